//! `pipeline simulate --report`: pair error statistics of a simulated session, split by
//! cause (the stations' sampling skew, the distortion, and what the tracker reports).

use crate::common::metrics::pair_errors;
use crate::simulate::{session::SLAB_Z_MM, session::Scene, session::SimRecord};

/// What `--report` measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReportKind {
    /// True poses against the object's geometry: the stations' 8.3 ms sampling skew alone.
    Skew,
    /// Distorted poses (before noise) against the true poses at the same instants: the
    /// distortion alone.
    Distortion,
    /// What the tracker reports (skew, distortion, noise, spikes) against the geometry.
    Measured,
}

/// Pair error statistics over a session's frames, for `--report`.
pub fn error_report(scene: &Scene, records: &[SimRecord], kind: ReportKind) -> String {
    let pairs = scene.object.pairs();
    let n = scene.object.stations.len();
    let mut inside = [Vec::new(), Vec::new()];
    let mut all = [Vec::new(), Vec::new()];
    for frame in records.chunks_exact(n) {
        let ok = frame
            .iter()
            .all(|r| r.p_true.norm() <= 750.0 && r.p_true.z <= SLAB_Z_MM - 300.0);
        for pr in &pairs {
            let (a, b) = (&frame[pr.i], &frame[pr.j]);
            let e = match kind {
                ReportKind::Skew => pair_errors(pr, &a.p_true, &a.q_true, &b.p_true, &b.q_true),
                ReportKind::Measured => pair_errors(pr, &a.p_meas, &a.q_meas, &b.p_meas, &b.q_meas),
                ReportKind::Distortion => {
                    let d = b.p_true - a.p_true;
                    let truth = crate::common::object::Pair {
                        i: pr.i,
                        j: pr.j,
                        t_ij: a.q_true.inverse() * d,
                        r_ij: a.q_true.inverse() * b.q_true,
                        l_ij: d.norm(),
                    };
                    pair_errors(&truth, &a.p_ideal, &a.q_ideal, &b.p_ideal, &b.q_ideal)
                }
            };
            all[0].push(e.distance_mm);
            all[1].push(e.rotation_deg);
            if ok {
                inside[0].push(e.distance_mm);
                inside[1].push(e.rotation_deg);
            }
        }
    }
    let ms = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
        let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len().max(2) - 1) as f64).sqrt();
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let p95 = s.get(s.len() * 95 / 100).copied().unwrap_or(0.0);
        let max = s.last().copied().unwrap_or(0.0);
        format!("{m:.2} ± {sd:.2} (P95 {p95:.2}, max {max:.1})")
    };
    let title = match kind {
        ReportKind::Skew => "station time skew alone (true poses)",
        ReportKind::Distortion => "distortion alone (before noise, same instants)",
        ReportKind::Measured => "as measured (skew, distortion, noise, spikes)",
    };
    format!(
        "pair errors, {title}:\n  inside 75 cm and 30 cm above the slab ({} pairs): distance {} mm, rotation {} °\n  everywhere ({} pairs): distance {} mm, rotation {} °\n",
        inside[0].len(),
        ms(&inside[0]),
        ms(&inside[1]),
        all[0].len(),
        ms(&all[0]),
        ms(&all[1]),
    )
}
