//! What the figures show, from which rows (drawing is in [`crate::figures`]):
//!
//! - per variant, `error-vs-distance`: mean pair errors before and after correction per
//!   distance-from-transmitter bin of the pair midpoint (thesis annex V), pooled validation
//!   pairs and calibration pairs, all frames, ± 1 SD over the pairs as a band;
//! - per variant and calibration session, `frames-ID`: every calibration frame's centroid
//!   projected on the frontal (x–z) and lateral (y–z) planes of the transmitter frame,
//!   coloured by the frame's mean distance error before correction; frames above
//!   mean + 1 SD of those errors are ringed (annex VI's outlier map);
//! - per sweep, `sweep-NAME`: error after correction against the last numeric swept
//!   parameter (log scale when it spans more than a factor of 20), one line per
//!   combination of the other swept values, ± 1 SD across repeats as a band (figures
//!   4.1–4.2), with the error before correction dashed.

use std::collections::BTreeMap;

use serde_json::Value;

use crate::config::study::Variant;
use crate::figures::canvas::Canvas;
use crate::figures::{LinePanel, PALETTE, ScatterPanel, Series, line_chart, scatter_chart};
use crate::study_tables::combine::{VariantRow, mean_sd};
use crate::summarize::tables::{POOLED, SummaryRow};

const GREYISH: crate::figures::canvas::Color = crate::figures::canvas::Color::rgb(110, 110, 110);

/// `(lower, upper)` of a bin label `"100-200 mm"`.
fn bin_range(label: &str) -> Option<(f64, f64)> {
    let (a, b) = label.trim_end_matches(" mm").split_once('-')?;
    Some((a.parse().ok()?, b.parse().ok()?))
}

/// Error against distance from the transmitter, or `None` without binned rows.
pub fn distance_figure(title: &str, rows: &[SummaryRow]) -> Option<Canvas> {
    // (session, its name in the legend)
    let sessions: Vec<(String, String)> = {
        let mut v: Vec<(String, String)> = Vec::new();
        if rows.iter().any(|r| r.session == POOLED) {
            v.push((POOLED.to_string(), "validation".to_string()));
        }
        for r in rows.iter().filter(|r| r.role == "calibration") {
            if !v.iter().any(|(s, _)| *s == r.session) {
                v.push((r.session.clone(), format!("calibration {}", r.session)));
            }
        }
        v
    };
    let mut panels = Vec::new();
    for (metric, label, unit) in [
        ("distance", "distance error", "mm"),
        ("rotation", "rotation error", "°"),
    ] {
        let mut series = Vec::new();
        for (k, (session, what)) in sessions.iter().enumerate() {
            let pts = |after: bool| -> Vec<(f64, f64, f64)> {
                let mut v: Vec<(f64, f64, f64)> = rows
                    .iter()
                    .filter(|r| {
                        r.session == *session && r.scope == "all" && r.group == "distance_bin" && r.metric == metric
                    })
                    .filter_map(|r| {
                        let (a, b) = bin_range(&r.group_value)?;
                        let s = if after { r.after } else { r.before };
                        Some(((a + b) / 2.0, s.mean, if after { s.sd } else { f64::NAN }))
                    })
                    .collect();
                v.sort_by(|a, b| a.0.total_cmp(&b.0));
                v
            };
            let color = PALETTE[k % PALETTE.len()];
            let (before, after) = (pts(false), pts(true));
            if after.is_empty() {
                continue;
            }
            series.push(Series {
                name: format!("{what}, before"),
                color,
                points: before,
                dashed: true,
            });
            series.push(Series {
                name: format!("{what}, after ± SD"),
                color,
                points: after,
                dashed: false,
            });
        }
        if series.is_empty() {
            return None;
        }
        panels.push(LinePanel {
            title: label.to_string(),
            y_label: format!("mean {label} ({unit})"),
            series,
        });
    }
    Some(line_chart(
        title,
        "pair midpoint distance from the transmitter (mm)",
        &panels,
        false,
    ))
}

/// One calibration frame: its centroid (mm) and mean distance error before correction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FramePoint {
    pub centroid: [f64; 3],
    pub error_mm: f64,
}

/// Frames from a pairs table's columns (rows grouped by frame, in order).
pub fn frame_points(frame: &[u64], mid: [&[f64]; 3], distance: &[f64]) -> Vec<FramePoint> {
    let mut out: Vec<FramePoint> = Vec::new();
    let mut i = 0;
    while i < frame.len() {
        let mut j = i;
        while j < frame.len() && frame[j] == frame[i] {
            j += 1;
        }
        let n = (j - i) as f64;
        let c = [0, 1, 2].map(|a| mid[a][i..j].iter().sum::<f64>() / n);
        let e: Vec<f64> = distance[i..j].iter().copied().filter(|x| !x.is_nan()).collect();
        if !e.is_empty() && c.iter().all(|x| x.is_finite()) {
            out.push(FramePoint {
                centroid: c,
                error_mm: e.iter().sum::<f64>() / e.len() as f64,
            });
        }
        i = j;
    }
    out
}

/// The calibration frames on the frontal and lateral planes, coloured by `what` (a mean
/// error before correction, mm), outliers (above mean + 1 SD, annex VI) ringed.
pub fn frames_figure(title: &str, what: &str, frames: &[FramePoint]) -> Option<Canvas> {
    if frames.is_empty() {
        return None;
    }
    let errors: Vec<f64> = frames.iter().map(|f| f.error_mm).collect();
    let (m, sd) = mean_sd(&errors);
    let threshold = m + if sd.is_finite() { sd } else { 0.0 };
    let mut sorted = errors.clone();
    sorted.sort_by(f64::total_cmp);
    let vmax = sorted[((sorted.len() - 1) as f64 * 0.99) as usize].max(1e-9);
    let outliers = errors.iter().filter(|e| **e > threshold).count();
    let panel = |t: &str, a: usize, xl: &str| ScatterPanel {
        title: t.to_string(),
        x_label: xl.to_string(),
        y_label: "z (mm)".to_string(),
        points: frames
            .iter()
            .map(|f| (f.centroid[a], f.centroid[2], f.error_mm, f.error_mm > threshold))
            .collect(),
    };
    Some(scatter_chart(
        title,
        what,
        &[panel("frontal plane", 0, "x (mm)"), panel("lateral plane", 1, "y (mm)")],
        vmax,
        &format!(
            "{} frames; ringed: {outliers} above mean + 1 SD = {threshold:.2} mm; colours clipped at the 99th percentile ({vmax:.2} mm); transmitter frame",
            frames.len()
        ),
    ))
}

fn numeric(v: &Value) -> Option<f64> {
    v.as_f64()
}

fn value_text(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// One x of one line of a sweep figure: `(x, after over repeats, before over repeats)`.
type SweepPoint = (f64, Vec<f64>, Vec<f64>);

/// The figure of one sweep, or `None` when it has no numeric axis or no rows.
pub fn sweep_figure(study: &str, sweep: &str, variants: &[&Variant], rows: &[VariantRow]) -> Option<Canvas> {
    let members: Vec<&&Variant> = variants.iter().filter(|v| v.sweep.as_deref() == Some(sweep)).collect();
    let first = members.first()?;
    // the swept parameters are the variant's first params (shared `set` ones follow and
    // are the same for all); keep those that vary
    let n_axes = first.params.len();
    let varying: Vec<usize> = (0..n_axes)
        .filter(|&k| members.iter().any(|v| v.params.get(k) != first.params.get(k)))
        .collect();
    let x_axis = *varying.iter().rev().find(|&&k| {
        members
            .iter()
            .all(|v| v.params.get(k).and_then(|p| numeric(&p.1)).is_some())
    })?;
    let x_name = first.params[x_axis].0.clone();
    let session = if rows.iter().any(|r| r.session == POOLED) {
        POOLED.to_string()
    } else {
        rows.iter().find(|r| r.role == "calibration")?.session.clone()
    };
    let scope = if rows.iter().any(|r| r.session == session && r.scope == "filtered") {
        "filtered"
    } else {
        "all"
    };
    // series key: the other varying parameters' values
    let key = |v: &Variant| -> String {
        varying
            .iter()
            .filter(|&&k| k != x_axis)
            .map(|&k| {
                format!(
                    "{}={}",
                    v.params[k].0.rsplit('.').next().unwrap_or(""),
                    value_text(&v.params[k].1)
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    };
    let mut panels = Vec::new();
    for (metric, label, unit) in [
        ("distance", "distance error", "mm"),
        ("rotation", "rotation error", "°"),
    ] {
        // series → x → values over repeats (after), and before
        let mut by: BTreeMap<String, BTreeMap<i64, SweepPoint>> = BTreeMap::new();
        let mut order: Vec<String> = Vec::new();
        for v in &members {
            let Some(r) = rows
                .iter()
                .find(|r| r.variant == v.name && r.session == session && r.scope == scope && r.metric == metric)
            else {
                continue;
            };
            let x = numeric(&v.params[x_axis].1).expect("numeric axis");
            let k = key(v);
            if !order.contains(&k) {
                order.push(k.clone());
            }
            let e = by
                .entry(k)
                .or_default()
                .entry((x * 1e6).round() as i64)
                .or_insert((x, Vec::new(), Vec::new()));
            e.1.push(r.after.mean);
            e.2.push(r.before.mean);
        }
        if by.is_empty() {
            return None;
        }
        let mut series = Vec::new();
        for (i, k) in order.iter().enumerate() {
            let color = PALETTE[i % PALETTE.len()];
            let pts: Vec<(f64, f64, f64)> = by[k]
                .values()
                .map(|(x, a, _)| {
                    let (m, sd) = mean_sd(a);
                    (*x, m, sd)
                })
                .collect();
            let name = if k.is_empty() {
                "after correction".to_string()
            } else {
                k.clone()
            };
            let repeats = by[k].values().map(|(_, a, _)| a.len()).max().unwrap_or(1);
            series.push(Series {
                name: if repeats > 1 {
                    format!("{name} (± SD over {repeats} repeats)")
                } else {
                    name
                },
                color,
                points: pts,
                dashed: false,
            });
        }
        let before: Vec<(f64, f64, f64)> = by[&order[0]]
            .values()
            .map(|(x, _, b)| (*x, mean_sd(b).0, f64::NAN))
            .collect();
        series.push(Series {
            name: "before correction".into(),
            color: GREYISH,
            points: before,
            dashed: true,
        });
        panels.push(LinePanel {
            title: label.to_string(),
            y_label: format!("mean {label} ({unit})"),
            series,
        });
    }
    let xs: Vec<f64> = members.iter().filter_map(|v| numeric(&v.params[x_axis].1)).collect();
    let (lo, hi) = xs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    let log_x = lo > 0.0 && hi / lo > 20.0;
    let what = if session == POOLED {
        "validation pairs pooled".to_string()
    } else {
        format!("session {session}")
    };
    Some(line_chart(
        &format!("{study}: sweep {sweep} ({what}, {scope} frames)"),
        &x_name,
        &panels,
        log_x,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_are_grouped_and_averaged() {
        let frame = [1, 1, 2, 2];
        let (x, y, z) = ([0.0, 2.0, 4.0, 6.0], [1.0, 1.0, 1.0, 1.0], [0.0; 4]);
        let d = [1.0, 3.0, f64::NAN, 5.0];
        let f = frame_points(&frame, [&x, &y, &z], &d);
        assert_eq!(f.len(), 2);
        assert_eq!(f[0].centroid, [1.0, 1.0, 0.0]);
        assert_eq!(f[0].error_mm, 2.0);
        assert_eq!(f[1].error_mm, 5.0);
        assert_eq!(bin_range("100-200 mm"), Some((100.0, 200.0)));
    }
}
