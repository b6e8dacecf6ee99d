//! Quantiles of a sample by selection: linear interpolation between order statistics
//! (type 7, NumPy's default), the order statistics found in `f64::total_cmp`'s order
//! without sorting — the values a sort would put there, so the same quantiles to the bit.
//! Used by the summaries' tables and by the model's uncertainty (its noise bins and its
//! widening).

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
    let first = a + (h[0] - lo[0] as f64) * (b - a);
    let (a2, right2) = if lo[1] == lo[0] {
        (a, right)
    } else {
        let (_, a2, r2) = right.select_nth_unstable_by(lo[1] - lo[0] - 1, f64::total_cmp);
        (*a2, r2)
    };
    let b2 = if h[1] > lo[1] as f64 { next(right2, a2) } else { a2 };
    [first, a2 + (h[1] - lo[1] as f64) * (b2 - a2)]
}

#[cfg(test)]
mod tests {
    use super::*;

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
