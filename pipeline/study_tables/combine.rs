//! The study's tables: one row per variant (and per validation session and the pooled
//! validation pairs), and, for repeated variants, the mean and SD across repeats.
//!
//! Runs after every variant's `summarize`, from the files they wrote
//! (`variants/V/summary.parquet`, `variants/V/model.json`), into `OUT/study/`:
//!
//! - `variants.{parquet,csv}`: per variant × session × scope × metric, the overall
//!   statistics before and after correction, the calibration frames used, the overridden
//!   parameters;
//! - `repeats.{parquet,csv}` (when some variant has repeats): per variant group × session ×
//!   scope × metric, the mean and SD across repeats of the statistics after correction;
//! - `study.md`, `study.tex`: the headline (pooled validation pairs, filtered scope,
//!   distance and rotation errors), a row per variant or per repeated group.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::common::columns::{ColumnData, ColumnType as T, Table, TableSpec, col};
use crate::config::{Study, study::Variant};
use crate::io::parquet::read_table;
use crate::summarize::tables::{POOLED, Stats, tex_escape};

/// One overall row of a variant's summary.
#[derive(Clone, Debug, PartialEq)]
pub struct VariantRow {
    pub variant: String,
    pub group: String,
    pub sweep: String,
    pub repeat: usize,
    /// The overridden parameters, as JSON.
    pub params: String,
    pub session: String,
    pub role: String,
    pub scope: String,
    pub metric: String,
    /// Calibration frames the fit used (0 with a given model).
    pub frames: usize,
    /// The fit's method (`difference`, `gradient`, `direct`; empty with a given model).
    pub method: String,
    pub before: Stats,
    pub after: Stats,
}

impl VariantRow {
    pub fn reduction_pct(&self) -> f64 {
        100.0 * (self.before.mean - self.after.mean) / self.before.mean
    }
}

/// Why the study tables could not be made.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct CombineError {
    pub path: PathBuf,
    pub message: String,
}

fn err(path: &Path, message: impl ToString) -> CombineError {
    CombineError {
        path: path.to_path_buf(),
        message: message.to_string(),
    }
}

/// The overall rows of the variants' summaries.
pub fn read_rows(out: &Path, variants: &[&Variant]) -> Result<Vec<VariantRow>, CombineError> {
    let mut rows = Vec::new();
    for v in variants {
        let path = crate::layout::summary(out, &v.name, "parquet");
        let t = read_table(&path).map_err(|e| err(&path, e))?;
        let s = |name: &str| match t.column(name) {
            Some(ColumnData::Str(x)) => Ok(x.clone()),
            Some(ColumnData::ConstStr(x, n)) => Ok(vec![x.clone(); *n]),
            _ => Err(err(&path, format!("column {name} is missing"))),
        };
        let f = |name: &str| match t.column(name) {
            Some(ColumnData::F64(x)) => Ok(x.clone()),
            _ => Err(err(&path, format!("column {name} is missing"))),
        };
        let n = match t.column("n") {
            Some(ColumnData::U64(x)) => x.clone(),
            _ => return Err(err(&path, "column n is missing")),
        };
        let (session, role, scope, group, metric) = (s("session")?, s("role")?, s("scope")?, s("group")?, s("metric")?);
        let stat = |when: &str| -> Result<Vec<Vec<f64>>, CombineError> {
            ["mean", "sd", "rms", "median", "p95", "max"]
                .iter()
                .map(|k| f(&format!("{when}_{k}")))
                .collect()
        };
        let (b, a) = (stat("before")?, stat("after")?);
        let model_path = crate::layout::model(out, &v.name);
        let model = std::fs::read_to_string(&model_path)
            .ok()
            .and_then(|text| serde_json::from_str::<serde_json::Value>(&text).ok());
        let frames = model
            .as_ref()
            .and_then(|m| m.pointer("/fit/frames").and_then(serde_json::Value::as_u64))
            .unwrap_or(0) as usize;
        let method = model
            .as_ref()
            .and_then(|m| m.pointer("/fit/method").and_then(serde_json::Value::as_str))
            .unwrap_or("")
            .to_string();
        let params = serde_json::to_string(&serde_json::Map::from_iter(
            v.params.iter().map(|(k, val)| (k.clone(), val.clone())),
        ))
        .expect("serialisable");
        for i in 0..n.len() {
            if group[i] != "overall" {
                continue;
            }
            let mk = |x: &[Vec<f64>]| Stats {
                n: n[i] as usize,
                mean: x[0][i],
                sd: x[1][i],
                rms: x[2][i],
                median: x[3][i],
                p95: x[4][i],
                max: x[5][i],
            };
            rows.push(VariantRow {
                variant: v.name.clone(),
                group: v.group.clone(),
                sweep: v.sweep.clone().unwrap_or_default(),
                repeat: v.repeat,
                params: params.clone(),
                session: session[i].clone(),
                role: role[i].clone(),
                scope: scope[i].clone(),
                metric: metric[i].clone(),
                frames,
                method: method.clone(),
                before: mk(&b),
                after: mk(&a),
            });
        }
    }
    Ok(rows)
}

const STATS: [&str; 6] = ["mean", "sd", "rms", "median", "p95", "max"];

fn stat_values(s: &Stats) -> [f64; 6] {
    [s.mean, s.sd, s.rms, s.median, s.p95, s.max]
}

/// The contract of `study/variants.parquet`.
pub fn variants_spec() -> TableSpec {
    let mut columns = vec![
        col("variant", T::Utf8, None, "Variant name."),
        col("group", T::Utf8, None, "The variant without its repeat suffix."),
        col(
            "sweep",
            T::Utf8,
            None,
            "The sweep it belongs to (empty for a declared variant).",
        ),
        col("repeat", T::U64, None, "Repeat number, from 1."),
        col("params", T::Utf8, None, "The overridden parameters, as a JSON object."),
        col(
            "session",
            T::Utf8,
            None,
            "Session id, or `pooled` (every validation session's pairs).",
        ),
        col("role", T::Utf8, None, "calibration or validation."),
        col("scope", T::Utf8, None, "`all` frames or the `filtered` ones."),
        col(
            "metric",
            T::Utf8,
            None,
            "`distance`, `vector` (mm) or `rotation` (degrees) error.",
        ),
        col("frames", T::U64, None, "Calibration frames the fit used."),
        col("n", T::U64, None, "Pairs."),
    ];
    columns.extend(crate::summarize::tables::stat_columns());
    TableSpec {
        name: "study-variants",
        version: 1,
        description: "Every variant's overall pair error statistics before and after correction.",
        columns,
        per_station_pattern: None,
    }
}

fn variants_table(rows: &[VariantRow]) -> Table {
    let s = |f: &dyn Fn(&VariantRow) -> String| ColumnData::Str(rows.iter().map(f).collect());
    let u = |f: &dyn Fn(&VariantRow) -> u64| ColumnData::U64(rows.iter().map(f).collect());
    let mut columns = vec![
        s(&|r| r.variant.clone()),
        s(&|r| r.group.clone()),
        s(&|r| r.sweep.clone()),
        u(&|r| r.repeat as u64),
        s(&|r| r.params.clone()),
        s(&|r| r.session.clone()),
        s(&|r| r.role.clone()),
        s(&|r| r.scope.clone()),
        s(&|r| r.metric.clone()),
        u(&|r| r.frames as u64),
        u(&|r| r.before.n as u64),
    ];
    for when in 0..2 {
        for k in 0..6 {
            columns.push(ColumnData::F64(
                rows.iter()
                    .map(|r| stat_values(if when == 0 { &r.before } else { &r.after })[k])
                    .collect(),
            ));
        }
    }
    columns.push(ColumnData::F64(rows.iter().map(VariantRow::reduction_pct).collect()));
    Table { columns }
}

/// Mean and sample SD (NaN for one value).
pub fn mean_sd(v: &[f64]) -> (f64, f64) {
    let s = crate::summarize::tables::stats(v);
    (s.mean, s.sd)
}

/// The repeats of one variant group, for one session, scope and metric.
#[derive(Clone, Debug, PartialEq)]
pub struct RepeatRow {
    pub group: String,
    pub sweep: String,
    pub params: String,
    pub session: String,
    pub role: String,
    pub scope: String,
    pub metric: String,
    pub repeats: usize,
    pub frames: (f64, f64),
    pub before_mean: (f64, f64),
    /// Mean and SD across repeats of each statistic after correction.
    pub after: [(f64, f64); 6],
    pub reduction_pct: (f64, f64),
}

/// Groups `rows` by variant group (in first-seen order), session, scope and metric.
pub fn repeat_rows(rows: &[VariantRow]) -> Vec<RepeatRow> {
    let mut order: Vec<(String, String, String, String)> = Vec::new();
    let mut by: BTreeMap<(String, String, String, String), Vec<&VariantRow>> = BTreeMap::new();
    for r in rows {
        let key = (r.group.clone(), r.session.clone(), r.scope.clone(), r.metric.clone());
        if !by.contains_key(&key) {
            order.push(key.clone());
        }
        by.entry(key).or_default().push(r);
    }
    order
        .into_iter()
        .map(|key| {
            let g = &by[&key];
            let ms = |f: &dyn Fn(&VariantRow) -> f64| mean_sd(&g.iter().map(|r| f(r)).collect::<Vec<_>>());
            let params = {
                // the repeats differ only in their seeds: the first repeat's parameters
                g[0].params.clone()
            };
            RepeatRow {
                group: key.0.clone(),
                sweep: g[0].sweep.clone(),
                params,
                session: key.1.clone(),
                role: g[0].role.clone(),
                scope: key.2.clone(),
                metric: key.3.clone(),
                repeats: g.len(),
                frames: ms(&|r| r.frames as f64),
                before_mean: ms(&|r| r.before.mean),
                after: std::array::from_fn(|k| ms(&|r| stat_values(&r.after)[k])),
                reduction_pct: ms(&|r| r.reduction_pct()),
            }
        })
        .collect()
}

/// The contract of `study/repeats.parquet`.
pub fn repeats_spec() -> TableSpec {
    let mut columns = vec![
        col(
            "group",
            T::Utf8,
            None,
            "Variant group (a variant without its repeat suffix).",
        ),
        col("sweep", T::Utf8, None, "The sweep it belongs to."),
        col(
            "params",
            T::Utf8,
            None,
            "The overridden parameters, as a JSON object (seeds of the first repeat).",
        ),
        col("session", T::Utf8, None, "Session id, or `pooled`."),
        col("role", T::Utf8, None, "calibration or validation."),
        col("scope", T::Utf8, None, "`all` or `filtered`."),
        col(
            "metric",
            T::Utf8,
            None,
            "`distance`, `vector` (mm) or `rotation` (degrees) error.",
        ),
        col("repeats", T::U64, None, "Repeats."),
        col(
            "frames_mean",
            T::F64,
            None,
            "Calibration frames used, mean over repeats.",
        ),
        col(
            "before_mean",
            T::F64,
            None,
            "Mean error before correction, mean over repeats.",
        ),
    ];
    for s in STATS {
        for (k, what) in [("mean", "mean"), ("sd", "SD")] {
            columns.push(col(
                format!("after_{s}_{k}"),
                T::F64,
                None,
                format!("{what} over repeats of the {s} after correction."),
            ));
        }
    }
    columns.push(col(
        "reduction_pct_mean",
        T::F64,
        Some("%"),
        "Reduction of the mean, mean over repeats.",
    ));
    columns.push(col(
        "reduction_pct_sd",
        T::F64,
        Some("%"),
        "Reduction of the mean, SD over repeats.",
    ));
    TableSpec {
        name: "study-repeats",
        version: 1,
        description: "Statistics after correction across the repeats of each variant group.",
        columns,
        per_station_pattern: None,
    }
}

fn repeats_table(rows: &[RepeatRow]) -> Table {
    let s = |f: &dyn Fn(&RepeatRow) -> String| ColumnData::Str(rows.iter().map(f).collect());
    let fl = |f: &dyn Fn(&RepeatRow) -> f64| ColumnData::F64(rows.iter().map(f).collect());
    let mut columns = vec![
        s(&|r| r.group.clone()),
        s(&|r| r.sweep.clone()),
        s(&|r| r.params.clone()),
        s(&|r| r.session.clone()),
        s(&|r| r.role.clone()),
        s(&|r| r.scope.clone()),
        s(&|r| r.metric.clone()),
        ColumnData::U64(rows.iter().map(|r| r.repeats as u64).collect()),
        fl(&|r| r.frames.0),
        fl(&|r| r.before_mean.0),
    ];
    for k in 0..6 {
        columns.push(fl(&|r| r.after[k].0));
        columns.push(fl(&|r| r.after[k].1));
    }
    columns.push(fl(&|r| r.reduction_pct.0));
    columns.push(fl(&|r| r.reduction_pct.1));
    Table { columns }
}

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

/// Markdown and LaTeX of the headline: per variant (or per repeated group) the pooled
/// validation pairs' distance and rotation errors, filtered scope.
pub fn headline_tables(
    study: &str,
    rows: &[VariantRow],
    repeats: &[RepeatRow],
    reference: Option<&crate::config::raw::RawReference>,
) -> (String, String) {
    // published figures by variant or group name: (distance, rotation) as text
    let published = |name: &str, tex: bool| -> Option<(String, String)> {
        let r = reference?.rows.get(name)?;
        let f = |v: Option<[f64; 2]>| v.map_or("".to_string(), |[m, sd]| if tex { tex_pm(m, sd) } else { pm(m, sd) });
        Some((f(r.distance_mm), f(r.rotation_deg)))
    };
    let source = reference.map(|r| r.source.clone());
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
    let mut tex = format!(
        "% {study}: pair errors by variant ({what}, {scope} frames). Generated by pipeline {}.\n\\begin{{table}}[htbp]\n\\centering\n\\caption{{Pair errors by variant ({what}, {scope} frames), mean $\\pm$ SD}}\n\\label{{tab:{study}-variants}}\n\\begin{{tabular}}{{{cols}}}\n\\toprule\nVariant & Frames & \\multicolumn{{3}}{{c}}{{Distance error (mm)}} & \\multicolumn{{3}}{{c}}{{Rotation error ($^\\circ$)}}{ref_head} \\\\\n\\cmidrule(lr){{3-5}} \\cmidrule(lr){{6-8}}\n & & before & after & red. & before & after & red.{ref_sub} \\\\\n\\midrule\n",
        env!("CARGO_PKG_VERSION")
    );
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
            .find(|r| r.variant == v && r.session == session && r.scope == scope && r.metric == metric)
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
        let extra = |tex: bool| match (&source, published(&r.variant, tex).or_else(|| published(&r.group, tex))) {
            (Some(_), Some((a, b))) => {
                if tex {
                    format!(" & {a} & {b}")
                } else {
                    format!(" {a} | {b} |")
                }
            }
            (Some(_), None) => {
                if tex {
                    " & & ".to_string()
                } else {
                    "  |  |".to_string()
                }
            }
            (None, _) => String::new(),
        };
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
        let _ = writeln!(
            tex,
            "{} & {} & {} & {} & {:.0}\\% & {} & {} & {:.0}\\%{} \\\\",
            tex_escape(&r.variant),
            d.frames,
            tex_pm(d.before.mean, d.before.sd),
            tex_pm(d.after.mean, d.after.sd),
            d.reduction_pct(),
            tex_pm(o.before.mean, o.before.sd),
            tex_pm(o.after.mean, o.after.sd),
            o.reduction_pct(),
            extra(true)
        );
    }
    tex.push_str("\\bottomrule\n\\end{tabular}\n\\end{table}\n");
    if repeats.iter().any(|r| r.repeats > 1) {
        let _ = write!(
            md,
            "\n## Across repeats\n\n{what}, {scope} frames; mean ± SD over repeats of the mean error after correction.\n\n| group | repeats | frames | distance after | red. | rotation after | red. |{}\n|---|---:|---:|---:|---:|---:|---:|{}\n",
            source
                .as_ref()
                .map_or(String::new(), |s| format!(" {s}: distance after | rotation after |")),
            if source.is_some() { "---:|---:|" } else { "" }
        );
        let _ = write!(
            tex,
            "\n\\begin{{table}}[htbp]\n\\centering\n\\caption{{Mean pair errors after correction across repeats ({what}, {scope} frames), mean $\\pm$ SD over repeats}}\n\\label{{tab:{study}-repeats}}\n\\begin{{tabular}}{{lrrrrrr{}}}\n\\toprule\nGroup & Repeats & Frames & Distance (mm) & red. & Rotation ($^\\circ$) & red.{} \\\\\n\\midrule\n",
            if source.is_some() { "rr" } else { "" },
            tex_src
                .as_ref()
                .map_or(String::new(), |s| format!(" & {s}: distance & rotation"))
        );
        let find = |g: &str, metric: &str| {
            repeats
                .iter()
                .find(|r| r.group == g && r.session == session && r.scope == scope && r.metric == metric)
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
            let extra = |tex: bool| match (&source, published(&r.group, tex)) {
                (Some(_), Some((a, b))) if tex => format!(" & {a} & {b}"),
                (Some(_), Some((a, b))) => format!(" {a} | {b} |"),
                (Some(_), None) if tex => " & & ".to_string(),
                (Some(_), None) => "  |  |".to_string(),
                (None, _) => String::new(),
            };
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
            let _ = writeln!(
                tex,
                "{} & {} & {:.0} & {} & {} & {} & {}{} \\\\",
                tex_escape(&r.group),
                d.repeats,
                d.frames.0,
                tex_pm(d.after[0].0, d.after[0].1),
                tex_pm(d.reduction_pct.0, d.reduction_pct.1),
                tex_pm(o.after[0].0, o.after[0].1),
                tex_pm(o.reduction_pct.0, o.reduction_pct.1),
                extra(true),
            );
        }
        tex.push_str("\\bottomrule\n\\end{tabular}\n\\end{table}\n");
    }
    absolute_tables(study, rows, &mut md, &mut tex);
    (md, tex)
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
    let _ = write!(
        tex,
        "\n\\begin{{table}}[htbp]\n\\centering\n\\caption{{Absolute errors against the optical truth by variant ({what}, {scope} frames), mean $\\pm$ SD}}\n\\label{{tab:{}-absolute}}\n\\begin{{tabular}}{{llrrrrrr}}\n\\toprule\nVariant & Method & \\multicolumn{{3}}{{c}}{{Position error (mm)}} & \\multicolumn{{3}}{{c}}{{Orientation error ($^\\circ$)}} \\\\\n\\cmidrule(lr){{3-5}} \\cmidrule(lr){{6-8}}\n & & before & after & red. & before & after & red. \\\\\n\\midrule\n",
        tex_escape(study)
    );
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
        let _ = writeln!(
            tex,
            "{} & {} & {} & {} & {:.0}\\% & {} & {} & {:.0}\\% \\\\",
            tex_escape(&r.variant),
            tex_escape(&r.method),
            tex_pm(p.before.mean, p.before.sd),
            tex_pm(p.after.mean, p.after.sd),
            p.reduction_pct(),
            tex_pm(o.before.mean, o.before.sd),
            tex_pm(o.after.mean, o.after.sd),
            o.reduction_pct()
        );
    }
    tex.push_str("\\bottomrule\n\\end{tabular}\n\\end{table}\n");
}

fn tex_pm(m: f64, sd: f64) -> String {
    if sd.is_nan() {
        format!("{m:.2}")
    } else {
        format!("${m:.2} \\pm {sd:.2}$")
    }
}

/// What the combine step wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct Combined {
    pub variants: usize,
    pub rows: Vec<VariantRow>,
    pub repeats: Vec<RepeatRow>,
    pub markdown: String,
}

/// Writes the study tables for the variants that were summarized.
pub fn combine(study: &Study, variants: &[&Variant], out: &Path) -> Result<Combined, CombineError> {
    use crate::io::atomic::write_atomic;
    let dir = crate::layout::study_dir(out);
    let rows = read_rows(out, variants)?;
    let meta = vec![
        (
            "pipeline.tool_version".to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
        ("pipeline.study".to_string(), study.name.clone()),
        ("pipeline.config_hash".to_string(), study.hash.clone()),
    ];
    let write = |name: &str, bytes: &[u8]| {
        let p = dir.join(name);
        write_atomic(&p, bytes).map_err(|e| err(&p, e))
    };
    let spec = variants_spec();
    let t = variants_table(&rows);
    write("variants.csv", crate::io::csv::to_csv(&spec, &t).as_bytes())?;
    let p = dir.join("variants.parquet");
    crate::io::parquet::write_table(&p, &spec, t, &meta).map_err(|e| err(&p, e))?;
    let repeats = repeat_rows(&rows);
    if variants.iter().any(|v| v.repeats > 1) {
        let spec = repeats_spec();
        let t = repeats_table(&repeats);
        write("repeats.csv", crate::io::csv::to_csv(&spec, &t).as_bytes())?;
        let p = dir.join("repeats.parquet");
        crate::io::parquet::write_table(&p, &spec, t, &meta).map_err(|e| err(&p, e))?;
    }
    let mut sweeps: Vec<&str> = variants.iter().filter_map(|v| v.sweep.as_deref()).collect();
    sweeps.dedup();
    let figures = crate::layout::figures_dir(&dir);
    for sw in sweeps {
        if let Some(c) = crate::summarize::figures::sweep_figure(&study.name, sw, variants, &rows) {
            let p = figures.join(format!("sweep-{sw}"));
            crate::figures::write(&c, &p).map_err(|e| err(&p.with_extension("svg"), e))?;
        }
    }
    let (md, tex) = headline_tables(&study.name, &rows, &repeats, study.raw.reference.as_ref());
    write("study.md", md.as_bytes())?;
    write("study.tex", tex.as_bytes())?;
    Ok(Combined {
        variants: variants.len(),
        rows,
        repeats,
        markdown: md,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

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
