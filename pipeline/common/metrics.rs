//! Pair errors (METHOD.md section 3): for a frame with poses `(p_k, R_k)` and every pair
//! `i < j` of the object,
//!
//! * distance error `e_d = | |p_j − p_i| − L_ij |` (mm; the thesis' "erreur de translation"),
//! * vector error `e_v = |R_iᵀ (p_j − p_i) − t_ij|` (mm),
//! * rotation error `e_r = angle(R_ijᵀ · R_iᵀ R_j)` (degrees).
//!
//! They compare the measured (or corrected) relative poses with the object's known ones,
//! so they do not depend on any global rigid motion of the data.

use crate::common::geometry::{Quat, Vec3, angle_deg};
use crate::common::object::Pair;

/// The three errors of one pair in one frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairErrors {
    pub distance_mm: f64,
    pub vector_mm: f64,
    pub rotation_deg: f64,
}

/// The errors of `pair` given the poses of its two stations.
#[inline]
pub fn pair_errors(pair: &Pair, p_i: &Vec3, q_i: &Quat, p_j: &Vec3, q_j: &Quat) -> PairErrors {
    let d = p_j - p_i;
    let distance_mm = (d.norm() - pair.l_ij).abs();
    let vector_mm = (q_i.inverse() * d - pair.t_ij).norm();
    let rotation_deg = angle_deg(&(pair.r_ij.inverse() * q_i.inverse() * q_j));
    PairErrors {
        distance_mm,
        vector_mm,
        rotation_deg,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::geometry::quat_from_fastrak_euler_deg;
    use crate::common::object::{Object, StationPose};

    fn object() -> Object {
        Object {
            name: None,
            stations: vec![
                StationPose {
                    station: 1,
                    t: Vec3::zeros(),
                    r: quat_from_fastrak_euler_deg(0.0, 0.0, 0.0),
                },
                StationPose {
                    station: 2,
                    t: Vec3::new(200.0, 0.0, 0.0),
                    r: quat_from_fastrak_euler_deg(90.0, 0.0, 0.0),
                },
            ],
        }
    }

    #[test]
    fn exact_object_has_no_error_in_any_pose() {
        let o = object();
        let pair = &o.pairs()[0];
        let g = quat_from_fastrak_euler_deg(33.0, -20.0, 71.0);
        let b = Vec3::new(120.0, 400.0, -80.0);
        let e = pair_errors(
            pair,
            &(g * o.stations[0].t + b),
            &(g * o.stations[0].r),
            &(g * o.stations[1].t + b),
            &(g * o.stations[1].r),
        );
        assert!(
            e.distance_mm < 1e-9 && e.vector_mm < 1e-9 && e.rotation_deg < 1e-9,
            "{e:?}"
        );
    }

    #[test]
    fn hand_computed_errors() {
        let o = object();
        let pair = &o.pairs()[0];
        // station 2 measured 3 mm too far along x and 4 mm off along y, rotated 2° more
        let q2 = quat_from_fastrak_euler_deg(92.0, 0.0, 0.0);
        let e = pair_errors(
            pair,
            &Vec3::zeros(),
            &Quat::identity(),
            &Vec3::new(203.0, 4.0, 0.0),
            &q2,
        );
        assert!((e.distance_mm - ((203f64.powi(2) + 16.0).sqrt() - 200.0)).abs() < 1e-12);
        assert!((e.vector_mm - 5.0).abs() < 1e-12);
        assert!((e.rotation_deg - 2.0).abs() < 1e-9);
    }
}
