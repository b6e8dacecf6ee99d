//! The object's optical track: its poses per optical frame, interpolated to tracker
//! times without ever bridging a gap, and each sensor's true pose from it and the study's
//! geometry.

use crate::common::geometry::{Quat, Vec3, slerp};
use crate::common::object::Object;

/// The object's optical poses, in time order (lab frame; `None` where dropped).
#[derive(Clone, Debug, Default)]
pub struct Track {
    pub time_s: Vec<f64>,
    pub poses: Vec<Option<(Vec3, Quat)>>,
    pub rate_hz: f64,
}

impl Track {
    /// The object's pose at optical time `t`, interpolated (linear positions, spherical
    /// rotations) between the two optical frames around it, if both have a pose and are
    /// at most 1.5 periods apart.
    pub fn at(&self, t: f64) -> Option<(Vec3, Quat)> {
        let j = self.time_s.partition_point(|&x| x <= t);
        if j == 0 || j >= self.time_s.len() {
            return None;
        }
        let (t0, t1) = (self.time_s[j - 1], self.time_s[j]);
        if t1 - t0 > 1.5 / self.rate_hz {
            return None;
        }
        let ((p0, q0), (p1, q1)) = (self.poses[j - 1]?, self.poses[j]?);
        let w = (t - t0) / (t1 - t0);
        Some((p0 * (1.0 - w) + p1 * w, slerp(&q0, &q1, w)))
    }
}

/// Each sensor's true pose in the lab frame, `[frame][sensor]` in the object's station
/// order, at the frames' times shifted by the clock offset (optical = tracker + offset).
pub fn sensor_truth(object: &Object, track: &Track, times: &[f64], offset_s: f64) -> Vec<Option<Vec<(Vec3, Quat)>>> {
    times
        .iter()
        .map(|&t| {
            let (c, r) = track.at(t + offset_s)?;
            Some(object.stations.iter().map(|st| (c + r * st.t, r * st.r)).collect())
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    #[test]
    fn interpolation_is_linear_and_never_bridges_gaps() {
        let q0 = Quat::identity();
        let q1 = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.2);
        let track = Track {
            time_s: vec![0.0, 0.01, 0.02, 0.05],
            poses: vec![
                Some((Vec3::zeros(), q0)),
                Some((Vec3::new(10.0, 0.0, 0.0), q1)),
                None,
                Some((Vec3::zeros(), q0)),
            ],
            rate_hz: 100.0,
        };
        let (p, q) = track.at(0.0025).unwrap();
        assert!((p.x - 2.5).abs() < 1e-12);
        assert!((q.angle() - 0.05).abs() < 1e-12);
        assert!(track.at(0.015).is_none(), "a dropped pose");
        assert!(track.at(0.03).is_none(), "a gap of three periods");
        assert!(
            track.at(-0.001).is_none() && track.at(0.06).is_none(),
            "outside the recording"
        );
    }
}
