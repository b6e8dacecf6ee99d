//! One stage of the fit (orientation or position) on one block: Gauss–Newton on the
//! increments of the stage's field (METHOD.md 5.1–5.2), with Huber weights by IRLS and
//! ridge, keeping the previous iterate when the objective would increase, and recording
//! why it stopped.

use crate::common::geometry::Vec3;
use crate::fit::config::{FitParams, Method};
use crate::fit::data::{FitData, FitError};
use crate::fit::design::{Coefs, Design};
use crate::fit::field::{Target, field_values, targets};
use crate::fit::prepare::{Block, Prepared};
use crate::fit::uncertainty::block_covariance;
use crate::model::file::StageReport;
use crate::model::uncertainty::BlockCovariance;

pub(crate) fn huber_weights(res: &[f64], k: f64) -> Vec<f64> {
    let mut s = res.to_vec();
    s.sort_by(f64::total_cmp);
    let med = s[s.len() / 2].max(1e-300);
    let c = k * med;
    res.iter().map(|&r| if r <= c { 1.0 } else { c / r }).collect()
}

pub(crate) fn objective(y: &[Vec3], w: &[f64]) -> f64 {
    y.iter().zip(w).map(|(v, w)| w * v.norm_squared()).sum()
}

pub(crate) fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for v in values {
        s += v * v;
        n += 1;
    }
    (s / n.max(1) as f64).sqrt()
}

/// RMS of the stage's residuals over a block's frames, in reporting units (degrees or mm).
pub(crate) fn residual_rms(y: &[Vec3], frames: &[usize], np: usize, which: Target) -> f64 {
    let of = frames.iter().flat_map(|&f| &y[f * np..(f + 1) * np]);
    match which {
        Target::Orientation => rms(of.map(|v| (2.0 * v.norm().min(1.0).asin()).to_degrees())),
        Target::Position => rms(of.map(|v| v.norm())),
    }
}

/// Fixes the reference zone's constant so that its field is zero at its centre. The other
/// zones' constants were solved relative to it, so they move by the same amount: a common
/// constant is exactly what the pairs cannot see, and the offsets between zones are kept.
pub(crate) fn fix_constants(prep: &Prepared, block: &Block, coefs: &mut Coefs) {
    let zero = prep.basis.at_zero();
    let z0 = block.zones[0];
    for c in 0..3 {
        let wanted = -(1..prep.r).map(|t| coefs[z0][t][c] * zero[t]).sum::<f64>();
        let shift = wanted - coefs[z0][0][c];
        for &z in &block.zones {
            coefs[z][0][c] += shift;
        }
    }
}

/// The ridge's penalty on a block's coefficients `c` (`(λ, by degree)`; none: 0).
pub(crate) fn penalty(prep: &Prepared, block: &Block, ridge: Option<(f64, bool)>, c: &Coefs) -> f64 {
    let Some((lambda, by_degree)) = ridge else {
        return 0.0;
    };
    let mut sum = 0.0;
    for &z in &block.zones {
        for t in 1..prep.r {
            let d = prep.basis.term_degree(t) as f64;
            let w = if by_degree { d * d } else { 1.0 };
            sum += lambda * w * w * (c[z][t][0].powi(2) + c[z][t][1].powi(2) + c[z][t][2].powi(2));
        }
    }
    sum
}

/// The ridge of a stage's field: `(λ, by degree)`.
pub(crate) fn stage_ridge(params: &FitParams, which: Target) -> Option<(f64, bool)> {
    params.ridge.map(|r| {
        let lambda = match which {
            Target::Orientation => r.orientation,
            Target::Position => r.position,
        };
        (lambda, r.degree_weighted)
    })
}

/// The coefficients of both fields, zone by zone.
pub(crate) struct FieldCoefs {
    pub(crate) q: Coefs,
    pub(crate) p: Coefs,
}

/// What a stage holds fixed while it iterates.
struct Stage<'a> {
    prep: &'a Prepared,
    data: &'a FitData,
    block: &'a Block,
    which: Target,
    params: &'a FitParams,
    /// `(λ, by degree)` of this stage's field.
    ridge: Option<(f64, bool)>,
    /// The rotations' field, for the position stage (which does not change it).
    fixed_vq: Option<Vec<Vec3>>,
    /// A reused buffer of field values.
    field: Vec<Vec3>,
}

impl Stage<'_> {
    /// The residual targets at coefficients `q` and `p`; `None` when `|f_q| ≥ 1` somewhere.
    fn targets_at(&mut self, q: &Coefs, p: &Coefs, out: &mut Vec<Vec3>) -> Option<()> {
        match &self.fixed_vq {
            Some(vq) => {
                field_values(self.prep, p, &mut self.field);
                targets(self.prep, self.data, self.which, vq, &self.field, out)
            }
            None => {
                field_values(self.prep, q, &mut self.field);
                targets(self.prep, self.data, self.which, &self.field, &[], out)
            }
        }
    }

    /// This stage's coefficients.
    fn mine(&self, c: &FieldCoefs) -> Coefs {
        match self.which {
            Target::Orientation => c.q.clone(),
            Target::Position => c.p.clone(),
        }
    }

    fn penalty(&self, c: &Coefs) -> f64 {
        penalty(self.prep, self.block, self.ridge, c)
    }

    fn objective_of(&self, y: &[Vec3], w: &[f64], c: &Coefs) -> f64 {
        let np = self.prep.npairs();
        self.block
            .frames
            .iter()
            .map(|&f| match w.is_empty() {
                // uniform: `1 · |y|²` is `|y|²`, the same bits
                true => y[f * np..(f + 1) * np].iter().map(|v| v.norm_squared()).sum(),
                false => objective(&y[f * np..(f + 1) * np], &w[f * np..(f + 1) * np]),
            })
            .sum::<f64>()
            + self.penalty(c)
    }

    /// Huber's weights for these residuals, when the loss is robust.
    fn reweight(&self, y: &[Vec3], w: &mut [f64]) {
        let Some(k) = self.params.huber_k else { return };
        let np = self.prep.npairs();
        let norms: Vec<f64> = self
            .block
            .frames
            .iter()
            .flat_map(|&f| y[f * np..(f + 1) * np].iter().map(|v| v.norm()))
            .collect();
        let hw = huber_weights(&norms, k);
        for (i, &f) in self.block.frames.iter().enumerate() {
            w[f * np..(f + 1) * np].copy_from_slice(&hw[i * np..(i + 1) * np]);
        }
    }

    /// The design of these weights (`None`: uniform).
    fn design(&self, weights: Option<&[f64]>) -> Result<Design, FitError> {
        self.prep
            .design(self.block, self.params.method, weights, self.ridge, self.params.solver)
    }

    fn step(&self, current: &Coefs, dx: &faer::Mat<f64>) -> Coefs {
        step(self.prep, self.block, current, dx)
    }
}

/// The current coefficients plus a block's increment `dx` (its columns), constants fixed.
pub(crate) fn step(prep: &Prepared, block: &Block, current: &Coefs, dx: &faer::Mat<f64>) -> Coefs {
    let mut cand = current.clone();
    for &z in &block.zones {
        let (off, sk) = (block.offset[z].expect("zone in block"), block.skip[z]);
        for t in sk..prep.r {
            for c in 0..3 {
                cand[z][t][c] += dx[(off + t - sk, c)];
            }
        }
    }
    fix_constants(prep, block, &mut cand);
    cand
}

/// A refusal when the stage's design does not have full column rank.
pub(crate) fn check_rank(design: &Design, block: &Block, which: Target) -> Result<usize, FitError> {
    let rank = design.rank();
    if rank < block.ncols {
        let hint = if block.zones.len() > 1 {
            format!(" (zones {:?} fitted jointly)", block.zones)
        } else {
            String::new()
        };
        return Err(FitError::RankDeficient {
            stage: which.name(),
            rank,
            columns: block.ncols,
            smallest: design.singular_values.iter().cloned().fold(f64::INFINITY, f64::min),
            hint,
        });
    }
    Ok(rank)
}

/// Runs one stage (orientation or position) on one block; `reuse` is a design already
/// factored for the same matrix. Also the stage's estimation covariance at its result.
pub(crate) fn run(
    prep: &Prepared,
    data: &FitData,
    block: &Block,
    which: Target,
    params: &FitParams,
    coefs: &mut FieldCoefs,
    reuse: Option<Design>,
) -> Result<(StageReport, Design, BlockCovariance), FitError> {
    let np = prep.npairs();
    let ridge = stage_ridge(params, which);
    // the position stage does not change the rotations: their field is evaluated once
    let fixed_vq = (which == Target::Position).then(|| {
        let mut v = Vec::new();
        field_values(prep, &coefs.q, &mut v);
        v
    });
    let mut st = Stage {
        prep,
        data,
        block,
        which,
        params,
        ridge,
        fixed_vq,
        field: Vec::new(),
    };
    let (mut y, mut y_new) = (Vec::new(), Vec::new());
    st.targets_at(&coefs.q, &coefs.p, &mut y)
        .ok_or(FitError::OrientationOutOfRange)?;
    let rms_before = residual_rms(&y, &block.frames, np, which);
    let uniform = params.huber_k.is_none();
    // uniform weights are not held (8 bytes a pair): `objective_of` takes none as ones
    let mut weights = if uniform { Vec::new() } else { vec![1.0; y.len()] };
    st.reweight(&y, &mut weights);
    // the design is fixed unless the IRLS weights change: factor it once (or take the
    // orientation stage's, when it is the same matrix)
    let mut design = match reuse {
        Some(d) => d,
        None => st.design((!uniform).then_some(&weights[..]))?,
    };
    let sv = design.singular_values.clone();
    let rank = check_rank(&design, block, which)?;
    let linear = which == Target::Position && params.method != Method::Gradient && uniform;
    let mut obj = st.objective_of(&y, &weights, &st.mine(coefs));
    let mut iterations = 0;
    let mut stop = String::from("iteration limit reached");
    for it in 1..=params.max_iterations {
        iterations = it;
        let current = st.mine(coefs);
        let dx = design.solve(&prep.rhs(&design, block, params.method, &y, ridge, &current))?;
        let cand = st.step(&current, &dx);
        let (q_new, p_new) = match which {
            Target::Orientation => (cand.clone(), coefs.p.clone()),
            Target::Position => (coefs.q.clone(), cand.clone()),
        };
        let Some(()) = st.targets_at(&q_new, &p_new, &mut y_new) else {
            stop = "the increment made |f_q| >= 1 (previous iterate kept)".into();
            break;
        };
        let obj_new = st.objective_of(&y_new, &weights, &cand);
        if obj_new > obj && !linear {
            stop = "the objective increased (previous iterate kept)".into();
            break;
        }
        let decrease = (obj - obj_new) / obj.max(1e-300);
        match which {
            Target::Orientation => coefs.q = cand,
            Target::Position => coefs.p = cand,
        }
        std::mem::swap(&mut y, &mut y_new);
        obj = obj_new;
        if linear {
            stop = "linear least squares (one exact solve)".into();
            break;
        }
        if decrease < params.tolerance {
            stop = format!("relative decrease below {:e}", params.tolerance);
            break;
        }
        if !uniform {
            st.reweight(&y, &mut weights);
            design = st.design(Some(&weights))?;
            obj = st.objective_of(&y, &weights, &st.mine(coefs));
        }
    }
    let report = StageReport {
        iterations,
        stop,
        rms_before,
        rms_after: residual_rms(&y, &block.frames, np, which),
        columns: block.ncols,
        rank,
        smallest_singular_value: sv.iter().cloned().fold(f64::INFINITY, f64::min),
        largest_singular_value: sv.iter().cloned().fold(0.0, f64::max),
    };
    let cov = block_covariance(
        prep,
        block,
        params.method,
        &design,
        &y,
        (!uniform).then_some(&weights[..]),
    );
    Ok((report, design, cov))
}

/// The reports of a stage's blocks as one.
pub(crate) fn merge(reports: Vec<StageReport>) -> StageReport {
    let mut stops: Vec<String> = reports.iter().map(|r| r.stop.clone()).collect();
    stops.dedup();
    StageReport {
        iterations: reports.iter().map(|r| r.iterations).max().unwrap_or(0),
        stop: stops.join("; "),
        rms_before: rms(reports.iter().map(|r| r.rms_before)),
        rms_after: rms(reports.iter().map(|r| r.rms_after)),
        columns: reports.iter().map(|r| r.columns).sum(),
        rank: reports.iter().map(|r| r.rank).sum(),
        smallest_singular_value: reports
            .iter()
            .map(|r| r.smallest_singular_value)
            .fold(f64::INFINITY, f64::min),
        largest_singular_value: reports.iter().map(|r| r.largest_singular_value).fold(0.0, f64::max),
    }
}
