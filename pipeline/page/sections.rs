//! The report page's sections, in the order a morning reader wants them (pure: from
//! [`PageData`], which the page's shell gathers from the run's files).

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::health::HealthRow;
use crate::page::html::{esc, figure, table};
use crate::run::manifest::Manifest;
use crate::study_tables::rows::VariantRow;
use crate::summarize::tables::POOLED;

/// A session's fate in the run.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionStatus {
    pub id: String,
    pub role: String,
    /// Its tasks' errors (failed or skipped), `label: error`.
    pub errors: Vec<String>,
}

/// A filter report (`filter.json`): frames, kept, dropped by reason.
#[derive(Clone, Debug, Default, PartialEq, serde::Deserialize)]
pub struct FilterCounts {
    pub frames: u64,
    pub kept: u64,
    #[serde(default)]
    pub dropped: BTreeMap<String, u64>,
}

/// What the page shows of one variant.
#[derive(Clone, Debug, Default)]
pub struct VariantInfo {
    pub name: String,
    pub model: Option<serde_json::Value>,
    /// Per session, its filter report.
    pub filters: Vec<(String, FilterCounts)>,
}

/// Everything the page is made of.
pub struct PageData<'a> {
    pub study: &'a str,
    pub description: Option<&'a str>,
    pub manifest: &'a Manifest,
    pub sessions: Vec<SessionStatus>,
    /// Other failures (the fit, the summaries), `label: error`.
    pub other_errors: Vec<String>,
    pub rows: &'a [VariantRow],
    pub variants: Vec<VariantInfo>,
    /// Variants beyond those shown in full (their tables and figures stay in their folders).
    pub more_variants: usize,
    /// Per session, ingest diagnostics by reason.
    pub diagnostics: Vec<(String, BTreeMap<String, u64>)>,
    /// `(caption, svg)`.
    pub figures: Vec<(String, String)>,
    /// This run's health rows, and the whole history (oldest first).
    pub health: &'a [HealthRow],
    pub history: &'a [HealthRow],
    /// Inputs: path as the study names it → blake3.
    pub inputs: BTreeMap<String, String>,
}

fn pm(m: f64, sd: f64) -> String {
    if sd.is_finite() {
        format!("{m:.2} ± {sd:.2}")
    } else {
        format!("{m:.2}")
    }
}

/// The header: study, description, run date (the manifest's start).
pub fn header(d: &PageData) -> String {
    format!(
        "<h1>{}: the run of {}</h1>\n<p class=\"meta\">{}pipeline {} · study hash <code>{}</code></p>\n",
        esc(d.study),
        esc(&crate::common::time::utc_iso(d.manifest.started_unix_s)),
        d.description.map_or(String::new(), |t| format!("{} · ", esc(t.trim()))),
        esc(&d.manifest.tool_version),
        esc(&d.manifest.study_hash[..16.min(d.manifest.study_hash.len())]),
    )
}

/// The verdict: sessions ok and failed, health warnings, interruption.
pub fn verdict(d: &PageData) -> String {
    let failed: Vec<&SessionStatus> = d.sessions.iter().filter(|s| !s.errors.is_empty()).collect();
    let flagged: Vec<&HealthRow> = d.health.iter().filter(|r| r.flagged).collect();
    let bad = !failed.is_empty() || !d.other_errors.is_empty() || d.manifest.interrupted;
    let class = if bad {
        "bad"
    } else if !flagged.is_empty() {
        "warn"
    } else {
        "ok"
    };
    let mut s = format!(
        "<h2>Verdict</h2>\n<div class=\"verdict {class}\"><strong>{} of {} session(s) ok</strong>, {} failed{}{}.</div>\n",
        d.sessions.len() - failed.len(),
        d.sessions.len(),
        failed.len(),
        if d.manifest.interrupted {
            "; the run was interrupted"
        } else {
            ""
        },
        match flagged.len() {
            0 => "; calibration health: no warning".to_string(),
            n => format!("; calibration health: {n} warning(s), recalibrate"),
        }
    );
    let mut items: Vec<String> = Vec::new();
    for f in &failed {
        for e in &f.errors {
            items.push(format!("session {} ({}): {}", f.id, f.role, e));
        }
    }
    items.extend(d.other_errors.iter().cloned());
    items.extend(flagged.iter().map(|r| r.warning()));
    if !items.is_empty() {
        s.push_str("<ul class=\"problems\">\n");
        for i in items {
            let _ = writeln!(s, "<li>{}</li>", esc(&i));
        }
        s.push_str("</ul>\n");
    }
    s
}

fn find<'a>(rows: &'a [VariantRow], v: &str, session: &str, scope: &str, metric: &str) -> Option<&'a VariantRow> {
    rows.iter()
        .find(|r| r.variant == v && r.session == session && r.scope == scope && r.metric == metric)
}

/// The cells of one row: pairs, distance before → after (reduction), rotation likewise.
fn error_cells(d: &VariantRow, o: &VariantRow) -> Vec<String> {
    vec![
        d.after.n.to_string(),
        pm(d.before.mean, d.before.sd),
        pm(d.after.mean, d.after.sd),
        format!("{:.0}%", d.reduction_pct()),
        pm(o.before.mean, o.before.sd),
        pm(o.after.mean, o.after.sd),
        format!("{:.0}%", o.reduction_pct()),
    ]
}

const ERROR_HEAD: [&str; 7] = [
    "pairs",
    "distance before (mm)",
    "after",
    "red.",
    "rotation before (°)",
    "after",
    "red.",
];

fn variant_names(rows: &[VariantRow]) -> Vec<&str> {
    let mut v: Vec<&str> = Vec::new();
    for r in rows {
        if !v.contains(&r.variant.as_str()) {
            v.push(&r.variant);
        }
    }
    v
}

/// The headline: per variant, the pooled validation pairs before → after (filtered
/// frames; the first calibration session when there is no validation session).
pub fn headline(d: &PageData) -> String {
    let mut body = Vec::new();
    for v in variant_names(d.rows) {
        let session = if find(d.rows, v, POOLED, "filtered", "distance").is_some() {
            POOLED.to_string()
        } else {
            match d.rows.iter().find(|r| r.variant == v && r.role == "calibration") {
                Some(r) => r.session.clone(),
                None => continue,
            }
        };
        let (Some(dr), Some(or)) = (
            find(d.rows, v, &session, "filtered", "distance"),
            find(d.rows, v, &session, "filtered", "rotation"),
        ) else {
            continue;
        };
        let mut row = vec![esc(v), esc(&session)];
        row.extend(error_cells(dr, or));
        body.push(row);
    }
    let mut head = vec!["variant", "validation"];
    head.extend(ERROR_HEAD);
    format!(
        "<h2>Headline</h2>\n<p>Pair errors before → after correction, mean ± SD over pairs, frames kept by the validation filters; <em>pooled</em>: every validation session's pairs.</p>\n{}",
        table(&head, &body)
    )
}

/// Per variant shown, per session and scope, the errors before and after.
pub fn per_session(d: &PageData) -> String {
    let mut s = String::from("<h2>Sessions</h2>\n");
    for v in &d.variants {
        let mut body = Vec::new();
        let mut keys: Vec<(&str, &str, &str)> = d
            .rows
            .iter()
            .filter(|r| r.variant == v.name && r.metric == "distance")
            .map(|r| (r.role.as_str(), r.session.as_str(), r.scope.as_str()))
            .collect();
        keys.sort_by_key(|k| (k.0, k.1 == POOLED, k.1, k.2));
        keys.dedup();
        for (role, session, scope) in keys {
            let (Some(dr), Some(or)) = (
                find(d.rows, &v.name, session, scope, "distance"),
                find(d.rows, &v.name, session, scope, "rotation"),
            ) else {
                continue;
            };
            let mut row = vec![esc(session), esc(role), esc(scope)];
            row.extend(error_cells(dr, or));
            body.push(row);
        }
        let mut head = vec!["session", "role", "frames"];
        head.extend(ERROR_HEAD);
        let _ = write!(s, "<h3>Variant {}</h3>\n{}", esc(&v.name), table(&head, &body));
    }
    if d.more_variants > 0 {
        let _ = writeln!(
            s,
            "<p>{} more variant(s): their tables are in <code>variants/NAME/summary.md</code>, the study's in <code>study/study.md</code>.</p>",
            d.more_variants
        );
    }
    s
}

/// A JSON number at `ptr` as text with `digits` decimals (an empty cell when absent).
fn num(m: &serde_json::Value, ptr: &str, digits: usize) -> String {
    m.pointer(ptr)
        .and_then(serde_json::Value::as_f64)
        .map_or(String::new(), |x| format!("{x:.digits$}"))
}

fn text(m: &serde_json::Value, ptr: &str) -> String {
    match m.pointer(ptr) {
        Some(serde_json::Value::String(s)) => esc(s),
        Some(serde_json::Value::Null) | None => String::new(),
        Some(v) => esc(&v.to_string()),
    }
}

/// Per variant shown, its model: basis, degree, zones, frames, residuals, conditioning,
/// constants, selection, object refinement.
pub fn models(d: &PageData) -> String {
    let mut s = String::from("<h2>Models</h2>\n");
    for v in &d.variants {
        let Some(m) = &v.model else {
            let _ = writeln!(
                s,
                "<h3>Variant {}</h3>\n<p>No model of its own (a given model file applied).</p>",
                esc(&v.name)
            );
            continue;
        };
        let mut rows = vec![
            vec![
                "basis, degree".into(),
                format!("{} {}", text(m, "/basis"), text(m, "/degree")),
            ],
            vec![
                "method, solver".into(),
                format!("{}, {}", text(m, "/fit/method"), text(m, "/fit/solver")),
            ],
            vec![
                "frames, pairs used".into(),
                format!("{}, {}", text(m, "/fit/frames"), text(m, "/fit/pairs")),
            ],
            vec!["zone boundaries (mm)".into(), text(m, "/boundaries_mm")],
            vec!["constants".into(), text(m, "/constants/method")],
        ];
        for (field, unit) in [("position", "mm"), ("orientation", "")] {
            rows.push(vec![
                format!("{field}: residual RMS before → after {unit}"),
                format!(
                    "{} → {}",
                    num(m, &format!("/fit/{field}/rms_before"), 3),
                    num(m, &format!("/fit/{field}/rms_after"), 3)
                ),
            ]);
            rows.push(vec![
                format!("{field}: rank / columns, singular values"),
                format!(
                    "{} / {}, {} … {}",
                    text(m, &format!("/fit/{field}/rank")),
                    text(m, &format!("/fit/{field}/columns")),
                    num(m, &format!("/fit/{field}/smallest_singular_value"), 3),
                    num(m, &format!("/fit/{field}/largest_singular_value"), 3)
                ),
            ]);
        }
        if let Some(z) = m.get("zones").and_then(|z| z.as_array()) {
            let frames: Vec<String> = z.iter().map(|z| text(z, "/frames")).collect();
            rows.push(vec!["frames per zone".into(), frames.join(", ")]);
        }
        if let Some(st) = m.pointer("/object_refined/stations").and_then(|x| x.as_array()) {
            let moved: Vec<String> = st
                .iter()
                .skip(1)
                .map(|x| {
                    let se = |k: &str| {
                        x.get(k)
                            .and_then(|v| v.as_array())
                            .map(|a| a.iter().filter_map(|v| v.as_f64()).map(|v| v * v).sum::<f64>().sqrt())
                            .unwrap_or(f64::NAN)
                    };
                    format!(
                        "station {}: {} mm, {}° (± {:.3} mm, {:.3}°)",
                        text(x, "/station"),
                        num(x, "/moved_mm", 3),
                        num(x, "/turned_deg", 3),
                        se("position_se_mm"),
                        se("rotation_se_deg")
                    )
                })
                .collect();
            rows.push(vec![
                "object refined (moved, turned from the nominal; standard errors)".into(),
                moved.join("<br>"),
            ]);
        }
        if let Some(w) = m.pointer("/fit/warnings").and_then(|w| w.as_array())
            && !w.is_empty()
        {
            let all: Vec<String> = w.iter().map(|x| esc(x.as_str().unwrap_or_default())).collect();
            rows.push(vec!["warnings".into(), all.join("<br>")]);
        }
        let _ = write!(s, "<h3>Variant {}</h3>\n{}", esc(&v.name), table(&["", ""], &rows));
        if let Some(sel) = m.pointer("/fit/selection") {
            s.push_str(&selection(sel));
        }
    }
    s
}

/// The model selection's candidates and scores (`fit.selection` of the model file).
fn selection(sel: &serde_json::Value) -> String {
    let body: Vec<Vec<String>> = sel
        .get("candidates")
        .and_then(|c| c.as_array())
        .map_or(&[][..], Vec::as_slice)
        .iter()
        .map(|c| {
            let ridge = c.get("ridge").map_or("none".to_string(), |r| {
                format!("{} / {}", text(r, "/position"), text(r, "/orientation"))
            });
            vec![
                text(c, "/degree"),
                ridge,
                num(c, "/score", 4),
                num(c, "/distance_ratio", 4),
                num(c, "/rotation_ratio", 4),
            ]
        })
        .collect();
    format!(
        "<p>Selection by cross-validation ({} folds; chosen degree {}): {}</p>\n{}",
        text(sel, "/folds"),
        text(sel, "/chosen_degree"),
        text(sel, "/method"),
        table(
            &[
                "degree",
                "ridge (position / orientation)",
                "score",
                "distance after/before",
                "rotation after/before"
            ],
            &body
        )
    )
}

/// Per variant shown, the frames each session's filters dropped, by reason.
pub fn filters(d: &PageData) -> String {
    let mut s = String::from("<h2>Filters</h2>\n<p>Frames dropped by the role's filters, by reason.</p>\n");
    for v in &d.variants {
        let mut reasons: Vec<&str> = v
            .filters
            .iter()
            .flat_map(|(_, f)| f.dropped.keys().map(String::as_str))
            .collect();
        reasons.sort_unstable();
        reasons.dedup();
        let body: Vec<Vec<String>> = v
            .filters
            .iter()
            .map(|(id, f)| {
                let mut r = vec![esc(id), f.frames.to_string(), f.kept.to_string()];
                r.extend(
                    reasons
                        .iter()
                        .map(|k| f.dropped.get(*k).copied().unwrap_or(0).to_string()),
                );
                r
            })
            .collect();
        let mut head = vec!["session", "frames", "kept"];
        head.extend(reasons.iter().copied());
        let _ = write!(s, "<h3>Variant {}</h3>\n{}", esc(&v.name), table(&head, &body));
    }
    s
}

/// Per session, the ingest diagnostics by reason.
pub fn diagnostics(d: &PageData) -> String {
    let mut reasons: Vec<&str> = d
        .diagnostics
        .iter()
        .flat_map(|(_, m)| m.keys().map(String::as_str))
        .collect();
    reasons.sort_unstable();
    reasons.dedup();
    let body: Vec<Vec<String>> = d
        .diagnostics
        .iter()
        .map(|(id, m)| {
            let mut r = vec![esc(id)];
            r.extend(reasons.iter().map(|k| m.get(*k).copied().unwrap_or(0).to_string()));
            r
        })
        .collect();
    let mut head = vec!["session"];
    head.extend(reasons.iter().copied());
    format!(
        "<h2>Ingest diagnostics</h2>\n<p>Lines and cycles the ingest set aside or noted, by reason (<code>pipeline inspect sessions/ID/diagnostics.parquet</code> lists them with their line numbers).</p>\n{}",
        if reasons.is_empty() {
            "<p>None.</p>\n".to_string()
        } else {
            table(&head, &body)
        }
    )
}

/// The figures, and the health trend of each validation session.
pub fn figures(d: &PageData) -> String {
    let mut s = String::from("<h2>Figures</h2>\n<div class=\"figures\">\n");
    for (caption, svg) in &d.figures {
        s.push_str(&figure(svg, caption));
    }
    s.push_str("</div>\n");
    s.push_str(&crate::page::trend::section(d.history));
    s
}

/// Tool, study and every input's blake3.
pub fn provenance(d: &PageData) -> String {
    let m = d.manifest;
    let mut rows = vec![
        vec!["tool".into(), format!("pipeline {}", esc(&m.tool_version))],
        vec!["study file".into(), esc(&m.study_file)],
        vec![
            "study hash (blake3)".into(),
            format!("<code>{}</code>", esc(&m.study_hash)),
        ],
    ];
    for (path, hash) in &d.inputs {
        rows.push(vec![esc(path), format!("<code>{}</code>", esc(hash))]);
    }
    format!("<h2>Provenance</h2>\n{}", table(&["", "blake3"], &rows))
}

/// The whole page.
pub fn page(d: &PageData) -> String {
    let mut s = format!(
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n<title>{} — pipeline report</title>\n<style>{}</style>\n</head>\n<body>\n<main>\n",
        esc(d.study),
        crate::page::html::CSS
    );
    for part in [
        header(d),
        verdict(d),
        headline(d),
        per_session(d),
        models(d),
        filters(d),
        diagnostics(d),
        figures(d),
        provenance(d),
    ] {
        s.push_str(&part);
    }
    s.push_str("</main>\n</body>\n</html>\n");
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_selection_table_lists_every_candidate_and_the_choice() {
        let sel = serde_json::json!({
            "method": "5 contiguous blocks",
            "folds": 5,
            "chosen_degree": 4,
            "candidates": [
                {"degree": 2, "score": 0.52849, "distance_ratio": 0.5, "rotation_ratio": 0.55},
                {"degree": 4, "ridge": {"position": 0.01, "orientation": 1e-5}, "score": 0.31, "distance_ratio": 0.3, "rotation_ratio": 0.32}
            ]
        });
        let t = selection(&sel);
        assert!(t.contains("5 folds; chosen degree 4"), "{t}");
        assert!(
            t.contains("<td>2</td><td class=\"n\">none</td><td class=\"n\">0.5285</td>"),
            "{t}"
        );
        assert!(t.contains("0.01 / 0.00001"), "{t}");
    }
}
