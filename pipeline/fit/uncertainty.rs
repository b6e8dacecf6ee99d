//! The fit's knowledge of its own error (issue 13; the types and their evaluation are in
//! [`crate::model::uncertainty`], the method and its assumptions in ARCHITECTURE.md, "The
//! correction's own error").
//!
//! * [`block_covariance`]: after a stage has converged, the grouped jackknife over `F`
//!   folds of consecutive calibration frames. Leaving fold `f` out of a least-squares fit
//!   at its solution `x` (normal equations `G x = Aᵀy`, `G = RᵀR` with the ridge) moves
//!   it by `δx_f = −(G − H_f)⁻¹ g_f`, where `H_f = A_fᵀA_f` is the fold's Gram matrix and
//!   `g_f = A_fᵀ r_f` its scores at the residuals `r`: exact for a linear fit, one
//!   Gauss–Newton step for the orientation's. Then `Cov(x) ≈ (F − 1)/F Σ_f δx_f δx_fᵀ`.
//!   Folds of consecutive frames keep the residuals' correlation in time (the sweep is
//!   slow; the model's misfit is smooth in space) within a fold, and a region the
//!   calibration visited once is left out with its fold, so the variance grows where the
//!   data is thin.
//! * [`noise_model`]: the calibration's pair errors after correction, 95 % quantiles by the
//!   distance of the pair's midpoint (measured) from the transmitter.
//! * [`widening`]: how much wider the correction's own bounds are beyond the data,
//!   calibrated on the folds held out.
//! * [`coverage`]: the calibration sensors' positions as occupied cells.

use crate::common::geometry::{Quat, Vec3};
use crate::common::metrics::pair_errors;
use crate::common::object::{Object, Pair};
use crate::common::quantile::quantile;
use crate::fit::config::Method;
use crate::fit::data::{FieldCovariance, FitData};
use crate::fit::design::Design;
use crate::fit::prepare::{Block, Prepared, fold_len};
use crate::model::coverage::{Grid, squared_distances};
use crate::model::file::CompiledModel;
use crate::model::uncertainty::{
    Beyond, BlockCovariance, BlockZone, Coverage, Evaluator, NoiseModel, Sensor, Steps, Volume, WIDENING_CAP_MM,
    WIDENING_CELL_MM, Widening,
};
use rayon::prelude::*;

/// Cell edge of the calibration coverage, mm.
pub const COVERAGE_CELL_MM: f64 = 10.0;
/// Width of the noise model's distance bins, mm, and the fewest pairs a bin holds (a
/// thinner bin is merged with its neighbour).
const NOISE_BIN_MM: f64 = 50.0;
const NOISE_BIN_PAIRS: usize = 200;
/// The fewest held-out pairs a bin of the widening holds, and the most held-out frames of a
/// block (every `frames / HELD_OUT_FRAMES`-th of each fold).
const WIDENING_BIN_PAIRS: usize = 200;
const HELD_OUT_FRAMES: usize = 4096;

/// The Cholesky factor `L` (row-major lower) of `m` (`n × n`), in place; `None` when `m`
/// is not positive definite relative to `scale` (the diagonal of the full problem's Gram
/// matrix: a pivot below `1e-10` of it is a direction the fold alone determined).
fn cholesky(m: &mut [f64], n: usize, scale: &[f64]) -> Option<()> {
    for j in 0..n {
        let mut d = m[j * n + j];
        for k in 0..j {
            d -= m[j * n + k] * m[j * n + k];
        }
        if d.is_nan() || d <= 1e-10 * scale[j] {
            return None;
        }
        let d = d.sqrt();
        m[j * n + j] = d;
        for i in j + 1..n {
            let mut v = m[i * n + j];
            for k in 0..j {
                v -= m[i * n + k] * m[j * n + k];
            }
            m[i * n + j] = v / d;
        }
    }
    Some(())
}

/// `x` of `L Lᵀ x = b`, in place.
fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut v = b[i];
        for k in 0..i {
            v -= l[i * n + k] * b[k];
        }
        b[i] = v / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut v = b[i];
        for k in i + 1..n {
            v -= l[k * n + i] * b[k];
        }
        b[i] = v / l[i * n + i];
    }
}

/// One stage's covariance over one block, at its converged residual targets `y` (and
/// pair weights: `None` when all 1): the scaled fold-out changes of its coefficients.
pub(crate) fn block_covariance(
    prep: &Prepared,
    block: &Block,
    method: Method,
    design: &Design,
    y: &[Vec3],
    weights: Option<&[f64]>,
) -> BlockCovariance {
    let n = block.ncols;
    let per = fold_len(block.frames.len());
    let folds: Vec<&[usize]> = block.frames.chunks(per).collect();
    let scores = prep.scores(block, method, weights, y, per);
    let grams = design
        .fold_grams
        .get_or_init(|| prep.fold_grams(block, method, weights, &folds));
    let r = design.r_factor();
    let mut g = vec![0.0; n * n];
    for i in 0..n {
        for j in 0..n {
            g[i * n + j] = (0..=i.min(j)).map(|k| r[(k, i)] * r[(k, j)]).sum();
        }
    }
    let diag: Vec<f64> = (0..n).map(|i| g[i * n + i]).collect();
    let scale = ((folds.len().saturating_sub(1)) as f64 / folds.len().max(1) as f64).sqrt();
    let mut out: [Vec<Vec<f64>>; 3] = Default::default();
    let mut left_out = Vec::new();
    for (f, (h, sc)) in grams.iter().zip(&scores).enumerate() {
        let mut m: Vec<f64> = g.iter().zip(h).map(|(a, b)| a - b).collect();
        if cholesky(&mut m, n, &diag).is_none() {
            continue;
        }
        left_out.push(f);
        for (c, o) in out.iter_mut().enumerate() {
            let mut d: Vec<f64> = sc.iter().map(|v| -v[c]).collect();
            cholesky_solve(&m, n, &mut d);
            o.push(d.into_iter().map(|x| x * scale).collect());
        }
    }
    let zones = block
        .zones
        .iter()
        .map(|&z| BlockZone {
            zone: z,
            offset: block.offset[z].expect("zone in block"),
            skip: block.skip[z],
        })
        .collect();
    let [x, y, z] = out;
    BlockCovariance {
        zones,
        columns: n,
        frames: block.frames.len(),
        folds_skipped: folds.len() - left_out.len(),
        left_out,
        x,
        y,
        z,
    }
}

/// A calibration pair: its midpoint's distance, its distance and rotation errors after.
type PairNoise = (f64, f64, f64);

/// The calibration's pair errors after correction by `model`, by distance bin.
pub fn noise_model(object: &Object, data: &FitData, model: &CompiledModel) -> NoiseModel {
    let pairs = object.pairs();
    let k = data.k;
    // (mean distance, distance error, rotation error) of every calibration pair, frames in
    // parallel chunks gathered in order
    let per = 4096;
    let chunks: Vec<Vec<PairNoise>> = (0..data.frames().div_ceil(per))
        .into_par_iter()
        .map(|c| {
            let frames = c * per..((c + 1) * per).min(data.frames());
            let mut out = Vec::with_capacity(frames.len() * pairs.len());
            let mut cp = vec![Vec3::zeros(); k];
            let mut cq = vec![Quat::identity(); k];
            // the chunk's sensors corrected at once, then its frames' pairs
            let sensors = frames.start * k..frames.end * k;
            let mut corrected = Vec::with_capacity(sensors.len());
            let pose = |i: usize| {
                let i = sensors.start + i;
                (Some(object.stations[i % k].station), data.p[i], data.q[i])
            };
            model.correct_each(sensors.len(), pose, |_, c| corrected.push(c));
            for f in frames.clone() {
                let mut ok = true;
                for s in 0..k {
                    let c = &corrected[(f - frames.start) * k + s];
                    ok &= c.ok;
                    (cp[s], cq[s]) = (c.p, c.q);
                }
                if !ok {
                    continue;
                }
                for pr in &pairs {
                    let e = pair_errors(pr, &cp[pr.i], &cq[pr.i], &cp[pr.j], &cq[pr.j]);
                    let r = ((data.p[f * k + pr.i] + data.p[f * k + pr.j]) / 2.0).norm();
                    if e.distance_mm.is_finite() && e.rotation_deg.is_finite() {
                        out.push((r, e.distance_mm, e.rotation_deg));
                    }
                }
            }
            out
        })
        .collect();
    // a stable sort (by buckets, in parallel): the one order, whatever the threads
    let all: Vec<PairNoise> = crate::common::sort::stable_by_key(&chunks, |e| e.0);
    drop(chunks);
    let groups: Vec<(f64, f64, &[PairNoise])> = bins(&all, |e| e.0, NOISE_BIN_MM, NOISE_BIN_PAIRS)
        .into_iter()
        .map(|(lo, hi, range)| (lo, hi, &all[range]))
        .collect();
    let mut m = NoiseModel {
        edges_mm: groups
            .first()
            .map(|g| g.0)
            .into_iter()
            .chain(groups.iter().map(|g| g.1))
            .collect(),
        pairs: groups.iter().map(|g| g.2.len()).collect(),
        distance_mm: Vec::new(),
        rotation_deg: Vec::new(),
        distance_exponents: [0.0; 2],
        rotation_exponents: [0.0; 2],
    };
    for (_, _, g) in &groups {
        m.distance_mm
            .push(quantile(&mut g.iter().map(|e| e.1).collect::<Vec<_>>(), 0.95));
        m.rotation_deg
            .push(quantile(&mut g.iter().map(|e| e.2).collect::<Vec<_>>(), 0.95));
    }
    let centres: Vec<f64> = groups.iter().map(|g| (g.0 + g.1) / 2.0).collect();
    m.distance_exponents = growths(&centres, &m.distance_mm);
    m.rotation_exponents = growths(&centres, &m.rotation_deg);
    m
}

/// Bins of `width` over `items` sorted by `key` (each from the multiple of `width` at or
/// below its first key), thin ones merged forward (the last into the one before) until
/// each holds `min` items: `(lo, hi, range of items)`.
fn bins<T>(items: &[T], key: impl Fn(&T) -> f64, width: f64, min: usize) -> Vec<(f64, f64, std::ops::Range<usize>)> {
    let mut groups: Vec<(f64, f64, std::ops::Range<usize>)> = Vec::new();
    let mut i = 0;
    while i < items.len() {
        let lo = (key(&items[i]) / width).floor() * width;
        let mut hi = lo + width;
        let mut j = i;
        loop {
            while j < items.len() && key(&items[j]) < hi {
                j += 1;
            }
            if j - i >= min || j == items.len() {
                break;
            }
            hi += width;
        }
        groups.push((lo, hi, i..j));
        i = j;
    }
    if groups.len() > 1 && groups.last().is_some_and(|g| g.2.len() < min) {
        let (_, hi, rest) = groups.pop().expect("two groups");
        let prev = groups.last_mut().expect("one group");
        prev.1 = hi;
        prev.2.end = rest.end;
    }
    groups
}

/// How `v` grows away from its smallest value, inwards and outwards: the [`growth`] of
/// the bins up to it (as `r` decreases) and from it.
fn growths(r: &[f64], v: &[f64]) -> [f64; 2] {
    let Some(min) = (0..v.len()).min_by(|&a, &b| v[a].total_cmp(&v[b])) else {
        return [0.0; 2];
    };
    let inv: Vec<f64> = r[..=min].iter().map(|x| 1.0 / x).collect();
    [growth(&inv, &v[..=min]), growth(&r[min..], &v[min..])]
}

/// The least-squares slope of `log v` on `log r`, clamped to 0–4 (0 with fewer than 2 bins).
fn growth(r: &[f64], v: &[f64]) -> f64 {
    let pts: Vec<(f64, f64)> = r
        .iter()
        .zip(v)
        .filter(|(r, v)| **r > 0.0 && **v > 0.0)
        .map(|(r, v)| (r.ln(), v.ln()))
        .collect();
    if pts.len() < 2 {
        return 0.0;
    }
    let n = pts.len() as f64;
    let (mx, my) = (
        pts.iter().map(|p| p.0).sum::<f64>() / n,
        pts.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let sxx: f64 = pts.iter().map(|p| (p.0 - mx).powi(2)).sum();
    let sxy: f64 = pts.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum();
    if sxx > 0.0 { (sxy / sxx).clamp(0.0, 4.0) } else { 0.0 }
}

/// The widening of the correction's own bounds beyond the calibration data
/// ([`Widening`]), from held-out folds: each fold's frames (every `stride`-th, at most
/// [`HELD_OUT_FRAMES`] a block) corrected by the model without the fold (the full model
/// moved by the fold's unscaled change, at the fold's block), their pair errors relative
/// to the pair's unwidened bound at the full model (`e / √(n² + c²)`). By the farther of
/// the pair's sensors' distances to the *other* folds' data (cells of
/// [`WIDENING_CELL_MM`]), in bins of that width merged to [`WIDENING_BIN_PAIRS`], the
/// factor is the 95 % quantile of these ratios over that of the first bin (the held-out
/// pairs within the data, where the in-sample bounds are calibrated): what the distance
/// adds. At least 1 and non-decreasing with the distance: the table within the
/// calibration's `volume`. Beyond it (when the volume filters dropped frames: `beyond`),
/// a second table also from those frames ([`beyond_ratios`], [`tables`]). `model` is the
/// fitted model with its unwidened uncertainty.
pub fn widening(
    object: &Object,
    data: &FitData,
    beyond: &FitData,
    volume: Option<Volume>,
    model: &CompiledModel,
    cov: &FieldCovariance,
) -> Widening {
    let none = Widening::none();
    let Some(ev) = model.uncertainty.as_ref().filter(|e| e.has_covariance()) else {
        return none;
    };
    let Some(grid) = Grid::around(&data.p, WIDENING_CELL_MM, 0) else {
        return none;
    };
    let k = data.k;
    let pairs = object.pairs();
    let cell: Vec<Option<usize>> = data.p.iter().map(|p| grid.index(p)).collect();
    let mut total = vec![0u32; grid.len()];
    for c in cell.iter().flatten() {
        total[*c] += 1;
    }
    // (distance of the farther sensor, [distance, rotation] error over its bound)
    let mut needed: Vec<Scored> = Vec::new();
    for (b, frames) in cov.blocks.iter().enumerate() {
        let (Some(pos), Some(ori)) = (cov.position.get(b), cov.orientation.get(b)) else {
            continue;
        };
        let per = fold_len(frames.len());
        let folds: Vec<&[usize]> = frames.chunks(per).collect();
        let scale = ((folds.len().saturating_sub(1)) as f64 / folds.len().max(1) as f64).sqrt();
        let stride = (frames.len() / HELD_OUT_FRAMES).max(1);
        // the folds in parallel, their pairs gathered in fold order
        let per_fold: Vec<Vec<Scored>> = folds
            .par_iter()
            .enumerate()
            .map(|(f, fold)| {
                let (Some(sp), Some(sq)) = (
                    pos.left_out.iter().position(|&x| x == f),
                    ori.left_out.iter().position(|&x| x == f),
                ) else {
                    return Vec::new();
                };
                let mut others = total.clone();
                for &fr in fold.iter() {
                    for c in cell[fr * k..(fr + 1) * k].iter().flatten() {
                        others[*c] -= 1;
                    }
                }
                let held_cells = fold
                    .iter()
                    .step_by(stride)
                    .flat_map(|&fr| cell[fr * k..(fr + 1) * k].iter().flatten());
                let distance = FoldDistances::new(&grid, &others, held_cells);
                let held = HeldOut {
                    data,
                    model,
                    ev,
                    pairs: &pairs,
                    block: b,
                    slots: Some([sp, sq]),
                    scale,
                };
                fold.iter()
                    .step_by(stride)
                    .flat_map(|&fr| {
                        let far: Vec<f64> = (0..k)
                            .map(|s| cell[fr * k + s].map_or(WIDENING_CAP_MM, |c| distance.at(c)))
                            .collect();
                        held.ratios(fr, &far, over_bound)
                    })
                    .collect()
            })
            .collect();
        needed.extend(per_fold.into_iter().flatten());
    }
    let outside = beyond_ratios(object, beyond, model, ev);
    tables(needed, outside, volume)
}

/// The pairs of the frames never fitted because of where they are (`beyond`, every
/// `frames / HELD_OUT_FRAMES`-th), corrected by the full model: (the farther sensor's
/// distance to the calibration data on the widening's grid — the distance apply looks the
/// factor up by —, the factor of the correction term each error needs,
/// [`needed_factor`]). Pairs within a cell of the data are left out: there the in-sample
/// bounds hold by construction.
fn beyond_ratios(object: &Object, beyond: &FitData, model: &CompiledModel, ev: &Evaluator) -> Vec<Scored> {
    let Ok(field) = ev.coverage().shared_distances(WIDENING_CELL_MM, WIDENING_CAP_MM) else {
        return Vec::new();
    };
    let (k, frames) = (beyond.k, beyond.frames());
    let pairs = object.pairs();
    let held = HeldOut {
        data: beyond,
        model,
        ev,
        pairs: &pairs,
        block: 0,
        slots: None,
        scale: 1.0,
    };
    let stride = (frames / HELD_OUT_FRAMES).max(1);
    let chosen: Vec<usize> = (0..frames).step_by(stride).collect();
    chosen
        .par_iter()
        .map(|&fr| {
            let far: Vec<f64> = (0..k).map(|s| field.at(&beyond.p[fr * k + s])).collect();
            held.ratios(fr, &far, needed_factor)
        })
        .collect::<Vec<_>>()
        .into_iter()
        .flatten()
        .filter(|e| e.0 >= WIDENING_CELL_MM)
        .collect()
}

/// The widening's tables from the held-out pairs (`held`: distance to the other folds'
/// data, error over bound — relative to the first bin's) and the pairs of frames the
/// volume filters dropped (`outside`: distance to the data, needed factor — absolute):
/// [`steps`] of `held` within the volume, of both beyond it.
fn tables(mut held: Vec<Scored>, mut outside: Vec<Scored>, volume: Option<Volume>) -> Widening {
    let mut out = Widening::none();
    held.sort_by(|a, b| a.0.total_cmp(&b.0));
    outside.sort_by(|a, b| a.0.total_cmp(&b.0));
    let first = bins(&held, |e| e.0, WIDENING_CELL_MM, WIDENING_BIN_PAIRS);
    let Some(first) = first.first().filter(|g| g.2.len() >= WIDENING_BIN_PAIRS) else {
        return out;
    };
    let base = [0, 1].map(|c| q95(&held[first.2.clone()], c).max(1e-12));
    out.within = steps(&[(&held, base)]);
    if let Some(volume) = volume.filter(|_| outside.len() >= WIDENING_BIN_PAIRS) {
        let beyond = steps(&[(&held, base), (&outside, [1.0; 2])]);
        out.beyond = Some(Beyond {
            volume,
            steps: Steps {
                pairs: outside_pairs(&beyond, &outside),
                ..beyond
            },
        });
    }
    out
}

/// The 95 % quantile of component `c` of the ratios of `g`.
fn q95(g: &[Scored], c: usize) -> f64 {
    quantile(&mut g.iter().map(|e| e.1[c]).collect::<Vec<_>>(), 0.95)
}

/// The factors of `sources` (each sorted by distance, with its base): per source, bins of
/// [`WIDENING_CELL_MM`] merged to [`WIDENING_BIN_PAIRS`] and their 95 % quantiles over
/// the base; on the union of their edges, the largest factor of the sources that have a
/// bin there, then the running maximum (never below 1). `pairs`: all sources' pairs.
fn steps(sources: &[(&[Scored], [f64; 2])]) -> Steps {
    let measured: Vec<Vec<Measured>> = sources
        .iter()
        .map(|&(v, base)| {
            bins(v, |e| e.0, WIDENING_CELL_MM, WIDENING_BIN_PAIRS)
                .into_iter()
                .filter(|g| g.2.len() >= WIDENING_BIN_PAIRS)
                .map(|g| (g.0, g.1, [0, 1].map(|c| q95(&v[g.2.clone()], c) / base[c]), g.2.len()))
                .collect()
        })
        .collect();
    let mut edges: Vec<f64> = measured.iter().flatten().flat_map(|g| [g.0, g.1]).collect();
    edges.sort_by(f64::total_cmp);
    edges.dedup();
    let mut out = Steps::default();
    let mut running = [1.0f64; 2];
    for w in edges.windows(2) {
        let mut pairs = 0;
        for st in &measured {
            if let Some(g) = st.iter().find(|g| g.0 <= w[0] && w[0] < g.1) {
                running = [0, 1].map(|c| running[c].max(g.2[c]));
                if g.0 == w[0] {
                    pairs += g.3;
                }
            }
        }
        out.pairs.push(pairs);
        out.position.push(running[0]);
        out.orientation.push(running[1]);
    }
    if !out.position.is_empty() {
        out.edges_mm = edges;
    }
    out
}

/// The pairs of `outside` in each bin of `s`.
fn outside_pairs(s: &Steps, outside: &[Scored]) -> Vec<usize> {
    let n = s.position.len();
    let mut pairs = vec![0; n];
    for e in outside {
        pairs[s.edges_mm[1..n].partition_point(|&x| x <= e.0)] += 1;
    }
    pairs
}

/// The distances (mm, to [`WIDENING_CAP_MM`]) from a fold's held-out cells to the
/// other folds' cells: the distance transform of the grid cropped to the held-out cells'
/// box and the cap around it (an occupied cell beyond the crop is farther than the cap
/// from every held-out cell, so the crop changes no distance).
struct FoldDistances {
    dims: [usize; 3],
    lo: [usize; 3],
    crop: [usize; 3],
    d2: Vec<f64>,
}

impl FoldDistances {
    fn new<'a>(grid: &Grid, others: &[u32], held: impl Iterator<Item = &'a usize>) -> FoldDistances {
        let dims = grid.dims;
        let xyz = |c: usize| [c % dims[0], (c / dims[0]) % dims[1], c / (dims[0] * dims[1])];
        let (mut lo, mut hi) = ([usize::MAX; 3], [0usize; 3]);
        for &c in held {
            let p = xyz(c);
            for a in 0..3 {
                lo[a] = lo[a].min(p[a]);
                hi[a] = hi[a].max(p[a]);
            }
        }
        if lo[0] == usize::MAX {
            return FoldDistances {
                dims,
                lo: [0; 3],
                crop: [0; 3],
                d2: Vec::new(),
            };
        }
        let pad = (WIDENING_CAP_MM / WIDENING_CELL_MM).ceil() as usize;
        let lo = lo.map(|l| l.saturating_sub(pad));
        let crop = [0, 1, 2].map(|a| (hi[a] + pad).min(dims[a] - 1) - lo[a] + 1);
        let mut occupied = vec![false; crop[0] * crop[1] * crop[2]];
        for z in 0..crop[2] {
            for y in 0..crop[1] {
                for x in 0..crop[0] {
                    let full = (lo[0] + x) + dims[0] * ((lo[1] + y) + dims[1] * (lo[2] + z));
                    occupied[x + crop[0] * (y + crop[1] * z)] = others[full] > 0;
                }
            }
        }
        FoldDistances {
            dims,
            lo,
            crop,
            d2: squared_distances(&occupied, crop),
        }
    }

    /// The distance of held-out cell `c` (an index of the full grid).
    fn at(&self, c: usize) -> f64 {
        let d = self.dims;
        let p = [c % d[0], (c / d[0]) % d[1], c / (d[0] * d[1])];
        let q = [0, 1, 2].map(|a| p[a].wrapping_sub(self.lo[a]));
        if (0..3).any(|a| q[a] >= self.crop[a]) {
            return WIDENING_CAP_MM;
        }
        let i = q[0] + self.crop[0] * (q[1] + self.crop[1] * q[2]);
        (self.d2[i].sqrt() * WIDENING_CELL_MM).min(WIDENING_CAP_MM)
    }
}

/// An error over its unwidened bound `√(n² + c²)` (noise `n`, correction `c`).
fn over_bound(e: f64, n: f64, c: f64) -> f64 {
    e / n.hypot(c)
}

/// The least factor of the correction term that puts an error within its bound: `g` of
/// `e = √(n² + g²c²)`, 0 within the noise alone.
fn needed_factor(e: f64, n: f64, c: f64) -> f64 {
    (e * e - n * n).max(0.0).sqrt() / c
}

/// A pair's distance (mm, of its farther sensor) and its `[distance, rotation]` scores.
type Scored = (f64, [f64; 2]);

/// A measured bin of one source: low and high edges (mm), factors, pairs.
type Measured = (f64, f64, [f64; 2], usize);

/// One fold's held-out frames, corrected by the model without the fold (or frames never
/// fitted, by the model).
struct HeldOut<'a> {
    data: &'a FitData,
    model: &'a CompiledModel,
    ev: &'a Evaluator,
    pairs: &'a [Pair],
    block: usize,
    /// The fold's stored change, per field (position, orientation); none: the full model
    /// (frames never fitted).
    slots: Option<[usize; 2]>,
    /// `√((F − 1)/F)`, by which the stored changes are scaled.
    scale: f64,
}

impl HeldOut<'_> {
    /// Frame `fr`'s pairs: (the farther sensor's distance in `far`, `score` of its
    /// distance and rotation errors with their bounds' parts `(error, noise, correction)`),
    /// where finite; none when a pose cannot be corrected.
    fn ratios(&self, fr: usize, far: &[f64], score: fn(f64, f64, f64) -> f64) -> Vec<Scored> {
        let (data, model, k) = (self.data, self.model, self.data.k);
        let mut phi = vec![0.0; model.basis.len()];
        let mut w = vec![Sensor::default(); k];
        let (mut cp, mut cq) = (vec![Vec3::zeros(); k], vec![Quat::identity(); k]);
        for s in 0..k {
            let (p, q) = (&data.p[fr * k + s], &data.q[fr * k + s]);
            let (mut fp, mut v, z) = model.fields_at(p, &mut phi);
            model.sensor(z, p, &mut phi, &mut w[s]);
            for (field, into) in [&mut fp, &mut v].into_iter().enumerate() {
                let proj = w[s].proj(field);
                if let Some(slots) = self
                    .slots
                    .filter(|_| w[s].block(field) == self.block && !proj.is_empty())
                {
                    let nf = proj.len() / 3;
                    for c in 0..3 {
                        into[c] += f64::from(proj[c * nf + slots[field]]) / self.scale;
                    }
                }
            }
            match model.corrected_by(p, q, &fp, &v) {
                Some((a, b)) => (cp[s], cq[s]) = (a, b),
                None => return Vec::new(),
            }
        }
        let mut out = Vec::with_capacity(self.pairs.len());
        for pr in self.pairs {
            let (pi, pj) = (data.p[fr * k + pr.i], data.p[fr * k + pr.j]);
            let dir = (pj - pi) / (pj - pi).norm().max(1e-300);
            let Some(parts) = self.ev.pair_parts(&w[pr.i], &w[pr.j], &dir, ((pi + pj) / 2.0).norm()) else {
                continue;
            };
            let e = pair_errors(pr, &cp[pr.i], &cq[pr.i], &cp[pr.j], &cq[pr.j]);
            let ratio = [
                score(e.distance_mm, parts[0][0], parts[0][1]),
                score(e.rotation_deg, parts[1][0], parts[1][1]),
            ];
            if ratio.iter().all(|x| x.is_finite()) {
                out.push((far[pr.i].max(far[pr.j]), ratio));
            }
        }
        out
    }
}

/// The calibration sensors' positions as occupied cells.
pub fn coverage(data: &FitData) -> Coverage {
    Coverage::of(&data.p, COVERAGE_CELL_MM)
}

#[cfg(test)]
#[path = "uncertainty_tests.rs"]
pub(crate) mod tests;
