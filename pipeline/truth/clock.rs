//! The clock offset between two recordings of the same motion (METHOD.md section 8): the
//! FASTRAK has no clock and the Vicon counts its own frames, so the offset is either
//! configured or estimated by matching their motion.
//!
//! Estimate: both speed profiles (|dp/dt| of a point, from central differences) are
//! resampled on a common 1 ms grid, and the lag maximising their normalised
//! cross-correlation over `±max_lag_s` is found on the grid and refined by a parabola
//! through the peak and its neighbours. The uncertainty is the standard error of the
//! offsets estimated on `segments` consecutive, non-overlapping parts of the overlap (at
//! least 2): a clock that drifts shows up as a large one. Recordings that do not overlap
//! in time by at least `2 max_lag_s` are refused with a clear message.

/// `t` (s, increasing) and positions → speeds at `t` (central differences; one-sided at
/// the ends). Non-finite positions give NaN speeds.
pub fn speeds(t: &[f64], p: &[[f64; 3]]) -> Vec<f64> {
    let n = t.len();
    (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
            if a == b {
                return f64::NAN;
            }
            let d: f64 = (0..3).map(|k| (p[b][k] - p[a][k]).powi(2)).sum::<f64>().sqrt();
            d / (t[b] - t[a])
        })
        .collect()
}

/// Linear interpolation of `(t, v)` at `x` (NaN outside, or next to a NaN sample).
fn interp(t: &[f64], v: &[f64], x: f64) -> f64 {
    if t.is_empty() || x < t[0] || x > t[t.len() - 1] {
        return f64::NAN;
    }
    let j = t.partition_point(|&s| s <= x).clamp(1, t.len() - 1);
    let (t0, t1) = (t[j - 1], t[j]);
    let w = if t1 > t0 { (x - t0) / (t1 - t0) } else { 0.0 };
    v[j - 1] * (1.0 - w) + v[j] * w
}

/// The estimated offset: `time in b = time in a + offset_s`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Offset {
    pub offset_s: f64,
    /// Standard error from the segments' estimates, s.
    pub uncertainty_s: f64,
    /// Peak normalised cross-correlation over the whole overlap.
    pub correlation: f64,
}

const STEP: f64 = 1e-3;

/// Best lag (s) of `b` against `a` on the grid `xs`, within `±max_lag` grid steps, and
/// the correlation there. Both profiles are sampled on the grid once (`b` on the grid
/// widened by the largest lag), so that a lag is an index shift.
fn best_lag(ta: &[f64], va: &[f64], tb: &[f64], vb: &[f64], xs: &[f64], max_lag: i64) -> Option<(f64, f64)> {
    let a: Vec<f64> = xs.iter().map(|&x| interp(ta, va, x)).collect();
    let m = max_lag as usize;
    let x0 = *xs.first()?;
    let b: Vec<f64> = (0..xs.len() + 2 * m)
        .map(|i| interp(tb, vb, x0 + (i as f64 - m as f64) * STEP))
        .collect();
    let corr = |lag: i64| -> f64 {
        if lag.unsigned_abs() as usize > m {
            return f64::NAN;
        }
        let off = (m as i64 + lag) as usize;
        let (mut sa, mut sb, mut saa, mut sbb, mut sab, mut n) = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0);
        for (i, &z) in a.iter().enumerate() {
            let y = b[i + off];
            if y.is_nan() || z.is_nan() {
                continue;
            }
            sa += z;
            sb += y;
            saa += z * z;
            sbb += y * y;
            sab += z * y;
            n += 1.0;
        }
        if n < 10.0 {
            return f64::NAN;
        }
        let cov = sab / n - sa / n * sb / n;
        let den = ((saa / n - (sa / n).powi(2)) * (sbb / n - (sb / n).powi(2))).sqrt();
        if den > 0.0 { cov / den } else { f64::NAN }
    };
    // coarse (every 4 ms), then every step around the best coarse lag
    let coarse = (-max_lag..=max_lag)
        .step_by(4)
        .map(|l| (l, corr(l)))
        .filter(|c| c.1.is_finite())
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    let fine = ((coarse.0 - 4).max(-max_lag)..=(coarse.0 + 4).min(max_lag))
        .map(|l| (l, corr(l)))
        .filter(|c| c.1.is_finite())
        .max_by(|a, b| a.1.total_cmp(&b.1))?;
    let (l, c0) = fine;
    let (cm, cp) = (corr(l - 1), corr(l + 1));
    let shift = if cm.is_finite() && cp.is_finite() && (cm - 2.0 * c0 + cp) < 0.0 {
        0.5 * (cm - cp) / (cm - 2.0 * c0 + cp)
    } else {
        0.0
    };
    Some(((l as f64 + shift) * STEP, c0))
}

/// Why a clock offset cannot be estimated.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ClockError {
    #[error(
        "the recordings do not overlap in time: [{:.2}, {:.2}] s and [{:.2}, {:.2}] s leave {common_s:.2} s in common within a lag of ±{max_lag_s} s; check the files, or configure the offset",
        a[0], a[1], b[0], b[1]
    )]
    NoOverlap {
        a: [f64; 2],
        b: [f64; 2],
        common_s: f64,
        max_lag_s: f64,
    },
    #[error("the speed profiles have no common samples to correlate")]
    NoCommonSamples,
}

/// Estimates the offset of `b`'s clock relative to `a`'s from their speed profiles.
pub fn estimate(
    ta: &[f64],
    va: &[f64],
    tb: &[f64],
    vb: &[f64],
    max_lag_s: f64,
    segments: usize,
) -> Result<Offset, ClockError> {
    let (a0, a1) = (ta.first().copied().unwrap_or(0.0), ta.last().copied().unwrap_or(0.0));
    let (b0, b1) = (tb.first().copied().unwrap_or(0.0), tb.last().copied().unwrap_or(0.0));
    // the part of a's time line that b can cover at every lag tried
    let (lo, hi) = (a0.max(b0 - max_lag_s) + max_lag_s, a1.min(b1 + max_lag_s) - max_lag_s);
    if hi - lo < 2.0 * max_lag_s || hi <= lo {
        return Err(ClockError::NoOverlap {
            a: [a0, a1],
            b: [b0, b1],
            common_s: (hi - lo).max(0.0),
            max_lag_s,
        });
    }
    let grid = |from: f64, to: f64| -> Vec<f64> {
        let n = ((to - from) / STEP).floor() as usize;
        (0..n).map(|i| from + i as f64 * STEP).collect()
    };
    let max_lag = (max_lag_s / STEP).round() as i64;
    let (offset_s, correlation) =
        best_lag(ta, va, tb, vb, &grid(lo, hi), max_lag).ok_or(ClockError::NoCommonSamples)?;
    let k = segments.max(2);
    let part = (hi - lo) / k as f64;
    let parts: Vec<f64> = (0..k)
        .filter_map(|i| {
            let from = lo + i as f64 * part;
            best_lag(ta, va, tb, vb, &grid(from, from + part), max_lag).map(|x| x.0)
        })
        .collect();
    let (m, n) = (parts.iter().sum::<f64>() / parts.len() as f64, parts.len() as f64);
    let sd = (parts.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    Ok(Offset {
        offset_s,
        uncertainty_s: sd / n.sqrt(),
        correlation,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A point moving irregularly, sampled at `rate` from `t0` for `secs`, its clock
    /// running `drift` fast.
    fn track(rate: f64, t0: f64, secs: f64, drift: f64) -> (Vec<f64>, Vec<[f64; 3]>) {
        let n = (secs * rate) as usize;
        let t: Vec<f64> = (0..n).map(|i| t0 + i as f64 / rate).collect();
        let p = t
            .iter()
            .map(|&s| {
                let u = s * (1.0 + drift);
                [
                    300.0 * (0.7 * u).sin() + 50.0 * (3.1 * u).sin(),
                    200.0 * (1.3 * u).cos() + 40.0 * (2.3 * u).sin(),
                    100.0 * (0.4 * u).sin() * (1.9 * u).cos(),
                ]
            })
            .collect();
        (t, p)
    }

    #[test]
    fn an_offset_is_recovered_to_a_fraction_of_a_millisecond() {
        // b (100 Hz) sees the same motion 0.2374 s later on its own clock
        let (ta, pa) = track(120.0, 0.0, 40.0, 0.0);
        let (tb0, pb) = track(100.0, -5.0, 50.0, 0.0);
        let tb: Vec<f64> = tb0.iter().map(|t| t + 0.2374).collect();
        let o = estimate(&ta, &speeds(&ta, &pa), &tb, &speeds(&tb, &pb), 1.0, 4).unwrap();
        assert!((o.offset_s - 0.2374).abs() < 5e-4, "{o:?}");
        assert!(o.uncertainty_s < 1e-3 && o.correlation > 0.99, "{o:?}");
    }

    #[test]
    fn a_drifting_clock_shows_in_the_uncertainty_and_disjoint_recordings_are_refused() {
        let (ta, pa) = track(120.0, 0.0, 40.0, 0.0);
        let (tb, pb) = track(100.0, 0.0, 40.0, 1e-3); // 1 ms per second
        let o = estimate(&ta, &speeds(&ta, &pa), &tb, &speeds(&tb, &pb), 0.5, 4).unwrap();
        assert!(o.uncertainty_s > 3e-3, "{o:?}");
        let (tc, pc) = track(100.0, 100.0, 20.0, 0.0);
        let e = estimate(&ta, &speeds(&ta, &pa), &tc, &speeds(&tc, &pc), 1.0, 4).unwrap_err();
        assert!(e.to_string().contains("do not overlap in time"), "{e}");
    }
}
