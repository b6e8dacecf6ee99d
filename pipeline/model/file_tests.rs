//! The model file's known answers: corrections of hand-made fields, zones and blending, and
//! the versions it refuses.

use super::*;
use crate::common::geometry::{angle_deg, quat_from_fastrak_euler_deg};

/// A degree-1 monomial model of `zones` (boundaries between them), each zone centred
/// at 0 with unit scale and a box of ±500 mm: `f_p = (a x, 0, 0)` and `f_q = (0, 0, s)`
/// in zone `z`, `(a, s)` given per zone.
pub(crate) fn linear(fields: &[(f64, f64)], boundaries: Vec<f64>) -> Model {
    let zones_def = Zones {
        boundaries_mm: boundaries,
    };
    let shape = Shape {
        basis: BasisKind::Monomial,
        degree: 1,
        zones: &zones_def,
        straddling: Straddling::Joint,
        method: "difference",
    };
    let basis = Basis::new(BasisKind::Monomial, 1);
    let term = |e: [u8; 3]| basis.terms.iter().position(|t| *t == e).unwrap();
    let zones = fields
        .iter()
        .enumerate()
        .map(|(z, &(a, s))| {
            let mut position = Field3::zeros(basis.len());
            position.x[term([1, 0, 0])] = a;
            let mut orientation = Field3::zeros(basis.len());
            orientation.z[term([0, 0, 0])] = s;
            let (r_min_mm, r_max_mm) = zones_def.range(z);
            ModelZone {
                index: z,
                r_min_mm,
                r_max_mm,
                centre_mm: [0.0; 3],
                scale_mm: [1.0; 3],
                box_min_mm: [-500.0; 3],
                box_max_mm: [500.0; 3],
                frames: 100,
                position,
                orientation,
            }
        })
        .collect();
    Model::bare(&shape, zones)
}

#[test]
fn a_pose_is_corrected_by_the_fields_of_its_zone() {
    let m = linear(&[(0.01, 0.002)], vec![]).compile();
    let mut phi = vec![0.0; m.basis.len()];
    let (p, q) = (
        Vec3::new(300.0, -20.0, 40.0),
        quat_from_fastrak_euler_deg(30.0, 10.0, -5.0),
    );
    let c = m.correct(&p, &q, &mut phi);
    assert!(c.ok && !c.outside_box && c.zone == 0);
    // p' = p + f_p(p), f_p = (0.01 x, 0, 0)
    assert!((c.p - Vec3::new(303.0, -20.0, 40.0)).norm() < 1e-12, "{:?}", c.p);
    // q' = q_e q, q_e = (sqrt(1 - s²), 0, 0, s): a rotation by 2 asin(s) about z
    let qe = c.q * q.inverse();
    assert!((angle_deg(&qe) - (2.0 * 0.002f64.asin()).to_degrees()).abs() < 1e-9);
    assert!((qe.axis().unwrap().into_inner() - Vec3::z()).norm() < 1e-9);
    assert!(c.q.w >= 0.0, "canonical sign");
}

#[test]
fn an_undefined_orientation_correction_is_refused_not_clipped() {
    let m = linear(&[(0.0, 1.5)], vec![]).compile();
    let mut phi = vec![0.0; m.basis.len()];
    let (p, q) = (Vec3::new(100.0, 0.0, 0.0), Quat::identity());
    let c = m.correct(&p, &q, &mut phi);
    assert!(!c.ok);
    assert_eq!((c.p, c.q), (p, q), "the measured pose is kept");
}

#[test]
fn zones_are_chosen_by_distance_and_blended_across_a_boundary() {
    let mut model = linear(&[(0.01, 0.0), (0.03, 0.0)], vec![400.0]);
    let m = model.compile();
    let mut phi = vec![0.0; m.basis.len()];
    assert_eq!(m.zone(&Vec3::new(399.9, 0.0, 0.0)), 0);
    assert_eq!(
        m.zone(&Vec3::new(400.0, 0.0, 0.0)),
        1,
        "a boundary belongs to the zone above"
    );
    let fx = |m: &CompiledModel, x: f64, phi: &mut [f64]| m.fields_at(&Vec3::new(x, 0.0, 0.0), phi).0.x;
    assert!((fx(&m, 300.0, &mut phi) - 3.0).abs() < 1e-12);
    assert!((fx(&m, 500.0, &mut phi) - 15.0).abs() < 1e-12);
    // a 20 mm band: the midpoint takes half of each zone's field, its edges either one
    model.blend_mm = 20.0;
    let m = model.compile();
    assert!((fx(&m, 400.0, &mut phi) - (4.0 + 12.0) / 2.0).abs() < 1e-12);
    assert!((fx(&m, 390.0, &mut phi) - 3.9).abs() < 1e-9);
    assert!((fx(&m, 410.0 + 1e-9, &mut phi) - 12.3).abs() < 1e-6);
    assert!((fx(&m, 395.0, &mut phi) - (0.75 * 3.95 + 0.25 * 11.85)).abs() < 1e-9);
}

#[test]
fn the_constants_frame_moves_corrected_poses_rigidly_and_the_box_is_flagged() {
    let mut model = linear(&[(0.01, 0.0)], vec![]);
    let r = quat_from_fastrak_euler_deg(90.0, 0.0, 0.0);
    let t = Vec3::new(1.0, 2.0, 3.0);
    model.constants.frame = Some(RigidMotion::new(&r, &t));
    let m = model.compile();
    let mut phi = vec![0.0; m.basis.len()];
    let c = m.correct(&Vec3::new(600.0, 0.0, 0.0), &Quat::identity(), &mut phi);
    // p'' = r (p + f_p) + t; a 90° azimuth turns x into y
    assert!((c.p - (r * Vec3::new(606.0, 0.0, 0.0) + t)).norm() < 1e-9, "{:?}", c.p);
    assert!((c.p - Vec3::new(1.0, 608.0, 3.0)).norm() < 1e-9, "{:?}", c.p);
    assert!(angle_deg(&(c.q * r.inverse())) < 1e-9);
    assert!(c.outside_box, "600 mm is beyond the ±500 mm box");
}

#[test]
fn model_files_of_another_version_or_inconsistent_are_refused() {
    let model = linear(&[(0.01, 0.0)], vec![]);
    let text = serde_json::to_string(&model).unwrap();
    assert_eq!(Model::parse(&text, "m.json").unwrap(), model);
    // a version-6 file (before fit.nuisance) is refused with what to do
    let other = text.replace("\"version\":7", "\"version\":6");
    let e = Model::parse(&other, "m.json").unwrap_err();
    assert!(matches!(e, ModelError::Version { found: 6, .. }), "{e}");
    assert!(e.to_string().contains("refit the model"), "{e}");
    let mut broken = model.clone();
    broken.boundaries_mm = vec![400.0];
    let e = Model::parse(&serde_json::to_string(&broken).unwrap(), "m.json").unwrap_err();
    assert!(
        matches!(
            e,
            ModelError::Invalid {
                source: Inconsistent::Zones {
                    zones: 1,
                    boundaries: 1
                },
                ..
            }
        ),
        "{e}"
    );
    let e = Model::parse("{\"format\": \"something else\"}", "m.json").unwrap_err();
    assert!(e.to_string().contains("not a model file"), "{e}");
}
