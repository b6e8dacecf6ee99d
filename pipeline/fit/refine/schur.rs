//! The Schur complement of the stations' columns over each block's field
//! (`fit::refine`): the full-space products of the station columns over the pairs, and the
//! field's least-squares responses to them through the block's factorisation.

use faer::Mat;
use nalgebra::{DMatrix, Matrix3};

use crate::common::geometry::Vec3;
use crate::fit::data::FitError;
use crate::fit::design::Design;
use crate::fit::field::Target;
use crate::fit::stage::stage_ridge;
use crate::fit::uncertainty::FOLDS;

use super::Joint;

/// Per block, the field's least-squares responses: to the targets (`y`) and to each
/// station column; and the block's folds' station scores `J_fᵀ W y_f`.
pub(crate) struct BlockSolve {
    pub(crate) y: Mat<f64>,
    pub(crate) cols: Vec<Mat<f64>>,
    pub(crate) fold_scores: Vec<Vec<f64>>,
}

/// The Schur complement of the stations over every block's field.
pub(crate) struct Schur {
    pub(crate) s: DMatrix<f64>,
    pub(crate) g: Vec<f64>,
    pub(crate) x: Vec<BlockSolve>,
}

impl Joint<'_> {
    #[allow(clippy::too_many_arguments)]
    pub(super) fn schur(
        &self,
        which: Target,
        designs: &[Design],
        y: &[Vec3],
        slopes: &[Matrix3<f64>],
        weights: &[f64],
        twist: Option<&[Vec3]>,
        m: usize,
    ) -> Result<Schur, FitError> {
        let (np, k) = (self.prep.npairs(), self.prep.k);
        let ms = 3 * (k - 1);
        let ridge = stage_ridge(self.params, which);
        let method = self.params.method;
        let mine = match which {
            Target::Orientation => &self.coefs.q,
            Target::Position => &self.coefs.p,
        };
        let mut s = DMatrix::zeros(m, m);
        let mut g = vec![0.0; m];
        let mut x = Vec::with_capacity(self.blocks.len());
        for (b, d) in self.blocks.iter().zip(designs) {
            // the full-space products over the block's pairs
            let per = b.frames.len().div_ceil(FOLDS).max(1);
            let mut fold_scores = vec![vec![0.0; m]; b.frames.len().div_ceil(per)];
            for (fi, &f) in b.frames.iter().enumerate() {
                for (pi, pr) in self.prep.pairs.iter().enumerate() {
                    let i = f * np + pi;
                    let (mm, w, yy) = (&slopes[i], weights[i], y[i]);
                    let mty = mm.transpose() * yy;
                    let mtm = mm.transpose() * mm;
                    let tw = twist.map(|t| t[i]);
                    for (sa, sign_a) in [(pr.i, 1.0), (pr.j, -1.0)] {
                        if sa == 0 {
                            continue;
                        }
                        let ia = 3 * (sa - 1);
                        for c in 0..3 {
                            g[ia + c] += w * sign_a * mty[c];
                            fold_scores[fi / per][ia + c] += w * sign_a * mty[c];
                        }
                        for (sb, sign_b) in [(pr.i, 1.0), (pr.j, -1.0)] {
                            if sb == 0 {
                                continue;
                            }
                            let ib = 3 * (sb - 1);
                            for c in 0..3 {
                                for e in 0..3 {
                                    s[(ia + c, ib + e)] += w * sign_a * sign_b * mtm[(c, e)];
                                }
                            }
                        }
                        if let Some(t) = tw {
                            let mta = mm.transpose() * t;
                            for c in 0..3 {
                                s[(ia + c, ms)] += w * sign_a * mta[c];
                                s[(ms, ia + c)] += w * sign_a * mta[c];
                            }
                        }
                    }
                    if let Some(t) = tw {
                        s[(ms, ms)] += w * t.norm_squared();
                        g[ms] += w * t.dot(&yy);
                        fold_scores[fi / per][ms] += w * t.dot(&yy);
                    }
                }
            }
            // the field's responses, through the block's factorisation
            // every column's right-hand side in one pass: the targets, then the stations'
            // columns (`(δ_si − δ_sj) M e_c` on pair `(i, j)`), then the twist's
            let all = self.prep.rhs_many(
                d,
                b,
                method,
                m + 1,
                |f, out| {
                    for (pi, pr) in self.prep.pairs.iter().enumerate() {
                        let i = f * np + pi;
                        let o = &mut out[pi * (m + 1)..(pi + 1) * (m + 1)];
                        o[0] = y[i];
                        for (kk, v) in o[1..=ms].iter_mut().enumerate() {
                            let s = kk / 3 + 1;
                            let sign = f64::from(i8::from(pr.i == s) - i8::from(pr.j == s));
                            *v = slopes[i].column(kk % 3) * sign;
                        }
                        if let Some(t) = twist {
                            o[ms + 1] = t[i];
                        }
                    }
                },
                ridge,
                mine,
            );
            let sol = d.solve(&all);
            let rx = d.r_factor() * &sol;
            for a in 0..m {
                g[a] -= dot3(&rx, 3 * (a + 1), 0);
                for bb in 0..m {
                    s[(a, bb)] -= dot3(&rx, 3 * (a + 1), 3 * (bb + 1));
                }
            }
            let block = |slot: usize| Mat::from_fn(sol.nrows(), 3, |i, c| sol[(i, 3 * slot + c)]);
            x.push(BlockSolve {
                y: block(0),
                cols: (1..=m).map(block).collect(),
                fold_scores,
            });
        }
        Ok(Schur { s, g, x })
    }
}

/// `⟨a, b⟩` of two `rows × 3` blocks of columns of `m` (starting at columns `a`, `b`).
fn dot3(m: &Mat<f64>, a: usize, b: usize) -> f64 {
    (0..3)
        .map(|c| {
            m.col(a + c)
                .iter()
                .zip(m.col(b + c).iter())
                .map(|(x, y)| x * y)
                .sum::<f64>()
        })
        .sum()
}
