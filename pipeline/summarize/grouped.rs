//! The statistics of every group of one value column in two passes over it: for a long
//! session's summaries, whose groups (each scope's overall, distance bins and zones) are
//! otherwise each copied out and read three times ([`crate::summarize::tables::stats`]).
//!
//! A row belongs to a few groups at once (`K` slots, [`NO_GROUP`] for none). The first
//! pass sums each group's values, their squares and their maximum in the rows' order,
//! and counts them in a histogram of their leading bits; the second sums each group's
//! squared deviations from its mean, in the same order, and gathers the values of the
//! histogram bins holding the group's order statistics, among which the median and the
//! 95th percentile are selected. Every addition is the one `stats` makes on the group's
//! values in the rows' order, and the order statistics are the same: the same figures to
//! the bit (`summarize::columns::tests`).

use crate::common::quantile::{Histogram, Plan, Wanted, quantiles};
use crate::summarize::tables::Stats;

/// A row's slot in no group.
pub const NO_GROUP: u32 = u32::MAX;

/// One group's sums, in the values' order.
#[derive(Clone, Copy)]
struct Acc {
    sum: f64,
    squares: f64,
    max: f64,
    n: usize,
}

impl Default for Acc {
    fn default() -> Acc {
        // `Sum`'s empty sum, and `f64::max`'s identity
        Acc {
            sum: -0.0,
            squares: -0.0,
            max: f64::NAN,
            n: 0,
        }
    }
}

/// The statistics of each of `groups` groups of `values`, `slots(i)` giving the groups of
/// row `i` (inlined into both passes: it is called twice a row); `None` for a group
/// without a row (a group whose rows are all NaN has statistics, of no value, as `stats`
/// gives them).
pub fn grouped_stats<const K: usize>(
    values: &[f64],
    groups: usize,
    slots: impl Fn(usize) -> [u32; K],
) -> Vec<Option<Stats>> {
    // a group's sums side by side (a row's groups are updated together), its histogram's
    // counters apart; whether a group has a NaN row (it has a row, then, even with no value)
    let mut acc = vec![Acc::default(); groups];
    let mut nan_rows = vec![false; groups];
    let mut hist: Vec<Histogram> = (0..groups).map(|_| Histogram::new()).collect();
    for (i, &x) in values.iter().enumerate() {
        let gs = slots(i);
        if x.is_nan() {
            for s in gs.into_iter().filter(|&s| s != NO_GROUP) {
                nan_rows[s as usize] = true;
            }
            continue;
        }
        let bin = Histogram::bin(x);
        for s in gs {
            if s == NO_GROUP {
                continue;
            }
            let a = &mut acc[s as usize];
            a.sum += x;
            a.squares += x * x;
            a.max = f64::max(a.max, x);
            a.n += 1;
            hist[s as usize].count_in(bin);
        }
    }
    for (h, a) in hist.iter_mut().zip(&acc) {
        h.set_len(a.n);
    }
    let means: Vec<f64> = acc.iter().map(|a| a.sum / a.n as f64).collect();
    let plans: Vec<Option<Plan>> = hist.iter().map(|h| h.plan([0.5, 0.95])).collect();
    let mut wanted: Vec<Option<Wanted>> = plans.iter().map(|p| p.as_ref().map(Plan::wanted)).collect();
    // the bins any group wants: most values are in none, and are not offered
    let mut any = vec![0u64; Histogram::BINS.div_ceil(64)];
    for w in wanted.iter().flatten() {
        for b in w.bins() {
            any[b / 64] |= 1 << (b % 64);
        }
    }
    // a group too long for the histogram's counters selects in a copy of its values
    let mut copies: Vec<Option<Vec<f64>>> = hist
        .iter()
        .zip(&plans)
        .map(|(h, p)| (p.is_none() && !h.is_empty()).then(Vec::new))
        .collect();
    let copying = copies.iter().any(Option::is_some);
    let mut deviations = vec![-0.0f64; groups];
    for (i, &x) in values.iter().enumerate() {
        if x.is_nan() {
            continue;
        }
        let gs = slots(i);
        for s in gs {
            if s != NO_GROUP {
                let s = s as usize;
                deviations[s] += (x - means[s]).powi(2);
            }
        }
        let bin = Histogram::bin(x);
        if any[bin / 64] >> (bin % 64) & 1 == 1 {
            for s in gs.into_iter().filter(|&s| s != NO_GROUP) {
                if let Some(w) = &mut wanted[s as usize] {
                    w.offer_in(bin, x);
                }
            }
        }
        if copying {
            for s in gs.into_iter().filter(|&s| s != NO_GROUP) {
                if let Some(c) = &mut copies[s as usize] {
                    c.push(x);
                }
            }
        }
    }
    (0..groups)
        .map(|s| {
            let n = acc[s].n;
            if n == 0 && !nan_rows[s] {
                return None;
            }
            let nf = n as f64;
            let [median, p95] = match (&plans[s], wanted[s].take(), copies[s].take()) {
                (Some(p), Some(w), _) => p.quantiles(w),
                (_, _, Some(mut c)) => quantiles(&mut c, [0.5, 0.95]),
                _ => [f64::NAN; 2],
            };
            Some(Stats {
                n,
                mean: means[s],
                sd: if n > 1 {
                    (deviations[s] / (nf - 1.0)).sqrt()
                } else {
                    f64::NAN
                },
                rms: (acc[s].squares / nf).sqrt(),
                median,
                p95,
                max: acc[s].max,
            })
        })
        .collect()
}
