//! The right-hand sides of a stage's least-squares problems for its targets: each frame's
//! difference rows (its pairs' targets combined by the design's reductions) or gradient
//! rows, weighted, then the ridge's rows. Built in parallel chunks of frames, each row
//! computed alone: the same bits on any number of threads.

use faer::Mat;
use rayon::prelude::*;

use crate::common::geometry::Vec3;
use crate::fit::config::Method;
use crate::fit::design::{Coefs, Design};
use crate::fit::prepare::{Block, Prepared};

/// Frames whose right-hand side rows one task computes.
const RHS_FRAMES: usize = 8192;

impl Prepared {
    /// The right-hand sides for these targets (with ridge also the current coefficients:
    /// the penalty is on the total coefficient while the solve is for an increment).
    pub(crate) fn rhs(
        &self,
        d: &Design,
        block: &Block,
        method: Method,
        targets: &[Vec3],
        ridge: Option<(f64, bool)>,
        coefs: &Coefs,
    ) -> Mat<f64> {
        let (r, np) = (self.r, self.npairs());
        let mut b = Mat::<f64>::zeros(d.rows, 3);
        // the design's parts the tasks read (its jackknife's cell is not shared)
        let (reductions, sqrt_w) = (&d.reductions, d.sqrt_w.as_deref());
        let sw = |f: usize, pi: usize| sqrt_w.map_or(1.0, |s| s[f * np + pi]);
        let reduced = method == Method::Difference;
        // frame `fi`'s reduction: one for all frames when the weights are uniform
        let reduction = |fi: usize| &reductions[if sqrt_w.is_none() { 0 } else { fi }];
        let rows_of = |fi: usize| if reduced { reduction(fi).len() } else { np };
        // the frames' rows in parallel chunks of frames, each row computed alone (the same
        // bits on any number of threads), into the three columns' disjoint ranges
        let mut tasks = Vec::new();
        let mut row = 0;
        {
            let mut cols: Vec<&mut [f64]> = b
                .col_iter_mut()
                .map(|c| c.try_as_col_major_mut().expect("contiguous column").as_slice_mut())
                .collect();
            for (ci, frames) in block.frames.chunks(RHS_FRAMES).enumerate() {
                let first = ci * RHS_FRAMES;
                let n: usize = (first..first + frames.len()).map(rows_of).sum();
                let mut mine = Vec::with_capacity(3);
                for c in cols.iter_mut() {
                    let (head, tail) = std::mem::take(c).split_at_mut(n);
                    mine.push(head);
                    *c = tail;
                }
                tasks.push((first, frames, mine));
                row += n;
            }
        }
        tasks.into_par_iter().for_each(|(first, frames, mut out)| {
            let mut at = 0;
            for (k, &f) in frames.iter().enumerate() {
                let y = &targets[f * np..(f + 1) * np];
                if reduced {
                    for qrow in reduction(first + k) {
                        let mut a = [0.0; 3];
                        for (pi, v) in y.iter().enumerate() {
                            let w = qrow[pi] * sw(f, pi);
                            for c in 0..3 {
                                a[c] += w * v[c];
                            }
                        }
                        for c in 0..3 {
                            out[c][at] = a[c];
                        }
                        at += 1;
                    }
                } else {
                    for (pi, v) in y.iter().enumerate() {
                        let w = sw(f, pi);
                        for c in 0..3 {
                            out[c][at] = w * v[c];
                        }
                        at += 1;
                    }
                }
            }
        });
        if let Some((lambda, by_degree)) = ridge {
            for &z in &block.zones {
                for t in block.skip[z]..r {
                    if t > 0 {
                        let dg = self.basis.term_degree(t) as f64;
                        let w = lambda.sqrt() * if by_degree { dg * dg } else { 1.0 };
                        for c in 0..3 {
                            b[(row, c)] = -w * coefs[z][t][c];
                        }
                    }
                    row += 1;
                }
            }
        }
        b
    }
}
