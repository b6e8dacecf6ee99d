//! The nuisance field's known answers: with a distortion beyond the study's degree, the
//! stations and the coil errors estimated with a field that can follow it are exact (on
//! every n-th frame too), where the study's own field lets them take up its misfit.

use super::tests::{mounted_off, worst};
use super::tests_sensors::{coil_errors, poses_about_all, terms_off};
use super::*;
use crate::fit::solve::fit as fit_model;
use crate::fit::solve::tests::{synthetic_with_terms, tetra};
use crate::model::basis::BasisKind;

#[test]
fn stations_and_coil_errors_estimated_with_a_field_that_follows_the_distortion_are_exact() {
    let truth_object = mounted_off(1.0, 0.5, 7);
    let truth_terms = coil_errors(&truth_object, 3e-3, 5);
    let ps = poses_about_all(1800, 17, 180.0);
    // a degree-4 distortion, the study's field of degree 2
    let (_, data) = synthetic_with_terms(
        &truth_object,
        BasisKind::Legendre,
        4,
        vec![],
        &ps,
        3,
        Some(truth_terms.clone()),
    );
    let with = |nuisance_degree: usize, nuisance_frames: usize| FitParams {
        refine_object: true,
        sensor_terms: true,
        max_iterations: 60,
        nuisance_degree,
        nuisance_frames,
        ..FitParams::default_for(2)
    };
    // on every frame, exact; on every other frame within 1e-4 mm: the joint fit of a
    // degree-4 field with both settles there on fewer frames (a few hundred of exact data
    // give 1e-4 to 1e-3 mm, in the one joint fit too: ARCHITECTURE, "The nuisance field")
    for (frames, stride, tol) in [(1800, 1, 1e-6), (900, 2, 1e-4)] {
        let fitted = fit_model(&tetra(), &data, &with(4, frames)).unwrap();
        let (dp, dr) = worst(&fitted.refined.as_ref().unwrap().object, &truth_object);
        let off = terms_off(fitted.sensor_terms.as_ref().unwrap(), &truth_terms);
        assert!(
            dp < tol && dr < tol,
            "stations off by {dp:e} mm, {dr:e}° (stride {stride})"
        );
        assert!(off < tol, "coil errors off by {off:e} (stride {stride})");
        let n = fitted.nuisance.as_ref().expect("the nuisance field is reported");
        assert_eq!((n.degree, n.frames, n.stride), (4, 1800 / stride, stride));
        // the study's field is of its own degree, fitted on every frame
        assert_eq!(fitted.zones[0].position.x.len(), 10);
        assert_eq!(fitted.frames, 1800);
        assert!(fitted.orientation.stop.contains("held at those of a degree-4 field"));
        let se = &fitted.refined.as_ref().unwrap().position_se_mm;
        assert!(se.iter().flatten().all(|v| v.is_finite()), "{se:?}");
    }
    // estimated with the study's own field (the nuisance degree not above it: one joint
    // fit), the stations and terms take up the misfit of a field that cannot follow it
    let one = fit_model(&tetra(), &data, &with(2, 1800)).unwrap();
    assert!(one.nuisance.is_none());
    let (dp, dr) = worst(&one.refined.as_ref().unwrap().object, &truth_object);
    let off = terms_off(one.sensor_terms.as_ref().unwrap(), &truth_terms);
    eprintln!("one joint fit at degree 2: stations off by {dp:e} mm, {dr:e}°, coil errors by {off:e}");
    assert!(dp > 1e-2 && off > 1e-5, "{dp:e} mm, {dr:e}°, {off:e}");
}

#[test]
fn a_calibration_too_short_for_the_nuisance_field_is_refused_with_its_keys() {
    // 40 frames: enough for the study's degree-2 field, not for a degree-6 one
    let ps = poses_about_all(40, 3, 180.0);
    let (_, data) = synthetic_with_terms(&tetra(), BasisKind::Legendre, 2, vec![], &ps, 3, None);
    let params = FitParams {
        sensor_terms: true,
        ..FitParams::default_for(2)
    };
    let e = fit_model(&tetra(), &data, &params).unwrap_err();
    assert!(
        matches!(&e, FitError::Nuisance { what: "the sensor terms", degree: 6, frames: 40, source } if matches!(**source, FitError::TooFewFrames { .. })),
        "{e:?}"
    );
    let text = e.to_string();
    assert!(
        text.contains("fit.nuisance_degree") && text.contains("degree-6 field on 40"),
        "{text}"
    );
    // with the nuisance field at the study's degree, the one joint fit
    let one = FitParams {
        nuisance_degree: 2,
        ..params
    };
    assert!(fit_model(&tetra(), &data, &one).is_ok());
}

/// The record bound of a field fitted with the stations held covers its own error 95 %
/// of the time: its fold-out changes carry the held stations' (noisy calibrations of an
/// exact degree-2 field with mounting errors, turned by up to 20° so that the stations'
/// error matters; the stations estimated at degree 3 on every other frame). Measured:
/// 0.920 inside; with the held stations' fold-out changes left out, 0.095.
#[test]
fn with_the_stations_held_the_record_bound_still_covers_the_fields_error() {
    use crate::fit::uncertainty::{coverage, noise_model};
    use crate::model::file::Model;
    use crate::model::uncertainty::{Uncertainty, Widening};
    let truth_object = mounted_off(1.0, 0.5, 7);
    let at = crate::fit::solve::tests::poses(60, 99, 300.0, 650.0);
    let (mut inside, mut total, mut ratio) = (0usize, 0usize, 0.0);
    for rep in 0..40u64 {
        let ps = poses_about_all(150, 1000 + rep, 20.0);
        let (truth, mut data) = synthetic_with_terms(&truth_object, BasisKind::Legendre, 2, vec![], &ps, 5, None);
        let mut rng = crate::common::random::Rng::new(rep);
        for p in data.p.iter_mut() {
            *p += Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.5;
        }
        let params = FitParams {
            refine_object: true,
            nuisance_degree: 3,
            nuisance_frames: 75,
            ..FitParams::default_for(2)
        };
        let fitted = fit_model(&tetra(), &data, &params).unwrap();
        assert!(fitted.nuisance.is_some());
        let cov = fitted.covariance.clone().unwrap();
        let mut model = Model::bare(&params.shape(), fitted.zones.clone());
        model.uncertainty = Some(Uncertainty {
            method: String::new(),
            confidence: 0.95,
            folds: crate::fit::prepare::FOLDS,
            orientation: cov.orientation.clone(),
            position: cov.position.clone(),
            noise: noise_model(&tetra(), &data, &model.compile()),
            coverage: coverage(&data),
            widening: Widening::none(),
        });
        let (i, t, r) = crate::fit::uncertainty::tests::bound_coverage(&model.compile(), &truth, &at);
        (inside, total, ratio) = (inside + i, total + t, ratio + r);
    }
    let frac = inside as f64 / total as f64;
    eprintln!(
        "held stations: {frac} inside (mean error/bound {})",
        ratio / total as f64
    );
    assert!(
        (0.90..=0.99).contains(&frac),
        "{frac} (mean error/bound {})",
        ratio / total as f64
    );
}
