//! A stable sort by a floating-point key, by buckets: the order of
//! `items.sort_by(|a, b| key(a).total_cmp(&key(b)))` over the chunks laid end to end, computed
//! without a comparison sort of the whole.
//!
//! The items are counted into buckets of the key's range (`⌊(key − min) · scale⌋`, a
//! non-decreasing function of the key: subtraction and multiplication by a positive number
//! round monotonically), scattered in their order into their bucket's run, and each run is
//! sorted alone, stably and in parallel. Items of equal keys share a bucket and keep their
//! order, and every key of a bucket is below every key of the next: the result is the stable
//! sort's, item for item. Keys that are not all finite take the plain stable sort. A long
//! session's noise model sorts 1.3 M pairs by distance (`fit::uncertainty::noise_model`):
//! by a parallel merge sort that took 0.14 s of the e2e bench's fit at `--jobs 1`
//! (temporary instrumentation, not kept); so, the fit stage is 4 % shorter (the journal in
//! `pipeline/benches/end_to_end.md`, "Where the time goes").

use rayon::prelude::*;

/// Items per bucket on average: small runs sort in cache.
const PER_BUCKET: usize = 32;

/// The items of `chunks`, in chunk order, stably sorted by `key` in [`f64::total_cmp`]'s order.
pub fn stable_by_key<T, K>(chunks: &[Vec<T>], key: K) -> Vec<T>
where
    T: Copy + Send + Sync,
    K: Fn(&T) -> f64 + Sync,
{
    let n: usize = chunks.iter().map(Vec::len).sum();
    let items = || chunks.iter().flatten();
    let (mut lo, mut hi, mut finite) = (f64::INFINITY, f64::NEG_INFINITY, true);
    for k in items().map(&key) {
        finite &= k.is_finite();
        lo = lo.min(k);
        hi = hi.max(k);
    }
    let Some(&first) = items().next() else {
        return Vec::new();
    };
    if !finite {
        let mut all: Vec<T> = items().copied().collect();
        all.par_sort_by(|a, b| key(a).total_cmp(&key(b)));
        return all;
    }
    let buckets = (n / PER_BUCKET).clamp(1, 1 << 20);
    // an infinite span (keys near ±f64::MAX) gives one bucket: the plain sort of the run
    let span = hi - lo;
    let scale = if span > 0.0 && span.is_finite() {
        buckets as f64 / span
    } else {
        0.0
    };
    let bucket = |t: &T| (((key(t) - lo) * scale) as usize).min(buckets - 1);
    let mut starts = vec![0usize; buckets + 1];
    for t in items() {
        starts[bucket(t) + 1] += 1;
    }
    for b in 1..=buckets {
        starts[b] += starts[b - 1];
    }
    let mut next = starts.clone();
    let mut out = vec![first; n];
    for t in items() {
        let b = bucket(t);
        out[next[b]] = *t;
        next[b] += 1;
    }
    let mut runs = Vec::with_capacity(buckets);
    let mut rest: &mut [T] = &mut out;
    for b in 0..buckets {
        let (run, tail) = std::mem::take(&mut rest).split_at_mut(starts[b + 1] - starts[b]);
        runs.push(run);
        rest = tail;
    }
    runs.into_par_iter()
        .with_min_len(64)
        .for_each(|run| run.sort_by(|a, b| key(a).total_cmp(&key(b))));
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::random::Rng;

    /// The stable sort's order, item for item: keys with many ties, both zeros, one key
    /// alone, chunks of every size (empty ones too), and keys that are not all finite.
    #[test]
    fn the_order_is_the_stable_sorts_item_for_item() {
        let mut rng = Rng::new(5);
        for case in 0..60 {
            let chunks: Vec<Vec<(f64, usize)>> = (0..(case % 7))
                .map(|c| {
                    let len = (rng.range(0.0, 1.0) * 3000.0) as usize * (c % 3);
                    (0..len)
                        .map(|i| {
                            let k = match case % 5 {
                                // ties: a few dozen values
                                0 => (rng.range(0.0, 40.0).floor()) * 0.25,
                                // both zeros among ties
                                1 => {
                                    if rng.range(0.0, 1.0) < 0.5 {
                                        -0.0
                                    } else {
                                        0.0
                                    }
                                }
                                // one key alone
                                2 => 3.5,
                                // a wide range, negative too
                                3 => rng.range(-1e6, 1e6),
                                _ => rng.range(0.0, 800.0),
                            };
                            (k, c * 100_000 + i)
                        })
                        .collect()
                })
                .collect();
            let mut want: Vec<(f64, usize)> = chunks.iter().flatten().copied().collect();
            want.sort_by(|a, b| a.0.total_cmp(&b.0));
            let got = stable_by_key(&chunks, |t| t.0);
            assert_eq!(got.len(), want.len());
            for (g, w) in got.iter().zip(&want) {
                assert_eq!((g.0.to_bits(), g.1), (w.0.to_bits(), w.1), "case {case}");
            }
        }
        // not all finite: the plain stable sort
        let chunks = vec![
            vec![(1.0, 0), (f64::NAN, 1), (-2.0, 2)],
            vec![(f64::INFINITY, 3), (1.0, 4)],
        ];
        let got: Vec<usize> = stable_by_key(&chunks, |t| t.0).into_iter().map(|t| t.1).collect();
        assert_eq!(got, [2, 0, 4, 3, 1]);
        // keys whose span overflows: one bucket, still sorted
        let chunks = vec![vec![(f64::MAX, 0), (-f64::MAX, 1), (0.0, 2)]];
        let got: Vec<usize> = stable_by_key(&chunks, |t| t.0).into_iter().map(|t| t.1).collect();
        assert_eq!(got, [1, 2, 0]);
        assert!(stable_by_key(&Vec::<Vec<(f64, usize)>>::new(), |t| t.0).is_empty());
    }
}
