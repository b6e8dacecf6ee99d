//! The sensor terms' known answers: coil errors recovered exactly with the field (alone and
//! with mounting errors), the gauge, and a calibration that never turns.

use super::sensors::COMPONENTS;
use super::tests::{mounted_off, poses_turning, worst};
use super::*;
use crate::common::random::Rng;
use crate::fit::solve::fit as fit_model;
use crate::fit::solve::tests::{field_error, model_of, poses, synthetic_with_terms, tetra};
use crate::model::basis::BasisKind;
use crate::model::file::CompiledModel;
use crate::model::sensors::{SensorStation, SensorTerms};

/// Random coil errors of about `scale` per station, each station's trace 0 (the gauge of
/// both stages: what the fit can return exactly).
pub(super) fn coil_errors(object: &Object, scale: f64, seed: u64) -> SensorTerms {
    let mut rng = Rng::new(seed);
    let stations = object
        .stations
        .iter()
        .map(|st| {
            let mut e: [f64; COMPONENTS] = std::array::from_fn(|_| rng.normal() * scale);
            let mean = (e[0] + e[1] + e[2]) / 3.0;
            for v in &mut e[..3] {
                *v -= mean;
            }
            SensorStation {
                station: st.station,
                orientation: e,
                orientation_se: [0.0; COMPONENTS],
                position: e,
                position_se: [0.0; COMPONENTS],
            }
        })
        .collect();
    SensorTerms {
        form: String::new(),
        stations,
        separability: [0.0; 2],
    }
}

/// Poses turned at random about every axis by up to `deg`.
pub(super) fn poses_about_all(n: usize, seed: u64, deg: f64) -> Vec<(Vec3, crate::common::geometry::Quat)> {
    let mut rng = Rng::new(seed + 1);
    poses(n, seed, 250.0, 650.0)
        .into_iter()
        .map(|(c, _)| {
            let a = Vec3::from(rng.unit_vector()) * rng.range(0.0, deg).to_radians();
            (c, nalgebra::UnitQuaternion::from_scaled_axis(a))
        })
        .collect()
}

/// The largest difference between the fitted and the true components, both stages.
pub(super) fn terms_off(fit: &crate::fit::data::SensorFit, truth: &SensorTerms) -> f64 {
    let mut worst = 0.0f64;
    for (s, t) in truth.stations.iter().enumerate() {
        for kk in 0..COMPONENTS {
            worst = worst
                .max((fit.orientation[s][kk] - t.orientation[kk]).abs())
                .max((fit.position[s][kk] - t.position[kk]).abs());
        }
    }
    worst
}

/// Exact data of a degree-2 field and receivers with the coil errors of seed 5 at `poses`,
/// fitted with the sensor terms; the terms are checked to be recovered to 1e-6.
fn recovered(object: &Object, poses: &[(Vec3, crate::common::geometry::Quat)]) -> (CompiledModel, FitData, Fitted) {
    let truth_terms = coil_errors(object, 3e-3, 5);
    let (truth, data) = synthetic_with_terms(
        object,
        BasisKind::Legendre,
        2,
        vec![],
        poses,
        3,
        Some(truth_terms.clone()),
    );
    let params = FitParams {
        sensor_terms: true,
        max_iterations: 60,
        ..FitParams::default_for(2)
    };
    let fitted = fit_model(object, &data, &params).unwrap();
    let off = terms_off(fitted.sensor_terms.as_ref().unwrap(), &truth_terms);
    assert!(off < 1e-6, "coil errors off by {off:e}");
    (truth, data, fitted)
}

#[test]
fn known_coil_errors_are_recovered_exactly_with_the_field() {
    let object = tetra();
    let (truth, data, fitted) = recovered(&object, &poses_about_all(500, 13, 180.0));
    let terms = fitted.sensor_terms.as_ref().unwrap();
    let model = model_of(BasisKind::Legendre, 2, fitted.zones.clone(), vec![]).compile();
    let (ep, eq) = field_error(&model, &truth, &data.p);
    assert!(ep < 1e-6 && eq < 1e-6, "fields off by {ep:e}, {eq:e} (relative)");
    assert!(terms.separability.iter().all(|&r| r > 1e-4), "{:?}", terms.separability);
    assert!(terms.position_se.iter().flatten().all(|v| v.is_finite()));
    // the field alone cannot follow errors that turn with the sensors
    let plain = fit_model(&object, &data, &FitParams::default_for(2)).unwrap();
    let plain = model_of(BasisKind::Legendre, 2, plain.zones, vec![]).compile();
    let (pp, pq) = field_error(&plain, &truth, &data.p);
    assert!(pp > 1e-3 || pq > 1e-3, "{pp} {pq}");
}

#[test]
fn coil_errors_and_mounting_errors_are_recovered_together_with_zones() {
    let truth_object = mounted_off(1.0, 0.5, 7);
    let truth_terms = coil_errors(&truth_object, 3e-3, 8);
    let ps = poses_about_all(900, 4, 180.0);
    let (truth, data) = synthetic_with_terms(
        &truth_object,
        BasisKind::Legendre,
        2,
        vec![420.0],
        &ps,
        3,
        Some(truth_terms.clone()),
    );
    let params = FitParams {
        sensor_terms: true,
        refine_object: true,
        max_iterations: 60,
        zones: crate::common::zones::Zones {
            boundaries_mm: vec![420.0],
        },
        ..FitParams::default_for(2)
    };
    let fitted = fit_model(&tetra(), &data, &params).unwrap();
    let off = terms_off(fitted.sensor_terms.as_ref().unwrap(), &truth_terms);
    assert!(off < 1e-6, "coil errors off by {off:e}");
    let (dp, dr) = worst(&fitted.refined.as_ref().unwrap().object, &truth_object);
    assert!(dp < 1e-6 && dr < 1e-6, "stations off by {dp:e} mm, {dr:e}°");
    let model = model_of(BasisKind::Legendre, 2, fitted.zones.clone(), vec![420.0]).compile();
    let (ep, eq) = field_error(&model, &truth, &data.p);
    assert!(ep < 1e-6 && eq < 1e-6, "fields off by {ep:e}, {eq:e} (relative)");
}

#[test]
fn a_gain_common_to_all_sensors_is_the_fields_and_the_traces_are_held() {
    // every station with the same uniform gain: a linear position field, which the field
    // carries; the terms stay at the gauge (traces 0) and the data are fitted exactly
    let object = tetra();
    let mut terms = coil_errors(&object, 0.0, 1);
    for s in &mut terms.stations {
        s.position = [2e-3, 2e-3, 2e-3, 0.0, 0.0, 0.0];
    }
    let ps = poses_about_all(400, 21, 180.0);
    let (_, data) = synthetic_with_terms(&object, BasisKind::Legendre, 2, vec![], &ps, 3, Some(terms));
    let params = FitParams {
        sensor_terms: true,
        max_iterations: 60,
        ..FitParams::default_for(2)
    };
    let fitted = fit_model(&object, &data, &params).unwrap();
    let t = fitted.sensor_terms.unwrap();
    for s in 0..4 {
        assert!(
            t.orientation[s][..3].iter().sum::<f64>().abs() < 1e-12,
            "{:?}",
            t.orientation[s]
        );
    }
    let traces: f64 = t.position.iter().map(|e| e[0] + e[1] + e[2]).sum();
    assert!(traces.abs() < 1e-12, "{traces:e}");
    let worst = t.position.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs()));
    assert!(worst < 1e-6, "{worst:e}");
    assert!(fitted.position.rms_after < 1e-6, "{}", fitted.position.rms_after);
}

#[test]
fn a_calibration_that_never_turns_still_separates_the_sensor_terms() {
    // unlike a mounting error, a coil error moves each station by its own function of
    // position when the object never turns, which the common field cannot follow
    let z = Vec3::new(0.0, 0.0, 1.0);
    let (_, _, fitted) = recovered(&tetra(), &poses_turning(400, 5, z, 0.0));
    let terms = fitted.sensor_terms.as_ref().unwrap();
    assert!(terms.separability.iter().all(|&r| r > 1e-4), "{:?}", terms.separability);
}
