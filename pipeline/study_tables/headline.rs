//! The headline of the study (`study.md`, `study.tex`): per variant (or per repeated
//! group) the pooled validation pairs' distance and rotation errors, filtered scope, with
//! published figures beside ours when the study gives them, and the absolute errors
//! against an optical truth.

use std::fmt::Write as _;

use crate::config::raw::RawReference;
use crate::study_tables::rows::{RepeatRow, VariantRow};
use crate::summarize::tables::{POOLED, tex_escape};

/// The session the headline tables show: the pooled validation pairs, else the first
/// calibration session.
fn headline_session(rows: &[VariantRow]) -> Option<String> {
    if rows.iter().any(|r| r.session == POOLED) {
        return Some(POOLED.into());
    }
    rows.iter().find(|r| r.role == "calibration").map(|r| r.session.clone())
}

fn pm(m: f64, sd: f64) -> String {
    if sd.is_nan() {
        format!("{m:.2}")
    } else {
        format!("{m:.2} ± {sd:.2}")
    }
}

/// What the headline shows: which session's rows (the pooled validation pairs, else the
/// first calibration session) in which scope, and the published figures beside ours.
struct Headline<'a> {
    study: &'a str,
    session: String,
    scope: &'static str,
    /// `validation pairs pooled` or `session ID`.
    what: String,
    reference: Option<&'a RawReference>,
}

impl Headline<'_> {
    /// The published figures for a variant or group name: (distance, rotation) as text.
    fn published(&self, name: &str, tex: bool) -> Option<(String, String)> {
        let r = self.reference?.rows.get(name)?;
        let f = |v: Option<[f64; 2]>| v.map_or("".to_string(), |[m, sd]| if tex { tex_pm(m, sd) } else { pm(m, sd) });
        Some((f(r.distance_mm), f(r.rotation_deg)))
    }

    /// The published columns of a row (empty cells when the reference has no figures for
    /// it, nothing when the study gives no reference).
    fn extra(&self, found: Option<(String, String)>, tex: bool) -> String {
        match (self.reference, found) {
            (Some(_), Some((a, b))) if tex => format!(" & {a} & {b}"),
            (Some(_), Some((a, b))) => format!(" {a} | {b} |"),
            (Some(_), None) if tex => " & & ".to_string(),
            (Some(_), None) => "  |  |".to_string(),
            (None, _) => String::new(),
        }
    }
}

/// Markdown and LaTeX of the headline: per variant (or per repeated group) the pooled
/// validation pairs' distance and rotation errors, filtered scope.
pub fn headline_tables(
    study: &str,
    rows: &[VariantRow],
    repeats: &[RepeatRow],
    reference: Option<&RawReference>,
) -> (String, String) {
    let Some(session) = headline_session(rows) else {
        return (String::new(), String::new());
    };
    let scope = if rows.iter().any(|r| r.scope == "filtered" && r.session == session) {
        "filtered"
    } else {
        "all"
    };
    let what = if session == POOLED {
        "validation pairs pooled".to_string()
    } else {
        format!("session {session}")
    };
    let h = Headline {
        study,
        session,
        scope,
        what,
        reference,
    };
    let (mut md, mut tex) = variants_table(&h, rows);
    if repeats.iter().any(|r| r.repeats > 1) {
        repeats_table(&h, repeats, &mut md, &mut tex);
    }
    absolute_tables(study, rows, &mut md, &mut tex);
    (md, tex)
}

/// The table of variants: frames, errors before and after, reductions.
fn variants_table(h: &Headline, rows: &[VariantRow]) -> (String, String) {
    let (study, what, scope) = (h.study, &h.what, h.scope);
    let source = h.reference.map(|r| r.source.clone());
    let mut md = format!(
        "# {study}: pair errors by variant\n\n{what}, {scope} frames; mean ± SD over pairs (mm, °), reduction of the mean.\n\n"
    );
    let tex_src = source.as_deref().map(tex_escape);
    let (cols, ref_head, ref_sub) = match &tex_src {
        Some(src) => (
            "lrrrrrrrrr",
            format!(" & \\multicolumn{{2}}{{c}}{{{src}, after}}"),
            " & distance & rotation",
        ),
        None => ("lrrrrrrr", String::new(), ""),
    };
    let mut tex = crate::common::latex::Table {
        caption: format!("Pair errors by variant ({what}, {scope} frames), mean $\\pm$ SD"),
        label: crate::common::latex::label(&format!("tab:{study}-variants")),
        columns: cols.to_string(),
        head: vec![
            format!(
                "Variant & Frames & \\multicolumn{{3}}{{c}}{{Distance error (mm)}} & \\multicolumn{{3}}{{c}}{{Rotation error ($^\\circ$)}}{ref_head} \\\\"
            ),
            "\\cmidrule(lr){3-5} \\cmidrule(lr){6-8}".to_string(),
            format!(" & & before & after & red. & before & after & red.{ref_sub} \\\\"),
        ],
        ..Default::default()
    };
    // a repeated variant is in the table across repeats (its mean ± SD), not once a repeat
    let repeated = |group: &str| {
        rows.iter()
            .filter(|r| r.group == group && r.metric == "distance" && r.session == h.session && r.scope == scope)
            .count()
            > 1
    };
    match &source {
        Some(src) => {
            let _ = write!(
                md,
                "| variant | frames | distance before | after | red. | rotation before | after | red. | {src}: distance after | rotation after |\n|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n"
            );
        }
        None => md.push_str(
            "| variant | frames | distance before | after | red. | rotation before | after | red. |\n|---|---:|---:|---:|---:|---:|---:|---:|\n",
        ),
    }
    let find = |v: &str, metric: &str| {
        rows.iter()
            .find(|r| r.variant == v && r.session == h.session && r.scope == scope && r.metric == metric)
    };
    let mut seen = Vec::new();
    for r in rows {
        if seen.contains(&r.variant) {
            continue;
        }
        seen.push(r.variant.clone());
        let (Some(d), Some(o)) = (find(&r.variant, "distance"), find(&r.variant, "rotation")) else {
            continue;
        };
        let extra = |tex: bool| h.extra(h.published(&r.variant, tex).or_else(|| h.published(&r.group, tex)), tex);
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.0}% | {} | {} | {:.0}% |{}",
            r.variant,
            d.frames,
            pm(d.before.mean, d.before.sd),
            pm(d.after.mean, d.after.sd),
            d.reduction_pct(),
            pm(o.before.mean, o.before.sd),
            pm(o.after.mean, o.after.sd),
            o.reduction_pct(),
            extra(false)
        );
        if repeated(&r.group) {
            continue;
        }
        tex.rows.push(format!(
            "{} & {} & {} & {} & {:.0}\\% & {} & {} & {:.0}\\%{}",
            tex_escape(&r.variant),
            d.frames,
            tex_pm(d.before.mean, d.before.sd),
            tex_pm(d.after.mean, d.after.sd),
            d.reduction_pct(),
            tex_pm(o.before.mean, o.before.sd),
            tex_pm(o.after.mean, o.after.sd),
            o.reduction_pct(),
            extra(true)
        ));
    }
    let comment =
        crate::common::latex::preamble_comment(&format!("{study}: pair errors by variant ({what}, {scope} frames)"));
    let tex = if tex.rows.is_empty() {
        comment
    } else {
        format!("{comment}{}", tex.render())
    };
    (md, tex)
}

/// The table across repeats: per variant group, the mean ± SD over repeats of the mean
/// error after correction and of its reduction.
fn repeats_table(h: &Headline, repeats: &[RepeatRow], md: &mut String, tex: &mut String) {
    let (study, what, scope) = (h.study, &h.what, h.scope);
    let source = h.reference.map(|r| r.source.clone());
    let tex_src = source.as_deref().map(tex_escape);
    let _ = write!(
        md,
        "\n## Across repeats\n\n{what}, {scope} frames; mean ± SD over repeats of the mean error after correction.\n\n| group | repeats | frames | distance after | red. | rotation after | red. |{}\n|---|---:|---:|---:|---:|---:|---:|{}\n",
        source
            .as_ref()
            .map_or(String::new(), |s| format!(" {s}: distance after | rotation after |")),
        if source.is_some() { "---:|---:|" } else { "" }
    );
    let mut t = crate::common::latex::Table {
        caption: format!("Mean pair errors after correction across repeats ({what}, {scope} frames), mean $\\pm$ SD over repeats"),
        label: crate::common::latex::label(&format!("tab:{study}-repeats")),
        columns: format!("lrrrrrr{}", if source.is_some() { "rr" } else { "" }),
        head: match &tex_src {
            Some(src) => vec![
                format!(" & & & & & & & \\multicolumn{{2}}{{c}}{{{src}}} \\\\"),
                "\\cmidrule(lr){8-9}".to_string(),
                "Group & Repeats & Frames & Distance (mm) & red. (\\%) & Rotation ($^\\circ$) & red. (\\%) & distance & rotation \\\\".to_string(),
            ],
            None => vec!["Group & Repeats & Frames & Distance (mm) & red. (\\%) & Rotation ($^\\circ$) & red. (\\%) \\\\".to_string()],
        },
        ..Default::default()
    };
    let find = |g: &str, metric: &str| {
        repeats
            .iter()
            .find(|r| r.group == g && r.session == h.session && r.scope == scope && r.metric == metric)
    };
    let mut seen = Vec::new();
    for r in repeats {
        if seen.contains(&r.group) {
            continue;
        }
        seen.push(r.group.clone());
        let (Some(d), Some(o)) = (find(&r.group, "distance"), find(&r.group, "rotation")) else {
            continue;
        };
        let extra = |tex: bool| h.extra(h.published(&r.group, tex), tex);
        let _ = writeln!(
            md,
            "| {} | {} | {:.0} | {} | {} | {} | {} |{}",
            r.group,
            d.repeats,
            d.frames.0,
            pm(d.after[0].0, d.after[0].1),
            pm(d.reduction_pct.0, d.reduction_pct.1),
            pm(o.after[0].0, o.after[0].1),
            pm(o.reduction_pct.0, o.reduction_pct.1),
            extra(false),
        );
        t.rows.push(format!(
            "{} & {} & {:.0} & {} & {} & {} & {}{}",
            tex_escape(&r.group),
            d.repeats,
            d.frames.0,
            tex_pm(d.after[0].0, d.after[0].1),
            tex_pm0(d.reduction_pct.0, d.reduction_pct.1),
            tex_pm(o.after[0].0, o.after[0].1),
            tex_pm0(o.reduction_pct.0, o.reduction_pct.1),
            extra(true),
        ));
    }
    if tex.contains("\\begin{") {
        tex.push('\n');
    }
    tex.push_str(&t.render());
}

/// The absolute errors against the optical truth by variant (validation sessions pooled,
/// or the first session that has them), when any variant has them: the object-only and
/// `direct` fits side by side.
fn absolute_tables(study: &str, rows: &[VariantRow], md: &mut String, tex: &mut String) {
    let [pos, ori] = crate::summarize::tables::ABSOLUTE_METRICS;
    let abs: Vec<&VariantRow> = rows.iter().filter(|r| r.metric == pos || r.metric == ori).collect();
    let Some(session) = abs
        .iter()
        .find(|r| r.session == POOLED)
        .or(abs.first())
        .map(|r| r.session.clone())
    else {
        return;
    };
    let scope = if abs.iter().any(|r| r.scope == "filtered" && r.session == session) {
        "filtered"
    } else {
        "all"
    };
    let what = if session == POOLED {
        "validation sensors pooled".to_string()
    } else {
        format!("session {session}")
    };
    let _ = write!(
        md,
        "\n## Absolute errors against the optical truth\n\n{what}, {scope} frames; mean ± SD over sensors and frames (mm, °), reduction of the mean.\n\n| variant | method | position before | after | red. | orientation before | after | red. |\n|---|---|---:|---:|---:|---:|---:|---:|\n"
    );
    let mut t = crate::common::latex::Table {
        caption: format!("Absolute errors against the optical truth by variant ({what}, {scope} frames), mean $\\pm$ SD"),
        label: crate::common::latex::label(&format!("tab:{study}-absolute")),
        columns: "llrrrrrr".into(),
        head: vec![
            "Variant & Method & \\multicolumn{3}{c}{Position error (mm)} & \\multicolumn{3}{c}{Orientation error ($^\\circ$)} \\\\".to_string(),
            "\\cmidrule(lr){3-5} \\cmidrule(lr){6-8}".to_string(),
            " & & before & after & red. & before & after & red. \\\\".to_string(),
        ],
        ..Default::default()
    };
    let mut seen = Vec::new();
    for r in &abs {
        if seen.contains(&r.variant) {
            continue;
        }
        seen.push(r.variant.clone());
        let find = |m: &str| {
            abs.iter()
                .find(|x| x.variant == r.variant && x.session == session && x.scope == scope && x.metric == m)
        };
        let (Some(p), Some(o)) = (find(pos), find(ori)) else {
            continue;
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {:.0}% | {} | {} | {:.0}% |",
            r.variant,
            r.method,
            pm(p.before.mean, p.before.sd),
            pm(p.after.mean, p.after.sd),
            p.reduction_pct(),
            pm(o.before.mean, o.before.sd),
            pm(o.after.mean, o.after.sd),
            o.reduction_pct()
        );
        t.rows.push(format!(
            "{} & {} & {} & {} & {:.0}\\% & {} & {} & {:.0}\\%",
            tex_escape(&r.variant),
            tex_escape(&r.method),
            tex_pm(p.before.mean, p.before.sd),
            tex_pm(p.after.mean, p.after.sd),
            p.reduction_pct(),
            tex_pm(o.before.mean, o.before.sd),
            tex_pm(o.after.mean, o.after.sd),
            o.reduction_pct()
        ));
    }
    if tex.contains("\\begin{") {
        tex.push('\n');
    }
    tex.push_str(&t.render());
}

/// `$m \pm sd$` without decimals (percentages).
fn tex_pm0(m: f64, sd: f64) -> String {
    if sd.is_nan() {
        format!("{m:.0}")
    } else {
        format!("${m:.0} \\pm {sd:.0}$")
    }
}

fn tex_pm(m: f64, sd: f64) -> String {
    if sd.is_nan() {
        format!("{m:.2}")
    } else {
        format!("${m:.2} \\pm {sd:.2}$")
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study_tables::rows::repeat_rows;
    use crate::summarize::tables::Stats;

    fn row(variant: &str, group: &str, after: f64) -> VariantRow {
        let st = |m| Stats {
            n: 10,
            mean: m,
            sd: 0.1,
            rms: m,
            median: m,
            p95: m,
            max: m,
        };
        VariantRow {
            variant: variant.into(),
            group: group.into(),
            sweep: "s".into(),
            repeat: 1,
            params: "{}".into(),
            session: POOLED.into(),
            role: "validation".into(),
            scope: "filtered".into(),
            metric: "distance".into(),
            frames: 5,
            method: "difference".into(),
            before: st(4.0),
            after: st(after),
        }
    }

    #[test]
    fn repeats_give_the_mean_and_sample_sd_across_repeats() {
        let rows = vec![
            row("a_r1", "a", 1.0),
            row("a_r2", "a", 2.0),
            row("a_r3", "a", 3.0),
            row("b", "b", 5.0),
        ];
        let r = repeat_rows(&rows);
        assert_eq!(r.len(), 2);
        assert_eq!(r[0].repeats, 3);
        assert_eq!(r[0].after[0], (2.0, 1.0));
        assert!((r[0].reduction_pct.0 - 50.0).abs() < 1e-12);
        assert_eq!(r[1].repeats, 1);
        assert!(r[1].after[0].1.is_nan());
    }

    #[test]
    fn published_figures_sit_next_to_ours() {
        let rows = vec![row("a_r1", "a", 1.0), row("a_r2", "a", 2.0), row("b", "b", 5.0)];
        let mut metric_rows = rows.clone();
        for r in &rows {
            metric_rows.push(VariantRow {
                metric: "rotation".into(),
                ..r.clone()
            });
        }
        let reference = crate::config::raw::RawReference {
            source: "thesis table 4.3".into(),
            rows: [(
                "a".to_string(),
                crate::config::raw::RawReferenceRow {
                    distance_mm: Some([6.6, 2.9]),
                    rotation_deg: None,
                },
            )]
            .into(),
        };
        let reps = repeat_rows(&metric_rows);
        let (md, tex) = headline_tables("t", &metric_rows, &reps, Some(&reference));
        assert!(md.contains("thesis table 4.3: distance after"), "{md}");
        assert!(md.contains("| a_r1 | 5 |") && md.contains("| 6.60 ± 2.90 |  |"), "{md}");
        assert!(md.contains("| a | 2 | 5 | 1.50 ± 0.71 |"), "{md}");
        assert!(
            tex.contains("{lrrrrrrrrr}") && tex.contains("$6.60 \\pm 2.90$"),
            "{tex}"
        );
        let (plain, _) = headline_tables("t", &metric_rows, &reps, None);
        assert!(!plain.contains("thesis"));
    }

    #[test]
    fn latex_names_are_escaped() {
        assert_eq!(tex_escape("frames_frames=25_r1"), "frames\\_frames=25\\_r1");
    }
}
