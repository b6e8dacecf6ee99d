//! Absolute errors against an optical ground truth (METHOD.md section 8): the object's
//! optical pose interpolated to each tracker frame, each sensor's true pose from it and the
//! study's geometry, the registration of the lab frame onto the transmitter frame, and per
//! sensor and frame the position and orientation errors before and after correction.
//!
//! **Registration, then constants.** The object-only fit cannot see a global rigid motion
//! of the corrected data (METHOD.md 5.4), and the registration of the lab frame onto the
//! transmitter frame is a rigid motion too: from corrected poses and the truth alone only
//! their composition can be known. So the two are fixed in order:
//!
//! 1. *Registration* at ingest (`sessions/ID/truth.json`), from the *measured* positions of
//!    the sensors within `optical.register_within_mm` of the transmitter, where distortion
//!    is smallest (errors grow with the fourth power of the distance): rigid fit of every
//!    such sensor position, trimmed ([`register`]). A few seconds with the object held
//!    close to the transmitter (a registration dwell) make it good to about 0.05° on the
//!    simulated sessions.
//! 2. *Constants from the truth* at the fit (`constants.method: truth` in the model, when
//!    every calibration session has a truth): the rigid motion taking the corrected
//!    calibration poses onto their registered truth is stored in the model
//!    (`constants.frame`) and applied after the polynomials, so corrected poses are in the
//!    transmitter frame the registration defines — also for `pipeline apply` later.
//! 3. *Refinement* here, after apply: the truth is registered again onto the corrected
//!    poses of every frame ([`register`]), and the absolute errors after correction use
//!    it; the refinement (angle and displacement between the two registrations, in the
//!    variant's `truth.json`) is what the model's constants left — nearly nothing with
//!    constants from the truth or a reference pose, the unobservable motion otherwise.
//!    Before correction the truth is registered by the ingest's transform.
//!
//! The interpolation never bridges a gap in the optical poses: a frame whose time falls
//! between two optical frames more than 1.5 periods apart, or next to a dropped pose, has
//! no truth.

use crate::common::geometry::{Quat, Vec3, angle_deg, slerp};
use crate::common::object::Object;
use crate::truth::rigid::{RigidFit, kabsch};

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
    pub fn from_ingest(t: &crate::run::tasks::Truth) -> Registration {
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

/// One sensor in one frame: its distance from the transmitter (measured) and its absolute
/// errors before and after correction (NaN where there is no corrected pose).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AbsoluteError {
    pub frame: usize,
    pub sensor: usize,
    /// Measured position, transmitter frame.
    pub p: Vec3,
    pub r_mm: f64,
    pub position_mm: [f64; 2],
    pub orientation_deg: [f64; 2],
}

/// The absolute errors of `before` and `after` poses (`[frame][sensor]`) against the
/// truth (`[frame][sensor]`, lab frame), registered by `reg_before` and `reg_after`.
pub fn absolute_errors(
    truth: &[Option<Vec<(Vec3, Quat)>>],
    before: &dyn Fn(usize, usize) -> (Vec3, Quat),
    after: &dyn Fn(usize, usize) -> Option<(Vec3, Quat)>,
    reg_before: &Registration,
    reg_after: &Registration,
) -> Vec<AbsoluteError> {
    let mut out = Vec::new();
    for (f, t) in truth.iter().enumerate() {
        let Some(t) = t else { continue };
        for (s, (tp, tq)) in t.iter().enumerate() {
            let (bp, bq) = before(f, s);
            let (rp, rq) = reg_before.map(tp, tq);
            let (pa, qa) = match after(f, s) {
                Some((ap, aq)) => {
                    let (rp2, rq2) = reg_after.map(tp, tq);
                    ((ap - rp2).norm(), angle_deg(&(aq * rq2.inverse())))
                }
                None => (f64::NAN, f64::NAN),
            };
            out.push(AbsoluteError {
                frame: f,
                sensor: s,
                p: bp,
                r_mm: bp.norm(),
                position_mm: [(bp - rp).norm(), pa],
                orientation_deg: [angle_deg(&(bq * rq.inverse())), qa],
            });
        }
    }
    out
}

/// The contract of `absolute.parquet`: one row per sensor and frame with a truth.
pub fn spec() -> crate::common::columns::TableSpec {
    use crate::common::columns::{ColumnType as T, col};
    crate::common::columns::TableSpec {
        name: "absolute",
        version: 1,
        description: "Absolute errors of every sensor against the optical truth, per frame, before and after correction.",
        columns: vec![
            col("session", T::Utf8, None, "Session id."),
            col("frame", T::U64, None, "Frame id, as in frames.parquet."),
            col("station", T::U8, None, "Station number."),
            col("x_mm", T::F64, Some("mm"), "Measured position, x (transmitter frame)."),
            col("y_mm", T::F64, Some("mm"), "Measured position, y."),
            col("z_mm", T::F64, Some("mm"), "Measured position, z."),
            col("r_mm", T::F64, Some("mm"), "Measured distance of the sensor from the transmitter."),
            col(
                "position_error_mm",
                T::F64,
                Some("mm"),
                "|measured − registered truth|, the truth registered by the ingest's transform.",
            ),
            col(
                "orientation_error_deg",
                T::F64,
                Some("deg"),
                "Angle of measured ⊗ truthᵀ, same registration.",
            ),
            col(
                "position_error_after_mm",
                T::F64,
                Some("mm"),
                "|corrected − registered truth|, the truth registered onto the corrected poses (null without a corrected pose).",
            )
            .nullable(),
            col(
                "orientation_error_after_deg",
                T::F64,
                Some("deg"),
                "Angle of corrected ⊗ truthᵀ, same registration (null without a corrected pose).",
            )
            .nullable(),
            col("kept", T::Bool, None, "The frame is kept by its role's filters."),
        ],
        per_station_pattern: None,
    }
}

/// The rows of [`spec`]: `frame_ids` and `stations` translate frame and sensor indices.
pub fn to_table(
    session: &str,
    errors: &[AbsoluteError],
    frame_ids: &[u64],
    stations: &[u8],
    kept: &[bool],
) -> crate::common::columns::Table {
    use crate::common::columns::ColumnData as C;
    let f = |g: &dyn Fn(&AbsoluteError) -> f64| C::F64(errors.iter().map(g).collect());
    crate::common::columns::Table {
        columns: vec![
            C::ConstStr(session.to_string(), errors.len()),
            C::U64(errors.iter().map(|e| frame_ids[e.frame]).collect()),
            C::U8(errors.iter().map(|e| stations[e.sensor]).collect()),
            f(&|e| e.p.x),
            f(&|e| e.p.y),
            f(&|e| e.p.z),
            f(&|e| e.r_mm),
            f(&|e| e.position_mm[0]),
            f(&|e| e.orientation_deg[0]),
            f(&|e| e.position_mm[1]),
            f(&|e| e.orientation_deg[1]),
            C::Bool(errors.iter().map(|e| kept[e.frame]).collect()),
        ],
    }
}

/// What a session's truth said for one variant (`variants/V/sessions/ID/truth.json`).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TruthReport {
    pub offset_s: f64,
    pub offset_uncertainty_s: f64,
    /// The ingest's registration, from measured poses near the transmitter: the truth
    /// before correction is registered by it.
    pub registration: Registration,
    /// The registration refined onto the corrected poses of every frame: the truth after
    /// correction is registered by it. It differs from `registration` by what the model's
    /// constants leave (nearly nothing when they were fixed from the truth, `constants.method:
    /// truth`; the unobservable rigid motion of METHOD.md 5.4 otherwise).
    pub refined: Registration,
    /// Between the two: rotation (°) and displacement at the centroid of the session's
    /// true sensor positions (mm).
    pub refinement_deg: f64,
    pub refinement_mm: f64,
    pub frames: usize,
    pub frames_with_truth: usize,
    /// Mean absolute errors over the sensors of every frame with a truth: position (mm)
    /// and orientation (°), before and after.
    pub mean_position_mm: [f64; 2],
    pub mean_orientation_deg: [f64; 2],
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
