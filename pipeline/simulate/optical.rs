//! Simulated optical recordings (issue 5): markers on the calibration object seen by a
//! Vicon-like system — 0.1 mm noise per coordinate, 100 Hz, a lab frame a rigid transform
//! away from the transmitter's, and its own clock (`optical time = FASTRAK time + offset`).
//! A SIMULATION: no occlusion model beyond the gaps asked for.

use nalgebra::UnitQuaternion;

use crate::common::geometry::{Quat, Vec3};
use crate::common::random::Rng;
use crate::formats::optical::Optical;

use super::motion::Trajectory;

/// How the optical system sees the session.
#[derive(Clone, Debug, PartialEq)]
pub struct OpticalSpec {
    pub rate_hz: f64,
    /// Standard deviation of each coordinate's noise, mm.
    pub noise_mm: f64,
    /// The lab frame: `x_lab = r x_transmitter + t`.
    pub lab_r: Quat,
    pub lab_t: Vec3,
    /// `optical time = FASTRAK time + offset_s`.
    pub offset_s: f64,
    /// The optical clock runs this much fast (s per s).
    pub drift: f64,
    /// Markers: label and position in the object frame, mm.
    pub markers: Vec<(String, Vec3)>,
    pub seed: u64,
}

impl OpticalSpec {
    /// The default: 100 Hz, 0.1 mm, a lab frame rotated by about 100° and 1.5 m away, a
    /// 0.3712 s offset, no drift, five markers on the 200 mm tetrahedron's frame.
    pub fn default_for(seed: u64) -> OpticalSpec {
        OpticalSpec {
            rate_hz: 100.0,
            noise_mm: 0.1,
            lab_r: UnitQuaternion::from_euler_angles(0.4, -0.2, 1.7),
            lab_t: Vec3::new(1500.0, -700.0, 950.0),
            offset_s: 0.3712,
            drift: 0.0,
            markers: default_markers(),
            seed,
        }
    }
}

/// Five markers on a plate fixed to the object (not coplanar, not symmetric).
pub fn default_markers() -> Vec<(String, Vec3)> {
    [
        ("obj:m1", [90.0, 0.0, 110.0]),
        ("obj:m2", [-60.0, 80.0, 105.0]),
        ("obj:m3", [-40.0, -95.0, 112.0]),
        ("obj:m4", [20.0, 30.0, 160.0]),
        ("obj:m5", [110.0, 70.0, 95.0]),
    ]
    .iter()
    .map(|(l, p)| (l.to_string(), Vec3::from(*p)))
    .collect()
}

/// The markers' lab positions at every optical frame that falls inside the trajectory.
pub fn simulate(traj: &Trajectory, spec: &OpticalSpec) -> Optical {
    let mut rng = Rng::derived(spec.seed, "optical");
    let duration = traj.duration();
    let mut o = Optical {
        rate_hz: spec.rate_hz,
        markers: spec.markers.iter().map(|(l, _)| l.clone()).collect(),
        frames: Vec::new(),
        positions: Vec::new(),
    };
    let first = (spec.offset_s * spec.rate_hz).ceil().max(0.0) as u64;
    for k in first.. {
        let s = k as f64 / spec.rate_hz;
        // the optical clock reads s at FASTRAK time t: s = (t + offset)(1 + drift)
        let t = s / (1.0 + spec.drift) - spec.offset_s;
        if t > duration {
            break;
        }
        if t < 0.0 {
            continue;
        }
        let pose = traj.pose(t);
        o.frames.push(k);
        for (_, m) in &spec.markers {
            let x = spec.lab_r * (pose.c + pose.q * m) + spec.lab_t;
            let n = Vec3::new(rng.normal(), rng.normal(), rng.normal()) * spec.noise_mm;
            o.positions.push(Some((x + n).into()));
        }
    }
    o
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::optical::{c3d, read, vicon_csv};
    use crate::simulate::{
        session::Defects, session::Output, session::Protocol, session::Scene, session::SessionSpec,
        session::simulate_records, session::trajectory,
    };

    fn session() -> (Scene, SessionSpec) {
        let spec = SessionSpec {
            id: "v".into(),
            seed: 21,
            protocol: Protocol::Validation { seconds: 40.0 },
            output: Output {
                format: crate::config::raw::RawFormat::FastrakAscii,
                output_list: vec![2, 4, 1],
                units: crate::config::raw::RawLengthUnit::Inch,
                compression: None,
            },
            defects: Defects::none(),
            rate_hz: 120.0,
            register_s: 0.0,
        };
        (Scene::default_scene(), spec)
    }

    #[test]
    fn written_recordings_read_back_and_give_the_clock_and_the_lab_frame() {
        let (scene, spec) = session();
        let traj = trajectory(&scene, &spec);
        let ospec = OpticalSpec::default_for(5);
        let mut o = simulate(&traj, &ospec);
        o.positions[7] = None; // a gap
        // both formats round-trip (CSV at 0.001 mm like Nexus, C3D at float32 precision)
        for back in [
            read(vicon_csv::write(&o).as_bytes()).unwrap(),
            read(&c3d::write(&o)).unwrap(),
        ] {
            assert_eq!(
                (back.markers.clone(), back.frames.clone(), back.rate_hz),
                (o.markers.clone(), o.frames.clone(), 100.0)
            );
            for (a, b) in o.positions.iter().zip(&back.positions) {
                assert_eq!(a.is_some(), b.is_some());
                if let (Some(a), Some(b)) = (a, b) {
                    assert!((0..3).all(|k| (a[k] - b[k]).abs() < 1e-3), "{a:?} {b:?}");
                }
            }
        }
        // the object's pose per optical frame
        let poses = crate::truth::rigid::object_poses(&o, &ospec.markers, 1.0).unwrap();
        assert_eq!((poses.too_few_markers, poses.residual), (0, 0));
        let ot: Vec<f64> = o.frames.iter().map(|&k| k as f64 / o.rate_hz).collect();
        let oc: Vec<[f64; 3]> = poses.poses.iter().map(|p| p.unwrap().t.into()).collect();
        // the tracker: the object's centre as the mean of its four measured sensors
        let recs = simulate_records(&scene, &spec);
        let k = scene.object.stations.len();
        let (mut tt, mut tc) = (Vec::new(), Vec::new());
        for c in recs.chunks(k) {
            tt.push(c.iter().map(|r| r.time_s).sum::<f64>() / k as f64);
            tc.push((c.iter().map(|r| r.p_meas).sum::<Vec3>() / k as f64).into());
        }
        let off = crate::truth::clock::estimate(
            &tt,
            &crate::truth::clock::speeds(&tt, &tc),
            &ot,
            &crate::truth::clock::speeds(&ot, &oc),
            1.0,
            4,
        )
        .unwrap();
        assert!((off.offset_s - ospec.offset_s).abs() < 2e-3, "{off:?}");
        // registration from the frames nearest the transmitter; with undistorted tracker
        // positions it must recover the lab frame (this checks the registration itself:
        // the default scene's absolute distortion near the transmitter is several mm, which
        // is issue 5's refinement with corrected poses and constants from the truth)
        let truth_c: Vec<[f64; 3]> = recs
            .chunks(k)
            .map(|c| (c.iter().map(|r| r.p_true).sum::<Vec3>() / k as f64).into())
            .collect();
        let (mut model, mut observed) = (Vec::new(), Vec::new());
        for (i, &t) in tt.iter().enumerate() {
            let p = Vec3::from(truth_c[i]);
            if Vec3::from(tc[i]).norm() > 450.0 {
                continue;
            }
            let s = t + off.offset_s;
            let j = ot.partition_point(|&x| x <= s);
            if j == 0 || j >= ot.len() {
                continue;
            }
            let w = (s - ot[j - 1]) / (ot[j] - ot[j - 1]);
            let a = Vec3::from(oc[j - 1]) * (1.0 - w) + Vec3::from(oc[j]) * w;
            model.push(a);
            observed.push(p);
        }
        assert!(model.len() > 200, "{}", model.len());
        let reg = crate::truth::rigid::kabsch(&model, &observed).unwrap();
        // reg maps lab → transmitter: the inverse of the simulated transform
        let (r_true, t_true) = (ospec.lab_r.inverse(), -(ospec.lab_r.inverse() * ospec.lab_t));
        let angle = reg.r.angle_to(&r_true).to_degrees();
        let shift = (reg.t - t_true).norm();
        eprintln!(
            "clock {off:?}; registration {angle:.4} deg, {shift:.3} mm, residual {:.3} mm over {} frames",
            reg.rms_mm,
            model.len()
        );
        assert!(angle < 0.1 && shift < 0.5, "{angle} deg, {shift} mm");
    }
}
