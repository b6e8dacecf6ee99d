//! The joint fit's known answers: mounting errors recovered exactly with the field, and
//! the refusal of a calibration that does not turn the object about every axis.

use nalgebra::UnitQuaternion;

use super::geometry::Geometry;
use super::*;
use crate::common::geometry::{Quat, angle_deg};
use crate::common::random::Rng;
use crate::fit::solve::fit as fit_model;
use crate::fit::solve::tests::{field_error, model_of, poses, synthetic_with, tetra};
use crate::model::basis::BasisKind;

/// The nominal tetrahedron with stations 2–4 mounted about `mm` and `deg` off, brought
/// back to the nominal size (which the pairs cannot see).
pub(crate) fn mounted_off(mm: f64, deg: f64, seed: u64) -> Object {
    let nominal = tetra();
    let mut g = Geometry::new(&nominal);
    g.object = crate::simulate::session::mounted_with_errors(&nominal, mm, deg, seed);
    g.translated(&[0.0; 9]).object
}

pub(super) fn worst(a: &Object, b: &Object) -> (f64, f64) {
    a.stations
        .iter()
        .zip(&b.stations)
        .fold((0.0f64, 0.0f64), |(p, r), (x, y)| {
            (p.max((x.t - y.t).norm()), r.max(angle_deg(&(x.r * y.r.inverse()))))
        })
}

#[test]
fn known_mounting_errors_are_recovered_exactly_with_the_field() {
    let truth_object = mounted_off(1.0, 0.5, 7);
    let nominal = tetra();
    let (before_mm, before_deg) = worst(&truth_object, &nominal);
    assert!(before_mm > 0.5 && before_deg > 0.3, "{before_mm} {before_deg}");
    let ps = poses(400, 11, 250.0, 650.0);
    let (truth, data) = synthetic_with(&truth_object, BasisKind::Legendre, 2, vec![], &ps, 3);
    let params = FitParams {
        refine_object: true,
        max_iterations: 60,
        ..FitParams::default_for(2)
    };
    let fitted = fit_model(&nominal, &data, &params).unwrap();
    let refined = fitted.refined.as_ref().unwrap();
    let (dp, dr) = worst(&refined.object, &truth_object);
    assert!(dp < 1e-6 && dr < 1e-6, "stations off by {dp:e} mm, {dr:e}°");
    let model = model_of(BasisKind::Legendre, 2, fitted.zones.clone(), vec![]).compile();
    let (ep, eq) = field_error(&model, &truth, &data.p);
    assert!(ep < 1e-6 && eq < 1e-6, "fields off by {ep:e}, {eq:e} (relative)");
    // without the refinement the same data gives a field that is not there
    let plain = fit_model(&nominal, &data, &FitParams::default_for(2)).unwrap();
    let plain = model_of(BasisKind::Legendre, 2, plain.zones, vec![]).compile();
    let (pp, pq) = field_error(&plain, &truth, &data.p);
    assert!(pp > 1e-3 || pq > 1e-3, "{pp} {pq}");
}

/// Poses whose orientation turns only by `deg` about `axis` (and a little noise-free
/// jitter of none): what a sweep that never turns the object gives.
pub(super) fn poses_turning(n: usize, seed: u64, axis: Vec3, deg: f64) -> Vec<(Vec3, Quat)> {
    let mut rng = Rng::new(seed);
    poses(n, seed, 250.0, 650.0)
        .into_iter()
        .map(|(c, _)| {
            (
                c,
                UnitQuaternion::from_scaled_axis(axis.normalize() * rng.range(-deg, deg).to_radians()),
            )
        })
        .collect()
}

#[test]
fn an_object_that_never_turns_or_turns_about_one_axis_is_refused_with_the_motion_it_lacks() {
    let truth_object = mounted_off(1.0, 0.5, 7);
    let about_all = |deg: f64| {
        let mut rng = Rng::new(9);
        poses(400, 5, 250.0, 650.0)
            .into_iter()
            .map(|(c, _)| {
                let a = Vec3::from(rng.unit_vector()) * rng.range(0.0, deg).to_radians();
                (c, UnitQuaternion::from_scaled_axis(a))
            })
            .collect::<Vec<_>>()
    };
    let z = Vec3::new(0.0, 0.0, 1.0);
    for (ps, refused, what) in [
        (poses_turning(400, 5, z, 0.0), true, "least-turned axis"),
        (poses_turning(400, 5, z, 30.0), true, "about its most-turned one"),
        (about_all(10.0), false, ""),
    ] {
        let (_, data) = synthetic_with(&truth_object, BasisKind::Legendre, 2, vec![], &ps, 3);
        let params = FitParams {
            refine_object: true,
            ..FitParams::default_for(2)
        };
        match fit_model(&tetra(), &data, &params) {
            Err(FitError::ObjectInseparable { motion, ratio, .. }) => {
                assert!(refused, "refused: {ratio:e}");
                assert!(motion.contains(what), "{motion}");
            }
            Ok(f) => {
                assert!(!refused, "not refused: {:?}", f.refined.as_ref().unwrap().separability);
                let (dp, dr) = worst(&f.refined.unwrap().object, &truth_object);
                assert!(dp < 1e-6 && dr < 1e-6, "{dp:e} {dr:e}");
            }
            Err(e) => panic!("{e}"),
        }
    }
}

#[test]
fn mounting_errors_are_recovered_with_zones_joint_or_apart_and_with_gradient_rows() {
    let truth_object = mounted_off(1.0, 0.5, 21);
    let ps = poses(900, 2, 200.0, 720.0);
    let (truth, data) = synthetic_with(&truth_object, BasisKind::Legendre, 3, vec![420.0], &ps, 3);
    for (method, straddling) in [
        (
            crate::fit::config::Method::Difference,
            crate::common::zones::Straddling::Joint,
        ),
        (
            crate::fit::config::Method::Gradient,
            crate::common::zones::Straddling::Joint,
        ),
        (
            crate::fit::config::Method::Difference,
            crate::common::zones::Straddling::Drop,
        ),
    ] {
        let params = FitParams {
            method,
            straddling,
            refine_object: true,
            max_iterations: 60,
            zones: crate::common::zones::Zones {
                boundaries_mm: vec![420.0],
            },
            ..FitParams::default_for(3)
        };
        let fitted = fit_model(&tetra(), &data, &params).unwrap();
        let (dp, dr) = worst(&fitted.refined.as_ref().unwrap().object, &truth_object);
        assert!(dp < 1e-6 && dr < 1e-6, "{method:?} {straddling:?}: {dp:e} mm, {dr:e}°");
        if straddling == crate::common::zones::Straddling::Joint {
            let model = model_of(BasisKind::Legendre, 3, fitted.zones.clone(), vec![420.0]).compile();
            let (ep, eq) = field_error(&model, &truth, &data.p);
            assert!(ep < 1e-6 && eq < 1e-6, "{method:?}: fields off by {ep:e}, {eq:e}");
        }
    }
}

#[test]
fn huber_and_ridge_leave_exact_data_where_it_is_and_the_errors_are_stated() {
    let truth_object = mounted_off(1.0, 0.5, 7);
    let ps = poses(400, 11, 250.0, 650.0);
    let (_, data) = synthetic_with(&truth_object, BasisKind::Legendre, 2, vec![], &ps, 3);
    let params = FitParams {
        refine_object: true,
        huber_k: Some(2.0),
        ..FitParams::default_for(2)
    };
    let fitted = fit_model(&tetra(), &data, &params).unwrap();
    let refined = fitted.refined.unwrap();
    let (dp, dr) = worst(&refined.object, &truth_object);
    assert!(dp < 1e-6 && dr < 1e-6, "Huber: {dp:e} mm, {dr:e}°");
    // exact data: the standard errors vanish with the residuals; the gauge station has none
    assert_eq!(refined.position_se_mm[0], [0.0; 3]);
    assert!(refined.position_se_mm[1..].iter().flatten().all(|v| *v < 1e-9));
    let ridge = FitParams {
        refine_object: true,
        ridge: Some(crate::fit::config::Ridge {
            position: 1e-3,
            orientation: 1e-9,
            degree_weighted: false,
        }),
        ..FitParams::default_for(2)
    };
    let fitted = fit_model(&tetra(), &data, &ridge).unwrap();
    let (dp, dr) = worst(&fitted.refined.unwrap().object, &truth_object);
    // a small ridge biases the field, and so the stations, a little
    assert!(dp < 0.05 && dr < 0.05, "ridge: {dp} mm, {dr}°");
}
