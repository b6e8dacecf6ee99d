//! The operator's motion of the calibration object: **simulated**.
//!
//! * `calibration`: the thesis protocol (chapter 3.2) — the calibration volume, a half-ball
//!   of 75 cm on the `+Y` side of the transmitter, is divided into 48 sub-volumes
//!   (2 radial shells of equal volume × 4 polar bands of equal solid angle × 6 azimuth
//!   sectors); the object is swept through each for 15 s with wrist rotations, and carried
//!   from one to the next (serpentine order) by a minimum-jerk move.
//! * `validation`: a free sweep — minimum-jerk moves between random poses of the volume,
//!   2–3 s each, with a wrist wobble on top.
//!
//! Speeds are those of a careful operator (about 0.1–0.25 m/s and 20–40°/s), at which
//! the 8.3 ms between consecutive stations already matters.

use nalgebra::UnitQuaternion;

use crate::common::geometry::{Quat, Vec3};
use crate::common::random::Rng;

/// The object's pose: the position of its frame's origin and its orientation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ObjectPose {
    pub c: Vec3,
    pub q: Quat,
}

/// Where the object's centre may go.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Volume {
    /// Nearest and farthest distances of the object's centre from the transmitter, mm.
    pub r_min: f64,
    pub r_max: f64,
    /// Largest z of the object's centre (it stays this far above the slab), mm.
    pub z_max: f64,
    /// Smallest y of the object's centre: its clearance from the plane that bounds the
    /// tracker's hemisphere (+Y), mm. Sensors beyond the plane would be solved on the other
    /// side and mirrored through the transmitter; an operator stays clear of it.
    pub y_min: f64,
}

#[derive(Clone, Debug)]
struct Wave {
    amp: f64,
    freq: f64,
    phase: f64,
}

impl Wave {
    fn at(&self, t: f64) -> f64 {
        self.amp * (std::f64::consts::TAU * self.freq * t + self.phase).sin()
    }
}

#[derive(Clone, Debug)]
enum Segment {
    /// Oscillation about a centre and a base orientation.
    Sweep {
        centre: Vec3,
        base: Quat,
        pos: [Vec<Wave>; 3],
        rot: Vec<(Vec3, Wave)>,
    },
    /// Minimum-jerk move between two poses.
    Move { from: ObjectPose, to: ObjectPose },
}

/// A trajectory: consecutive segments.
#[derive(Clone, Debug)]
pub struct Trajectory {
    /// (start time, duration, segment)
    segments: Vec<(f64, f64, Segment)>,
    /// A wobble added everywhere (validation sweeps).
    wobble: Vec<(Vec3, Wave)>,
}

fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

fn rotation_of(terms: &[(Vec3, Wave)], t: f64) -> Quat {
    let mut v = Vec3::zeros();
    for (axis, w) in terms {
        v += axis * w.at(t);
    }
    UnitQuaternion::from_scaled_axis(v)
}

impl Segment {
    fn at(&self, t: f64, duration: f64) -> ObjectPose {
        match self {
            Segment::Sweep { centre, base, pos, rot } => {
                let mut c = *centre;
                for (a, waves) in pos.iter().enumerate() {
                    c[a] += waves.iter().map(|w| w.at(t)).sum::<f64>();
                }
                ObjectPose {
                    c,
                    q: base * rotation_of(rot, t),
                }
            }
            Segment::Move { from, to } => {
                let s = min_jerk(t / duration);
                ObjectPose {
                    c: from.c + (to.c - from.c) * s,
                    q: from.q.slerp(&to.q, s),
                }
            }
        }
    }
}

impl Trajectory {
    pub fn duration(&self) -> f64 {
        self.segments.last().map_or(0.0, |(s, d, _)| s + d)
    }

    /// The object's pose at time `t` (clamped to the trajectory).
    pub fn pose(&self, t: f64) -> ObjectPose {
        let i = self.segments.partition_point(|(s, _, _)| *s <= t).saturating_sub(1);
        let (start, dur, seg) = &self.segments[i];
        let mut p = seg.at((t - start).clamp(0.0, *dur), *dur);
        if !self.wobble.is_empty() {
            p.q *= rotation_of(&self.wobble, t);
        }
        p
    }

    fn push(&mut self, duration: f64, seg: Segment) {
        let start = self.duration();
        self.segments.push((start, duration, seg));
    }

    fn end_pose(&self) -> ObjectPose {
        let (_, d, seg) = self.segments.last().expect("non-empty");
        seg.at(*d, *d)
    }
}

/// Spherical coordinates about the +Y axis: polar angle from +Y, azimuth in the X–Z plane.
fn from_spherical(r: f64, cos_theta: f64, phi: f64) -> Vec3 {
    let sin_theta = (1.0 - cos_theta * cos_theta).max(0.0).sqrt();
    Vec3::new(r * sin_theta * phi.cos(), r * cos_theta, r * sin_theta * phi.sin())
}

fn random_rotation(rng: &mut Rng, max_deg: f64) -> Quat {
    let axis = Vec3::from(rng.unit_vector());
    UnitQuaternion::from_scaled_axis(axis * rng.range(0.0, max_deg).to_radians())
}

fn clamp_centre(c: Vec3, v: &Volume, margin: f64) -> Vec3 {
    let mut c = c;
    let r = c.norm();
    c *= r.clamp(v.r_min + margin, v.r_max - margin) / r;
    c.z = c.z.min(v.z_max - margin);
    c.y = c.y.max(v.y_min + margin);
    c
}

/// The 48 sub-volume centres of the thesis protocol, in serpentine order, and each one's
/// extent (a length scale for the sweep amplitude), mm.
pub fn subvolumes(v: &Volume) -> Vec<(Vec3, f64)> {
    let r_mid = ((v.r_min.powi(3) + v.r_max.powi(3)) / 2.0).cbrt();
    let shells = [(v.r_min, r_mid), (r_mid, v.r_max)];
    let bands = [(0.0, 0.25), (0.25, 0.5), (0.5, 0.75), (0.75, 1.0)];
    let sectors = 6;
    let mut out = Vec::new();
    for (si, (ra, rb)) in shells.iter().enumerate() {
        let r_c = ((ra.powi(3) + rb.powi(3)) / 2.0).cbrt();
        for (bi, (ca, cb)) in bands.iter().enumerate() {
            let order: Vec<usize> = if (si * 4 + bi) % 2 == 0 {
                (0..sectors).collect()
            } else {
                (0..sectors).rev().collect()
            };
            for k in order {
                let phi = (k as f64 + 0.5) * std::f64::consts::TAU / sectors as f64;
                let c = from_spherical(r_c, (ca + cb) / 2.0, phi);
                let extent = (rb - ra).min(r_c * std::f64::consts::TAU / sectors as f64 * 0.5);
                out.push((c, extent));
            }
        }
    }
    out
}

fn waves(rng: &mut Rng, n: usize, amp: f64, f_lo: f64, f_hi: f64) -> Vec<Wave> {
    (0..n)
        .map(|_| Wave {
            amp: amp * rng.range(0.6, 1.0),
            freq: rng.range(f_lo, f_hi),
            phase: rng.range(0.0, std::f64::consts::TAU),
        })
        .collect()
}

fn wrist(rng: &mut Rng, amp_deg: f64, f_lo: f64, f_hi: f64) -> Vec<(Vec3, Wave)> {
    (0..3)
        .map(|_| {
            let axis = Vec3::from(rng.unit_vector());
            let w = waves(rng, 1, amp_deg.to_radians(), f_lo, f_hi).remove(0);
            (axis, w)
        })
        .collect()
}

/// The thesis calibration protocol: 48 sub-volumes × `dwell` seconds, `transition` seconds
/// between them.
pub fn calibration(rng: &mut Rng, v: &Volume, dwell: f64, transition: f64) -> Trajectory {
    let mut traj = Trajectory {
        segments: Vec::new(),
        wobble: Vec::new(),
    };
    let mut base = random_rotation(rng, 180.0);
    for (i, (centre, extent)) in subvolumes(v).into_iter().enumerate() {
        let amp = (extent / 3.0).clamp(30.0, 90.0);
        let centre = clamp_centre(centre, v, amp * 1.2);
        base = random_rotation(rng, 50.0) * base;
        let sweep = Segment::Sweep {
            centre,
            base,
            pos: [
                waves(rng, 2, amp / 1.5, 0.12, 0.35),
                waves(rng, 2, amp / 1.5, 0.12, 0.35),
                waves(rng, 2, amp / 1.5, 0.12, 0.35),
            ],
            rot: wrist(rng, 22.0, 0.12, 0.3),
        };
        if i > 0 {
            let from = traj.end_pose();
            let to = sweep.at(0.0, dwell);
            traj.push(transition, Segment::Move { from, to });
        }
        traj.push(dwell, sweep);
    }
    traj
}

/// A free validation sweep of `seconds` through the volume.
pub fn validation(rng: &mut Rng, v: &Volume, seconds: f64) -> Trajectory {
    let mut traj = Trajectory {
        segments: Vec::new(),
        wobble: wrist(rng, 8.0, 0.2, 0.5),
    };
    let random_point = |rng: &mut Rng| loop {
        let r = rng.range(v.r_min, v.r_max).max(rng.range(v.r_min, v.r_max));
        let c = from_spherical(r, rng.range(0.05, 1.0), rng.range(0.0, std::f64::consts::TAU));
        if c.z <= v.z_max - 60.0 && c.y >= v.y_min && c.norm() >= v.r_min + 60.0 && c.norm() <= v.r_max - 40.0 {
            return c;
        }
    };
    let mut pose = ObjectPose {
        c: random_point(rng),
        q: random_rotation(rng, 180.0),
    };
    while traj.duration() < seconds {
        let next = ObjectPose {
            c: random_point(rng),
            q: random_rotation(rng, 45.0) * pose.q,
        };
        let distance = (next.c - pose.c).norm();
        let duration = (distance / 180.0).clamp(1.8, 3.5);
        traj.push(duration, Segment::Move { from: pose, to: next });
        pose = next;
    }
    traj
}

/// Where the operator holds the object for a registration dwell: as close to the
/// transmitter as the tracker's hemisphere allows (the object's sensors stay 80 mm or more
/// on its +Y side), where distortion is smallest.
pub const REGISTRATION_CENTRE_MM: [f64; 3] = [0.0, 190.0, 0.0];

/// `traj` after a registration dwell of `seconds`: the object held near the transmitter
/// ([`REGISTRATION_CENTRE_MM`]) with small wrist rotations, then carried to where `traj`
/// starts (2.5 s, minimum jerk). What a lab records so that the optical frame can be
/// registered where the distortion is smallest (METHOD.md section 8).
pub fn with_registration_dwell(rng: &mut Rng, traj: Trajectory, seconds: f64) -> Trajectory {
    let (_, d0, first) = traj.segments.first().expect("non-empty");
    let start = first.at(0.0, *d0);
    let dwell = Segment::Sweep {
        centre: Vec3::from(REGISTRATION_CENTRE_MM),
        base: start.q,
        pos: [0, 1, 2].map(|_| waves(rng, 1, 12.0, 0.2, 0.4)),
        rot: wrist(rng, 25.0, 0.15, 0.35),
    };
    let held = dwell.at(seconds, seconds);
    let mut out = Trajectory {
        segments: Vec::new(),
        wobble: traj.wobble.clone(),
    };
    out.push(seconds, dwell);
    out.push(2.5, Segment::Move { from: held, to: start });
    let shift = out.duration();
    out.segments
        .extend(traj.segments.into_iter().map(|(s, d, seg)| (s + shift, d, seg)));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::geometry::angle_deg;

    fn volume() -> Volume {
        Volume {
            r_min: 250.0,
            r_max: 750.0,
            z_max: 480.0,
            y_min: 200.0,
        }
    }

    #[test]
    fn protocol_has_48_subvolumes_in_the_half_ball() {
        let s = subvolumes(&volume());
        assert_eq!(s.len(), 48);
        assert!(s.iter().all(|(c, _)| c.y > 0.0 && c.norm() < 750.0));
        let t = calibration(&mut Rng::new(1), &volume(), 15.0, 1.5);
        assert!((t.duration() - (48.0 * 15.0 + 47.0 * 1.5)).abs() < 1e-9);
    }

    #[test]
    fn motion_is_continuous_and_at_operator_speed() {
        for traj in [
            calibration(&mut Rng::new(2), &volume(), 15.0, 1.5),
            validation(&mut Rng::new(3), &volume(), 60.0),
        ] {
            let dt = 1.0 / 120.0;
            let mut speeds = Vec::new();
            let mut rot_speeds = Vec::new();
            let mut prev = traj.pose(0.0);
            let n = (traj.duration() / dt) as usize;
            for k in 1..n {
                let p = traj.pose(k as f64 * dt);
                speeds.push((p.c - prev.c).norm() / dt);
                rot_speeds.push(angle_deg(&(prev.q.inverse() * p.q)) / dt);
                prev = p;
            }
            let max = speeds.iter().cloned().fold(0.0, f64::max);
            let mean = speeds.iter().sum::<f64>() / speeds.len() as f64;
            let rot_mean = rot_speeds.iter().sum::<f64>() / rot_speeds.len() as f64;
            assert!(max < 1000.0, "no jumps: {max} mm/s");
            assert!((50.0..300.0).contains(&mean), "mean speed {mean} mm/s");
            assert!((8.0..60.0).contains(&rot_mean), "mean rotation speed {rot_mean} °/s");
        }
    }
}
