//! The lab registration and the clock offset estimated jointly against the *corrected*
//! poses of every frame (issue 14 point 6): what a recording without a registration dwell
//! needs, where the ingest's registration (from the measured poses near the transmitter)
//! is off by half a degree and its offset (from the speed profiles) by several
//! milliseconds.
//!
//! **The problem.** Per frame `f` with a truth and every sensor corrected, and per sensor
//! `s`: `e = R x_s(t_f + τ) + t − p_s(f)`, `x_s` the sensor's true lab position from the
//! optical track at optical time `t_f + τ`, `p_s(f)` its corrected position. Seven
//! parameters: a rotation `R ← exp(ω) R`, a translation `t`, the offset `τ`, by
//! Gauss–Newton from the ingest's estimates (`∂e/∂ω = −[R x]×`, `∂e/∂t = I`,
//! `∂e/∂τ = R v`, `v` the track's velocity by central differences over 1 ms), residuals
//! beyond four times the median left out at each iteration. The registration and the
//! model's constants are both rigid motions and only their composition is visible against
//! the truth: this is that composition (with constants from the truth, the refinement of
//! the registration the ingest made).
//!
//! **Uncertainty.** A sweep's frames are not independent, so the standard errors are a
//! block jackknife over [`BLOCKS`] contiguous blocks of the frames: one Gauss–Newton step
//! from the solution with each block left out (the linearisation at the solution),
//! `√((B−1)/B Σ (θ_b − θ̄)²)`.

use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion};

use crate::common::geometry::{Quat, Vec3, wxyz};
use crate::common::object::Object;
use crate::truth::registration::Registration;
use crate::truth::track::{Track, sensor_truth};

/// Contiguous blocks of the block jackknife.
pub const BLOCKS: usize = 10;
/// Gauss–Newton iterations at most.
const ITERATIONS: usize = 20;
/// Half the time step of the track's velocity, s.
const H_S: f64 = 5e-4;

/// The joint estimate and its standard errors.
#[derive(Clone, Debug, PartialEq)]
pub struct Joint {
    pub registration: Registration,
    /// optical time = tracker time + offset, s.
    pub offset_s: f64,
    pub offset_uncertainty_s: f64,
    /// Standard errors of the registration's rotation (°) and translation (mm, norms).
    pub rotation_uncertainty_deg: f64,
    pub translation_uncertainty_mm: f64,
    pub iterations: usize,
}

/// One residual's pieces: frame (for the blocks), lab position and velocity, corrected
/// position.
struct Point {
    frame: usize,
    x: Vec3,
    v: Vec3,
    p: Vec3,
}

type Normal = (SMatrix<f64, 7, 7>, SVector<f64, 7>);

/// The corrected positions `corrected(f, s)` (none: frame `f` not corrected) against the
/// truth of `track` at `times` (+ the offset), from the ingest's `offset_s` and
/// registration `start`; none with fewer than 3 frames.
pub fn estimate(
    object: &Object,
    track: &Track,
    times: &[f64],
    corrected: &dyn Fn(usize, usize) -> Option<Vec3>,
    offset_s: f64,
    start: &Registration,
) -> Option<Joint> {
    let (mut r, mut t, mut tau) = (start.rotation(), Vec3::from(start.translation_mm), offset_s);
    let mut iterations = 0;
    let mut points = Vec::new();
    let mut keep = Vec::new();
    for it in 1..=ITERATIONS {
        iterations = it;
        points = points_at(object, track, times, corrected, tau);
        if points.len() < 3 * object.stations.len() {
            return None;
        }
        keep = kept(&points, &r, &t);
        let (h, g) = normal(&points, &keep, &r, &t, |_| true);
        let d = h.lu().solve(&(-g))?;
        r = UnitQuaternion::from_scaled_axis(Vec3::new(d[0], d[1], d[2])) * r;
        t += Vec3::new(d[3], d[4], d[5]);
        tau += d[6];
        if d[6].abs() < 1e-8 && d.fixed_rows::<3>(0).norm() < 1e-10 && d.fixed_rows::<3>(3).norm() < 1e-7 {
            break;
        }
    }
    // the block jackknife, one step from the solution with each block left out
    let frames: Vec<usize> = {
        let mut f: Vec<usize> = points.iter().map(|p| p.frame).collect();
        f.dedup();
        f
    };
    let per = frames.len().div_ceil(BLOCKS).max(1);
    let block_of = |frame: usize| frames.partition_point(|&f| f < frame) / per;
    let blocks = frames.len().div_ceil(per);
    let steps: Vec<SVector<f64, 7>> = (0..blocks)
        .filter_map(|b| {
            let (h, g) = normal(&points, &keep, &r, &t, |p| block_of(p.frame) != b);
            h.lu().solve(&(-g))
        })
        .collect();
    let n = steps.len().max(1) as f64;
    let mean = steps.iter().sum::<SVector<f64, 7>>() / n;
    let var = |rows: std::ops::Range<usize>| {
        ((n - 1.0) / n
            * steps
                .iter()
                .map(|s| (s - mean).rows(rows.start, rows.len()).norm_squared())
                .sum::<f64>())
        .sqrt()
    };
    let mut registration = Registration {
        rotation_wxyz: wxyz(&r),
        translation_mm: t.into(),
        residual_mm: 0.0,
        used: 0,
        trimmed: 0,
    };
    let kept_residuals: Vec<f64> = points
        .iter()
        .zip(&keep)
        .filter(|(_, k)| **k)
        .map(|(p, _)| (r * p.x + t - p.p).norm_squared())
        .collect();
    registration.used = kept_residuals.len();
    registration.trimmed = points.len() - kept_residuals.len();
    registration.residual_mm = (kept_residuals.iter().sum::<f64>() / kept_residuals.len().max(1) as f64).sqrt();
    Some(Joint {
        registration,
        offset_s: tau,
        offset_uncertainty_s: var(6..7),
        rotation_uncertainty_deg: var(0..3).to_degrees(),
        translation_uncertainty_mm: var(3..6),
        iterations,
    })
}

/// Every sensor of every corrected frame with a truth at `τ` and `τ ± H_S`.
fn points_at(
    object: &Object,
    track: &Track,
    times: &[f64],
    corrected: &dyn Fn(usize, usize) -> Option<Vec3>,
    tau: f64,
) -> Vec<Point> {
    let at = |dt: f64| sensor_truth(object, track, times, tau + dt);
    let (now, ahead, behind) = (at(0.0), at(H_S), at(-H_S));
    let mut out = Vec::new();
    for f in 0..times.len() {
        let (Some(x), Some(a), Some(b)) = (&now[f], &ahead[f], &behind[f]) else {
            continue;
        };
        for s in 0..object.stations.len() {
            if let Some(p) = corrected(f, s) {
                out.push(Point {
                    frame: f,
                    x: x[s].0,
                    v: (a[s].0 - b[s].0) / (2.0 * H_S),
                    p,
                });
            }
        }
    }
    out
}

/// The residuals kept: within four times the median residual.
fn kept(points: &[Point], r: &Quat, t: &Vec3) -> Vec<bool> {
    let e: Vec<f64> = points.iter().map(|p| (r * p.x + t - p.p).norm()).collect();
    let mut sorted = e.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    e.iter().map(|&x| x <= 4.0 * median.max(1e-9)).collect()
}

/// The normal equations of the kept points `take` selects.
fn normal(points: &[Point], keep: &[bool], r: &Quat, t: &Vec3, take: impl Fn(&Point) -> bool) -> Normal {
    let mut h = SMatrix::<f64, 7, 7>::zeros();
    let mut g = SVector::<f64, 7>::zeros();
    for (p, _) in points.iter().zip(keep).filter(|(p, k)| **k && take(p)) {
        let rx = r * p.x;
        let e = rx + t - p.p;
        let mut j = SMatrix::<f64, 3, 7>::zeros();
        j.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-rx.cross_matrix()));
        j.fixed_view_mut::<3, 3>(0, 3).copy_from(&Matrix3::identity());
        j.set_column(6, &(r * p.v));
        h += j.transpose() * j;
        g += j.transpose() * e;
    }
    (h, g)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A track of known motion seen through a known registration and offset, corrected
    /// positions exact but for a little noise: both recovered, the offset to well under a
    /// millisecond, and the stated uncertainties small and honest.
    #[test]
    fn a_known_registration_and_clock_offset_are_recovered() {
        let object = crate::simulate::session::tetrahedron(200.0);
        let rate = 100.0;
        let n = 6000;
        let pose = |t: f64| {
            let c = Vec3::new(
                300.0 * (0.7 * t).sin(),
                450.0 + 200.0 * (0.5 * t).cos(),
                150.0 * (0.9 * t).sin(),
            );
            let q = UnitQuaternion::from_euler_angles(0.8 * (0.3 * t).sin(), 0.6 * (0.4 * t).cos(), 1.1 * t);
            (c, q)
        };
        let track = Track {
            time_s: (0..n).map(|i| i as f64 / rate).collect(),
            poses: (0..n).map(|i| Some(pose(i as f64 / rate))).collect(),
            rate_hz: rate,
        };
        let (r_true, t_true, tau_true) = (
            UnitQuaternion::from_euler_angles(0.3, -0.2, 1.0),
            Vec3::new(100.0, -50.0, 20.0),
            0.3712,
        );
        let times: Vec<f64> = (0..4000).map(|i| 1.0 + i as f64 / 120.0).collect();
        let truth = sensor_truth(&object, &track, &times, tau_true);
        let mut rng = crate::common::random::Rng::new(3);
        let noisy: Vec<Vec<Vec3>> = truth
            .iter()
            .map(|t| {
                t.as_ref()
                    .unwrap()
                    .iter()
                    .map(|(x, _)| r_true * x + t_true + Vec3::new(rng.normal(), rng.normal(), rng.normal()) * 0.3)
                    .collect()
            })
            .collect();
        // the start: half a degree and 8 ms off
        let start = Registration {
            rotation_wxyz: wxyz(&(UnitQuaternion::from_euler_angles(0.006, 0.0, -0.004) * r_true)),
            translation_mm: (t_true + Vec3::new(3.0, -2.0, 1.0)).into(),
            residual_mm: 0.0,
            used: 0,
            trimmed: 0,
        };
        let j = estimate(
            &object,
            &track,
            &times,
            &|f, s| Some(noisy[f][s]),
            tau_true + 0.008,
            &start,
        )
        .unwrap();
        let off_tau = (j.offset_s - tau_true).abs();
        let off_r = j.registration.rotation().angle_to(&r_true).to_degrees();
        assert!(off_tau < 2e-4, "offset off by {off_tau:e} s");
        assert!(off_r < 0.01, "rotation off by {off_r}°");
        assert!(j.offset_uncertainty_s > 0.0 && off_tau < 4.0 * j.offset_uncertainty_s.max(1e-5));
        assert!(j.rotation_uncertainty_deg > 0.0 && j.rotation_uncertainty_deg < 0.01);
        assert!(
            (j.registration.residual_mm - 0.3 * 3f64.sqrt()).abs() < 0.05,
            "{}",
            j.registration.residual_mm
        );
    }
}
