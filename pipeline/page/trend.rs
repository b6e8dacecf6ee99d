//! The health trend: per validation session, its errors after correction over the runs
//! of the history (one line per variant, the baseline dashed).

use std::fmt::Write as _;

use crate::figures::charts::{GREYISH, LinePanel, PALETTE, Series, line_chart};
use crate::health::HealthRow;
use crate::page::html::figure;

/// At most this many sessions get a trend figure (the history has them all).
pub const MAX_SESSIONS: usize = 24;

/// The trend figure of `session` as SVG; runs are numbered 1, 2, … oldest first over the
/// whole history.
pub fn trend_svg(session: &str, history: &[HealthRow]) -> String {
    let mut runs: Vec<f64> = history.iter().map(|r| r.run_started_unix_s).collect();
    runs.sort_by(f64::total_cmp);
    runs.dedup();
    let run_no = |t: f64| (runs.partition_point(|&x| x < t) + 1) as f64;
    let rows: Vec<&HealthRow> = history.iter().filter(|r| r.session == session).collect();
    let mut variants: Vec<&str> = rows.iter().map(|r| r.variant.as_str()).collect();
    variants.sort_unstable();
    variants.dedup();
    let panel = |title: &str, unit: &str, value: fn(&HealthRow) -> f64, base: fn(&HealthRow) -> f64| {
        let mut series: Vec<Series> = variants
            .iter()
            .take(PALETTE.len())
            .enumerate()
            .map(|(k, v)| Series {
                name: v.to_string(),
                color: PALETTE[k],
                points: rows
                    .iter()
                    .filter(|r| r.variant == *v)
                    .map(|r| (run_no(r.run_started_unix_s), value(r), f64::NAN))
                    .collect(),
                dashed: false,
            })
            .collect();
        if let Some(v) = variants.first() {
            series.push(Series {
                name: format!("baseline ({v})"),
                color: GREYISH,
                points: rows
                    .iter()
                    .filter(|r| r.variant == *v && base(r).is_finite())
                    .map(|r| (run_no(r.run_started_unix_s), base(r), f64::NAN))
                    .collect(),
                dashed: true,
            });
        }
        LinePanel {
            title: title.to_string(),
            y_label: unit.to_string(),
            series,
        }
    };
    let panels = [
        panel(
            "distance error after correction",
            "mean (mm)",
            |r| r.distance_mean_mm,
            |r| r.baseline_distance_mm,
        ),
        panel(
            "rotation error after correction",
            "mean (°)",
            |r| r.rotation_mean_deg,
            |r| r.baseline_rotation_deg,
        ),
    ];
    line_chart(
        &format!("session {session}: calibration health by run"),
        "run (oldest first)",
        &panels,
        false,
    )
    .to_svg()
}

/// The trends section: a figure per validation session of the history (the first
/// [`MAX_SESSIONS`] by id).
pub fn section(history: &[HealthRow]) -> String {
    let mut sessions: Vec<&str> = history.iter().map(|r| r.session.as_str()).collect();
    sessions.sort_unstable();
    sessions.dedup();
    let mut s = String::from("<h3>Calibration health by run</h3>\n");
    if sessions.is_empty() {
        s.push_str("<p>No validation session in the history yet.</p>\n");
        return s;
    }
    let _ = writeln!(
        s,
        "<p>Mean errors after correction of each validation session over the {} run(s) of <code>history.parquet</code>; dashed: the baseline it was compared with.</p>",
        {
            let mut r: Vec<u64> = history.iter().map(|r| r.run_started_unix_s.to_bits()).collect();
            r.sort_unstable();
            r.dedup();
            r.len()
        }
    );
    s.push_str("<div class=\"figures\">\n");
    for id in sessions.iter().take(MAX_SESSIONS) {
        s.push_str(&figure(&trend_svg(id, history), &format!("Health trend, session {id}")));
    }
    s.push_str("</div>\n");
    if sessions.len() > MAX_SESSIONS {
        let _ = writeln!(
            s,
            "<p>{} more session(s) in the history: <code>pipeline status</code> lists them.</p>",
            sessions.len() - MAX_SESSIONS
        );
    }
    s
}
