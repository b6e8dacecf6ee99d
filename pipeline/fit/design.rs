//! The fit's design matrix, built block of rows by block of rows and factored as it comes
//! (Householder QR, [`crate::fit::qr`]) or whole (SVD): difference rows reduced per frame
//! to `K − 1` orthogonal combinations of its sensors' basis rows, or the thesis' gradient
//! rows; ridge rows after them. Also the solve (the right-hand sides for a stage's
//! targets are built beside it, in the fit's `rhs` module).

use faer::Mat;
use rayon::prelude::*;

use crate::common::geometry::Vec3;
use crate::fit::config::{Method, Solver};
use crate::fit::data::FitError;
use crate::fit::prepare::{Block, Prepared, fold_len};
use crate::fit::qr::TallQr;
use crate::model::basis::LANES;

/// Coefficients of every zone: `coefs[z][t]` = the 3 components of term `t`.
pub(crate) type Coefs = Vec<Vec<[f64; 3]>>;

/// An orthonormal basis of the column space of `m` (`rows × cols`, rank `cols − 1`): the
/// first `cols − 1` columns by modified Gram–Schmidt, twice. Returns `Qᵀ` (`(cols−1) × rows`).
pub(crate) fn reduce(m: &[Vec<f64>], cols: usize) -> Vec<Vec<f64>> {
    let rows = m.len();
    let mut q: Vec<Vec<f64>> = Vec::with_capacity(cols - 1);
    for c in 0..cols - 1 {
        let mut v: Vec<f64> = (0..rows).map(|r| m[r][c]).collect();
        for _ in 0..2 {
            for b in &q {
                let d: f64 = b.iter().zip(&v).map(|(x, y)| x * y).sum();
                for (vi, bi) in v.iter_mut().zip(b) {
                    *vi -= d * bi;
                }
            }
        }
        let n = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        // a direction with no weight left (all its pairs weigh 0) contributes a zero row
        if n > 1e-12 * (1.0 + (0..rows).map(|r| m[r][c].abs()).fold(0.0, f64::max)) {
            q.push(v.iter().map(|x| x / n).collect());
        } else {
            q.push(vec![0.0; rows]);
        }
    }
    q
}

/// `QᵀM`: how each reduced row combines the frame's `k` sensors.
fn combine(qt: &[Vec<f64>], mm: &[Vec<f64>], k: usize) -> Vec<Vec<f64>> {
    let np = mm.len();
    qt.iter()
        .map(|qrow| (0..k).map(|s| (0..np).map(|pi| qrow[pi] * mm[pi][s]).sum()).collect())
        .collect()
}

/// A factored design: the matrix's factorisation, the square roots of the pair weights it
/// was built with (none when they are all 1) and, for difference rows, each frame's
/// reduction `Qᵀ` (shared by all frames when the weights are uniform).
pub(crate) struct Design {
    factor: Factor,
    pub(crate) singular_values: Vec<f64>,
    pub(super) reductions: Vec<Vec<Vec<f64>>>,
    pub(super) sqrt_w: Option<Vec<f64>>,
    pub(super) rows: usize,
    /// The jackknife folds' Gram matrices of this design, once computed (both stages use
    /// the same when they share the design).
    pub(crate) fold_grams: std::cell::OnceCell<Vec<Vec<f64>>>,
}

enum Factor {
    /// Householder QR, row chunk by row chunk.
    Qr(TallQr),
    Svd {
        u: Mat<f64>,
        s: Vec<f64>,
        v: Mat<f64>,
    },
}

/// Frames whose basis values the scores evaluate at a time (about 1 MB of them).
const SCORE_FRAMES: usize = 1024;

/// Rows of the design built (and factored) at a time: the whole matrix never exists at once.
const DESIGN_BLOCK: usize = 8192;

/// Writes a block's rows, frame by frame.
struct Rows<'a> {
    prep: &'a Prepared,
    block: &'a Block,
    /// Difference rows, reduced (else the thesis' gradient rows).
    reduced: bool,
    sqrt_w: Option<&'a [f64]>,
    /// The reduced rows' sensor combinations, when all frames share them.
    shared: Option<Vec<Vec<f64>>>,
    grad: Vec<f64>,
}

impl Rows<'_> {
    fn per_frame(&self) -> usize {
        if self.reduced {
            self.prep.k - 1
        } else {
            self.prep.npairs()
        }
    }

    /// Frame `f`'s rows, row-major, appended to `out`; `phi`: its sensors' basis values
    /// (difference rows only); a frame's own reduction goes to `reductions`.
    fn emit(&mut self, f: usize, phi: &[f64], out: &mut Vec<f64>, reductions: &mut Vec<Vec<Vec<f64>>>) {
        let ncols = self.block.ncols;
        let base = out.len();
        out.resize(base + self.per_frame() * ncols, 0.0);
        let rows = &mut out[base..];
        if self.reduced {
            self.emit_differences(f, phi, rows, reductions);
        } else {
            self.emit_gradients(f, rows);
        }
    }

    fn emit_differences(&self, f: usize, phi: &[f64], rows: &mut [f64], reductions: &mut Vec<Vec<Vec<f64>>>) {
        let (prep, block) = (self.prep, self.block);
        let (k, r) = (prep.k, prep.r);
        let own;
        let comb = match &self.shared {
            Some(c) => c,
            None => {
                let mm = prep.incidence(f, self.sqrt_w);
                let qt = reduce(&mm, k);
                own = combine(&qt, &mm, k);
                reductions.push(qt);
                &own
            }
        };
        for (crow, row) in comb.iter().zip(rows.chunks_exact_mut(block.ncols)) {
            for s in 0..k {
                let coef = crow[s];
                let z = prep.zone(f * k + s);
                let (off, sk) = (block.offset[z].expect("zone in block"), block.skip[z]);
                let (ph, dst) = (&phi[s * r + sk..(s + 1) * r], &mut row[off..off + r - sk]);
                for (d, p) in dst.iter_mut().zip(ph) {
                    *d += coef * p;
                }
            }
        }
    }

    fn emit_gradients(&mut self, f: usize, rows: &mut [f64]) {
        let (prep, block) = (self.prep, self.block);
        let (k, r, np) = (prep.k, prep.r, prep.npairs());
        let straddling = prep.straddles(f);
        for ((pi, pr), row) in prep.pairs.iter().enumerate().zip(rows.chunks_exact_mut(block.ncols)) {
            let w = self.sqrt_w.map_or(1.0, |s| s[f * np + pi]);
            let (si, sj) = (f * k + pr.i, f * k + pr.j);
            let (zi, zj) = (prep.zone(si), prep.zone(sj));
            if straddling || zi != zj {
                for (sensor, z, sign) in [(si, zi, -w), (sj, zj, w)] {
                    let (off, sk) = (block.offset[z].expect("zone in block"), block.skip[z]);
                    prep.basis.eval(prep.u(sensor), &mut self.grad);
                    for t in sk..r {
                        row[off + t - sk] += sign * self.grad[t];
                    }
                }
            } else {
                let (ui, uj) = (prep.u(si), prep.u(sj));
                let um = [0, 1, 2].map(|x| (ui[x] + uj[x]) / 2.0);
                let du = [0, 1, 2].map(|x| uj[x] - ui[x]);
                prep.basis.eval_directional(um, du, &mut self.grad);
                let (off, sk) = (block.offset[zi].expect("zone in block"), block.skip[zi]);
                for t in sk..r {
                    row[off + t - sk] = w * self.grad[t];
                }
            }
        }
    }
}

impl Prepared {
    /// The row writer of a block: difference rows (`reduced`) or gradient rows, for these
    /// pair weights' square roots; with uniform weights the frames' shared reduction is
    /// made once (and pushed to `reductions`).
    fn rows<'a>(
        &'a self,
        block: &'a Block,
        reduced: bool,
        sqrt_w: Option<&'a [f64]>,
        reductions: &mut Vec<Vec<Vec<f64>>>,
    ) -> Rows<'a> {
        let shared = (reduced && sqrt_w.is_none() && !block.frames.is_empty()).then(|| {
            let mm = self.incidence(block.frames[0], None);
            reductions.push(reduce(&mm, self.k));
            combine(&reductions[reductions.len() - 1], &mm, self.k)
        });
        Rows {
            prep: self,
            block,
            reduced,
            sqrt_w,
            shared,
            grad: vec![0.0; self.r],
        }
    }

    /// The row writer of a block's gradient rows without weights (the scores' and the
    /// cross products' unreduced rows).
    fn unweighted_gradient_rows<'a>(&'a self, block: &'a Block) -> Rows<'a> {
        Rows {
            prep: self,
            block,
            reduced: false,
            sqrt_w: None,
            shared: None,
            grad: vec![0.0; self.r],
        }
    }

    /// `diag(√w) Δ` of frame `f` (pairs × sensors).
    fn incidence(&self, f: usize, sqrt_w: Option<&[f64]>) -> Vec<Vec<f64>> {
        let np = self.npairs();
        let mut mm = vec![vec![0.0; self.k]; np];
        for (pi, pr) in self.pairs.iter().enumerate() {
            let w = sqrt_w.map_or(1.0, |s| s[f * np + pi]);
            mm[pi][pr.i] = -w;
            mm[pi][pr.j] = w;
        }
        mm
    }

    /// The basis values of every sensor of `frames`, sensor by sensor (`frames.len() · k · r`
    /// values), [`LANES`] sensors at a time.
    fn basis_of_frames(&self, frames: &[usize], phi: &mut Vec<f64>) {
        let (k, r) = (self.k, self.r);
        phi.clear();
        phi.resize(frames.len() * k * r, 0.0);
        let sensors: Vec<usize> = frames.iter().flat_map(|&f| f * k..(f + 1) * k).collect();
        let mut each = vec![[0.0; LANES]; r];
        for (c, chunk) in sensors.chunks(LANES).enumerate() {
            let mut u = [[0.0; LANES]; 3];
            for (l, &i) in chunk.iter().enumerate() {
                for a in 0..3 {
                    u[a][l] = self.u(i)[a];
                }
            }
            self.basis.eval_lanes(&u, &mut each);
            for l in 0..chunk.len() {
                let dst = &mut phi[(c * LANES + l) * r..(c * LANES + l + 1) * r];
                for (d, e) in dst.iter_mut().zip(&each) {
                    *d = e[l];
                }
            }
        }
    }

    /// The ridge's rows (`λ`, by degree or not) of a block: one per non-constant column;
    /// the other zones' constants are not penalised (their row stays empty).
    fn ridge_rows(&self, block: &Block, ridge: Option<(f64, bool)>) -> Vec<f64> {
        let mut rows = Vec::new();
        let Some((lambda, by_degree)) = ridge else {
            return rows;
        };
        for &z in &block.zones {
            let (off, sk) = (block.offset[z].expect("zone in block"), block.skip[z]);
            for t in sk..self.r {
                let mut row = vec![0.0; block.ncols];
                if t > 0 {
                    let d = self.basis.term_degree(t) as f64;
                    row[off + t - sk] = lambda.sqrt() * if by_degree { d * d } else { 1.0 };
                }
                rows.extend(row);
            }
        }
        rows
    }

    /// Builds and factors the design of `block` for these pair weights (`None`: all 1).
    pub(crate) fn design(
        &self,
        block: &Block,
        method: Method,
        weights: Option<&[f64]>,
        ridge: Option<(f64, bool)>,
        solver: Solver,
    ) -> Result<Design, FitError> {
        let (k, r, ncols) = (self.k, self.r, block.ncols);
        let reduced = method == Method::Difference;
        let sqrt_w: Option<Vec<f64>> = weights.map(|w| w.iter().map(|x| x.sqrt()).collect());
        let mut reductions = Vec::new();
        // one reduction for all frames when the weights are uniform
        let mut rows = self.rows(block, reduced, sqrt_w.as_deref(), &mut reductions);
        let per_frame = rows.per_frame();
        let ridge_rows = self.ridge_rows(block, ridge);
        let numerical = |e: &dyn std::fmt::Debug| FitError::Numerical(format!("{e:?}"));
        // the frames' rows and basis values, `frames` at a time
        let mut emit = |frames: &[usize], buf: &mut Vec<f64>, phi: &mut Vec<f64>| {
            if reduced {
                self.basis_of_frames(frames, phi);
            }
            for (fi, &f) in frames.iter().enumerate() {
                rows.emit(
                    f,
                    phi.get(fi * k * r..(fi + 1) * k * r).unwrap_or(&[]),
                    buf,
                    &mut reductions,
                );
            }
        };
        let fold_grams = std::cell::OnceCell::new();
        let (factor, singular_values, n) = match solver {
            Solver::Qr => {
                let mut qr = TallQr::new(ncols, block.frames.len() * per_frame + ridge_rows.len() / ncols);
                // the next block's rows are built while this one is factored (on another
                // thread when there is one): the same rows, pushed in the same order
                let per_chunk = DESIGN_BLOCK.div_ceil(per_frame);
                let chunks: Vec<&[usize]> = block.frames.chunks(per_chunk).collect();
                // with uniform weights (the design the covariance will use), the jackknife
                // folds' Gram matrices from the same rows, on the thread that builds them
                let mut grams = weights
                    .is_none()
                    .then(|| FoldGrams::new(block.frames.len(), per_frame, ncols));
                let (mut cur, mut next) = (
                    Vec::with_capacity(DESIGN_BLOCK * ncols),
                    Vec::with_capacity(DESIGN_BLOCK * ncols),
                );
                let mut phi = Vec::new();
                if let Some(first) = chunks.first() {
                    emit(first, &mut cur, &mut phi);
                    if let Some(g) = &mut grams {
                        g.add(0, &cur);
                    }
                }
                for i in 0..chunks.len() {
                    next.clear();
                    let following = chunks.get(i + 1);
                    let (pushed, ()) = rayon::join(
                        || qr.push(&cur),
                        || {
                            if let Some(c) = following {
                                emit(c, &mut next, &mut phi);
                                if let Some(g) = &mut grams {
                                    g.add((i + 1) * per_chunk, &next);
                                }
                            }
                        },
                    );
                    pushed.map_err(FitError::spill)?;
                    std::mem::swap(&mut cur, &mut next);
                }
                qr.push(&ridge_rows).map_err(FitError::spill)?;
                if let Some(g) = grams {
                    let _ = fold_grams.set(g.finish());
                }
                let sv = qr.r().singular_values().map_err(|e| numerical(&e))?;
                let n = qr.rows();
                (Factor::Qr(qr), sv, n)
            }
            Solver::Svd => {
                let mut buf = Vec::with_capacity(block.frames.len() * per_frame * ncols + ridge_rows.len());
                emit(&block.frames, &mut buf, &mut Vec::new());
                buf.extend_from_slice(&ridge_rows);
                let n = buf.len() / ncols;
                let svd = faer::MatRef::from_row_major_slice(&buf, n, ncols)
                    .thin_svd()
                    .map_err(|e| numerical(&e))?;
                let s: Vec<f64> = svd.S().column_vector().iter().copied().collect();
                let factor = Factor::Svd {
                    u: svd.U().to_owned(),
                    s: s.clone(),
                    v: svd.V().to_owned(),
                };
                (factor, s, n)
            }
        };
        debug_assert_eq!(n, block.frames.len() * per_frame + ridge_rows.len() / ncols);
        Ok(Design {
            factor,
            singular_values,
            reductions,
            sqrt_w,
            rows: n,
            fold_grams,
        })
    }
}

/// Frames of [`Prepared::cross_products`] at a time.
const CROSS_FRAMES: usize = 2048;

impl Prepared {
    /// `AᵀW J` (`columns × 3n`, three columns a target) of `n` sparse pair-level columns
    /// `J` at once, `entries(f, pi, out)` writing the non-zero `(column, value)` of pair `pi`
    /// of frame `f`, over the pairs' *unreduced* rows (difference rows: `φ(u_j) − φ(u_i)`,
    /// which the reduction leaves unchanged, as [`Prepared::scores`]; gradient rows as they
    /// are), with the pair weights `weights` (none: all 1); ridge rows have no `J`.
    /// Difference rows are summed per sensor first (`Σ_pairs ±w J` on each of a frame's
    /// sensors), so the product is one matrix product `Φᵀ H` of the sensors' basis values
    /// with those sums, `CROSS_FRAMES` frames at a time, in parallel, summed in their order
    /// (the same bits on any number of threads).
    pub(crate) fn cross_products(
        &self,
        block: &Block,
        method: Method,
        weights: Option<&[f64]>,
        n: usize,
        entries: impl Fn(usize, usize, &mut Vec<(usize, Vec3)>) + Sync,
    ) -> Mat<f64> {
        let (k, r, np, ncols) = (self.k, self.r, self.npairs(), block.ncols);
        let reduced = method == Method::Difference;
        let per_frame = if reduced { k } else { np };
        let w = |f: usize, pi: usize| weights.map_or(1.0, |w| w[f * np + pi]);
        // `Φᵀ` and `Hᵀ` of a chunk of frames, one contiguous column a row of the design;
        // the chunks in parallel, summed in their order (the same bits on any threads)
        let chunk = |frames: &[usize]| {
            let mut rows = self.unweighted_gradient_rows(block);
            let (mut phi, mut buf, mut e) = (Vec::new(), vec![0.0; np * ncols], Vec::new());
            let nrows = frames.len() * per_frame;
            let (mut ut, mut ht) = (vec![0.0; nrows * ncols], vec![0.0; nrows * 3 * n]);
            if reduced {
                self.basis_of_frames(frames, &mut phi);
            }
            for (fi, &f) in frames.iter().enumerate() {
                if reduced {
                    for s in 0..k {
                        let z = self.zone(f * k + s);
                        let (off, sk) = (block.offset[z].expect("zone in block"), block.skip[z]);
                        let row = fi * k + s;
                        let ph = &phi[row * r + sk..(row + 1) * r];
                        ut[row * ncols + off..row * ncols + off + r - sk].copy_from_slice(ph);
                    }
                } else {
                    buf.iter_mut().for_each(|x| *x = 0.0);
                    rows.emit_gradients(f, &mut buf);
                    ut[fi * np * ncols..(fi + 1) * np * ncols].copy_from_slice(&buf);
                }
                for (pi, pr) in self.pairs.iter().enumerate() {
                    entries(f, pi, &mut e);
                    let wp = w(f, pi);
                    let targets: &[(usize, f64)] = if reduced {
                        &[(fi * k + pr.i, -wp), (fi * k + pr.j, wp)]
                    } else {
                        &[(fi * np + pi, wp)]
                    };
                    for &(row, sign) in targets {
                        let h = &mut ht[row * 3 * n..(row + 1) * 3 * n];
                        for &(col, v) in &e {
                            for c in 0..3 {
                                h[3 * col + c] += sign * v[c];
                            }
                        }
                    }
                }
            }
            let mut g = Mat::<f64>::zeros(ncols, 3 * n);
            faer::linalg::matmul::matmul(
                g.as_mut(),
                faer::Accum::Replace,
                faer::MatRef::from_column_major_slice(&ut, ncols, nrows),
                faer::MatRef::from_column_major_slice(&ht, 3 * n, nrows).transpose(),
                1.0,
                faer::Par::Seq,
            );
            g
        };
        let parts: Vec<Mat<f64>> = block.frames.par_chunks(CROSS_FRAMES).map(chunk).collect();
        let mut g = Mat::<f64>::zeros(ncols, 3 * n);
        for part in parts {
            g += part;
        }
        g
    }

    /// The scores `Σ w · rowᵀ y` of a block's frames at residual targets `y` (pair weights
    /// `weights`, none: all 1), summed over `per_block` consecutive frames at a time:
    /// `columns × 3` values per time block. For difference rows they are those of the
    /// pairs' unreduced rows `φ(u_j) − φ(u_i)`, which the reduction leaves unchanged
    /// (`(√W Δ)ᵀ P = (√W Δ)ᵀ` for `P` the projection on its range).
    pub(crate) fn scores(
        &self,
        block: &Block,
        method: Method,
        weights: Option<&[f64]>,
        y: &[Vec3],
        per_block: usize,
    ) -> Vec<Vec<[f64; 3]>> {
        let (k, r, np, ncols) = (self.k, self.r, self.npairs(), block.ncols);
        let w = |f: usize, pi: usize| weights.map_or(1.0, |w| w[f * np + pi]);
        // the time blocks in parallel, each summed in its own order
        block
            .frames
            .par_chunks(per_block.max(1))
            .map(|frames| {
                if method == Method::Difference {
                    // per component, the columns' sums (`gc[c][column]`), each summed over
                    // the sensors in their order; the basis 1,024 frames at a time
                    let mut gc = [vec![0.0; ncols], vec![0.0; ncols], vec![0.0; ncols]];
                    let (mut phi, mut h) = (Vec::new(), vec![[0.0; 3]; k]);
                    for part in frames.chunks(SCORE_FRAMES) {
                        self.basis_of_frames(part, &mut phi);
                        for (pf, &f) in part.iter().enumerate() {
                            let yf = &y[f * np..(f + 1) * np];
                            h.iter_mut().for_each(|x| *x = [0.0; 3]);
                            for (pi, pr) in self.pairs.iter().enumerate() {
                                for c in 0..3 {
                                    h[pr.i][c] -= w(f, pi) * yf[pi][c];
                                    h[pr.j][c] += w(f, pi) * yf[pi][c];
                                }
                            }
                            for (s, hs) in h.iter().enumerate() {
                                let z = self.zone(f * k + s);
                                let (off, sk) = (block.offset[z].expect("zone in block"), block.skip[z]);
                                let ph = &phi[(pf * k + s) * r + sk..(pf * k + s + 1) * r];
                                for (gcc, &hc) in gc.iter_mut().zip(hs) {
                                    for (a, &p) in gcc[off..off + r - sk].iter_mut().zip(ph) {
                                        *a += p * hc;
                                    }
                                }
                            }
                        }
                    }
                    return (0..ncols).map(|t| [gc[0][t], gc[1][t], gc[2][t]]).collect();
                }
                let mut rows = self.unweighted_gradient_rows(block);
                let mut buf = vec![0.0; np * ncols];
                let mut g = vec![[0.0; 3]; ncols];
                for &f in frames {
                    let yf = &y[f * np..(f + 1) * np];
                    buf.iter_mut().for_each(|x| *x = 0.0);
                    rows.emit_gradients(f, &mut buf);
                    for (pi, row) in buf.chunks_exact(ncols).enumerate() {
                        for (gt, a) in g.iter_mut().zip(row) {
                            for c in 0..3 {
                                gt[c] += w(f, pi) * a * yf[pi][c];
                            }
                        }
                    }
                }
                g
            })
            .collect()
    }
}

impl Prepared {
    /// The Gram matrix `A_fᵀ A_f` (`columns²` values, row-major) of each fold's rows of the
    /// block's design (the same rows [`Prepared::design`] factors, for these pair weights).
    pub(crate) fn fold_grams(
        &self,
        block: &Block,
        method: Method,
        weights: Option<&[f64]>,
        folds: &[&[usize]],
    ) -> Vec<Vec<f64>> {
        let (k, r, n) = (self.k, self.r, block.ncols);
        let reduced = method == Method::Difference;
        let sqrt_w: Option<Vec<f64>> = weights.map(|w| w.iter().map(|x| x.sqrt()).collect());
        // the folds in parallel, each summed in its own order: the same bits on any threads
        folds
            .par_iter()
            .map(|frames| {
                let mut scratch = Vec::new();
                let mut rows = self.rows(block, reduced, sqrt_w.as_deref(), &mut scratch);
                let (mut buf, mut phi) = (Vec::new(), Vec::new());
                let mut g = vec![0.0; n * n];
                for chunk in frames.chunks(DESIGN_BLOCK.div_ceil(rows.per_frame())) {
                    buf.clear();
                    if reduced {
                        self.basis_of_frames(chunk, &mut phi);
                    }
                    for (fi, &f) in chunk.iter().enumerate() {
                        scratch.clear();
                        rows.emit(
                            f,
                            phi.get(fi * k * r..(fi + 1) * k * r).unwrap_or(&[]),
                            &mut buf,
                            &mut scratch,
                        );
                    }
                    pulp::Arch::new().dispatch(Syrk {
                        rows: &buf,
                        n,
                        g: &mut g,
                    });
                }
                lower_from_upper(&mut g, n);
                g
            })
            .collect()
    }
}

/// The jackknife folds' Gram matrices (`fold_len` frames each, in the block's order)
/// summed as the design's rows are built: the rows of [`Prepared::fold_grams`], added by
/// the same kernel in the same order, so the same bits.
struct FoldGrams {
    per_fold: usize,
    /// Values of a frame's rows.
    frame_values: usize,
    n: usize,
    grams: Vec<Vec<f64>>,
}

impl FoldGrams {
    fn new(frames: usize, per_frame: usize, n: usize) -> FoldGrams {
        let per_fold = fold_len(frames);
        FoldGrams {
            per_fold,
            frame_values: per_frame * n,
            n,
            grams: vec![vec![0.0; n * n]; frames.div_ceil(per_fold)],
        }
    }

    /// The rows of the block's frames from position `start` on.
    fn add(&mut self, start: usize, rows: &[f64]) {
        let end = start + rows.len() / self.frame_values;
        let mut at = start;
        while at < end {
            let fold = at / self.per_fold;
            let to = ((fold + 1) * self.per_fold).min(end);
            pulp::Arch::new().dispatch(Syrk {
                rows: &rows[(at - start) * self.frame_values..(to - start) * self.frame_values],
                n: self.n,
                g: &mut self.grams[fold],
            });
            at = to;
        }
    }

    fn finish(mut self) -> Vec<Vec<f64>> {
        for g in &mut self.grams {
            lower_from_upper(g, self.n);
        }
        self.grams
    }
}

/// The lower triangle of `g` (`n × n`, row-major) from its upper.
fn lower_from_upper(g: &mut [f64], n: usize) {
    for a in 0..n {
        for b in 0..a {
            g[a * n + b] = g[b * n + a];
        }
    }
}

/// `G += Σ_rows rᵀ r`, the upper triangle (rows of `n` values), in vectors of the
/// processor's width (as the QR's kernels).
struct Syrk<'a> {
    rows: &'a [f64],
    n: usize,
    g: &'a mut [f64],
}

impl pulp::WithSimd for Syrk<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let n = self.n;
        for row in self.rows.chunks_exact(n) {
            for (a, &ra) in row.iter().enumerate() {
                if ra != 0.0 {
                    crate::fit::qr::axpys(simd, [ra], &row[a..], [&mut self.g[a * n + a..(a + 1) * n]]);
                }
            }
        }
    }
}

impl Design {
    /// The triangular factor `R` of the design (`RᵀR = AᵀA`, ridge rows included).
    pub(crate) fn r_factor(&self) -> Mat<f64> {
        match &self.factor {
            Factor::Qr(qr) => qr.r(),
            Factor::Svd { s, v, .. } => {
                // R of diag(s) Vᵀ: the same Gram matrix V S² Vᵀ
                let n = v.nrows();
                let mut rows = vec![0.0; s.len() * n];
                for (i, si) in s.iter().enumerate() {
                    for j in 0..n {
                        rows[i * n + j] = si * v[(j, i)];
                    }
                }
                // n × n values, never spilled: no file to fail
                let mut qr = TallQr::with_spill(n, s.len(), usize::MAX);
                qr.push(&rows).expect("in memory: no file to fail");
                qr.r()
            }
        }
    }

    /// The least-squares solution for each column of `b`; the error is the temporary
    /// file's, when the Householder vectors spilled.
    pub(crate) fn solve(&self, b: &Mat<f64>) -> Result<Mat<f64>, FitError> {
        match &self.factor {
            Factor::Qr(qr) => qr.solve(b).map_err(FitError::spill),
            Factor::Svd { u, s, v } => {
                let smax = s.iter().cloned().fold(0.0, f64::max);
                let mut x = Mat::<f64>::zeros(v.nrows(), b.ncols());
                for (i, &si) in s.iter().enumerate() {
                    if si <= 1e-12 * smax {
                        continue;
                    }
                    for c in 0..b.ncols() {
                        let dot: f64 = (0..u.nrows()).map(|r| u[(r, i)] * b[(r, c)]).sum();
                        for j in 0..v.nrows() {
                            x[(j, c)] += v[(j, i)] * dot / si;
                        }
                    }
                }
                Ok(x)
            }
        }
    }

    pub(crate) fn rank(&self) -> usize {
        let smax = self.singular_values.iter().cloned().fold(0.0, f64::max);
        self.singular_values.iter().filter(|&&x| x > 1e-10 * smax).count()
    }
}
