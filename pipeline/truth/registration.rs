//! Registration of the lab (optical) frame onto the transmitter frame, and what the
//! ingest found of a session's truth (`sessions/ID/truth.json`): its clock offset and
//! registration.

use crate::common::geometry::{Quat, Vec3};
use crate::truth::rigid::{RigidFit, kabsch};

/// The clock offset and the registration of the lab frame onto the transmitter frame,
/// as the ingest estimated them (`sessions/ID/truth.json`).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IngestTruth {
    /// optical time = tracker time + offset, s.
    pub offset_s: f64,
    pub offset_uncertainty_s: f64,
    /// The speed profiles' correlation at the offset (0 when the offset is configured).
    pub offset_correlation: f64,
    /// `x_transmitter = r x_lab + t`.
    pub rotation_wxyz: [f64; 4],
    pub translation_mm: [f64; 3],
    /// RMS distance between the registered optical sensor positions and the tracker's
    /// (those kept by the trimming), mm.
    pub registration_residual_mm: f64,
    /// Sensor positions used (within `registration_within_mm`, kept by the trimming).
    pub registration_sensors: usize,
    pub registration_within_mm: f64,
    pub note: String,
}

/// A registration `x_transmitter = r x_lab + t`, with what it was estimated from.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Registration {
    pub rotation_wxyz: [f64; 4],
    pub translation_mm: [f64; 3],
    /// RMS position residual of the sensors it kept, mm.
    pub residual_mm: f64,
    /// Sensor positions used, and left out by the trimming.
    pub used: usize,
    pub trimmed: usize,
}

impl Registration {
    pub fn of(fit: &RigidFit, used: usize, trimmed: usize) -> Registration {
        Registration {
            rotation_wxyz: crate::common::geometry::wxyz(&fit.r),
            translation_mm: fit.t.into(),
            residual_mm: fit.rms_mm,
            used,
            trimmed,
        }
    }

    /// The ingest's registration (`truth.json` of the session).
    pub fn from_ingest(t: &IngestTruth) -> Registration {
        Registration {
            rotation_wxyz: t.rotation_wxyz,
            translation_mm: t.translation_mm,
            residual_mm: t.registration_residual_mm,
            used: t.registration_sensors,
            trimmed: 0,
        }
    }

    pub fn rotation(&self) -> Quat {
        let [w, x, y, z] = self.rotation_wxyz;
        crate::common::geometry::quat_wxyz(w, x, y, z).unwrap_or_else(Quat::identity)
    }

    pub fn map(&self, p: &Vec3, q: &Quat) -> (Vec3, Quat) {
        let r = self.rotation();
        (r * p + Vec3::from(self.translation_mm), r * q)
    }
}

/// The rigid transform taking `lab` points onto `tracker` points, trimmed robustly: fit,
/// leave out the points farther than three times the median residual, refit (twice).
pub fn register(lab: &[Vec3], tracker: &[Vec3]) -> Option<Registration> {
    let mut keep: Vec<usize> = (0..lab.len()).collect();
    let mut fit = kabsch(lab, tracker)?;
    for _ in 0..2 {
        let res: Vec<f64> = (0..lab.len())
            .map(|i| (fit.r * lab[i] + fit.t - tracker[i]).norm())
            .collect();
        let mut sorted = res.clone();
        sorted.sort_by(f64::total_cmp);
        let limit = 3.0 * sorted[sorted.len() / 2];
        keep = (0..lab.len()).filter(|&i| res[i] <= limit).collect();
        let (a, b): (Vec<Vec3>, Vec<Vec3>) = keep.iter().map(|&i| (lab[i], tracker[i])).unzip();
        fit = kabsch(&a, &b)?;
    }
    Some(Registration::of(&fit, keep.len(), lab.len() - keep.len()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::geometry::angle_deg;
    use nalgebra::UnitQuaternion;

    #[test]
    fn registration_recovers_a_transform_and_trims_outliers() {
        let r = UnitQuaternion::from_euler_angles(0.3, -0.2, 1.1);
        let t = Vec3::new(100.0, -50.0, 20.0);
        let lab: Vec<Vec3> = (0..200)
            .map(|i| {
                let x = i as f64;
                Vec3::new((x * 0.37).sin() * 300.0, (x * 0.11).cos() * 200.0, x)
            })
            .collect();
        let mut trk: Vec<Vec3> = lab.iter().map(|p| r * p + t).collect();
        for i in (0..200).step_by(20) {
            trk[i].x += 50.0; // ten wild points
        }
        let reg = register(&lab, &trk).unwrap();
        assert_eq!((reg.used, reg.trimmed), (190, 10));
        assert!(reg.residual_mm < 1e-9);
        assert!(angle_deg(&(reg.rotation() * r.inverse())) < 1e-9);
        assert!((Vec3::from(reg.translation_mm) - t).norm() < 1e-9);
    }
}
