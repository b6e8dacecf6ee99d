//! A session's pair observations held as columns, and their summary rows computed a value
//! column at a time.
//!
//! A long session has millions of pairs: held as [`PairObs`] (80 bytes each) and grouped by
//! index lists, they cost hundreds of MB. Here each pair costs its group keys (distance bin,
//! zone, kept: 11 bytes) and, when the values are held ([`ObsColumns::new`], for short
//! samples), 8 bytes per metric before and after; otherwise ([`ObsColumns::keys_only`])
//! each value column is handed over when its statistics are computed
//! ([`ObsColumns::rows_from`], in parallel over the columns). A short session's column
//! values of a scope are scattered by group with a stable counting sort, so each group's
//! values stay in the session's order and [`stats`] sums them in that order; a long
//! session's groups are all summed together in the rows' order
//! ([`crate::summarize::grouped`]) — either way the same figures, to the bit, as
//! [`crate::summarize::tables::grouped_rows`] of the observations.

use std::collections::BTreeMap;

use crate::summarize::grouped::{NO_GROUP, grouped_stats};
use crate::summarize::tables::{Group, PairObs, SCOPES, Stats, SummaryRow, group_rows, stats};

/// `zone` of a pair whose sensors are in different zones.
pub const STRADDLING: u16 = u16::MAX;

/// A session's observations, column by column.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ObsColumns {
    /// `⌊r / bin⌋` of the pair midpoint's distance `r` from the transmitter.
    pub bin: Vec<i64>,
    /// The pair's zone, or [`STRADDLING`].
    pub zone: Vec<u16>,
    pub kept: Vec<bool>,
    /// Per metric `m`: the values before (`2m`) and after (`2m + 1`) correction.
    pub values: Vec<Vec<f64>>,
}

/// Sessions of this many pairs or more have each column's groups summed together, in two
/// passes over the column ([`crate::summarize::grouped`]); shorter ones copy each group
/// out (the same figures: a histogram's 65,536 counters per group cost more there).
const GROUPED_ROWS: usize = 1 << 16;

/// The rows of one scope falling in each group of one kind (distance bins or zones), as
/// contiguous runs of a stably sorted order.
struct Partition {
    /// Each selected row's slot, or [`NO_GROUP`].
    slot: Vec<u32>,
    /// Where each slot's run starts in the sorted order (one more entry than slots).
    starts: Vec<usize>,
    groups: Vec<Group>,
}

impl Partition {
    fn new(slot: Vec<u32>, groups: Vec<Group>) -> Partition {
        let mut starts = vec![0usize; groups.len() + 1];
        for &s in slot.iter().filter(|&&s| s != NO_GROUP) {
            starts[s as usize + 1] += 1;
        }
        for k in 1..starts.len() {
            starts[k] += starts[k - 1];
        }
        Partition { slot, starts, groups }
    }

    /// The distance bins of `bins` (one per selected row), slots in the bins' order.
    fn bins(bins: &[i64]) -> Partition {
        let (lo, hi) = bins
            .iter()
            .fold((i64::MAX, i64::MIN), |(lo, hi), &b| (lo.min(b), hi.max(b)));
        if bins.is_empty() {
            return Partition::new(Vec::new(), Vec::new());
        }
        // bins span a few dozen values: slot = b - lo, the empty ones left out by `runs`
        let span = hi.abs_diff(lo);
        if span < 1 << 16 {
            let slot = bins.iter().map(|&b| (b - lo) as u32).collect();
            return Partition::new(slot, (lo..=hi).map(Group::Bin).collect());
        }
        let mut present = bins.to_vec();
        present.sort_unstable();
        present.dedup();
        let slot = bins
            .iter()
            .map(|b| present.binary_search(b).expect("a bin of the rows") as u32)
            .collect();
        Partition::new(slot, present.into_iter().map(Group::Bin).collect())
    }

    /// `values` (one per selected row) sorted by slot, each slot's values in their order.
    fn scatter(&self, values: &[f64]) -> Vec<f64> {
        let mut next = self.starts.clone();
        let mut out = vec![0.0; *self.starts.last().unwrap_or(&0)];
        for (v, &s) in values.iter().zip(&self.slot) {
            if s != NO_GROUP {
                out[next[s as usize]] = *v;
                next[s as usize] += 1;
            }
        }
        out
    }

    /// Each non-empty group with its values (from [`Self::scatter`]).
    fn runs<'a>(&'a self, sorted: &'a [f64]) -> impl Iterator<Item = (Group, &'a [f64])> + 'a {
        self.groups
            .iter()
            .enumerate()
            .filter(|(k, _)| self.starts[k + 1] > self.starts[*k])
            .map(move |(k, g)| (*g, &sorted[self.starts[k]..self.starts[k + 1]]))
    }
}

/// The `sel` rows of `column` (every row without a selection).
fn pick<T: Copy>(sel: &Option<Vec<u32>>, column: &[T]) -> Vec<T> {
    match sel {
        Some(sel) => sel.iter().map(|&i| column[i as usize]).collect(),
        None => column.to_vec(),
    }
}

impl ObsColumns {
    /// Empty columns for `metrics` metrics.
    pub fn new(metrics: usize) -> ObsColumns {
        ObsColumns {
            values: vec![Vec::new(); 2 * metrics],
            ..ObsColumns::default()
        }
    }

    /// Empty columns holding the group keys only (the values come to
    /// [`Self::rows_from`]).
    pub fn keys_only() -> ObsColumns {
        ObsColumns::default()
    }

    pub fn len(&self) -> usize {
        self.kept.len()
    }

    pub fn is_empty(&self) -> bool {
        self.kept.is_empty()
    }

    /// Room for `n` more observations (a session's pairs: its columns are not regrown).
    pub fn reserve(&mut self, n: usize) {
        self.bin.reserve(n);
        self.zone.reserve(n);
        self.kept.reserve(n);
        for v in &mut self.values {
            v.reserve(n);
        }
    }

    /// Appends observations (their first `values.len() / 2` metrics).
    pub fn extend(&mut self, obs: &[PairObs], bin_mm: f64) {
        let m = self.values.len() / 2;
        for o in obs {
            self.bin.push((o.mid_r_mm / bin_mm).floor() as i64);
            self.zone.push(
                o.zone
                    .map_or(STRADDLING, |z| u16::try_from(z).unwrap_or(STRADDLING - 1)),
            );
            self.kept.push(o.kept);
            for k in 0..m {
                self.values[2 * k].push(o.before[k]);
                self.values[2 * k + 1].push(o.after[k]);
            }
        }
    }

    /// The observations' summary rows, named `session` and `role`, for `metrics` (as
    /// many as the columns hold), in the order of [`crate::summarize::tables::groups`].
    pub fn rows(
        &self,
        session: &str,
        role: &str,
        bin_mm: f64,
        zone_labels: &[String],
        metrics: &[&str],
    ) -> Vec<SummaryRow> {
        let held = |i: usize| Ok::<_, std::convert::Infallible>(std::borrow::Cow::Borrowed(&self.values[i][..]));
        match self.rows_from(session, role, bin_mm, zone_labels, metrics, &held) {
            Ok(rows) => rows,
            Err(e) => match e {},
        }
    }

    /// [`Self::rows`] with the value columns (`2m` before, `2m + 1` after, one value per
    /// observation) from `column`, called once each, in parallel: a long session's
    /// columns need not be held at once.
    #[allow(clippy::type_complexity)]
    pub fn rows_from<'c, E: Send>(
        &self,
        session: &str,
        role: &str,
        bin_mm: f64,
        zone_labels: &[String],
        metrics: &[&str],
        column: &(dyn Fn(usize) -> Result<std::borrow::Cow<'c, [f64]>, E> + Sync),
    ) -> Result<Vec<SummaryRow>, E> {
        use rayon::prelude::*;
        let per_column: Vec<Result<Vec<(usize, Group, Stats)>, E>> = if self.len() >= GROUPED_ROWS {
            let groups = self.groups(zone_labels.len());
            (0..2 * metrics.len())
                .into_par_iter()
                .map(|i| Ok(groups.stats(&column(i)?)))
                .collect()
        } else {
            self.copied_stats(zone_labels.len(), 2 * metrics.len(), column)
        };
        let mut by_group: BTreeMap<(usize, Group), Vec<Stats>> = BTreeMap::new();
        for column in per_column {
            for (scope, g, s) in column? {
                by_group.entry((scope, g)).or_default().push(s);
            }
        }
        let mut rows = Vec::new();
        for ((scope, group), s) in by_group {
            rows.extend(group_rows(
                (session, role),
                (scope, group),
                (bin_mm, zone_labels),
                metrics,
                |m| (s[2 * m], s[2 * m + 1]),
            ));
        }
        Ok(rows)
    }

    /// Each column's statistics per scope and group, each group copied out of it: the
    /// scope's rows, then each kind's groups scattered by a stable counting sort.
    #[allow(clippy::type_complexity)]
    fn copied_stats<'c, E: Send>(
        &self,
        zones: usize,
        columns: usize,
        column: &(dyn Fn(usize) -> Result<std::borrow::Cow<'c, [f64]>, E> + Sync),
    ) -> Vec<Result<Vec<(usize, Group, Stats)>, E>> {
        use rayon::prelude::*;
        // per scope: its rows (every row, or those kept) and their groups of each kind
        let mut scopes = Vec::new();
        for (scope, (_, keep)) in SCOPES.iter().enumerate() {
            let sel: Option<Vec<u32>> =
                keep.then(|| (0..self.len() as u32).filter(|&i| self.kept[i as usize]).collect());
            if sel.as_ref().map_or(self.len(), Vec::len) == 0 {
                continue;
            }
            let mut kinds = vec![Partition::bins(&pick(&sel, &self.bin))];
            if zones > 1 {
                let slot = pick(&sel, &self.zone)
                    .into_iter()
                    .map(|z| match z {
                        STRADDLING => zones as u32,
                        z if (z as usize) < zones => z as u32,
                        _ => NO_GROUP,
                    })
                    .collect();
                let groups = (0..zones).map(Group::Zone).chain([Group::Straddling]).collect();
                kinds.push(Partition::new(slot, groups));
            }
            scopes.push((scope, sel, kinds));
        }
        (0..columns)
            .into_par_iter()
            .map(|i| {
                let column = column(i)?;
                let mut out = Vec::new();
                for (scope, sel, kinds) in &scopes {
                    let v: std::borrow::Cow<[f64]> = match sel {
                        Some(sel) => sel.iter().map(|&i| column[i as usize]).collect::<Vec<f64>>().into(),
                        None => column[..].into(),
                    };
                    out.push((*scope, Group::Overall, stats(&v)));
                    for p in kinds {
                        let sorted = p.scatter(&v);
                        out.extend(p.runs(&sorted).map(|(g, run)| (*scope, g, stats(run))));
                    }
                }
                Ok(out)
            })
            .collect()
    }

    /// The groups of the rows: per scope, its overall group, then its distance bins, then
    /// (with more than one zone) its zones and the straddling pairs.
    fn groups(&self, zones: usize) -> Groups<'_> {
        let (lo, hi) = self
            .bin
            .iter()
            .fold((i64::MAX, i64::MIN), |(lo, hi), &b| (lo.min(b), hi.max(b)));
        // bins span a few dozen values: slot = b - lo; otherwise the present ones, sorted
        let dense = hi.abs_diff(lo) < 1 << 16;
        let bins: Vec<i64> = if dense {
            (lo..=hi).collect()
        } else {
            let mut p = self.bin.clone();
            p.sort_unstable();
            p.dedup();
            p
        };
        let zone_slots = if zones > 1 { zones + 1 } else { 0 };
        Groups {
            cols: self,
            zones,
            lo,
            dense,
            per_scope: 1 + bins.len() + zone_slots,
            bins,
        }
    }
}

/// A session's groups, numbered: scope `s`'s overall group is `s × per_scope`, its bins
/// follow, then its zones ([`ObsColumns::groups`]).
struct Groups<'a> {
    cols: &'a ObsColumns,
    zones: usize,
    lo: i64,
    /// The bins are `lo..`, every value: a row's slot is its bin less `lo`.
    dense: bool,
    bins: Vec<i64>,
    per_scope: usize,
}

impl Groups<'_> {
    /// Row `i`'s groups in the scopes that hold it (all, then filtered).
    #[inline(always)]
    fn slots(&self, i: usize) -> [u32; 6] {
        let c = self.cols;
        let bin = if self.dense {
            (c.bin[i] - self.lo) as u32
        } else {
            self.bins.binary_search(&c.bin[i]).expect("a bin of the rows") as u32
        };
        let zone = match c.zone[i] {
            _ if self.zones < 2 => NO_GROUP,
            STRADDLING => self.zones as u32,
            z if (z as usize) < self.zones => z as u32,
            _ => NO_GROUP,
        };
        let of_scope = |scope: usize| {
            let base = (scope * self.per_scope) as u32;
            let zone = if zone == NO_GROUP {
                NO_GROUP
            } else {
                base + 1 + self.bins.len() as u32 + zone
            };
            [base, base + 1 + bin, zone]
        };
        let [a, b, z] = of_scope(0);
        let [fa, fb, fz] = if c.kept[i] { of_scope(1) } else { [NO_GROUP; 3] };
        [a, b, z, fa, fb, fz]
    }

    /// A column's statistics per scope and group (the groups with a row).
    fn stats(&self, column: &[f64]) -> Vec<(usize, Group, Stats)> {
        debug_assert_eq!(column.len(), self.cols.len());
        let stats = grouped_stats(
            column,
            SCOPES.len() * self.per_scope,
            #[inline(always)]
            |i| self.slots(i),
        );
        let group = |k: usize| match k {
            0 => Group::Overall,
            k if k <= self.bins.len() => Group::Bin(self.bins[k - 1]),
            k if k - 1 - self.bins.len() < self.zones => Group::Zone(k - 1 - self.bins.len()),
            _ => Group::Straddling,
        };
        stats
            .into_iter()
            .enumerate()
            .filter_map(|(g, s)| Some((g / self.per_scope, group(g % self.per_scope), s?)))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::random::Rng;
    use crate::summarize::tables::grouped_rows;

    /// Both ways of computing a column's groups (each copied out, for short sessions; all
    /// summed together, for long ones: [`GROUPED_ROWS`]) against the observations' rows.
    #[test]
    fn rows_from_columns_are_those_of_the_observations_to_the_bit() {
        for n in [5000, GROUPED_ROWS + 4321] {
            rows_from_columns_of(n);
        }
    }

    fn rows_from_columns_of(n: usize) {
        let mut rng = Rng::new(11 + n as u64);
        let labels: Vec<String> = vec!["0".into(), "1".into()];
        let mut obs: Vec<PairObs> = (0..n)
            .map(|_| {
                let e = rng.range(0.0, 9.0);
                PairObs {
                    mid_r_mm: rng.range(50.0, 780.0),
                    zone: match rng.range(0.0, 3.0) as usize {
                        0 => Some(0),
                        1 => Some(1),
                        _ => None,
                    },
                    before: [e, e * 1.1, e / 3.0],
                    after: [
                        e / 4.0,
                        rng.range(0.0, 2.0),
                        if e > 8.5 { f64::NAN } else { (e * 40.0).round() / 360.0 },
                    ],
                    kept: rng.range(0.0, 1.0) < 0.7,
                }
            })
            .collect();
        // two pairs far out: bins spanning more than 65,536 values are numbered as present
        for o in &mut obs[n / 2..n / 2 + 2] {
            o.mid_r_mm = 7.0e8;
        }
        let names = ["distance", "vector", "rotation"];
        let want = grouped_rows("s", "validation", &obs, 100.0, &labels, &names);
        let mut c = ObsColumns::new(3);
        c.extend(&obs[..1234], 100.0);
        c.extend(&obs[1234..], 100.0);
        let got = c.rows("s", "validation", 100.0, &labels, &names);
        // the same rows, every figure to the bit (NaN included: a group's SD of one value)
        let same = |got: &[SummaryRow], want: &[SummaryRow]| {
            assert_eq!(got.len(), want.len());
            for (g, w) in got.iter().zip(want) {
                assert_eq!(
                    (&g.scope, &g.group, &g.group_value, &g.metric),
                    (&w.scope, &w.group, &w.group_value, &w.metric)
                );
                for (a, b) in [(g.before, w.before), (g.after, w.after)] {
                    assert_eq!(a.n, b.n);
                    for (x, y) in a.values().iter().zip(b.values()) {
                        assert_eq!(x.to_bits(), y.to_bits(), "{} {} {}", g.group, g.group_value, g.metric);
                    }
                }
            }
        };
        same(&got, &want);
        // the keys held, the values handed over a column at a time: the same rows
        let mut keys = ObsColumns::keys_only();
        keys.extend(&obs, 100.0);
        assert!(keys.values.is_empty() && keys.len() == obs.len());
        let column = |i: usize| Ok::<_, ()>(std::borrow::Cow::Owned(c.values[i].clone()));
        let streamed = keys
            .rows_from("s", "validation", 100.0, &labels, &names, &column)
            .unwrap();
        same(&streamed, &got);
        assert!(got.iter().any(|r| r.group_value == "700000000-700000100 mm"));
        // one zone: no zone rows
        let one = c.rows("s", "validation", 100.0, &labels[..1], &names);
        assert!(one.iter().all(|r| r.group != "zone"));
    }
}
