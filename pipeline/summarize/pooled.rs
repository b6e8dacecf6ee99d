//! Exact statistics of samples too large to hold in memory: the pooled validation rows of
//! the summaries (every validation session's pairs together), in memory bounded whatever
//! the number of sessions (issue 6).
//!
//! The pooled sample is read in passes, one session at a time, in the study's order:
//!
//! 1. the count, sum, sum of squares and maximum (summed in the order of the values, as
//!    [`crate::summarize::tables::stats`] sums the pooled sample, so the figures are the same to
//!    the bit), and the values themselves while there are at most `cap` of them;
//! 2. beyond `cap`, a histogram of the values' leading 22 bits (ordered as `f64::total_cmp`
//!    orders them: sign, exponent, the mantissa's first 10 bits), from which the bucket
//!    holding each order statistic the quantiles need (NumPy's type 7: ranks ⌊h⌋ and
//!    ⌊h⌋ + 1) is known. It is kept in two levels: the counts by the leading 12 bits (sign
//!    and exponent: one bucket a binade), and for each binade met, the counts by the next
//!    10 bits (4 KB a binade: with 12 bits, 16 KB a binade, the counts missed the cache
//!    and the 500-session summaries took 66.5 s rather than 47.9 s, a run each);
//! 3. each further pass, the sum of squared deviations from the now known mean (for the
//!    SD, as `stats` computes it) and, within each bucket still holding more than `cap`
//!    values, a histogram of the next 12 bits; a bucket holding at most `cap` values is
//!    collected and the order statistic selected from it.
//!
//! The first pass narrows the sample 4,194,304-fold, each further pass a bucket 4,096-fold;
//! a bucket whose 64 bits are all known holds copies of one value. So the quantiles are
//! exact (the same order statistics as a sort), the memory is a few histograms and at most
//! `cap` values per order statistic, and the passes needed grow with the logarithm of the
//! sample: for 500 ten-minute sessions, two (the least there can be: the deviations need the
//! mean). With a first histogram of 12 bits, as until 2026-12-24, they took three, and each
//! pass reads every validation session again.

use std::collections::BTreeMap;

use crate::summarize::tables::{PairObs, Stats, SummaryRow};

/// Values a bucket may hold before it is histogrammed rather than collected.
pub const CAP: usize = 1 << 16;

/// Bits resolved per pass after the first, and by the first's counts by binade.
const LEVEL_BITS: u32 = 12;

/// Bits of the mantissa a binade's first-pass counts resolve: for 500 ten-minute
/// sessions (54 M pairs), even if a third of them fell in one binade, the bucket of an order
/// statistic would hold about 18,000 values, within [`CAP`].
const SUB_BITS: u32 = 10;

/// Values a binade's counts by their next bits (`u32`) may reach: beyond it (4 billion
/// values in one binade), its order statistics are narrowed from its own count alone.
const SUB_LIMIT: u64 = u32::MAX as u64;

/// The quantiles of the summaries.
const QUANTILES: [f64; 2] = [0.5, 0.95];

/// `x` as a key ordered as `f64::total_cmp` orders the values.
fn key(x: f64) -> u64 {
    let b = x.to_bits();
    if b >> 63 == 1 { !b } else { b | 1 << 63 }
}

/// The value of a key.
fn value(k: u64) -> f64 {
    f64::from_bits(if k >> 63 == 1 { k & !(1 << 63) } else { !k })
}

/// The bits a histogram resolves below `level` known bits.
fn next_bits(level: u32) -> u32 {
    LEVEL_BITS.min(64 - level)
}

/// The bucket of `k` among those of `bits` bits below the `level` known bits.
fn bucket(k: u64, level: u32, bits: u32) -> usize {
    ((k << level) >> (64 - bits)) as usize
}

/// The values sharing a key's leading `level` bits.
#[derive(Debug)]
struct Node {
    prefix: u64,
    level: u32,
    work: Work,
}

#[derive(Debug)]
enum Work {
    /// Counts by the next bits.
    Histogram(Vec<u64>),
    /// The values themselves (at most `cap`).
    Collect(Vec<f64>),
}

impl Node {
    fn new(prefix: u64, level: u32, count: u64, cap: usize) -> Node {
        let work = if count as usize <= cap {
            Work::Collect(Vec::with_capacity(count as usize))
        } else {
            Work::Histogram(vec![0; 1 << next_bits(level)])
        };
        Node { prefix, level, work }
    }

    /// Whether `k` is in this bucket (nodes know at least the first pass's 12 bits).
    fn holds(&self, k: u64) -> bool {
        k >> (64 - self.level) == self.prefix
    }

    fn push(&mut self, k: u64, x: f64) {
        match &mut self.work {
            Work::Histogram(h) => h[bucket(k, self.level, next_bits(self.level))] += 1,
            Work::Collect(v) => v.push(x),
        }
    }
}

/// The first pass's histogram of the leading 22 bits: the counts by the leading 12 bits
/// and, for each of those buckets that holds values, the counts by the next 10.
#[derive(Debug)]
struct FirstHistogram {
    top: Vec<u64>,
    /// By top bucket: its counts by the next bits; none until it holds a value, and none
    /// again once its count outgrows `limit` ([`SUB_LIMIT`]).
    sub: Vec<Option<Box<[u32]>>>,
    limit: u64,
}

impl FirstHistogram {
    fn new(limit: u64) -> FirstHistogram {
        FirstHistogram {
            top: vec![0; 1 << LEVEL_BITS],
            sub: (0..1 << LEVEL_BITS).map(|_| None).collect(),
            limit,
        }
    }

    #[inline]
    fn push(&mut self, k: u64) {
        let b = bucket(k, 0, LEVEL_BITS);
        self.top[b] += 1;
        if self.top[b] > self.limit {
            self.sub[b] = None;
            return;
        }
        let sub = self.sub[b].get_or_insert_with(|| vec![0; 1 << SUB_BITS].into_boxed_slice());
        sub[bucket(k, LEVEL_BITS, SUB_BITS)] += 1;
    }

    /// Where the `rank`-th smallest value is: the bucket (prefix, known bits, its count)
    /// and its rank within it.
    fn locate(&self, rank: u64) -> (u64, u32, u64, u64) {
        let (b, r) = locate(&self.top, rank);
        match &self.sub[b] {
            Some(sub) => {
                let (c, r) = locate(sub, r);
                (
                    (b as u64) << SUB_BITS | c as u64,
                    LEVEL_BITS + SUB_BITS,
                    u64::from(sub[c]),
                    r,
                )
            }
            None => (b as u64, LEVEL_BITS, self.top[b], r),
        }
    }
}

/// The bucket of a histogram holding the `rank`-th smallest value, and its rank within it.
fn locate<T: Copy + Into<u64>>(h: &[T], mut rank: u64) -> (usize, u64) {
    let mut b = 0;
    while rank >= h[b].into() {
        rank -= h[b].into();
        b += 1;
    }
    (b, rank)
}

/// One order statistic being looked for: the `within`-th smallest value of a node.
#[derive(Debug)]
enum Target {
    Open { node: usize, within: u64 },
    Found(f64),
}

/// The first pass's values, while there are at most `cap`, then their histogram.
#[derive(Debug)]
enum Root {
    Collect(Vec<f64>),
    Histogram(FirstHistogram),
}

/// The exact [`Stats`] of a sample fed in passes.
#[derive(Debug)]
pub struct StreamStats {
    cap: usize,
    pass: usize,
    n: usize,
    sum: f64,
    sumsq: f64,
    max: f64,
    mean: f64,
    dev2: f64,
    /// Pass 1 only: the values while there are at most `cap`, then a histogram.
    root: Root,
    /// A binade's count beyond which its next bits are not counted ([`SUB_LIMIT`]).
    sub_limit: u64,
    nodes: Vec<Node>,
    /// The order statistics the quantiles need, ascending ranks.
    ranks: Vec<u64>,
    targets: Vec<Target>,
}

impl StreamStats {
    pub fn new(cap: usize) -> StreamStats {
        StreamStats::with_sub_limit(cap, SUB_LIMIT)
    }

    /// The same, a binade's next bits not counted beyond `sub_limit` of its values (lower
    /// than [`SUB_LIMIT`] in tests).
    fn with_sub_limit(cap: usize, sub_limit: u64) -> StreamStats {
        StreamStats {
            cap,
            pass: 0,
            n: 0,
            sum: 0.0,
            sumsq: 0.0,
            max: f64::NAN,
            mean: f64::NAN,
            dev2: 0.0,
            root: Root::Collect(Vec::new()),
            sub_limit,
            nodes: Vec::new(),
            ranks: Vec::new(),
            targets: Vec::new(),
        }
    }

    /// Feeds the current pass's next value, in order (a NaN is ignored, as by `stats`).
    #[inline]
    pub fn push(&mut self, x: f64) {
        if x.is_nan() {
            return;
        }
        if self.pass == 0 {
            self.n += 1;
            self.sum += x;
            self.sumsq += x * x;
            self.max = self.max.max(x);
            match &mut self.root {
                Root::Histogram(h) => h.push(key(x)),
                Root::Collect(v) if v.len() < self.cap => v.push(x),
                Root::Collect(v) => {
                    let mut h = FirstHistogram::new(self.sub_limit);
                    for &y in v.iter().chain([&x]) {
                        h.push(key(y));
                    }
                    self.root = Root::Histogram(h);
                }
            }
            return;
        }
        if self.pass == 1 {
            self.dev2 += (x - self.mean).powi(2);
        }
        let k = key(x);
        for node in &mut self.nodes {
            if node.holds(k) {
                node.push(k, x);
            }
        }
    }

    /// Ends a pass; true when the statistics are known (no further pass needed).
    pub fn end_pass(&mut self) -> bool {
        if self.done() {
            return true;
        }
        if self.pass == 0 {
            self.mean = self.sum / self.n as f64;
            let mut ranks = Vec::new();
            if self.n > 0 {
                for q in QUANTILES {
                    let h = (self.n - 1) as f64 * q;
                    let lo = h.floor();
                    ranks.push(lo as u64);
                    if h > lo {
                        ranks.push(lo as u64 + 1);
                    }
                }
            }
            ranks.sort_unstable();
            ranks.dedup();
            self.ranks = ranks;
            match std::mem::replace(&mut self.root, Root::Collect(Vec::new())) {
                Root::Collect(mut v) => {
                    // the whole sample is here: the deviations in the order fed, as `stats`
                    self.dev2 = v.iter().map(|x| (x - self.mean).powi(2)).sum();
                    self.targets = self.ranks.iter().map(|&r| Target::Found(select(&mut v, r))).collect();
                    self.pass = 2;
                    return true;
                }
                Root::Histogram(h) => {
                    let found = self.ranks.iter().map(|&r| h.locate(r)).collect();
                    (self.nodes, self.targets) = place(found, self.cap);
                }
            }
        } else {
            let mut nodes = std::mem::take(&mut self.nodes);
            let mut targets = Vec::with_capacity(self.targets.len());
            // (slot in `targets`, node, rank within it) of the targets to narrow further
            let mut narrow = Vec::new();
            for t in std::mem::take(&mut self.targets) {
                match t {
                    Target::Open { node, within } => match &mut nodes[node].work {
                        Work::Collect(v) => targets.push(Target::Found(select(v, within))),
                        Work::Histogram(_) => {
                            narrow.push((targets.len(), node, within));
                            targets.push(Target::Found(f64::NAN));
                        }
                    },
                    found => targets.push(found),
                }
            }
            let found = narrow
                .iter()
                .map(|&(_, node, within)| match &nodes[node].work {
                    Work::Histogram(h) => {
                        let (prefix, level) = (nodes[node].prefix, nodes[node].level);
                        let bits = next_bits(level);
                        let (b, r) = locate(h, within);
                        (prefix << bits | b as u64, level + bits, h[b], r)
                    }
                    Work::Collect(_) => unreachable!("collected nodes are resolved above"),
                })
                .collect();
            let (children, narrowed) = place(found, self.cap);
            for (&(slot, _, _), t) in narrow.iter().zip(narrowed) {
                targets[slot] = t;
            }
            self.nodes = children;
            self.targets = targets;
        }
        self.pass += 1;
        self.done()
    }

    /// True once the statistics are known.
    pub fn done(&self) -> bool {
        self.pass >= 2 && self.targets.iter().all(|t| matches!(t, Target::Found(_)))
    }
    /// The statistics, once [`end_pass`](Self::end_pass) has returned true.
    pub fn stats(&self) -> Stats {
        assert!(self.done(), "statistics asked for before the last pass");
        let (n, nf) = (self.n, self.n as f64);
        let at = |rank: u64| match self.targets[self.ranks.iter().position(|&r| r == rank).expect("rank")] {
            Target::Found(x) => x,
            Target::Open { .. } => unreachable!("done"),
        };
        let quantile = |q: f64| {
            if n == 0 {
                return f64::NAN;
            }
            let h = (n - 1) as f64 * q;
            let lo = h.floor();
            let a = at(lo as u64);
            let b = if h > lo { at(lo as u64 + 1) } else { a };
            a + (h - lo) * (b - a)
        };
        Stats {
            n,
            mean: self.mean,
            sd: if n > 1 {
                (self.dev2 / (nf - 1.0)).sqrt()
            } else {
                f64::NAN
            },
            rms: (self.sumsq / nf).sqrt(),
            median: quantile(QUANTILES[0]),
            p95: quantile(QUANTILES[1]),
            max: self.max,
        }
    }
}

/// For each order statistic's bucket `(prefix, known bits, count, rank within it)`: the
/// bucket as a new node (shared by the targets in the same bucket) and the target in it
/// (found outright once all 64 bits are known).
fn place(found: Vec<(u64, u32, u64, u64)>, cap: usize) -> (Vec<Node>, Vec<Target>) {
    let mut nodes: Vec<Node> = Vec::new();
    let mut targets = Vec::new();
    for (prefix, level, count, r) in found {
        if level == 64 {
            targets.push(Target::Found(value(prefix)));
            continue;
        }
        let at = match nodes.iter().position(|n| n.prefix == prefix && n.level == level) {
            Some(at) => at,
            None => {
                nodes.push(Node::new(prefix, level, count, cap));
                nodes.len() - 1
            }
        };
        targets.push(Target::Open { node: at, within: r });
    }
    (nodes, targets)
}

/// The `rank`-th smallest of `v` (reordered).
fn select(v: &mut [f64], rank: u64) -> f64 {
    *v.select_nth_unstable_by(rank as usize, f64::total_cmp).1
}

/// The pooled rows of the summaries, fed a session's observations at a time, pass after
/// pass, until [`end_pass`](Self::end_pass) says they are known: the same rows, to the bit,
/// as [`crate::summarize::tables::grouped_rows`] of every session's observations concatenated.
#[derive(Debug)]
pub struct Pooled {
    bin_mm: f64,
    zone_labels: Vec<String>,
    metrics: Vec<String>,
    cap: usize,
    /// Per scope and group, the statistics of each metric before (`2m`) and after (`2m + 1`).
    groups: BTreeMap<(usize, crate::summarize::tables::Group), Vec<StreamStats>>,
    pass: usize,
}

impl Pooled {
    pub fn new(bin_mm: f64, zone_labels: &[String], metrics: &[&str], cap: usize) -> Pooled {
        Pooled {
            bin_mm,
            zone_labels: zone_labels.to_vec(),
            metrics: metrics.iter().map(|m| m.to_string()).collect(),
            cap,
            groups: BTreeMap::new(),
            pass: 0,
        }
    }

    /// Feeds one session's observations (the same sessions, in the same order, each pass).
    /// The statistics are fed in parallel, each its values in order: the same figures
    /// whatever the number of threads.
    pub fn feed(&mut self, obs: &[PairObs]) {
        use rayon::prelude::*;
        let (m, cap) = (self.metrics.len(), self.cap);
        let lists: BTreeMap<_, Vec<u32>> = crate::summarize::tables::groups(obs, self.bin_mm, self.zone_labels.len())
            .into_iter()
            .map(|(scope, group, idx)| ((scope, group), idx))
            .collect();
        if self.pass == 0 {
            for k in lists.keys() {
                self.groups
                    .entry(*k)
                    .or_insert_with(|| (0..2 * m).map(|_| StreamStats::new(cap)).collect());
            }
        }
        // a group's statistics fed together, one read of each observation for all of them
        // (each statistic still sees its values in order)
        let mut work: Vec<(&mut [StreamStats], Vec<usize>, &[u32])> = Vec::new();
        for (k, stats) in self.groups.iter_mut() {
            if let Some(idx) = lists.get(k) {
                let open: Vec<usize> = (0..stats.len()).filter(|&i| !stats[i].done()).collect();
                if !open.is_empty() {
                    work.push((&mut stats[..], open, &idx[..]));
                }
            }
        }
        work.into_par_iter().for_each(|(stats, open, idx)| {
            for &o in idx {
                let o = &obs[o as usize];
                for &i in &open {
                    let (m, after) = (i / 2, i % 2 == 1);
                    stats[i].push(if after { o.after[m] } else { o.before[m] });
                }
            }
        });
    }

    /// Ends a pass; true when every row is known.
    pub fn end_pass(&mut self) -> bool {
        let mut done = true;
        for s in self.groups.values_mut().flatten() {
            done &= s.end_pass();
        }
        self.pass += 1;
        done
    }

    /// The rows, named `session` and `role`, once every pass is done.
    pub fn rows(&self, session: &str, role: &str) -> Vec<SummaryRow> {
        let mut rows = Vec::new();
        for ((scope, group), stats) in &self.groups {
            rows.extend(crate::summarize::tables::group_rows(
                (session, role),
                (*scope, *group),
                (self.bin_mm, &self.zone_labels),
                &self.metrics,
                |m| (stats[2 * m].stats(), stats[2 * m + 1].stats()),
            ));
        }
        rows
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::summarize::tables::stats;

    fn streamed(v: &[f64], cap: usize) -> (Stats, usize) {
        streamed_limited(v, cap, SUB_LIMIT)
    }

    fn streamed_limited(v: &[f64], cap: usize, sub_limit: u64) -> (Stats, usize) {
        let mut s = StreamStats::with_sub_limit(cap, sub_limit);
        let mut passes = 0;
        loop {
            for &x in v {
                s.push(x);
            }
            passes += 1;
            if s.end_pass() {
                return (s.stats(), passes);
            }
        }
    }

    fn same(a: Stats, b: Stats) -> bool {
        let eq = |x: f64, y: f64| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan());
        a.n == b.n
            && eq(a.mean, b.mean)
            && eq(a.sd, b.sd)
            && eq(a.rms, b.rms)
            && eq(a.median, b.median)
            && eq(a.p95, b.p95)
            && eq(a.max, b.max)
    }

    #[test]
    fn keys_order_values_as_total_cmp() {
        let v = [-1e300, -2.5, -0.0, 0.0, 1e-310, 0.5, 3.0, f64::INFINITY];
        for w in v.windows(2) {
            assert!(key(w[0]) < key(w[1]), "{w:?}");
        }
        for x in v {
            assert_eq!(value(key(x)).to_bits(), x.to_bits());
        }
    }

    #[test]
    fn by_hand_in_one_pass_and_in_several() {
        let v = [1.0, 2.0, 3.0, 4.0, f64::NAN];
        for cap in [1, 2, 100] {
            let (s, _) = streamed(&v, cap);
            assert_eq!((s.n, s.mean, s.median, s.max), (4, 2.5, 2.5, 4.0));
            assert!((s.p95 - 3.85).abs() < 1e-12, "cap {cap}: {}", s.p95); // numpy.percentile
        }
        let (empty, _) = streamed(&[], 4);
        assert!(same(empty, stats(&[])));
    }

    #[test]
    fn the_same_statistics_to_the_bit_as_in_memory_whatever_the_cap() {
        let mut rng = crate::common::random::Rng::new(11);
        let samples: Vec<Vec<f64>> = vec![
            (0..5000).map(|_| rng.range(0.0, 3.0).powi(3)).collect(),
            // heavy ties: few distinct values, so buckets whose 64 bits are all known
            (0..5000).map(|_| (rng.range(0.0, 4.0)).floor() * 0.25).collect(),
            (0..3001).map(|_| rng.range(-2.0, 2.0)).collect(),
            vec![7.0; 10],
            vec![1.5],
        ];
        for v in &samples {
            for cap in [1, 3, 64, 1000, usize::MAX] {
                let (s, passes) = streamed(v, cap);
                assert!(same(s, stats(v)), "cap {cap}, n {}: {s:?} vs {:?}", v.len(), stats(v));
                if cap >= v.len() {
                    assert_eq!(passes, 1);
                }
            }
        }
        // a large sample histogrammed: narrowed 22 bits by the first pass (the busiest
        // bucket of the order statistics holds about 100 values), collected by the second
        let v: Vec<f64> = (0..400_000).map(|_| rng.range(0.0, 1.0).powi(2) * 5.0).collect();
        let (s, passes) = streamed(&v, 256);
        assert!(same(s, stats(&v)));
        assert_eq!(passes, 2);
        // narrowed 12 bits a pass after the first: collected by the third
        let (s, passes) = streamed(&v, 16);
        assert!(same(s, stats(&v)));
        assert_eq!(passes, 3);
    }

    #[test]
    fn a_binade_too_full_for_its_next_bits_is_narrowed_by_its_count_alone() {
        // binades holding more than `sub_limit` values lose their counts by the next bits:
        // the order statistics there take a pass more (12 bits known after the first, not
        // 22), and are the same
        let mut rng = crate::common::random::Rng::new(5);
        let v: Vec<f64> = (0..50_000).map(|_| rng.range(1.0, 2.0)).collect();
        let (full, passes) = streamed(&v, 100);
        assert!(same(full, stats(&v)));
        assert_eq!(passes, 2);
        for limit in [0, 1, 1000] {
            let (s, passes) = streamed_limited(&v, 100, limit);
            assert!(same(s, stats(&v)), "limit {limit}");
            assert_eq!(passes, 3, "limit {limit}");
        }
        let (s, _) = streamed_limited(&v, 100, 50_000);
        assert!(same(s, full));
    }

    #[test]
    fn pooled_rows_equal_the_rows_of_the_concatenated_sessions() {
        let mut rng = crate::common::random::Rng::new(3);
        let mut sessions: Vec<Vec<PairObs>> = Vec::new();
        for _ in 0..4 {
            sessions.push(
                (0..700)
                    .map(|_| {
                        let b = rng.range(0.0, 6.0);
                        let nan = rng.range(0.0, 1.0) < 0.02;
                        PairObs {
                            mid_r_mm: rng.range(100.0, 700.0),
                            zone: [None, Some(0), Some(1)][(rng.range(0.0, 3.0) as usize).min(2)],
                            before: [b, b * 1.1, if nan { f64::NAN } else { b / 4.0 }],
                            after: [b / 5.0, b / 4.0, b / 20.0],
                            kept: rng.range(0.0, 1.0) < 0.8,
                        }
                    })
                    .collect(),
            );
        }
        let labels = vec!["near".to_string(), "far".to_string()];
        let all: Vec<PairObs> = sessions.concat();
        let want = crate::summarize::tables::session_rows("pooled", "validation", &all, 100.0, &labels);
        for cap in [2, 50, usize::MAX] {
            let names = crate::summarize::tables::METRICS.map(|(n, _)| n);
            let mut p = Pooled::new(100.0, &labels, &names, cap);
            let mut passes = 0;
            loop {
                for s in &sessions {
                    p.feed(s);
                }
                passes += 1;
                if p.end_pass() {
                    break;
                }
            }
            let got = p.rows("pooled", "validation");
            assert_eq!(got.len(), want.len());
            for (g, w) in got.iter().zip(&want) {
                assert_eq!(
                    (&g.scope, &g.group, &g.group_value, &g.metric),
                    (&w.scope, &w.group, &w.group_value, &w.metric)
                );
                assert!(
                    same(g.before, w.before) && same(g.after, w.after),
                    "cap {cap}: {g:?} vs {w:?}"
                );
            }
            assert_eq!(passes > 1, cap < all.len(), "cap {cap}: {passes} passes");
        }
    }
}
