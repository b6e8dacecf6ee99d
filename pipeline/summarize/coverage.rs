//! The coverage of the pair bounds (issue 13): over the pairs of the frames the filters
//! keep, the share whose error after correction lies within its 95 % prediction bound
//! (`pairs.parquet`'s `distance_error_bound_mm`, `rotation_error_bound_deg`), per session,
//! pooled over the validation sessions, overall and per distance-from-transmitter bin of
//! the pair midpoint. Counts only: the memory is one small map whatever the sessions'
//! length. Written as `coverage.{parquet,csv}` and as sections of `summary.md` and
//! `summary.tex`.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use crate::common::bins::BinMap;
use crate::common::columns::{ColumnData, ColumnType as T, Table, TableSpec, col};
use crate::summarize::tables::{POOLED, PairObs};

/// The metrics the bounds are of, as the summary tables name them (index into the bounds).
pub const BOUNDED: [&str; 2] = ["distance", "rotation"];
/// A bin's coverage is judged (`*` in the tables) from this many pairs.
pub const JUDGED_FROM: u64 = 200;

/// Counts of one group: pairs, pairs within their bound, sum of the bounds.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Counts {
    pairs: u64,
    within: u64,
    bound_sum: f64,
}

/// `None`: the session's overall row; `Some(b)`: distance bin `b` (`⌊r / bin⌋`).
type Group = Option<i64>;

/// One session's counters a chunk touched: overall and by bin, by metric.
struct Touched {
    s: usize,
    overall: [Option<Counts>; 2],
    bins: BinMap<[Option<Counts>; 2]>,
}

/// Adds a pair to a counter, which starts from the run's (`run`) the first time.
#[inline]
fn add<'a>(c: &mut Option<Counts>, run: impl FnOnce() -> Option<&'a Counts>, error: f64, bound: f64) {
    let c = c.get_or_insert_with(|| run().copied().unwrap_or_default());
    c.pairs += 1;
    c.within += u64::from(error <= bound);
    c.bound_sum += bound;
}

/// The coverage counts of a variant's sessions.
#[derive(Clone, Debug)]
pub struct Coverage {
    bin_mm: f64,
    /// `(session order, group, metric)` → counts; sessions by first appearance.
    counts: BTreeMap<(usize, Group, usize), Counts>,
    sessions: Vec<(String, String)>,
}

/// One row of the coverage table.
#[derive(Clone, Debug, PartialEq)]
pub struct CoverageRow {
    pub session: String,
    pub role: String,
    /// `overall` or `distance_bin`.
    pub group: String,
    pub group_value: String,
    pub metric: String,
    pub pairs: u64,
    pub within: u64,
    pub coverage_pct: f64,
    pub mean_bound: f64,
}

impl Coverage {
    pub fn new(bin_mm: f64) -> Coverage {
        Coverage {
            bin_mm,
            counts: BTreeMap::new(),
            sessions: Vec::new(),
        }
    }

    /// Counts a session's pairs (`bounds[i]` of `obs[i]`), the kept ones with a bound;
    /// validation sessions also into the pooled rows.
    pub fn feed(&mut self, session: &str, role: &str, obs: &[PairObs], bounds: &[[f64; 2]]) {
        let mut index = |id: &str, role: &str| match self.sessions.iter().position(|(s, _)| s == id) {
            Some(i) => i,
            None => {
                self.sessions.push((id.into(), role.into()));
                self.sessions.len() - 1
            }
        };
        let own = index(session, role);
        let pooled = (role == "validation").then(|| index(POOLED, role));
        // the chunk's counters by session, group and metric, each continued from the run's
        // (the same additions in the same order), written back after the chunk
        let counts = &self.counts;
        let mut local: Vec<Touched> = [Some(own), pooled]
            .into_iter()
            .flatten()
            .map(|s| Touched {
                s,
                overall: [None; 2],
                bins: BinMap::new(),
            })
            .collect();
        for (o, b) in obs.iter().zip(bounds) {
            if !o.kept {
                continue;
            }
            let bin = (o.mid_r_mm / self.bin_mm).floor() as i64;
            // distance after is metric 0, rotation after metric 2
            for (m, (error, bound)) in [(o.after[0], b[0]), (o.after[2], b[1])].into_iter().enumerate() {
                if !(error.is_finite() && bound.is_finite()) {
                    continue;
                }
                for t in local.iter_mut() {
                    let s = t.s;
                    add(&mut t.overall[m], || counts.get(&(s, None, m)), error, bound);
                    let by_bin = t.bins.get_or_insert_with(bin, || [None; 2]);
                    add(&mut by_bin[m], || counts.get(&(s, Some(bin), m)), error, bound);
                }
            }
        }
        for t in local {
            for (m, c) in t.overall.into_iter().enumerate() {
                if let Some(c) = c {
                    self.counts.insert((t.s, None, m), c);
                }
            }
            for (b, by_bin) in t.bins.into_sorted() {
                for (m, c) in by_bin.into_iter().enumerate() {
                    if let Some(c) = c {
                        self.counts.insert((t.s, Some(b), m), c);
                    }
                }
            }
        }
    }

    /// The rows: each session in order (the pooled rows last), overall then by bin, both
    /// metrics.
    pub fn rows(&self) -> Vec<CoverageRow> {
        let mut order: Vec<usize> = (0..self.sessions.len())
            .filter(|&s| self.sessions[s].0 != POOLED)
            .collect();
        order.extend((0..self.sessions.len()).filter(|&s| self.sessions[s].0 == POOLED));
        let mut rows = Vec::new();
        for s in order {
            let (session, role) = &self.sessions[s];
            for (&(_, g, m), c) in self.counts.range((s, None, 0)..(s + 1, None, 0)) {
                let (group, group_value) = match g {
                    None => ("overall".to_string(), String::new()),
                    Some(b) => (
                        "distance_bin".to_string(),
                        format!("{:.0}-{:.0} mm", b as f64 * self.bin_mm, (b + 1) as f64 * self.bin_mm),
                    ),
                };
                rows.push(CoverageRow {
                    session: session.clone(),
                    role: role.clone(),
                    group,
                    group_value,
                    metric: BOUNDED[m].into(),
                    pairs: c.pairs,
                    within: c.within,
                    coverage_pct: 100.0 * c.within as f64 / c.pairs.max(1) as f64,
                    mean_bound: c.bound_sum / c.pairs.max(1) as f64,
                });
            }
        }
        rows
    }
}

/// The contract of `coverage.parquet`.
pub fn spec() -> TableSpec {
    TableSpec {
        name: "coverage",
        version: 1,
        description: "The share of pairs (frames kept by the filters) whose error after correction lies within its 95% prediction bound, per session (and pooled over the validation sessions), overall and per distance bin of the pair midpoint.",
        columns: vec![
            col("variant", T::Utf8, None, "Variant."),
            col(
                "session",
                T::Utf8,
                None,
                "Session id, or `pooled` (every validation session).",
            ),
            col("role", T::Utf8, None, "Session role."),
            col("group", T::Utf8, None, "`overall` or `distance_bin`."),
            col("group_value", T::Utf8, None, "The bin, `lo-hi mm`."),
            col("metric", T::Utf8, None, "`distance` or `rotation`."),
            col("pairs", T::U64, None, "Pairs with a bound."),
            col(
                "within",
                T::U64,
                None,
                "Pairs whose error after correction is within the bound.",
            ),
            col("coverage_pct", T::F64, Some("%"), "within / pairs."),
            col("mean_bound", T::F64, None, "Mean bound (mm or degrees, by metric)."),
        ],
        per_station_pattern: None,
    }
}

pub fn to_table(variant: &str, rows: &[CoverageRow]) -> Table {
    let n = rows.len();
    let s = |f: fn(&CoverageRow) -> &String| ColumnData::Str(rows.iter().map(|r| f(r).clone()).collect());
    Table {
        columns: vec![
            ColumnData::ConstStr(variant.into(), n),
            s(|r| &r.session),
            s(|r| &r.role),
            s(|r| &r.group),
            s(|r| &r.group_value),
            s(|r| &r.metric),
            ColumnData::U64(rows.iter().map(|r| r.pairs).collect()),
            ColumnData::U64(rows.iter().map(|r| r.within).collect()),
            ColumnData::F64(rows.iter().map(|r| r.coverage_pct).collect()),
            ColumnData::F64(rows.iter().map(|r| r.mean_bound).collect()),
        ],
    }
}

/// The rows of one session and group, distance and rotation side by side.
fn paired(rows: &[CoverageRow]) -> Vec<(&CoverageRow, &CoverageRow)> {
    rows.chunks(2)
        .filter_map(|w| match w {
            [d, r] if d.metric == BOUNDED[0] && r.metric == BOUNDED[1] => Some((d, r)),
            _ => None,
        })
        .collect()
}

/// The Markdown section: per session overall, then the pooled validation pairs by bin.
pub fn markdown(rows: &[CoverageRow]) -> String {
    let mut out = String::from(
        "\n## Coverage of the 95 % pair bounds\n\nPairs of the kept frames whose error after correction lies within its prediction bound (calibrated: 90–99 %; `*` marks bins of fewer than 200 pairs).\n\n| session | role | group | pairs | distance within | mean bound (mm) | rotation within | mean bound (°) |\n|---|---|---|---:|---:|---:|---:|---:|\n",
    );
    for (d, r) in paired(rows) {
        let thin = if d.group != "overall" && d.pairs < JUDGED_FROM {
            " *"
        } else {
            ""
        };
        let _ = writeln!(
            out,
            "| {} | {} | {}{} | {} | {:.1} % | {:.2} | {:.1} % | {:.2} |",
            d.session,
            d.role,
            if d.group == "overall" {
                "overall"
            } else {
                &d.group_value
            },
            thin,
            d.pairs,
            d.coverage_pct,
            d.mean_bound,
            r.coverage_pct,
            r.mean_bound
        );
    }
    out
}

/// The LaTeX table: per session and the pooled bins, the coverage of both bounds.
pub fn latex(caption: &str, label: &str, rows: &[CoverageRow]) -> String {
    use crate::common::latex::escape;
    let body: Vec<String> = paired(rows)
        .into_iter()
        .filter(|(d, _)| d.group == "overall" || d.session == POOLED)
        .map(|(d, r)| {
            format!(
                "{} & {} & {} & {:.1} & {:.2} & {:.1} & {:.2}",
                escape(&d.session),
                escape(if d.group == "overall" { "all" } else { &d.group_value }),
                d.pairs,
                d.coverage_pct,
                d.mean_bound,
                r.coverage_pct,
                r.mean_bound
            )
        })
        .collect();
    crate::common::latex::Table {
        caption: caption.into(),
        label: crate::common::latex::label(label),
        columns: "llrrrrr".into(),
        head: vec![
            "Session & Distance & Pairs & \\multicolumn{2}{c}{Distance bound} & \\multicolumn{2}{c}{Rotation bound} \\\\".into(),
            " & from transmitter & & within (\\%) & mean (mm) & within (\\%) & mean ($^\\circ$) \\\\".into(),
        ],
        rows: body,
        gaps_after: Vec::new(),
    }
    .render()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs(r: f64, d: f64, rot: f64, kept: bool) -> PairObs {
        PairObs {
            mid_r_mm: r,
            zone: Some(0),
            before: [0.0; 3],
            after: [d, 0.0, rot],
            kept,
        }
    }

    #[test]
    fn counts_by_hand_per_session_pooled_and_bin() {
        let mut c = Coverage::new(100.0);
        // bounds 1 mm and 1°: within, out, within; one dropped frame's pair not counted
        let o = [
            obs(150.0, 0.5, 0.5, true),
            obs(150.0, 2.0, 0.5, true),
            obs(250.0, 0.9, 3.0, true),
            obs(250.0, 9.0, 9.0, false),
        ];
        let b = [[1.0, 1.0]; 4];
        c.feed("a", "validation", &o, &b);
        c.feed("cal", "calibration", &o[..1], &b[..1]);
        let rows = c.rows();
        let find = |s: &str, g: &str, m: &str| {
            rows.iter()
                .find(|r| r.session == s && r.group_value == g && r.metric == m)
                .unwrap()
                .clone()
        };
        let a = find("a", "", "distance");
        assert_eq!((a.pairs, a.within), (3, 2));
        assert_eq!(find("a", "", "rotation").within, 2);
        assert_eq!(find("a", "100-200 mm", "distance").within, 1);
        assert_eq!(find("a", "200-300 mm", "rotation").within, 0);
        // the pooled rows are the validation sessions' only, and come last
        assert_eq!(find(POOLED, "", "distance").pairs, 3);
        assert_eq!(rows.last().unwrap().session, POOLED);
        assert_eq!(rows[0].session, "a");
        assert_eq!(find("cal", "", "distance").pairs, 1);
        assert!((a.coverage_pct - 200.0 / 3.0).abs() < 1e-12);
        let md = markdown(&rows);
        assert!(md.contains("| a | validation | overall | 3 | 66.7 % |"), "{md}");
        assert!(latex("c", "tab:c", &rows).contains("pooled & 100-200 mm & 2 & 50.0"));
    }
}
