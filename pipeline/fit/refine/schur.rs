//! The Schur complement of the extra columns (the stations', the twist's, the sensor
//! terms') over each block's field (`fit::refine`): the full-space products of the columns
//! over the pairs, and the field's least-squares responses to them.
//!
//! The responses `X_k = (AᵀWA)⁻¹ AᵀW J_k` come from the cross products `AᵀW J` (one matrix
//! product over the sensors' basis values, `Prepared::cross_products`) and two triangular
//! solves with the design's `R` (`RᵀR = AᵀWA`, ridge rows included): `Z = R⁻ᵀ AᵀWJ`, `X =
//! R⁻¹ Z`, and `(RX_a)ᵀ(RX_b) = Z_aᵀ Z_b`. The targets' own response goes through the
//! factorisation as in the plain fit. The cost is one product of the basis values with all
//! the columns, where applying the reflections to every column cost as much again per
//! column.

use faer::Mat;
use nalgebra::{DMatrix, Matrix3};

use crate::common::geometry::Vec3;
use crate::fit::data::FitError;
use crate::fit::design::Design;
use crate::fit::field::Target;
use crate::fit::stage::stage_ridge;
use crate::fit::uncertainty::FOLDS;

use super::Joint;
use super::sensors::COMPONENTS;

/// Per block, the field's least-squares responses: to the targets (`y`) and to each
/// extra column; and the block's folds' column scores `J_fᵀ W y_f`.
pub(crate) struct BlockSolve {
    pub(crate) y: Mat<f64>,
    pub(crate) cols: Vec<Mat<f64>>,
    pub(crate) fold_scores: Vec<Vec<f64>>,
}

/// The Schur complement of the extra columns over every block's field.
pub(crate) struct Schur {
    pub(crate) s: DMatrix<f64>,
    pub(crate) g: Vec<f64>,
    pub(crate) x: Vec<BlockSolve>,
}

/// What a linearisation's columns are made of: the targets' slopes along the stations,
/// the twist's column (position stage).
pub(crate) struct Linear<'a> {
    pub(crate) y: &'a [Vec3],
    pub(crate) slopes: &'a [Matrix3<f64>],
    pub(crate) weights: &'a [f64],
    pub(crate) twist: Option<&'a [Vec3]>,
}

impl Joint<'_> {
    /// The non-zero extra columns on pair `pi` of frame `f` (global pair index `i`), as
    /// `(column, value)`: the stations' `(δ_si − δ_sj) M e_c`, the twist's, and the sensor
    /// terms' `(δ_sj − δ_si) β_k(s)` (the field's difference form).
    fn entries(&self, which: Target, lin: &Linear, f: usize, pi: usize, out: &mut Vec<(usize, Vec3)>) {
        out.clear();
        let (np, k) = (self.prep.npairs(), self.prep.k);
        let i = f * np + pi;
        let pr = &self.prep.pairs[pi];
        let ms = self.ms();
        if ms > 0 {
            for (s, sign) in [(pr.i, 1.0), (pr.j, -1.0)] {
                if s > 0 {
                    for c in 0..3 {
                        out.push((3 * (s - 1) + c, lin.slopes[i].column(c) * sign));
                    }
                }
            }
        }
        if let Some(t) = lin.twist {
            out.push((ms, t[i]));
        }
        if let Some(beta) = &self.beta {
            let beta = &beta[usize::from(which == Target::Position)];
            let base = self.base(which);
            for (s, sign) in [(pr.i, -1.0), (pr.j, 1.0)] {
                let b = &beta[f * k + s];
                for (kk, bk) in b.iter().enumerate() {
                    out.push((base + COMPONENTS * s + kk, bk * sign));
                }
            }
        }
    }

    pub(super) fn schur(&self, which: Target, designs: &[Design], lin: &Linear) -> Result<Schur, FitError> {
        let np = self.prep.npairs();
        let m = self.m(which);
        let ridge = stage_ridge(self.params, which);
        let method = self.params.method;
        let mine = match which {
            Target::Orientation => &self.coefs.q,
            Target::Position => &self.coefs.p,
        };
        let mut s = DMatrix::zeros(m, m);
        let mut g = vec![0.0; m];
        let mut x = Vec::with_capacity(self.blocks.len());
        let mut e = Vec::new();
        for (b, d) in self.blocks.iter().zip(designs) {
            // the full-space products over the block's pairs
            let per = b.frames.len().div_ceil(FOLDS).max(1);
            let mut fold_scores = vec![vec![0.0; m]; b.frames.len().div_ceil(per)];
            for (fi, &f) in b.frames.iter().enumerate() {
                for pi in 0..np {
                    let i = f * np + pi;
                    let (w, yy) = (lin.weights[i], lin.y[i]);
                    self.entries(which, lin, f, pi, &mut e);
                    for (a, &(ca, va)) in e.iter().enumerate() {
                        let gy = w * va.dot(&yy);
                        g[ca] += gy;
                        fold_scores[fi / per][ca] += gy;
                        for &(cb, vb) in &e[a..] {
                            let v = w * va.dot(&vb);
                            s[(ca, cb)] += v;
                            if cb != ca {
                                s[(cb, ca)] += v;
                            }
                        }
                    }
                }
            }
            // the field's responses: the targets' through the factorisation, the
            // columns' from their cross products and the triangular factor
            let sol = d.solve(&self.prep.rhs(d, b, method, lin.y, ridge, mine));
            let r = d.r_factor();
            let ry = &r * &sol;
            let cross = self.prep.cross_products(b, method, Some(lin.weights), m, |f, out| {
                out.iter_mut().for_each(|v| *v = Vec3::zeros());
                let mut e = Vec::new();
                for pi in 0..np {
                    self.entries(which, lin, f, pi, &mut e);
                    for &(c, v) in &e {
                        out[pi * m + c] += v;
                    }
                }
            });
            let z = solve_upper_transposed(&r, cross);
            for a in 0..m {
                g[a] -= dot3(&z, &ry, 3 * a, 0);
                for bb in a..m {
                    let v = dot3(&z, &z, 3 * a, 3 * bb);
                    s[(a, bb)] -= v;
                    if bb != a {
                        s[(bb, a)] -= v;
                    }
                }
            }
            let cols = solve_upper(&r, z);
            x.push(BlockSolve {
                y: sol,
                cols: (0..m)
                    .map(|a| Mat::from_fn(cols.nrows(), 3, |i, c| cols[(i, 3 * a + c)]))
                    .collect(),
                fold_scores,
            });
        }
        Ok(Schur { s, g, x })
    }
}

/// `R⁻ᵀ B`, `R` upper triangular (forward substitution with `Rᵀ`), in place of `B`.
fn solve_upper_transposed(r: &Mat<f64>, mut b: Mat<f64>) -> Mat<f64> {
    let n = r.nrows();
    for c in 0..b.ncols() {
        for i in 0..n {
            let mut v = b[(i, c)];
            for l in 0..i {
                v -= r[(l, i)] * b[(l, c)];
            }
            b[(i, c)] = v / r[(i, i)];
        }
    }
    b
}

/// `R⁻¹ B`, `R` upper triangular (back substitution), in place of `B`.
fn solve_upper(r: &Mat<f64>, mut b: Mat<f64>) -> Mat<f64> {
    let n = r.nrows();
    for c in 0..b.ncols() {
        for i in (0..n).rev() {
            let mut v = b[(i, c)];
            for l in i + 1..n {
                v -= r[(i, l)] * b[(l, c)];
            }
            b[(i, c)] = v / r[(i, i)];
        }
    }
    b
}

/// `⟨a, b⟩` of two `rows × 3` blocks of columns (starting at column `ca` of `a`, `cb` of `b`).
fn dot3(a: &Mat<f64>, b: &Mat<f64>, ca: usize, cb: usize) -> f64 {
    (0..3)
        .map(|c| {
            a.col(ca + c)
                .iter()
                .zip(b.col(cb + c).iter())
                .map(|(x, y)| x * y)
                .sum::<f64>()
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_triangular_solves_invert_r_and_its_transpose() {
        let r = Mat::from_fn(4, 4, |i, j| if j >= i { 1.0 + (i + 2 * j) as f64 } else { 0.0 });
        let b = Mat::from_fn(4, 2, |i, j| (i * 3 + j) as f64 - 2.5);
        let x = solve_upper(&r, b.clone());
        let back = &r * &x;
        let z = solve_upper_transposed(&r, b.clone());
        let back_t = r.transpose() * &z;
        for i in 0..4 {
            for j in 0..2 {
                assert!((back[(i, j)] - b[(i, j)]).abs() < 1e-12);
                assert!((back_t[(i, j)] - b[(i, j)]).abs() < 1e-12);
            }
        }
    }
}
