//! Station time alignment (METHOD.md section 2, "Time alignment").
//!
//! FASTRAK samples the stations of a cycle one after another, 1/120 s apart, so a moving
//! object is seen at K different instants: at 0.2 m/s and 30°/s the 25 ms between the first
//! and the last station are worth 5 mm and 0.75°. Alignment resamples every station's
//! trajectory to the frame's common time `T` (the mean of its stations' times):
//!
//! * positions by the cubic Lagrange interpolant through the station's four samples around
//!   `T` (two before, two after) — exact for motion that is a cubic in time;
//! * orientations by spherical linear interpolation between the two samples bracketing `T`,
//!   after aligning their quaternion signs — exact for a constant angular velocity.
//!
//! The four samples must come from four consecutive cycles with increasing times; a frame
//! for which any station lacks them (next to a gap, at the start or end) is dropped and
//! counted (`alignment_gap`). The interpolation uses every record of the station, also
//! those of incomplete cycles.

use crate::common::frameset::FrameSet;
use crate::common::geometry::{Quat, Vec3, slerp};
use crate::formats::records::RecordBuf;

struct Series {
    time: Vec<f64>,
    cycle: Vec<u64>,
    p: Vec<Vec3>,
    q: Vec<Quat>,
}

/// Cubic Lagrange weights at `x` for the nodes `t`.
fn lagrange(t: [f64; 4], x: f64) -> [f64; 4] {
    let mut w = [1.0; 4];
    for i in 0..4 {
        for j in 0..4 {
            if i != j {
                w[i] *= (x - t[j]) / (t[i] - t[j]);
            }
        }
    }
    w
}

/// Aligns `frames` using the session's records around them: `records`, the first being
/// record `first_record` of the session (a chunk's records with those of the cycles next
/// to it: the four samples around a frame's time lie within two cycles of it). Returns the
/// aligned frames (same frames, same order, every station's `record_time` the frame's
/// common time) and, per frame, whether it could be aligned (frames that could not keep
/// their raw poses).
pub fn align(frames: &FrameSet, first_record: u64, records: &RecordBuf) -> (FrameSet, Vec<bool>) {
    let n_rec = records.len();
    let mut series: Vec<Series> = Vec::with_capacity(frames.stations.len());
    let mut position = vec![u32::MAX; n_rec];
    let pose = &records.pose;
    for &s in &frames.stations {
        let mut se = Series {
            time: Vec::new(),
            cycle: Vec::new(),
            p: Vec::new(),
            q: Vec::new(),
        };
        for i in (0..n_rec).filter(|&i| records.station[i] == s) {
            position[i] = se.time.len() as u32;
            se.time.push(records.time_s[i]);
            se.cycle.push(records.cycle[i]);
            se.p.push(Vec3::new(pose.x[i], pose.y[i], pose.z[i]));
            se.q.push(
                crate::common::geometry::quat_wxyz(pose.qw[i], pose.qx[i], pose.qy[i], pose.qz[i])
                    .unwrap_or_else(Quat::identity),
            );
        }
        series.push(se);
    }
    let mut out = frames.clone();
    let mut ok = vec![true; frames.len()];
    for f in 0..frames.len() {
        let t_common = frames.time_s[f];
        let mut poses = Vec::with_capacity(frames.stations.len());
        for (k, se) in series.iter().enumerate() {
            let pos = frames.record[k][f]
                .checked_sub(first_record)
                .and_then(|i| position.get(i as usize).copied())
                .unwrap_or(u32::MAX);
            if pos == u32::MAX {
                ok[f] = false;
                break;
            }
            let pos = pos as usize;
            let t_own = se.time[pos];
            if (t_common - t_own).abs() < 1e-12 {
                poses.push((se.p[pos], se.q[pos]));
                continue;
            }
            // nodes: two samples on each side of the common time
            let first = if t_common > t_own {
                pos.checked_sub(1)
            } else {
                pos.checked_sub(2)
            };
            let Some(first) = first.filter(|&i| i + 3 < se.time.len()) else {
                ok[f] = false;
                break;
            };
            let nodes = [first, first + 1, first + 2, first + 3];
            let consecutive =
                se.cycle[nodes[3]] - se.cycle[nodes[0]] == 3 && nodes.windows(2).all(|w| se.time[w[1]] > se.time[w[0]]);
            if !consecutive {
                ok[f] = false;
                break;
            }
            let t = nodes.map(|i| se.time[i]);
            let w = lagrange(t, t_common);
            let p = nodes
                .iter()
                .zip(w)
                .fold(Vec3::zeros(), |acc, (&i, wi)| acc + se.p[i] * wi);
            let (a, b) = (nodes[1], nodes[2]);
            let s = (t_common - se.time[a]) / (se.time[b] - se.time[a]);
            poses.push((p, slerp(&se.q[a], &se.q[b], s)));
        }
        if !ok[f] {
            continue;
        }
        for (k, (p, q)) in poses.into_iter().enumerate() {
            out.p[k][f] = p;
            out.q[k][f] = q;
            out.record_time[k][f] = t_common;
        }
    }
    (out, ok)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::geometry::{angle_deg, wxyz};
    use crate::formats::records::Record;
    use nalgebra::UnitQuaternion;

    /// Records of `n` stations sampled one after another at 120 Hz, moving along `motion`.
    fn session(n_st: u8, cycles: u64, motion: impl Fn(f64) -> (Vec3, Quat), skip: &[(u64, u8)]) -> RecordBuf {
        let mut r = RecordBuf::default();
        for c in 0..cycles {
            for s in 1..=n_st {
                if skip.contains(&(c, s)) {
                    continue;
                }
                let t = (c * u64::from(n_st) + u64::from(s) - 1) as f64 / 120.0;
                let (p, q) = motion(t);
                let p = p + Vec3::new(f64::from(s) * 100.0, 0.0, 0.0);
                r.push(&Record {
                    line: 0,
                    byte_offset: 0,
                    station: s,
                    status: b' ',
                    cycle: c,
                    time_s: t,
                    p: p.into(),
                    q: wxyz(&q),
                });
            }
        }
        r
    }

    fn frames_of(r: &RecordBuf, stations: &[u8]) -> FrameSet {
        let mut index = crate::common::frameset::FrameIndex::new(stations);
        let mut a = crate::ingest::frames::FrameAssembler::new(stations);
        let mut d = Vec::new();
        a.push(r, 0, &mut index, &mut d);
        a.finish(&mut index, &mut d);
        r.frames(0, &index).unwrap()
    }

    /// Aligning a session chunk by chunk, each with the records of the cycles next to it,
    /// gives what aligning it whole gives.
    #[test]
    fn chunks_with_their_neighbouring_cycles_align_as_the_whole() {
        let spin = |t: f64| UnitQuaternion::from_scaled_axis(Vec3::new(0.3, -0.2, 0.9).normalize() * (0.7 * t));
        let motion = |t: f64| (Vec3::new(40.0 * t.powi(3) - 20.0 * t, 100.0 * t * t, 5.0), spin(t));
        let r = session(3, 60, motion, &[(20, 2), (29, 1), (30, 3)]);
        let fs = frames_of(&r, &[1, 2, 3]);
        let (whole, ok) = align(&fs, 0, &r);
        // cut between frames 25 and 26: each part with four cycles of the other's records
        let cut = 26;
        let first_rec = fs.record[0][cut];
        let part = |idx: std::ops::Range<usize>, recs: std::ops::Range<usize>| {
            let mut sub = RecordBuf::default();
            for i in recs.clone() {
                sub.push(&r.get(i));
            }
            let frames = fs.select(&idx.collect::<Vec<_>>());
            align(&frames, recs.start as u64, &sub)
        };
        let c = r.cycle[first_rec as usize];
        let lo = (0..r.len()).find(|&i| r.cycle[i] + 4 >= c).unwrap();
        let hi = (0..r.len()).rfind(|&i| r.cycle[i] <= c + 4).unwrap() + 1;
        let (a, oka) = part(0..cut, 0..hi);
        let (b, okb) = part(cut..fs.len(), lo..r.len());
        assert_eq!([oka, okb].concat(), ok);
        for k in 0..3 {
            assert_eq!([a.p[k].clone(), b.p[k].clone()].concat(), whole.p[k]);
            assert_eq!([a.q[k].clone(), b.q[k].clone()].concat(), whole.q[k]);
        }
    }

    #[test]
    fn cubic_motion_and_constant_spin_are_aligned_exactly() {
        let spin = |t: f64| UnitQuaternion::from_scaled_axis(Vec3::new(0.3, -0.2, 0.9).normalize() * (0.7 * t));
        let motion = |t: f64| (Vec3::new(40.0 * t.powi(3) - 20.0 * t, 100.0 * t * t, 5.0), spin(t));
        let r = session(4, 40, motion, &[]);
        let fs = frames_of(&r, &[1, 2, 3, 4]);
        let (al, ok) = align(&fs, 0, &r);
        // the cubic needs two samples on each side: the first two and last two frames go
        assert!(!ok[0] && !ok[1] && !ok[38] && !ok[39] && ok[2..38].iter().all(|&b| b));
        for f in 2..38 {
            let t = al.time_s[f];
            let (p, q) = motion(t);
            for k in 0..4 {
                let expect = p + Vec3::new((k as f64 + 1.0) * 100.0, 0.0, 0.0);
                assert!((al.p[k][f] - expect).norm() < 1e-9, "frame {f} station {k}");
                assert!(angle_deg(&(al.q[k][f].inverse() * q)) < 1e-9);
            }
        }
        // without alignment the skew shows
        let (p0, _) = motion(fs.record_time[3][10]);
        let (pc, _) = motion(fs.time_s[10]);
        assert!((p0 - pc).norm() > 0.1);
    }

    #[test]
    fn frames_next_to_gaps_are_dropped() {
        let still = |_t: f64| (Vec3::new(1.0, 2.0, 3.0), Quat::identity());
        // station 2 loses its record of cycle 10: cycles 8..12 need it as a neighbour
        let r = session(2, 20, still, &[(10, 2)]);
        let fs = frames_of(&r, &[1, 2]);
        let (_, ok) = align(&fs, 0, &r);
        let dropped: Vec<u64> = fs
            .frame
            .iter()
            .zip(&ok)
            .filter(|(_, o)| !**o)
            .map(|(f, _)| *f)
            .collect();
        // frames 0..9 are cycles 0..9, frames 10..18 cycles 11..19 (cycle 10 is incomplete):
        // two frames at each end, and those whose four station-2 samples span cycle 10
        // (cycles 9, 11, 12)
        assert_eq!(fs.len(), 19);
        assert_eq!(dropped, vec![0, 1, 9, 10, 11, 17, 18]);
    }
}
