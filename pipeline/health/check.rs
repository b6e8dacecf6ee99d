//! The health rows of a run and their flags (pure): per variant and validation session,
//! the errors after correction on the filtered frames, the baseline they are compared
//! with, and whether they exceed it by more than `max_ratio`.

use crate::health::config::{Baseline, RawHealth};
use crate::study_tables::rows::VariantRow;
use crate::summarize::tables::POOLED;

/// One row of `history.parquet`: a validation session of a variant, in one run.
#[derive(Clone, Debug, PartialEq)]
pub struct HealthRow {
    /// The run's start (Unix seconds, from its manifest) and the same as UTC text.
    pub run_started_unix_s: f64,
    pub run_date: String,
    pub variant: String,
    pub session: String,
    /// `filtered` (the validation filters' frames) or `all` when the summary has no
    /// filtered rows.
    pub scope: String,
    pub pairs: u64,
    pub distance_mean_mm: f64,
    pub distance_p95_mm: f64,
    pub rotation_mean_deg: f64,
    pub rotation_p95_deg: f64,
    /// blake3 of the model file the variant applied (empty when there was none).
    pub model_blake3: String,
    /// `calibration`, `history`, or `none` (nothing to compare with: no flag).
    pub baseline: String,
    /// The baseline's mean errors after correction (NaN with `none`).
    pub baseline_distance_mm: f64,
    pub baseline_rotation_deg: f64,
    /// The larger of the two ratios (session mean / baseline mean; NaN with `none`).
    pub ratio: f64,
    /// The ratio exceeds `max_ratio` (and the check is enabled).
    pub flagged: bool,
}

impl HealthRow {
    /// What the run prints for a flagged row.
    pub fn warning(&self) -> String {
        format!(
            "health: variant {}, session {}: error after correction {:.2} mm / {:.2}° is {:.1}× the {} baseline ({:.2} mm / {:.2}°): recalibrate",
            self.variant,
            self.session,
            self.distance_mean_mm,
            self.rotation_mean_deg,
            self.ratio,
            self.baseline,
            self.baseline_distance_mm,
            self.baseline_rotation_deg
        )
    }
}

/// The run a row belongs to, and the model its variant applied.
pub struct RunInfo<'a> {
    pub started_unix_s: f64,
    pub date: &'a str,
    pub model_blake3: &'a str,
}

/// The baseline's mean distance and rotation errors after correction, and its name.
fn baseline(
    variant: &str,
    rows: &[VariantRow],
    scope: &str,
    health: &RawHealth,
    earlier: &[HealthRow],
) -> Option<(&'static str, f64, f64)> {
    if health.baseline == Baseline::History {
        let before: Vec<&HealthRow> = earlier.iter().filter(|r| r.variant == variant).collect();
        if !before.is_empty() {
            let d = median(before.iter().map(|r| r.distance_mean_mm).collect());
            let o = median(before.iter().map(|r| r.rotation_mean_deg).collect());
            return Some(("history", d, o));
        }
    }
    // the calibration sessions pooled, weighted by their pairs
    let pooled = |metric: &str| {
        let (mut n, mut sum) = (0.0, 0.0);
        for r in rows
            .iter()
            .filter(|r| r.role == "calibration" && r.scope == scope && r.metric == metric && r.after.n > 0)
        {
            n += r.after.n as f64;
            sum += r.after.n as f64 * r.after.mean;
        }
        (n > 0.0).then(|| sum / n)
    };
    Some(("calibration", pooled("distance")?, pooled("rotation")?))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The health rows of one variant's summary (`rows`: its overall rows), compared with
/// its baseline; `earlier`: the rows of earlier runs.
pub fn evaluate(
    variant: &str,
    rows: &[VariantRow],
    health: &RawHealth,
    earlier: &[HealthRow],
    run: &RunInfo,
) -> Vec<HealthRow> {
    let scope = if rows.iter().any(|r| r.scope == "filtered") {
        "filtered"
    } else {
        "all"
    };
    let base = baseline(variant, rows, scope, health, earlier);
    let find = |session: &str, metric: &str| {
        rows.iter()
            .find(|r| r.session == session && r.scope == scope && r.metric == metric)
    };
    let mut sessions: Vec<&str> = rows
        .iter()
        .filter(|r| r.role == "validation" && r.session != POOLED)
        .map(|r| r.session.as_str())
        .collect();
    sessions.sort_unstable();
    sessions.dedup();
    let mut out = Vec::new();
    for s in sessions {
        let (Some(d), Some(o)) = (find(s, "distance"), find(s, "rotation")) else {
            continue;
        };
        let (name, bd, bo) = base.unwrap_or(("none", f64::NAN, f64::NAN));
        let ratio = (d.after.mean / bd).max(o.after.mean / bo);
        out.push(HealthRow {
            run_started_unix_s: run.started_unix_s,
            run_date: run.date.to_string(),
            variant: variant.to_string(),
            session: s.to_string(),
            scope: scope.to_string(),
            pairs: d.after.n as u64,
            distance_mean_mm: d.after.mean,
            distance_p95_mm: d.after.p95,
            rotation_mean_deg: o.after.mean,
            rotation_p95_deg: o.after.p95,
            model_blake3: run.model_blake3.to_string(),
            baseline: name.to_string(),
            baseline_distance_mm: bd,
            baseline_rotation_deg: bo,
            ratio,
            flagged: health.enabled && ratio > health.max_ratio,
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::summarize::tables::Stats;

    fn row(session: &str, role: &str, metric: &str, n: usize, after: f64) -> VariantRow {
        let st = |m| Stats {
            n,
            mean: m,
            sd: 0.1,
            rms: m,
            median: m,
            p95: 2.0 * m,
            max: 3.0 * m,
        };
        VariantRow {
            variant: "v".into(),
            group: "v".into(),
            sweep: String::new(),
            repeat: 1,
            params: "{}".into(),
            session: session.into(),
            role: role.into(),
            scope: "filtered".into(),
            metric: metric.into(),
            frames: 5,
            method: "difference".into(),
            before: st(5.0),
            after: st(after),
        }
    }

    fn run() -> RunInfo<'static> {
        RunInfo {
            started_unix_s: 100.0,
            date: "1970-01-01T00:01:40Z",
            model_blake3: "m",
        }
    }

    fn rows(val_distance: f64) -> Vec<VariantRow> {
        vec![
            row("c1", "calibration", "distance", 100, 0.5),
            row("c1", "calibration", "rotation", 100, 0.2),
            row("c2", "calibration", "distance", 300, 1.0),
            row("c2", "calibration", "rotation", 300, 0.2),
            row("v1", "validation", "distance", 50, val_distance),
            row("v1", "validation", "rotation", 50, 0.1),
            row(POOLED, "validation", "distance", 50, val_distance),
            row(POOLED, "validation", "rotation", 50, 0.1),
        ]
    }

    #[test]
    fn a_session_beyond_twice_the_calibration_is_flagged_and_one_within_is_not() {
        // calibration pooled: (100·0.5 + 300·1.0) / 400 = 0.875 mm
        let h = RawHealth::default();
        let ok = evaluate("v", &rows(1.75), &h, &[], &run());
        assert_eq!(ok.len(), 1, "the pooled row is not a session");
        assert_eq!(ok[0].baseline, "calibration");
        assert!((ok[0].baseline_distance_mm - 0.875).abs() < 1e-12);
        assert!((ok[0].ratio - 2.0).abs() < 1e-12);
        assert!(!ok[0].flagged, "exactly max_ratio is not beyond it");
        let stale = evaluate("v", &rows(4.24), &h, &[], &run());
        assert!(stale[0].flagged);
        assert!(stale[0].warning().contains("recalibrate"));
        assert_eq!((stale[0].pairs, stale[0].distance_p95_mm), (50, 8.48));
        let off = RawHealth {
            enabled: false,
            ..RawHealth::default()
        };
        assert!(!evaluate("v", &rows(4.24), &off, &[], &run())[0].flagged);
    }

    #[test]
    fn the_history_baseline_is_the_median_of_earlier_rows_of_the_variant() {
        let h = RawHealth {
            baseline: Baseline::History,
            ..RawHealth::default()
        };
        // no earlier run: the calibration baseline
        assert_eq!(evaluate("v", &rows(1.0), &h, &[], &run())[0].baseline, "calibration");
        let mut earlier = Vec::new();
        for (i, d) in [0.4, 0.5, 9.0].into_iter().enumerate() {
            let mut r = evaluate("v", &rows(d), &RawHealth::default(), &[], &run()).remove(0);
            r.run_started_unix_s = i as f64;
            earlier.push(r);
        }
        let mut other = earlier[0].clone();
        other.variant = "w".into();
        other.distance_mean_mm = 100.0;
        earlier.push(other);
        let r = evaluate("v", &rows(1.2), &h, &earlier, &run()).remove(0);
        assert_eq!(r.baseline, "history");
        assert_eq!(r.baseline_distance_mm, 0.5);
        assert!(r.flagged, "1.2 / 0.5 = 2.4 > 2");
    }

    #[test]
    fn without_calibration_rows_there_is_nothing_to_compare_with() {
        let v: Vec<VariantRow> = rows(9.0).into_iter().filter(|r| r.role == "validation").collect();
        let r = evaluate("v", &v, &RawHealth::default(), &[], &run()).remove(0);
        assert_eq!(r.baseline, "none");
        assert!(r.ratio.is_nan() && !r.flagged);
    }
}
