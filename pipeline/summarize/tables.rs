//! The `summarize` stage: the tables a paper reports (METHOD.md section 3, thesis tables
//! 4.1–4.2).
//!
//! For each calibration and validation session and each *scope* — `all` frames (every
//! frame that could be aligned and corrected) and `filtered` (the frames the role's filters
//! keep: for calibration the frames the fit used) — and for each metric (distance, vector,
//! rotation error), before and after correction: N (pairs), mean, sample SD, RMS, median,
//! 95th percentile, max, and the reduction of the mean in percent; overall, per
//! distance-from-transmitter bin of the pair midpoint, and per zone. Quantiles are linear
//! interpolations between order statistics (NumPy's default, Hyndman–Fan type 7).
//!
//! Written as Parquet and CSV (one row per session, scope, group and metric), Markdown and
//! LaTeX (booktabs, ready for `\input`), and a headline table printed after a run.

use std::fmt::Write as _;

use crate::common::bins::BinMap;
use crate::common::columns::{ColumnData, ColumnType as T, Table, TableSpec, col};
use crate::common::quantile::{Histogram, quantiles};

/// The session name of the rows pooling every validation session's pairs.
pub const POOLED: &str = "pooled";

/// Statistics of a sample.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Stats {
    pub n: usize,
    pub mean: f64,
    pub sd: f64,
    pub rms: f64,
    pub median: f64,
    pub p95: f64,
    pub max: f64,
}

/// The statistics of `v` (NaN values are ignored).
pub fn stats(v: &[f64]) -> Stats {
    // the sums, the squares and the maximum in the values' order from `Sum`'s `-0.0`: the
    // same bits as a pass for each; the quantiles of a long sample read in place through
    // a histogram, of a short one selected in a copy: the same order statistics
    let values = || v.iter().copied().filter(|x| !x.is_nan());
    let mut hist = (v.len() >= HISTOGRAM_VALUES).then(Histogram::new);
    let (mut sum, mut squares, mut max, mut n) = (-0.0, -0.0, f64::NAN, 0usize);
    for x in values() {
        sum += x;
        squares += x * x;
        max = f64::max(max, x);
        n += 1;
        if let Some(h) = &mut hist {
            h.add(x);
        }
    }
    let nf = n as f64;
    let mean = sum / nf;
    let sd = if n > 1 {
        (values().map(|x| (x - mean).powi(2)).sum::<f64>() / (nf - 1.0)).sqrt()
    } else {
        f64::NAN
    };
    let rms = (squares / nf).sqrt();
    let [median, p95] = match hist {
        Some(h) => h.quantiles(v, [0.5, 0.95]),
        None => quantiles(&mut values().collect::<Vec<f64>>(), [0.5, 0.95]),
    };
    Stats {
        n,
        mean,
        sd,
        rms,
        median,
        p95,
        max,
    }
}

/// Samples from this many values take their quantiles by histogram: below, clearing its
/// 65,536 counters costs more than a copy and a selection.
const HISTOGRAM_VALUES: usize = 1 << 14;

/// Mean and sample SD (NaN for one value), as in [`stats`].
pub fn mean_sd(v: &[f64]) -> (f64, f64) {
    let s = stats(v);
    (s.mean, s.sd)
}

impl Stats {
    /// Mean, SD, RMS, median, P95 and max, in the tables' column order.
    pub fn values(&self) -> [f64; 6] {
        [self.mean, self.sd, self.rms, self.median, self.p95, self.max]
    }
}

/// The three metrics, as named in tables.
pub const METRICS: [(&str, &str); 3] = [
    ("distance", "distance error (mm)"),
    ("vector", "vector error (mm)"),
    ("rotation", "rotation error (°)"),
];

/// The absolute errors against an optical truth, per sensor (`pipeline::truth`), as named in
/// tables.
pub const ABSOLUTE_METRICS: [&str; 2] = ["absolute_position", "absolute_orientation"];

/// One pair observation for the summaries.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairObs {
    pub mid_r_mm: f64,
    /// The pair's zone, or `None` when it straddles.
    pub zone: Option<usize>,
    pub before: [f64; 3],
    pub after: [f64; 3],
    /// Kept by the role's filters.
    pub kept: bool,
}

/// One row of the summary table.
#[derive(Clone, Debug, PartialEq)]
pub struct SummaryRow {
    pub session: String,
    pub role: String,
    pub scope: String,
    /// `overall`, `distance_bin` or `zone`.
    pub group: String,
    pub group_value: String,
    pub metric: String,
    pub before: Stats,
    pub after: Stats,
}

impl SummaryRow {
    /// Reduction of the mean, percent.
    pub fn reduction_pct(&self) -> f64 {
        100.0 * (self.before.mean - self.after.mean) / self.before.mean
    }
}

/// The summary rows of one session.
pub fn session_rows(
    session: &str,
    role: &str,
    obs: &[PairObs],
    bin_mm: f64,
    zone_labels: &[String],
) -> Vec<SummaryRow> {
    let names = METRICS.map(|(n, _)| n);
    grouped_rows(session, role, obs, bin_mm, zone_labels, &names)
}

/// The scopes of the rows: every frame, or those the role's filters keep.
pub const SCOPES: [(&str, bool); 2] = [("all", false), ("filtered", true)];

/// A group of rows within a scope, in the order tables list them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Group {
    Overall,
    /// Distance-from-transmitter bin of the pair midpoint, `⌊r / bin⌋`.
    Bin(i64),
    Zone(usize),
    /// Pairs whose sensors are in different zones.
    Straddling,
}

impl Group {
    /// The `group` and `group_value` columns.
    pub fn name(self, bin_mm: f64, zone_labels: &[String]) -> (String, String) {
        match self {
            Group::Overall => ("overall".into(), String::new()),
            Group::Bin(b) => (
                "distance_bin".into(),
                format!("{:.0}-{:.0} mm", b as f64 * bin_mm, (b + 1) as f64 * bin_mm),
            ),
            Group::Zone(z) => ("zone".into(), zone_labels[z].clone()),
            Group::Straddling => ("zone".into(), "straddling".into()),
        }
    }
}

/// The observations (indices, in order) of each scope (index into [`SCOPES`]) and group,
/// in the order of the rows; empty groups are left out. Zones are groups when there are
/// more than one.
pub fn groups(obs: &[PairObs], bin_mm: f64, zones: usize) -> Vec<(usize, Group, Vec<u32>)> {
    let mut out = Vec::new();
    for (scope, (_, keep)) in SCOPES.iter().enumerate() {
        let sel: Vec<u32> = (0..obs.len() as u32)
            .filter(|&i| !keep || obs[i as usize].kept)
            .collect();
        if sel.is_empty() {
            continue;
        }
        let mut bins: BinMap<Vec<u32>> = BinMap::new();
        let mut by_zone: Vec<Vec<u32>> = vec![Vec::new(); if zones > 1 { zones + 1 } else { 0 }];
        for &i in &sel {
            let o = &obs[i as usize];
            bins.get_or_insert_with((o.mid_r_mm / bin_mm).floor() as i64, Vec::new)
                .push(i);
            if zones > 1 {
                match o.zone {
                    Some(z) if z < zones => by_zone[z].push(i),
                    Some(_) => {}
                    None => by_zone[zones].push(i),
                }
            }
        }
        out.push((scope, Group::Overall, sel));
        out.extend(bins.into_sorted().into_iter().map(|(b, v)| (scope, Group::Bin(b), v)));
        for (z, v) in by_zone.into_iter().enumerate() {
            if !v.is_empty() {
                out.push((scope, if z < zones { Group::Zone(z) } else { Group::Straddling }, v));
            }
        }
    }
    out
}

/// The summary rows of one session's observations, for the first `metrics.len()` values of
/// each observation, named `metrics` (the absolute errors use two).
pub fn grouped_rows(
    session: &str,
    role: &str,
    obs: &[PairObs],
    bin_mm: f64,
    zone_labels: &[String],
    metrics: &[&str],
) -> Vec<SummaryRow> {
    let mut rows = Vec::new();
    for (scope, group, idx) in groups(obs, bin_mm, zone_labels.len()) {
        rows.extend(group_rows(
            (session, role),
            (scope, group),
            (bin_mm, zone_labels),
            metrics,
            |m| {
                let before: Vec<f64> = idx.iter().map(|&i| obs[i as usize].before[m]).collect();
                let after: Vec<f64> = idx.iter().map(|&i| obs[i as usize].after[m]).collect();
                (stats(&before), stats(&after))
            },
        ));
    }
    rows
}

/// The rows of one scope (index into [`SCOPES`]) and group of a session (`(session,
/// role)`), a row per metric, in order; `stats(m)` gives metric `m`'s statistics before and
/// after correction.
pub fn group_rows<M: AsRef<str>>(
    (session, role): (&str, &str),
    (scope, group): (usize, Group),
    (bin_mm, zone_labels): (f64, &[String]),
    metrics: &[M],
    mut stats: impl FnMut(usize) -> (Stats, Stats),
) -> Vec<SummaryRow> {
    let (group, value) = group.name(bin_mm, zone_labels);
    (0..metrics.len())
        .map(|m| {
            let (before, after) = stats(m);
            SummaryRow {
                session: session.into(),
                role: role.into(),
                scope: SCOPES[scope].0.into(),
                group: group.clone(),
                group_value: value.clone(),
                metric: metrics[m].as_ref().into(),
                before,
                after,
            }
        })
        .collect()
}

/// The statistics columns before and after correction and the reduction, as every summary
/// table has them.
pub fn stat_columns() -> Vec<crate::common::columns::ColumnSpec> {
    let mut columns = Vec::new();
    for when in ["before", "after"] {
        for s in ["mean", "sd", "rms", "median", "p95", "max"] {
            columns.push(col(
                format!("{when}_{s}"),
                T::F64,
                None,
                format!("{s} {when} correction (mm or degrees, by metric)."),
            ));
        }
    }
    columns.push(col(
        "reduction_pct",
        T::F64,
        Some("%"),
        "Reduction of the mean by the correction.",
    ));
    columns
}

/// The contract of `summary.parquet` / `summary.csv`.
pub fn spec() -> TableSpec {
    let mut columns = vec![
        col("variant", T::Utf8, None, "Variant of the study."),
        col("session", T::Utf8, None, "Session id."),
        col("role", T::Utf8, None, "calibration or validation."),
        col(
            "scope",
            T::Utf8,
            None,
            "`all` frames, or those the role's filters keep (`filtered`).",
        ),
        col(
            "group",
            T::Utf8,
            None,
            "`overall`, `distance_bin` (pair midpoint from the transmitter) or `zone`.",
        ),
        col("group_value", T::Utf8, None, "The bin or the zone."),
        col(
            "metric",
            T::Utf8,
            None,
            "`distance`, `vector` (mm) or `rotation` (degrees) pair error; with an optical truth also `absolute_position` (mm) and `absolute_orientation` (degrees) per sensor.",
        ),
        col("n", T::U64, None, "Pairs (sensor-frames for the absolute errors)."),
    ];
    columns.extend(stat_columns());
    TableSpec {
        name: "summary",
        version: 1,
        description: "Pair error statistics before and after correction.",
        columns,
        per_station_pattern: None,
    }
}

/// The rows as a [`Table`] matching [`spec`].
pub fn to_table(variant: &str, rows: &[SummaryRow]) -> Table {
    let s = |f: &dyn Fn(&SummaryRow) -> String| ColumnData::Str(rows.iter().map(f).collect());
    let mut columns = vec![
        ColumnData::ConstStr(variant.to_string(), rows.len()),
        s(&|r| r.session.clone()),
        s(&|r| r.role.clone()),
        s(&|r| r.scope.clone()),
        s(&|r| r.group.clone()),
        s(&|r| r.group_value.clone()),
        s(&|r| r.metric.clone()),
        ColumnData::U64(rows.iter().map(|r| r.before.n as u64).collect()),
    ];
    for when in 0..2 {
        let st = |r: &SummaryRow| if when == 0 { r.before } else { r.after };
        for g in [
            |s: Stats| s.mean,
            |s: Stats| s.sd,
            |s: Stats| s.rms,
            |s: Stats| s.median,
            |s: Stats| s.p95,
            |s: Stats| s.max,
        ] {
            columns.push(ColumnData::F64(rows.iter().map(|r| g(st(r))).collect()));
        }
    }
    columns.push(ColumnData::F64(rows.iter().map(SummaryRow::reduction_pct).collect()));
    Table { columns }
}

fn find<'a>(rows: &'a [SummaryRow], session: &str, scope: &str, metric: &str) -> Option<&'a SummaryRow> {
    rows.iter()
        .find(|r| r.session == session && r.scope == scope && r.group == "overall" && r.metric == metric)
}

/// The sessions in the order tables list them: calibration first, then by id.
fn sessions(rows: &[SummaryRow]) -> Vec<(String, String)> {
    let mut s: Vec<(String, bool, String)> = rows
        .iter()
        .map(|r| (r.role.clone(), r.session == POOLED, r.session.clone()))
        .collect();
    s.sort();
    s.dedup();
    s.into_iter().map(|(role, _, id)| (id, role)).collect()
}

/// The headline table, as text: per session and scope, mean ± SD of the distance and
/// rotation errors before and after, and the reductions (thesis tables 4.1–4.2).
pub fn headline(rows: &[SummaryRow]) -> String {
    let mut out = String::new();
    let _ = writeln!(
        out,
        "{:<12} {:<11} {:<8} {:>7}  {:>15} {:>15} {:>6}  {:>13} {:>13} {:>6}",
        "session",
        "role",
        "scope",
        "pairs",
        "distance before",
        "after (mm)",
        "red.",
        "rotation bef.",
        "after (°)",
        "red."
    );
    for (id, role) in sessions(rows) {
        for scope in ["all", "filtered"] {
            let (Some(d), Some(r)) = (find(rows, &id, scope, "distance"), find(rows, &id, scope, "rotation")) else {
                continue;
            };
            let _ = writeln!(
                out,
                "{:<12} {:<11} {:<8} {:>7}  {:>15} {:>15} {:>5.0}%  {:>13} {:>13} {:>5.0}%",
                id,
                role,
                scope,
                d.before.n,
                format!("{:.2} ± {:.2}", d.before.mean, d.before.sd),
                format!("{:.2} ± {:.2}", d.after.mean, d.after.sd),
                d.reduction_pct(),
                format!("{:.2} ± {:.2}", r.before.mean, r.before.sd),
                format!("{:.2} ± {:.2}", r.after.mean, r.after.sd),
                r.reduction_pct(),
            );
        }
    }
    out
}

/// Markdown: the title, an optional note under it, the headline table, then each
/// session's full statistics.
pub fn markdown(title: &str, note: Option<&str>, rows: &[SummaryRow]) -> String {
    let mut out = format!("# {title}\n\n");
    if let Some(n) = note {
        out.push_str(n);
        out.push_str("\n\n");
    }
    out.push_str("| session | role | scope | pairs | distance before (mm) | after | reduction | rotation before (°) | after | reduction |\n");
    out.push_str("|---|---|---|---:|---:|---:|---:|---:|---:|---:|\n");
    for (id, role) in sessions(rows) {
        for scope in ["all", "filtered"] {
            let (Some(d), Some(r)) = (find(rows, &id, scope, "distance"), find(rows, &id, scope, "rotation")) else {
                continue;
            };
            let _ = writeln!(
                out,
                "| {id} | {role} | {scope} | {} | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.0} % | {:.2} ± {:.2} | {:.2} ± {:.2} | {:.0} % |",
                d.before.n,
                d.before.mean,
                d.before.sd,
                d.after.mean,
                d.after.sd,
                d.reduction_pct(),
                r.before.mean,
                r.before.sd,
                r.after.mean,
                r.after.sd,
                r.reduction_pct()
            );
        }
    }
    for (id, role) in sessions(rows) {
        let _ = writeln!(out, "\n## {id} ({role})\n");
        out.push_str("| scope | group | value | metric | N | before: mean | SD | RMS | median | P95 | max | after: mean | SD | RMS | median | P95 | max | reduction |\n");
        out.push_str("|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|\n");
        for r in rows.iter().filter(|r| r.session == id) {
            let (b, a) = (r.before, r.after);
            let _ = writeln!(
                out,
                "| {} | {} | {} | {} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | {:.1} % |",
                r.scope,
                r.group,
                r.group_value,
                r.metric,
                b.n,
                b.mean,
                b.sd,
                b.rms,
                b.median,
                b.p95,
                b.max,
                a.mean,
                a.sd,
                a.rms,
                a.median,
                a.p95,
                a.max,
                r.reduction_pct()
            );
        }
    }
    out
}

pub use crate::common::latex::escape as tex_escape;

/// One LaTeX table of `metrics` (two: a linear and an angular one): per session (rows:
/// calibration sessions first, the pooled validation pairs last), mean and SD before and
/// after correction.
fn latex_table(caption: &str, label: &str, rows: &[SummaryRow], scope: &str, metrics: [(&str, &str); 2]) -> String {
    let ss = sessions(rows);
    let unit = |m: &str| {
        if m == "rotation" || m == ABSOLUTE_METRICS[1] {
            "($^\\circ$)"
        } else {
            "(mm)"
        }
    };
    let head = vec![
        format!(
            " & & \\multicolumn{{4}}{{c}}{{{} {}}} & \\multicolumn{{4}}{{c}}{{{} {}}} \\\\",
            metrics[0].1,
            unit(metrics[0].0),
            metrics[1].1,
            unit(metrics[1].0)
        ),
        "\\cmidrule(lr){3-6}\\cmidrule(lr){7-10}".to_string(),
        " & & \\multicolumn{2}{c}{before} & \\multicolumn{2}{c}{after} & \\multicolumn{2}{c}{before} & \\multicolumn{2}{c}{after} \\\\"
            .to_string(),
        "Session & Role & Mean & SD & Mean & SD & Mean & SD & Mean & SD \\\\".to_string(),
    ];
    let mut body = Vec::new();
    let mut gaps = Vec::new();
    for (k, (id, role)) in ss.iter().enumerate() {
        let mut cells = vec![tex_escape(id), tex_escape(role)];
        for (metric, _) in metrics {
            let d = if unit(metric) == "(mm)" { 1 } else { 2 };
            match find(rows, id, scope, metric) {
                Some(r) => {
                    for st in [r.before, r.after] {
                        cells.push(format!("{:.*} & {:.*}", d, st.mean, d, st.sd));
                    }
                }
                None => cells.push("-- & -- & -- & --".into()),
            }
        }
        if ss.get(k + 1).is_some_and(|(_, next)| next != role) {
            gaps.push(k);
        }
        body.push(cells.join(" & "));
    }
    crate::common::latex::Table {
        caption: tex_escape(caption),
        label: crate::common::latex::label(label),
        columns: "llrrrrrrrr".into(),
        head,
        rows: body,
        gaps_after: gaps,
    }
    .render()
}

/// LaTeX (booktabs): the thesis' tables 4.1–4.2 with the sessions as rows (any number of
/// them fits the page width; a longtable beyond a page): per session, mean and SD of the
/// distance and rotation errors before and after correction; with an optical truth, a
/// second table of the absolute errors.
pub fn latex(caption: &str, label: &str, rows: &[SummaryRow], scope: &str) -> String {
    let mut out = latex_table(
        caption,
        label,
        rows,
        scope,
        [("distance", "Distance error"), ("rotation", "Rotation error")],
    );
    if rows.iter().any(|r| r.metric == ABSOLUTE_METRICS[0]) {
        out.push('\n');
        out.push_str(&latex_table(
            &format!("{caption}: absolute errors against the optical truth"),
            &format!("{label}-absolute"),
            rows,
            scope,
            [
                (ABSOLUTE_METRICS[0], "Position error"),
                (ABSOLUTE_METRICS[1], "Orientation error"),
            ],
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statistics_by_hand() {
        let s = stats(&[1.0, 2.0, 3.0, 4.0, f64::NAN]);
        assert_eq!(s.n, 4);
        assert_eq!(s.mean, 2.5);
        assert!((s.sd - (5.0f64 / 3.0).sqrt()).abs() < 1e-15);
        assert!((s.rms - 7.5f64.sqrt()).abs() < 1e-15);
        assert_eq!(s.median, 2.5);
        assert!((s.p95 - 3.85).abs() < 1e-12); // numpy.percentile([1,2,3,4], 95)
        assert_eq!(s.max, 4.0);
    }

    /// The one-pass sums are those of a pass for each (`Iterator::sum`, `fold(NaN, max)`),
    /// and the quantiles those selected in a copy, to the bit, NaN values left out: short
    /// samples and long ones (whose quantiles come from a histogram).
    #[test]
    fn one_pass_statistics_are_those_of_a_pass_each() {
        let mut rng = crate::common::random::Rng::new(8);
        for n in [1usize, 2, 7, 1000, 4099, HISTOGRAM_VALUES, 70_001] {
            let v: Vec<f64> = (0..n)
                .map(|i| {
                    if i % 13 == 5 {
                        f64::NAN
                    } else {
                        rng.range(0.0, 9.0).powi(3)
                    }
                })
                .collect();
            let s: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
            let nf = s.len() as f64;
            let got = stats(&v);
            assert_eq!(got.n, s.len());
            assert_eq!(got.mean.to_bits(), (s.iter().sum::<f64>() / nf).to_bits());
            assert_eq!(
                got.rms.to_bits(),
                (s.iter().map(|x| x * x).sum::<f64>() / nf).sqrt().to_bits()
            );
            assert_eq!(got.max.to_bits(), s.iter().copied().fold(f64::NAN, f64::max).to_bits());
            let mean = s.iter().sum::<f64>() / nf;
            let sd = (s.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (nf - 1.0)).sqrt();
            assert_eq!(got.sd.to_bits(), if s.len() > 1 { sd } else { f64::NAN }.to_bits());
            let [median, p95] = quantiles(&mut s.clone(), [0.5, 0.95]);
            assert_eq!(
                [got.median, got.p95].map(f64::to_bits),
                [median, p95].map(f64::to_bits),
                "n {n}"
            );
        }
        assert_eq!(stats(&[-0.0]).mean.to_bits(), (-0.0f64).to_bits());
    }

    fn obs(r: f64, zone: Option<usize>, before: f64, after: f64, kept: bool) -> PairObs {
        PairObs {
            mid_r_mm: r,
            zone,
            before: [before, before, before / 4.0],
            after: [after, after, after / 4.0],
            kept,
        }
    }

    #[test]
    fn rows_tables_and_layouts() {
        let o = vec![
            obs(150.0, Some(0), 4.0, 2.0, true),
            obs(450.0, Some(1), 8.0, 2.0, false),
            obs(420.0, None, 6.0, 3.0, true),
        ];
        let rows = session_rows("val_a", "validation", &o, 100.0, &["0–400 mm".into(), "400 mm+".into()]);
        let overall = find(&rows, "val_a", "all", "distance").unwrap();
        assert_eq!(
            (overall.before.n, overall.before.mean, overall.after.mean),
            (3, 6.0, 7.0 / 3.0)
        );
        assert!((overall.reduction_pct() - 100.0 * (6.0 - 7.0 / 3.0) / 6.0).abs() < 1e-12);
        let filtered = find(&rows, "val_a", "filtered", "distance").unwrap();
        assert_eq!(filtered.before.n, 2);
        assert!(
            rows.iter()
                .any(|r| r.group == "distance_bin" && r.group_value == "400-500 mm" && r.before.n == 2)
        );
        assert!(rows.iter().any(|r| r.group == "zone" && r.group_value == "straddling"));
        let t = to_table("default", &rows);
        assert_eq!(t.columns.len(), spec().columns.len());
        assert!(headline(&rows).contains("6.00 ± 2.00"));
        let md = markdown("t", None, &rows);
        assert!(md.contains("| val_a | validation | all | 3 |"));
        let tex = latex("Validation", "tab:val", &rows, "all");
        assert!(
            tex.contains("\\toprule") && tex.contains("val\\_a & validation & 6.0 & 2.0 & 2.3 & 0.6 & 1.50"),
            "{tex}"
        );
    }
}
