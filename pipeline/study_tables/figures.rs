//! The study's figures: per sweep, `sweep-NAME`: error after correction against the last
//! numeric swept parameter (log scale when it spans more than a factor of 20), one line per
//! combination of the other swept values, ± 1 SD across repeats as a band (thesis figures
//! 4.1–4.2), with the error before correction dashed. Drawing is in [`crate::figures`].

use std::collections::BTreeMap;

use serde_json::Value;

use crate::config::variants::Variant;
use crate::figures::canvas::Canvas;
use crate::figures::{charts::GREYISH, charts::LinePanel, charts::PALETTE, charts::Series, charts::line_chart};
use crate::study_tables::rows::VariantRow;
use crate::summarize::tables::{POOLED, mean_sd};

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

/// What a sweep's figure plots: its variants, the axis along x, the other varying
/// parameters (one line per combination), and the rows' session and scope.
struct Sweep<'a> {
    members: Vec<&'a Variant>,
    x_axis: usize,
    varying: Vec<usize>,
    session: String,
    scope: &'static str,
}

impl Sweep<'_> {
    /// A line's key: the other varying parameters' values.
    fn key(&self, v: &Variant) -> String {
        self.varying
            .iter()
            .filter(|&&k| k != self.x_axis)
            .map(|&k| {
                format!(
                    "{}={}",
                    v.params[k].0.rsplit('.').next().unwrap_or(""),
                    value_text(&v.params[k].1)
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// One metric's panel: each line's mean after correction ± SD over repeats, and the
    /// error before correction dashed; `None` without rows.
    fn panel(&self, rows: &[VariantRow], (metric, label, unit): (&str, &str, &str)) -> Option<LinePanel> {
        // line → x → values over repeats (after), and before
        let mut by: BTreeMap<String, BTreeMap<i64, SweepPoint>> = BTreeMap::new();
        let mut order: Vec<String> = Vec::new();
        for v in &self.members {
            let Some(r) = rows.iter().find(|r| {
                r.variant == v.name && r.session == self.session && r.scope == self.scope && r.metric == metric
            }) else {
                continue;
            };
            let x = numeric(&v.params[self.x_axis].1).expect("numeric axis");
            let k = self.key(v);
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
            let points: Vec<(f64, f64, f64)> = by[k]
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
                color: PALETTE[i % PALETTE.len()],
                points,
                dashed: false,
            });
        }
        series.push(Series {
            name: "before correction".into(),
            color: GREYISH,
            points: by[&order[0]]
                .values()
                .map(|(x, _, b)| (*x, mean_sd(b).0, f64::NAN))
                .collect(),
            dashed: true,
        });
        Some(LinePanel {
            title: label.to_string(),
            y_label: format!("mean {label} ({unit})"),
            series,
        })
    }
}

/// The figure of one sweep, or `None` when it has no numeric axis or no rows.
pub fn sweep_figure(study: &str, sweep: &str, variants: &[&Variant], rows: &[VariantRow]) -> Option<Canvas> {
    let members: Vec<&Variant> = variants
        .iter()
        .copied()
        .filter(|v| v.sweep.as_deref() == Some(sweep))
        .collect();
    let first = members.first()?;
    // the swept parameters are the variant's first params (shared `set` ones follow and
    // are the same for all); keep those that vary
    let varying: Vec<usize> = (0..first.params.len())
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
    let sw = Sweep {
        members,
        x_axis,
        varying,
        session,
        scope,
    };
    let mut panels = Vec::new();
    for metric in [
        ("distance", "distance error", "mm"),
        ("rotation", "rotation error", "°"),
    ] {
        panels.push(sw.panel(rows, metric)?);
    }
    let xs: Vec<f64> = sw.members.iter().filter_map(|v| numeric(&v.params[x_axis].1)).collect();
    let (lo, hi) = xs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
    let log_x = lo > 0.0 && hi / lo > 20.0;
    let what = if sw.session == POOLED {
        "validation pairs pooled".to_string()
    } else {
        format!("session {}", sw.session)
    };
    Some(line_chart(
        &format!("{study}: sweep {sweep} ({what}, {scope} frames)"),
        &x_name,
        &panels,
        log_x,
    ))
}
