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
//!    such sensor position, trimmed (`truth::registration::register`). A few seconds with the object held
//!    close to the transmitter (a registration dwell) make it good to about 0.05° on the
//!    simulated sessions.
//! 2. *Constants from the truth* at the fit (`constants.method: truth` in the model, when
//!    every calibration session has a truth): the rigid motion taking the corrected
//!    calibration poses onto their registered truth is stored in the model
//!    (`constants.frame`) and applied after the polynomials, so corrected poses are in the
//!    transmitter frame the registration defines — also for `pipeline apply` later.
//! 3. *Refinement* here, after apply: the truth is registered again onto the corrected
//!    poses of every frame (`truth::registration::register`), and the absolute errors after correction use
//!    it; the refinement (angle and displacement between the two registrations, in the
//!    variant's `truth.json`) is what the model's constants left — nearly nothing with
//!    constants from the truth or a reference pose, the unobservable motion otherwise.
//!    Before correction the truth is registered by the ingest's transform.
//!
//! The interpolation never bridges a gap in the optical poses: a frame whose time falls
//! between two optical frames more than 1.5 periods apart, or next to a dropped pose, has
//! no truth.

use crate::common::geometry::{Quat, Vec3, angle_deg};
use crate::truth::registration::Registration;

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
/// truth (`[frame][sensor]`, lab frame) registered by `reg_before`, and against the truth
/// at the refined clock offset (`truth_after`) registered by `reg_after`.
pub fn absolute_errors(
    truth: &[Option<Vec<(Vec3, Quat)>>],
    truth_after: &[Option<Vec<(Vec3, Quat)>>],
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
            let (pa, qa) = match (after(f, s), &truth_after[f]) {
                (Some((ap, aq)), Some(ta)) => {
                    let (rp2, rq2) = reg_after.map(&ta[s].0, &ta[s].1);
                    ((ap - rp2).norm(), angle_deg(&(aq * rq2.inverse())))
                }
                _ => (f64::NAN, f64::NAN),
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
        version: 2,
        description: "Absolute errors of every sensor against the optical truth, per frame, before and after correction (the measured pose: the aligned frames'; the frame's fate: selection.parquet).",
        columns: vec![
            col("session", T::Utf8, None, "Session id."),
            col("frame", T::U64, None, "Frame id, as in frames.parquet."),
            col("station", T::U8, None, "Station number."),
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
) -> crate::common::columns::Table {
    use crate::common::columns::ColumnData as C;
    let f = |g: &dyn Fn(&AbsoluteError) -> f64| C::F64(errors.iter().map(g).collect());
    crate::common::columns::Table {
        columns: vec![
            C::ConstStr(session.to_string(), errors.len()),
            C::U64(errors.iter().map(|e| frame_ids[e.frame]).collect()),
            C::U8(errors.iter().map(|e| stations[e.sensor]).collect()),
            f(&|e| e.position_mm[0]),
            f(&|e| e.orientation_deg[0]),
            f(&|e| e.position_mm[1]),
            f(&|e| e.orientation_deg[1]),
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
    /// The clock offset refined with it (`truth::joint`), s, and the standard errors of
    /// the refined offset (s), rotation (°) and translation (mm) by a block jackknife.
    pub refined_offset_s: f64,
    pub refined_offset_uncertainty_s: f64,
    pub refined_rotation_uncertainty_deg: f64,
    pub refined_translation_uncertainty_mm: f64,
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
