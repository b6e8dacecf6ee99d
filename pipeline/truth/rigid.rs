//! Rigid registration by SVD (Kabsch/Horn; METHOD.md section 8): the rotation and
//! translation that best map known points onto measured ones in the least-squares sense,
//! and its use on optical recordings: the calibration object's pose in every optical
//! frame from the markers named in the study.
//!
//! A frame with fewer than 3 visible markers, or with markers (nearly) collinear, has no
//! pose; nor has a frame whose fit residual (RMS distance between the measured markers and
//! the fitted ones) exceeds the threshold — which is what catches a labelling error such
//! as two swapped markers. Every dropped frame is counted by reason.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion};

use crate::common::geometry::{Quat, Vec3};
use crate::formats::optical::Optical;

/// A rigid transform `x ↦ r x + t` and the RMS residual of the fit (mm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidFit {
    pub r: Quat,
    pub t: Vec3,
    pub rms_mm: f64,
}

/// The rigid transform mapping `model[i]` onto `observed[i]`, or `None` with fewer than 3
/// points or points that do not fix a rotation (collinear within `1e-6` of their spread).
pub fn kabsch(model: &[Vec3], observed: &[Vec3]) -> Option<RigidFit> {
    let n = model.len();
    if n < 3 || observed.len() != n {
        return None;
    }
    let cm = model.iter().sum::<Vec3>() / n as f64;
    let co = observed.iter().sum::<Vec3>() / n as f64;
    let mut h = Matrix3::zeros();
    for (a, b) in model.iter().zip(observed) {
        h += (a - cm) * (b - co).transpose();
    }
    let svd = h.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut s = svd.singular_values.as_slice().to_vec();
    s.sort_by(|a, b| b.total_cmp(a));
    // two independent directions are needed to fix a rotation
    if s[1] <= 1e-6 * s[0].max(1e-300) {
        return None;
    }
    let mut d = Matrix3::identity();
    if (vt.transpose() * u.transpose()).determinant() < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let rm = vt.transpose() * d * u.transpose();
    let r = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(rm));
    let t = co - r * cm;
    let rms = (model
        .iter()
        .zip(observed)
        .map(|(a, b)| (r * a + t - b).norm_squared())
        .sum::<f64>()
        / n as f64)
        .sqrt();
    Some(RigidFit { r, t, rms_mm: rms })
}

/// Why an optical frame has no object pose.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Dropped {
    /// Fewer than 3 of the object's markers visible (or visible ones collinear).
    TooFewMarkers,
    /// The fit residual is above the threshold (a swapped or mislabelled marker).
    Residual,
}

/// The object's pose in every optical frame, and counts of dropped frames.
#[derive(Clone, Debug, PartialEq)]
pub struct ObjectPoses {
    /// Per optical frame: the object pose in the optical frame (`None`: dropped).
    pub poses: Vec<Option<RigidFit>>,
    /// Per optical frame: why it was dropped.
    pub reasons: Vec<Option<Dropped>>,
    pub too_few_markers: usize,
    pub residual: usize,
}

/// A marker the study names that the recording lacks.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("marker {label:?} is not in the recording (it has {has})")]
pub struct UnknownMarker {
    pub label: String,
    /// The recording's first markers, comma-separated.
    pub has: String,
}

/// Fits the object's pose per frame from `markers` (label, position in the object frame).
/// Labels must exist in the recording; the error names the missing ones.
pub fn object_poses(
    optical: &Optical,
    markers: &[(String, Vec3)],
    max_residual_mm: f64,
) -> Result<ObjectPoses, UnknownMarker> {
    let index: Vec<usize> = markers
        .iter()
        .map(|(l, _)| optical.marker(l).ok_or_else(|| l.clone()))
        .collect::<Result<_, _>>()
        .map_err(|label| UnknownMarker {
            label,
            has: optical.markers.iter().take(12).cloned().collect::<Vec<_>>().join(", "),
        })?;
    let mut out = ObjectPoses {
        poses: Vec::with_capacity(optical.n_frames()),
        reasons: Vec::with_capacity(optical.n_frames()),
        too_few_markers: 0,
        residual: 0,
    };
    let (mut model, mut observed) = (Vec::new(), Vec::new());
    for f in 0..optical.n_frames() {
        model.clear();
        observed.clear();
        for (k, &m) in index.iter().enumerate() {
            if let Some(p) = optical.at(f, m) {
                model.push(markers[k].1);
                observed.push(Vec3::from(p));
            }
        }
        match kabsch(&model, &observed) {
            None => {
                out.too_few_markers += 1;
                out.poses.push(None);
                out.reasons.push(Some(Dropped::TooFewMarkers));
            }
            Some(fit) if fit.rms_mm > max_residual_mm => {
                out.residual += 1;
                out.poses.push(None);
                out.reasons.push(Some(Dropped::Residual));
            }
            Some(fit) => {
                out.poses.push(Some(fit));
                out.reasons.push(None);
            }
        }
    }
    Ok(out)
}

/// The contract of `optical-poses.parquet`.
pub fn poses_spec() -> crate::common::columns::TableSpec {
    use crate::common::columns::{ColumnType as T, col};
    let mut columns = vec![
        col("session", T::Utf8, None, "Session id."),
        col("frame", T::U64, None, "Optical frame number, as in the recording."),
        col("time_s", T::F64, Some("s"), "frame / rate: the optical clock's time."),
    ];
    for (c, d) in [("x_mm", "x"), ("y_mm", "y"), ("z_mm", "z")] {
        columns.push(
            col(
                c,
                T::F64,
                Some("mm"),
                format!("Object origin, {d}, optical lab frame (null when dropped)."),
            )
            .nullable(),
        );
    }
    for c in ["qw", "qx", "qy", "qz"] {
        columns.push(
            col(
                c,
                T::F64,
                None,
                "Object orientation, optical lab frame (null when dropped).",
            )
            .nullable(),
        );
    }
    columns.push(
        col(
            "residual_mm",
            T::F64,
            Some("mm"),
            "RMS distance of the markers to the fitted ones.",
        )
        .nullable(),
    );
    columns.push(col(
        "status",
        T::Utf8,
        None,
        "`ok`, `too_few_markers` (fewer than 3, or collinear) or `residual` (above the threshold).",
    ));
    crate::common::columns::TableSpec {
        name: "optical_poses",
        version: 1,
        description: "The calibration object's pose in every optical frame, from its markers by SVD.",
        columns,
        per_station_pattern: None,
    }
}

/// The poses as a table matching [`poses_spec`]; `reasons[f]` for dropped frames.
pub fn poses_table(
    session: &str,
    optical: &Optical,
    poses: &[Option<RigidFit>],
    reasons: &[Option<Dropped>],
) -> crate::common::columns::Table {
    use crate::common::columns::ColumnData as C;
    let n = poses.len();
    let f = |g: &dyn Fn(&RigidFit) -> f64| C::F64(poses.iter().map(|p| p.as_ref().map_or(f64::NAN, g)).collect());
    crate::common::columns::Table {
        columns: vec![
            C::ConstStr(session.to_string(), n),
            C::U64(optical.frames.clone()),
            C::F64(optical.frames.iter().map(|&k| k as f64 / optical.rate_hz).collect()),
            f(&|p| p.t.x),
            f(&|p| p.t.y),
            f(&|p| p.t.z),
            f(&|p| p.r.w),
            f(&|p| p.r.i),
            f(&|p| p.r.j),
            f(&|p| p.r.k),
            f(&|p| p.rms_mm),
            C::Str(
                reasons
                    .iter()
                    .map(|r| match r {
                        None => "ok",
                        Some(Dropped::TooFewMarkers) => "too_few_markers",
                        Some(Dropped::Residual) => "residual",
                    })
                    .map(str::to_string)
                    .collect(),
            ),
        ],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn object() -> Vec<(String, Vec3)> {
        [
            ("m1", [0.0, 0.0, 0.0]),
            ("m2", [120.0, 0.0, 0.0]),
            ("m3", [0.0, 90.0, 0.0]),
            ("m4", [30.0, 40.0, 70.0]),
        ]
        .iter()
        .map(|(l, p)| (format!("obj:{l}"), Vec3::from(*p)))
        .collect()
    }

    fn recording(poses: &[(Quat, Vec3)], swap_in_frame: Option<usize>, hide: &[(usize, usize)]) -> Optical {
        let obj = object();
        let mut o = Optical {
            rate_hz: 100.0,
            markers: obj.iter().map(|(l, _)| l.clone()).collect(),
            frames: (1..=poses.len() as u64).collect(),
            positions: Vec::new(),
        };
        for (f, (r, t)) in poses.iter().enumerate() {
            let mut pts: Vec<[f64; 3]> = obj.iter().map(|(_, p)| (r * p + t).into()).collect();
            if swap_in_frame == Some(f) {
                pts.swap(0, 1);
            }
            for (m, p) in pts.into_iter().enumerate() {
                o.positions.push((!hide.contains(&(f, m))).then_some(p));
            }
        }
        o
    }

    #[test]
    fn a_known_pose_is_recovered() {
        let r = UnitQuaternion::from_euler_angles(0.3, -1.1, 2.0);
        let t = Vec3::new(400.0, -250.0, 900.0);
        let model: Vec<Vec3> = object().into_iter().map(|(_, p)| p).collect();
        let observed: Vec<Vec3> = model.iter().map(|p| r * p + t).collect();
        let fit = kabsch(&model, &observed).unwrap();
        assert!(fit.r.angle_to(&r) < 1e-12 && (fit.t - t).norm() < 1e-9 && fit.rms_mm < 1e-9);
        // three points suffice; two, or collinear ones, do not
        assert!(kabsch(&model[..3], &observed[..3]).is_some());
        assert!(kabsch(&model[..2], &observed[..2]).is_none());
        let line = [Vec3::zeros(), Vec3::x(), Vec3::x() * 2.0];
        assert!(kabsch(&line, &line).is_none());
    }

    #[test]
    fn gaps_missing_markers_and_a_swap_are_handled_and_counted() {
        let poses: Vec<(Quat, Vec3)> = (0..5)
            .map(|i| {
                (
                    UnitQuaternion::from_euler_angles(0.1 * i as f64, 0.2, -0.3),
                    Vec3::new(i as f64 * 10.0, 5.0, 800.0),
                )
            })
            .collect();
        // frame 1: one marker hidden (3 left: fine); frame 2: two hidden (too few);
        // frame 3: markers 1 and 2 swapped (a labelling error)
        let o = recording(&poses, Some(3), &[(1, 3), (2, 0), (2, 2)]);
        let p = object_poses(&o, &object(), 1.0).unwrap();
        assert!(p.poses[0].is_some() && p.poses[1].is_some() && p.poses[4].is_some());
        assert!(p.poses[2].is_none() && p.poses[3].is_none());
        assert_eq!((p.too_few_markers, p.residual), (1, 1));
        let fit = p.poses[1].unwrap();
        assert!(fit.r.angle_to(&poses[1].0) < 1e-12);
        let e = object_poses(&o, &[("obj:nose".to_string(), Vec3::zeros())], 1.0).unwrap_err();
        assert!(e.to_string().contains("\"obj:nose\" is not in the recording"), "{e}");
    }
}
