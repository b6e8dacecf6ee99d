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
use rayon::prelude::*;

use crate::common::geometry::Vec3;
use crate::fit::data::FitError;
use crate::fit::design::Design;
use crate::fit::field::Target;
use crate::fit::prepare::fold_len;
use crate::fit::stage::stage_ridge;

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

/// The extra columns of one stage's linearisation, pair by pair.
struct Columns<'a> {
    pairs: &'a [crate::common::object::Pair],
    k: usize,
    /// The stations' columns (0 without them).
    ms: usize,
    /// The first sensor-term column.
    base: usize,
    lin: &'a Linear<'a>,
    /// The stage's sensor-term columns per sensor.
    beta: Option<&'a [[Vec3; COMPONENTS]]>,
    /// The sensor terms' columns are each station's trace (the position stage).
    traces: bool,
}

impl Columns<'_> {
    /// The non-zero extra columns on pair `pi` of frame `f`, as `(column, value)` in
    /// ascending columns: the stations' `(δ_si − δ_sj) M e_c`, the twist's, and the sensor
    /// terms' `(δ_sj − δ_si) β_k(s)` (the field's difference form; in the position stage one
    /// a station, its trace direction `(β_xx + β_yy + β_zz)/√3`).
    fn entries(&self, f: usize, pi: usize, out: &mut Vec<(usize, Vec3)>) {
        out.clear();
        let (np, k) = (self.pairs.len(), self.k);
        let i = f * np + pi;
        let pr = &self.pairs[pi];
        if self.ms > 0 {
            for (s, sign) in [(pr.i, 1.0), (pr.j, -1.0)] {
                if s > 0 {
                    for c in 0..3 {
                        out.push((3 * (s - 1) + c, self.lin.slopes[i].column(c) * sign));
                    }
                }
            }
        }
        if let Some(t) = self.lin.twist {
            out.push((self.ms, t[i]));
        }
        if let Some(beta) = self.beta {
            for (s, sign) in [(pr.i, -1.0), (pr.j, 1.0)] {
                let b = &beta[f * k + s];
                if self.traces {
                    out.push((self.base + s, (b[0] + b[1] + b[2]) * (sign / 3f64.sqrt())));
                } else {
                    for (kk, bk) in b.iter().enumerate() {
                        out.push((self.base + COMPONENTS * s + kk, bk * sign));
                    }
                }
            }
        }
    }
}

impl Joint<'_> {
    pub(super) fn schur(&self, which: Target, designs: &[Design], lin: &Linear) -> Result<Schur, FitError> {
        let np = self.prep.npairs();
        let m = self.m(which);
        let ridge = stage_ridge(self.params, which);
        let method = self.params.method;
        let mine = match which {
            Target::Orientation => &self.coefs.q,
            Target::Position => &self.coefs.p,
        };
        // the upper triangle, row-major (the entries come in ascending columns)
        let mut upper = vec![0.0; m * m];
        let mut g = vec![0.0; m];
        let mut x = Vec::with_capacity(self.blocks.len());
        let mut schur_terms = vec![0.0; m * m];
        let columns = Columns {
            pairs: &self.prep.pairs,
            k: self.prep.k,
            ms: self.ms(),
            base: self.base(which),
            lin,
            beta: self
                .beta
                .as_ref()
                .filter(|_| self.term_columns)
                .map(|b| &b[usize::from(which == Target::Position)][..]),
            traces: which == Target::Position,
        };
        for (b, d) in self.blocks.iter().zip(designs) {
            if m == 0 {
                // every extra parameter held: the targets' response alone
                let sol = d.solve(&self.prep.rhs(d, b, method, lin.y, ridge, mine))?;
                x.push(BlockSolve {
                    y: sol,
                    cols: Vec::new(),
                    fold_scores: Vec::new(),
                });
                continue;
            }
            // the full-space products over the block's pairs, fold by fold in parallel,
            // summed in the folds' order (the same bits on any number of threads)
            let per = fold_len(b.frames.len());
            let folds: Vec<(Vec<f64>, Vec<f64>)> = b
                .frames
                .par_chunks(per)
                .map(|frames| {
                    let (mut up, mut gf, mut e) = (vec![0.0; m * m], vec![0.0; m], Vec::new());
                    for &f in frames {
                        for pi in 0..np {
                            let i = f * np + pi;
                            let (w, yy) = (lin.weights[i], lin.y[i]);
                            columns.entries(f, pi, &mut e);
                            for (a, &(ca, va)) in e.iter().enumerate() {
                                gf[ca] += w * va.dot(&yy);
                                let wa = va * w;
                                let row = &mut up[ca * m..(ca + 1) * m];
                                for &(cb, vb) in &e[a..] {
                                    row[cb] += wa.dot(&vb);
                                }
                            }
                        }
                    }
                    (up, gf)
                })
                .collect();
            let mut fold_scores = Vec::with_capacity(folds.len());
            for (up, gf) in folds {
                upper.iter_mut().zip(&up).for_each(|(a, b)| *a += b);
                g.iter_mut().zip(&gf).for_each(|(a, b)| *a += b);
                fold_scores.push(gf);
            }
            // the field's responses: the targets' through the factorisation, the
            // columns' from their cross products and the triangular factor
            let sol = d.solve(&self.prep.rhs(d, b, method, lin.y, ridge, mine))?;
            let r = d.r_factor();
            let ry = &r * &sol;
            let cross = self.prep.cross_products(b, method, Some(lin.weights), m, |f, pi, out| {
                columns.entries(f, pi, out)
            });
            let z = solve_upper_transposed(&r, cross);
            for a in 0..m {
                g[a] -= dot3(&z, &ry, 3 * a, 0);
                for bb in a..m {
                    schur_terms[a * m + bb] += dot3(&z, &z, 3 * a, 3 * bb);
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
        let s = DMatrix::from_fn(m, m, |a, bb| {
            let (lo, hi) = (a.min(bb), a.max(bb));
            upper[lo * m + hi] - schur_terms[lo * m + hi]
        });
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
