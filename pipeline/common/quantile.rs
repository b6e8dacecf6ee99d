//! Quantiles of a sample by selection: linear interpolation between order statistics
//! (type 7, NumPy's default), the order statistics found in `f64::total_cmp`'s order
//! without sorting — the values a sort would put there, so the same quantiles to the bit.
//! Used by the summaries' tables and by the model's uncertainty (its noise bins and its
//! widening). Long samples are read in place instead, through a histogram of their
//! values' leading bits ([`Histogram`]): the same order statistics.

/// The `q` quantile of `v`, which it reorders (NaN for no value).
pub fn quantile(v: &mut [f64], q: f64) -> f64 {
    quantiles(v, [q, q])[0]
}

/// The quantiles `q[0] <= q[1]` of `v` (as [`quantile`] gives each), which it reorders: the
/// second selected among the values above the first's order statistic, so the same order
/// statistics in about half the time of two selections.
pub fn quantiles(v: &mut [f64], q: [f64; 2]) -> [f64; 2] {
    if v.is_empty() {
        return [f64::NAN; 2];
    }
    let n = v.len();
    let h = q.map(|q| (n - 1) as f64 * q);
    let lo = h.map(|h| h.floor() as usize);
    // the order statistic after one: the least of the values above it
    let next = |s: &[f64], a: f64| s.iter().copied().min_by(f64::total_cmp).unwrap_or(a);
    let (_, a, right) = v.select_nth_unstable_by(lo[0], f64::total_cmp);
    let a = *a;
    let b = if h[0] > lo[0] as f64 { next(right, a) } else { a };
    let first = between(h[0], lo[0], a, b);
    let (a2, right2) = if lo[1] == lo[0] {
        (a, right)
    } else {
        let (_, a2, r2) = right.select_nth_unstable_by(lo[1] - lo[0] - 1, f64::total_cmp);
        (*a2, r2)
    };
    let b2 = if h[1] > lo[1] as f64 { next(right2, a2) } else { a2 };
    [first, between(h[1], lo[1], a2, b2)]
}

/// Type 7's interpolation at `h` between the order statistics `lo` (value `a`) and the
/// one after it (`b`).
fn between(h: f64, lo: usize, a: f64, b: f64) -> f64 {
    a + (h - lo as f64) * (b - a)
}

/// Bits of a value's order key that make its histogram bin: sign, exponent and four
/// mantissa bits (16 bins an octave), 65,536 counters.
const BIN_BITS: u32 = 16;

/// `x`'s place in [`f64::total_cmp`]'s order, as an unsigned integer.
fn order_key(x: f64) -> u64 {
    let b = x.to_bits();
    if b >> 63 == 1 { !b } else { b | 1 << 63 }
}

fn bin_of(x: f64) -> usize {
    (order_key(x) >> (64 - BIN_BITS)) as usize
}

/// [`quantiles`] of the values of a sample that are not NaN, leaving the sample as it is: a
/// first pass counts the values in bins of their leading bits in total order (a
/// non-decreasing function of the value, [`Histogram::add`]), which places each wanted order
/// statistic in a bin; a second copies the values of those bins, among which each is
/// selected ([`Histogram::quantiles`]). The same order statistics, so the same quantiles to
/// the bit, without copying or reordering the sample: for long samples (a long session's
/// summaries: millions of values a group), whose caller counts them in a pass of its own.
pub struct Histogram {
    counts: Vec<u32>,
    n: usize,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    /// Its bins ([`Self::bin`] is below this).
    pub const BINS: usize = 1 << BIN_BITS;

    pub fn new() -> Histogram {
        Histogram {
            counts: vec![0; Self::BINS],
            n: 0,
        }
    }

    /// Whether no value was counted.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Counts `x`, which is not NaN.
    #[inline]
    pub fn add(&mut self, x: f64) {
        self.count_in(bin_of(x));
        self.n += 1;
    }

    /// The bin `x` (not NaN) is counted in.
    #[inline]
    pub fn bin(x: f64) -> usize {
        bin_of(x)
    }

    /// Counts a value of bin `bin` ([`Self::bin`]) in that bin only: the caller counts
    /// the values, and says how many with [`Self::set_len`] before asking for quantiles.
    #[inline]
    pub fn count_in(&mut self, bin: usize) {
        self.counts[bin] += 1;
    }

    /// The number of values counted by [`Self::count_in`].
    pub fn set_len(&mut self, n: usize) {
        self.n = n;
    }

    /// The quantiles of the values of `v` that are not NaN, every one of which was
    /// [`Self::add`]ed (and nothing else).
    pub fn quantiles(&self, v: &[f64], q: [f64; 2]) -> [f64; 2] {
        if self.n == 0 {
            return [f64::NAN; 2];
        }
        let Some(plan) = self.plan(q) else {
            let mut s: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
            return quantiles(&mut s, q);
        };
        let mut wanted = plan.wanted();
        for &x in v.iter().filter(|x| !x.is_nan()) {
            wanted.offer(x);
        }
        plan.quantiles(wanted)
    }

    /// Where the order statistics of the quantiles `q` (`q[0] <= q[1]`) lie: `None` for no
    /// value, or more than the counters hold (the caller then selects in a copy).
    pub fn plan(&self, q: [f64; 2]) -> Option<Plan> {
        let (hist, n) = (&self.counts, self.n);
        if n == 0 || n > u32::MAX as usize {
            return None;
        }
        let h = q.map(|q| (n - 1) as f64 * q);
        let lo = h.map(|h| h.floor() as usize);
        // the order statistics of both quantiles and the ones after them, each in its bin
        let ranks = [lo[0], lo[0] + 1, lo[1], lo[1] + 1].map(|r| r.min(n - 1));
        let mut order: Vec<usize> = (0..4).collect();
        order.sort_by_key(|&i| ranks[i]);
        let (mut bin, mut below) = ([0usize; 4], [0usize; 4]);
        let (mut b, mut cum) = (0usize, 0usize);
        for &i in &order {
            while cum + hist[b] as usize <= ranks[i] {
                cum += hist[b] as usize;
                b += 1;
            }
            (bin[i], below[i]) = (b, cum);
        }
        let sizes = bin.map(|b| hist[b] as usize);
        Some(Plan {
            h,
            lo,
            ranks,
            bin,
            below,
            sizes,
        })
    }
}

/// The bins of a [`Histogram`] holding the order statistics two quantiles need, and each
/// one's rank within its bin ([`Histogram::plan`]).
#[derive(Clone, Debug)]
pub struct Plan {
    h: [f64; 2],
    lo: [usize; 2],
    ranks: [usize; 4],
    bin: [usize; 4],
    below: [usize; 4],
    sizes: [usize; 4],
}

/// The values of a sample in a [`Plan`]'s bins, gathered by [`Wanted::offer`] in any
/// order: each order statistic is selected among them.
#[derive(Clone, Debug)]
pub struct Wanted {
    /// The plan's bins, the first repeated to four (a value is tested against each).
    bins: [usize; 4],
    values: [Vec<f64>; 4],
}

impl Wanted {
    /// Keeps `x` (not NaN) if it lies in one of the bins.
    #[inline]
    pub fn offer(&mut self, x: f64) {
        self.offer_in(bin_of(x), x);
    }

    /// [`Self::offer`] of `x` in bin `bin` ([`Histogram::bin`]).
    #[inline]
    pub fn offer_in(&mut self, bin: usize, x: f64) {
        if let Some(k) = self.bins.iter().position(|&w| w == bin) {
            self.values[k].push(x);
        }
    }

    /// The bins it keeps the values of.
    pub fn bins(&self) -> [usize; 4] {
        self.bins
    }
}

impl Plan {
    /// Room for the values of the plan's bins.
    pub fn wanted(&self) -> Wanted {
        let mut bins = [self.bin[0]; 4];
        let mut values: [Vec<f64>; 4] = Default::default();
        let mut k = 0;
        for (i, &b) in self.bin.iter().enumerate() {
            if !bins[..k].contains(&b) {
                bins[k] = b;
                values[k] = Vec::with_capacity(self.sizes[i]);
                k += 1;
            }
        }
        Wanted { bins, values }
    }

    /// The quantiles, from every value of the sample in the plan's bins.
    pub fn quantiles(&self, mut wanted: Wanted) -> [f64; 2] {
        let mut stat = |i: usize| -> f64 {
            let k = wanted
                .bins
                .iter()
                .position(|&w| w == self.bin[i])
                .expect("a bin of the plan");
            *wanted.values[k]
                .select_nth_unstable_by(self.ranks[i] - self.below[i], f64::total_cmp)
                .1
        };
        let (h, lo) = (self.h, self.lo);
        let mut at = |k: usize| {
            let a = stat(2 * k);
            let b = if h[k] > lo[k] as f64 { stat(2 * k + 1) } else { a };
            between(h[k], lo[k], a, b)
        };
        [at(0), at(1)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// By histogram, the same quantiles as by selection in a copy without the NaN, to the
    /// bit: long and short samples, ties, both zeros, negative values, a narrow range
    /// (every value in one bin), a wide one, infinities, and no value at all.
    #[test]
    fn quantiles_by_histogram_are_those_by_selection() {
        let quantiles_by_histogram = |v: &[f64], q: [f64; 2]| {
            let mut h = Histogram::new();
            for &x in v.iter().filter(|x| !x.is_nan()) {
                h.add(x);
            }
            h.quantiles(v, q)
        };
        let mut rng = crate::common::random::Rng::new(9);
        let samples: Vec<Vec<f64>> = vec![
            (0..200_000).map(|_| rng.range(0.0, 9.0)).collect(),
            (0..50_000).map(|_| (rng.range(0.0, 8.0) * 4.0).floor() / 4.0).collect(),
            (0..30_000)
                .map(|_| if rng.range(0.0, 1.0) < 0.5 { -0.0 } else { 0.0 })
                .collect(),
            (0..30_000).map(|_| rng.range(-5.0, 5.0)).collect(),
            (0..40_000).map(|_| 1.5 + rng.range(0.0, 1e-9)).collect(),
            (0..40_000).map(|_| rng.range(-30.0, 30.0).exp()).collect(),
            (0..20_000)
                .map(|i| match i % 97 {
                    0 => f64::NAN,
                    1 => f64::INFINITY,
                    2 => f64::NEG_INFINITY,
                    _ => rng.range(0.0, 2.0),
                })
                .collect(),
            vec![2.0, f64::NAN, 1.0],
            vec![7.0],
            vec![f64::NAN; 5],
            vec![],
        ];
        for (k, v) in samples.iter().enumerate() {
            for q in [[0.5, 0.95], [0.0, 1.0], [0.05, 0.05], [0.25, 0.999]] {
                let mut copy: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
                let want = quantiles(&mut copy, q);
                let got = quantiles_by_histogram(v, q);
                assert_eq!(
                    got.map(f64::to_bits),
                    want.map(f64::to_bits),
                    "sample {k} {q:?}: {got:?} {want:?}"
                );
            }
        }
    }

    /// The quantile by selection is the one of the sorted values (type 7), to the bit: known
    /// answers, then random samples with ties, of every length up to 60 and at many `q`.
    #[test]
    fn quantiles_by_selection_are_those_of_the_sorted_values() {
        assert_eq!(quantile(&mut [3.0, 1.0, 2.0, 4.0], 0.5), 2.5);
        assert_eq!(quantile(&mut [5.0], 0.95), 5.0);
        assert!(quantile(&mut [], 0.5).is_nan());
        // (n − 1) q = 0.95 · 19 = 18.05: 0.95 of the way from the 19th value to the 20th
        let mut v: Vec<f64> = (1..=20).rev().map(f64::from).collect();
        assert!((quantile(&mut v, 0.95) - 19.05).abs() < 1e-12);
        let mut rng = crate::common::random::Rng::new(5);
        for n in 1..60 {
            for q in [0.0, 0.05, 0.5, 0.95, 0.999, 1.0] {
                let v: Vec<f64> = (0..n).map(|_| (rng.range(0.0, 8.0) * 4.0).floor() / 4.0).collect();
                let mut sorted = v.clone();
                sorted.sort_by(f64::total_cmp);
                let h = (n - 1) as f64 * q;
                let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
                let want = sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo]);
                assert_eq!(quantile(&mut v.clone(), q).to_bits(), want.to_bits(), "{n} {q}");
            }
        }
    }

    /// Two quantiles at once are each the one alone, to the bit.
    #[test]
    fn two_quantiles_at_once_are_each_alone() {
        let mut rng = crate::common::random::Rng::new(5);
        for n in [1usize, 2, 3, 10, 101, 1000] {
            let v: Vec<f64> = (0..n).map(|_| (rng.range(0.0, 20.0)).round() / 4.0).collect();
            let mut sorted = v.clone();
            sorted.sort_by(f64::total_cmp);
            for q in [0.0, 0.05, 0.5, 0.95, 1.0] {
                let h = (n - 1) as f64 * q;
                let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
                let want = sorted[lo] + (h - lo as f64) * (sorted[hi] - sorted[lo]);
                let got = quantile(&mut v.clone(), q);
                assert!((got - want).abs() < 1e-12, "n {n} q {q}: {got} vs {want}");
                // with the median first, the same bits
                let [m, p] = quantiles(&mut v.clone(), [0.5, q.max(0.5)]);
                assert_eq!(m.to_bits(), quantile(&mut v.clone(), 0.5).to_bits());
                assert_eq!(p.to_bits(), quantile(&mut v.clone(), q.max(0.5)).to_bits());
            }
        }
    }
}
