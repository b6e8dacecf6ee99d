//! The `fit` stage (METHOD.md section 5): from calibration frames, the polynomials of
//! every zone.
//!
//! **Orientation first.** For a pair `(i, j)`, `D_ij = R̃_i R_ij R̃_jᵀ` follows from the
//! measurements and the object alone, and `vec q(D_ij) ≈ f_q(p_j) − f_q(p_i)`. Gauss–Newton:
//! correct the rotations with the current `f_q`, take the residual discrepancy
//! `D'_ij = R'_i R_ij R'_jᵀ`, fit the increment, add it; the objective is
//! `Σ |vec q(D'_ij)|²` (`w ≥ 0`). It stops when the relative decrease falls below
//! `tolerance`, or after `max_iterations`, or when the objective would increase (the
//! previous iterate is kept); the reason is recorded.
//!
//! **Position second.** With the corrected rotations, `f_p(p_j) − f_p(p_i) = y_ij` with
//! `y_ij = ½(R'_i t_ij − R'_j t_ji) − (p_j − p_i)`: linear, one solve.
//!
//! **Rows.** `method: difference` uses the exact rows `φ(u_j) − φ(u_i)`; `method: gradient`
//! the thesis' `∇φ(u_m) · (u_j − u_i)` at the pair midpoint, iterated (fit, correct,
//! recompute) keeping the best iterate; straddling pairs of joint zones, which have no
//! common gradient, use difference rows. The basis is always evaluated at the *measured*
//! positions, so the design is fixed and one factorisation serves every iteration. A
//! frame's `K(K−1)/2` difference rows are combinations of its `K` sensors' basis rows with
//! the incidence matrix Δ (rank `K − 1`); replacing them by the `K − 1` rows of an
//! orthogonal reduction of Δ (weighted by the pairs' IRLS weights) gives exactly the same
//! least-squares problem with half the rows.
//!
//! **Zones and constants.** Each zone has its own normalisation (the centre and half-range
//! of its calibration data) and polynomials. Differences cancel constants: the first zone
//! of each solve has no constant column and its fields are fixed to zero at its centre
//! (for Legendre products the constant is set to `−Σ c_t φ_t(0)`); with joint zones every
//! other zone has constant columns, pinned by the straddling pairs and not penalised by
//! the ridge. With `straddling: drop` each zone is solved alone, its constants zero at its
//! own centre.
//!
//! **Numerics.** Householder QR (`fit::qr`, row chunk by row chunk) or SVD (faer) of the
//! design (`fit::design`), never the normal equations;
//! the singular values and rank are reported. Optional ridge on the non-constant
//! coefficients (`λ Σ c_t²`, or `λ Σ (deg_t² c_t)²` degree-weighted) as extra rows;
//! optional Huber loss by iteratively reweighted least squares (threshold `k` times the
//! median pair residual). Without ridge, a design that is rank-deficient, or a zone with
//! fewer than `2(R − 1)/(K − 1)` frames, is refused with what to do about it.

use faer::Mat;
use faer::linalg::solvers::SolveLstsq;

use crate::common::geometry::{Quat, Vec3, angle_deg, canonical};
use crate::common::object::Object;
use crate::fit::config::{FitParams, Method};
use crate::fit::data::{FieldCovariance, FitData, FitError, Fitted};
use crate::fit::field::Target;
use crate::fit::prepare::{Prepared, blocks, frame_count_rule, prepare};
use crate::fit::stage::{self, FieldCoefs, merge};
use crate::model::file::StageReport;

/// Fits the model's zones from calibration frames.
pub fn fit(object: &Object, data: &FitData, params: &FitParams) -> Result<Fitted, FitError> {
    if params.method == Method::Direct {
        return Err(FitError::DirectNeedsTruth);
    }
    if data.frames() == 0 {
        return Err(FitError::NoFrames);
    }
    let prep = prepare(object, data, params)?;
    let r = prep.r;
    let nz = params.zones.count();
    let blocks = blocks(&prep, params)?;
    let warnings = frame_count_rule(&prep, &blocks, params)?;
    if params.refine_object || params.sensor_terms {
        return crate::fit::refine::fit(object, data, params, prep, &blocks, warnings);
    }
    let mut coefs = FieldCoefs {
        q: vec![vec![[0.0; 3]; r]; nz],
        p: vec![vec![[0.0; 3]; r]; nz],
    };
    // both stages solve with the same matrix when the weights are uniform and the ridge is
    // the same: factor it once for both
    let same_design = params.huber_k.is_none() && params.ridge.is_none_or(|r| r.position == r.orientation);
    let mut reports_q = Vec::new();
    let mut designs = Vec::new();
    let mut covariance = FieldCovariance::default();
    for b in &blocks {
        let (report, design, cov) = stage::run(&prep, data, b, Target::Orientation, params, &mut coefs, None)?;
        reports_q.push(report);
        designs.push(same_design.then_some(design));
        covariance.orientation.push(cov);
    }
    let mut reports_p = Vec::new();
    for (b, d) in blocks.iter().zip(designs) {
        let (report, _, cov) = stage::run(&prep, data, b, Target::Position, params, &mut coefs, d)?;
        reports_p.push(report);
        covariance.position.push(cov);
        covariance.blocks.push(b.frames.clone());
    }
    let mut zones = prep.zones.clone();
    for (z, zone) in zones.iter_mut().enumerate() {
        for c in 0..3 {
            *zone.orientation.component_mut(c) = (0..r).map(|t| coefs.q[z][t][c]).collect();
            *zone.position.component_mut(c) = (0..r).map(|t| coefs.p[z][t][c]).collect();
        }
    }
    let used: usize = blocks.iter().map(|b| b.frames.len()).sum();
    Ok(Fitted {
        zones,
        orientation: merge(reports_q),
        position: merge(reports_p),
        frames: used,
        pairs: used * prep.npairs(),
        warnings,
        covariance: Some(covariance),
        refined: None,
        sensor_terms: None,
        nuisance: None,
    })
}

/// Sums of squared residuals of a direct fit, before (the raw errors) and after:
/// position (mm²) and orientation (deg²).
#[derive(Default)]
struct DirectResiduals {
    before: [f64; 2],
    after: [f64; 2],
}

/// The prior work's direct fit (Ikits et al. 2001; METHOD.md section 8, `method: direct`):
/// with a true pose for every calibration sensor (from an optical recording), fit `f_p` to
/// `p_true − p` and `f_q` to the vector part of `q_true q⁻¹` directly, sensor by sensor,
/// each zone alone (linear least squares by Householder QR; the constants are fitted too,
/// since the truth fixes them). For the side-by-side comparison with the object-only fit.
/// A zone with fewer sensors than terms, or a rank-deficient design, is refused.
pub fn fit_direct(
    object: &Object,
    data: &FitData,
    truth_p: &[Vec3],
    truth_q: &[Quat],
    params: &FitParams,
) -> Result<Fitted, FitError> {
    if truth_p.len() != data.p.len() || truth_q.len() != data.q.len() {
        return Err(FitError::TruthCount {
            truth: truth_p.len(),
            measured: data.p.len(),
        });
    }
    if params.ridge.is_some() || params.huber_k.is_some() {
        return Err(FitError::DirectIsPlain);
    }
    if data.frames() == 0 {
        return Err(FitError::NoFrames);
    }
    let prep = prepare(object, data, params)?;
    let r = prep.r;
    let mut zones = prep.zones.clone();
    let (mut sv_min, mut sv_max) = (f64::INFINITY, 0.0f64);
    let mut res = DirectResiduals::default();
    for z in 0..zones.len() {
        let (sv, x) = direct_zone(&prep, data, (truth_p, truth_q), z, params, &mut res)?;
        sv_min = sv.iter().cloned().fold(sv_min, f64::min);
        sv_max = sv.iter().cloned().fold(sv_max, f64::max);
        for c in 0..3 {
            *zones[z].position.component_mut(c) = (0..r).map(|t| x[(t, c)]).collect();
            *zones[z].orientation.component_mut(c) = (0..r).map(|t| x[(t, 3 + c)]).collect();
        }
    }
    let m = data.p.len() as f64;
    let report = |which: usize| StageReport {
        iterations: 1,
        stop: "linear least squares against the truth (one exact solve)".into(),
        rms_before: (res.before[which] / m).sqrt(),
        rms_after: (res.after[which] / m).sqrt(),
        columns: r * zones.len(),
        rank: r * zones.len(),
        smallest_singular_value: sv_min,
        largest_singular_value: sv_max,
    };
    Ok(Fitted {
        orientation: report(1),
        position: report(0),
        zones,
        frames: data.frames(),
        pairs: 0,
        warnings: Vec::new(),
        covariance: None,
        refined: None,
        sensor_terms: None,
        nuisance: None,
    })
}

/// Zone `z` of a direct fit: its design's singular values and the coefficients (terms ×
/// `[p_x, p_y, p_z, q_x, q_y, q_z]`); the squared residuals are added to `res`.
fn direct_zone(
    prep: &Prepared,
    data: &FitData,
    (truth_p, truth_q): (&[Vec3], &[Quat]),
    z: usize,
    params: &FitParams,
    res: &mut DirectResiduals,
) -> Result<(Vec<f64>, Mat<f64>), FitError> {
    let r = prep.r;
    let sensors = &prep.by_zone[z];
    let n = sensors.len();
    if n < r {
        return Err(FitError::TooFewFrames {
            zone: z,
            label: params.zones.label(z),
            frames: n,
            needed: r,
            degree: params.degree,
            terms: r,
        });
    }
    let mut phi = vec![0.0; r];
    let mut a = Mat::<f64>::zeros(n, r);
    let mut b = Mat::<f64>::zeros(n, 6);
    for (row, &i) in sensors.iter().enumerate() {
        prep.basis.eval(prep.u(i), &mut phi);
        for t in 0..r {
            a[(row, t)] = phi[t];
        }
        let dp = truth_p[i] - data.p[i];
        let e = canonical(truth_q[i] * data.q[i].inverse());
        for c in 0..3 {
            b[(row, c)] = dp[c];
        }
        b[(row, 3)] = e.i;
        b[(row, 4)] = e.j;
        b[(row, 5)] = e.k;
        res.before[0] += dp.norm_squared();
        res.before[1] += angle_deg(&e).powi(2);
    }
    let sv = a.singular_values().map_err(|e| FitError::Numerical(format!("{e:?}")))?;
    let smax = sv.iter().cloned().fold(0.0, f64::max);
    let rank = sv.iter().filter(|&&x| x > 1e-10 * smax).count();
    if rank < r {
        return Err(FitError::RankDeficient {
            stage: "direct",
            rank,
            columns: r,
            smallest: sv.iter().cloned().fold(f64::INFINITY, f64::min),
            hint: format!(" (zone {z})"),
        });
    }
    let x = a.qr().solve_lstsq(&b);
    let fitted = &a * &x;
    for row in 0..n {
        let dp = Vec3::new(
            b[(row, 0)] - fitted[(row, 0)],
            b[(row, 1)] - fitted[(row, 1)],
            b[(row, 2)] - fitted[(row, 2)],
        );
        let dq = Vec3::new(
            b[(row, 3)] - fitted[(row, 3)],
            b[(row, 4)] - fitted[(row, 4)],
            b[(row, 5)] - fitted[(row, 5)],
        );
        res.after[0] += dp.norm_squared();
        // the vector part's residual, as an angle (2 asin |v|)
        res.after[1] += (2.0 * dq.norm().min(1.0).asin()).to_degrees().powi(2);
    }
    Ok((sv, x))
}

/// The largest angle between two models' orientation corrections at `points`, degrees.
pub fn max_rotation_difference(
    a: &crate::model::file::CompiledModel,
    b: &crate::model::file::CompiledModel,
    points: &[Vec3],
) -> f64 {
    let mut pa = vec![0.0; a.basis.len()];
    let mut pb = vec![0.0; b.basis.len()];
    points
        .iter()
        .map(|p| {
            let ca = a.correct(p, &Quat::identity(), &mut pa);
            let cb = b.correct(p, &Quat::identity(), &mut pb);
            angle_deg(&(ca.q.inverse() * cb.q))
        })
        .fold(0.0, f64::max)
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::common::random::Rng;
    use crate::common::zones::Straddling;
    use crate::common::zones::Zones;
    use crate::fit::config::Ridge;
    use crate::fit::design::reduce;
    use crate::fit::field::error_rotation;
    use crate::model::basis::{Basis, BasisKind};
    use crate::model::file::{CompiledModel, Field3, Model, ModelZone};
    use nalgebra::UnitQuaternion;

    pub(crate) fn tetra() -> Object {
        crate::simulate::session::tetrahedron(200.0)
    }

    /// A model with given zones, in the file format (for evaluation).
    pub(crate) fn model_of(basis: BasisKind, degree: usize, zones: Vec<ModelZone>, boundaries: Vec<f64>) -> Model {
        let params = FitParams {
            basis,
            zones: Zones {
                boundaries_mm: boundaries,
            },
            ..FitParams::default_for(degree)
        };
        Model::bare(&params.shape(), zones)
    }

    /// True object poses: random in a shell of the +Y half-space, random orientations.
    pub(crate) fn poses(n: usize, seed: u64, r_lo: f64, r_hi: f64) -> Vec<(Vec3, Quat)> {
        let mut rng = Rng::new(seed);
        (0..n)
            .map(|_| {
                let u = rng.unit_vector();
                let c = Vec3::new(u[0], u[1].abs().max(0.3), u[2]).normalize() * rng.range(r_lo, r_hi);
                let q = UnitQuaternion::from_scaled_axis(Vec3::from(rng.unit_vector()) * rng.range(0.0, 3.0));
                (c, q)
            })
            .collect()
    }

    /// What a tracker whose distortion is exactly `truth` measures for the object at `poses`.
    pub(crate) fn measure(truth: &CompiledModel, object: &Object, poses: &[(Vec3, Quat)]) -> FitData {
        let k = object.stations.len();
        let mut data = FitData {
            k,
            p: Vec::new(),
            q: Vec::new(),
        };
        let mut phi = vec![0.0; truth.basis.len()];
        'pose: for (c, r) in poses {
            let mut frame = Vec::new();
            for st in &object.stations {
                let (pt, qt) = (c + r * st.t, r * st.r);
                // p_meas + f_p(p_meas) = p_true, by fixed point (with sensor terms, also
                // the orientation they depend on); a piecewise field that jumps at a zone
                // boundary can have no solution there: such poses are skipped
                let total = |pm: &Vec3, qm: &Quat, phi: &mut [f64]| {
                    let (mut fp, mut v, _) = truth.fields_at(pm, phi);
                    if let Some((dp, dv)) = truth.sensors.as_ref().and_then(|t| t.at(st.station, pm, qm)) {
                        fp += dp;
                        v += dv;
                    }
                    (fp, v)
                };
                let (mut pm, mut qm) = (pt, qt);
                for _ in 0..60 {
                    let (fp, v) = total(&pm, &qm, &mut phi);
                    pm = pt - fp;
                    if truth.sensors.is_some() {
                        qm = canonical(error_rotation(&v).unwrap().inverse() * qt);
                    }
                }
                let (fp, v) = total(&pm, &qm, &mut phi);
                if (pm + fp - pt).norm() > 1e-11 {
                    continue 'pose;
                }
                frame.push((pm, canonical(error_rotation(&v).unwrap().inverse() * qt)));
            }
            for (p, q) in frame {
                data.p.push(p);
                data.q.push(q);
            }
        }
        data
    }

    /// A random degree-`r` field per zone (a few mm, about a degree), whose zone-0 fields
    /// vanish at the box centre of the measured data — the fit's convention — by a few
    /// fixed-point passes.
    pub(crate) fn synthetic(
        basis: BasisKind,
        degree: usize,
        boundaries: Vec<f64>,
        poses: &[(Vec3, Quat)],
        seed: u64,
    ) -> (CompiledModel, FitData) {
        synthetic_with(&tetra(), basis, degree, boundaries, poses, seed)
    }

    /// [`synthetic`], measured with the object `object` (e.g. one mounted off the nominal).
    pub(crate) fn synthetic_with(
        object: &Object,
        basis: BasisKind,
        degree: usize,
        boundaries: Vec<f64>,
        poses: &[(Vec3, Quat)],
        seed: u64,
    ) -> (CompiledModel, FitData) {
        synthetic_with_terms(object, basis, degree, boundaries, poses, seed, None)
    }

    /// [`synthetic_with`], the receivers also with these sensor terms.
    pub(crate) fn synthetic_with_terms(
        object: &Object,
        basis: BasisKind,
        degree: usize,
        boundaries: Vec<f64>,
        poses: &[(Vec3, Quat)],
        seed: u64,
        terms: Option<crate::model::sensors::SensorTerms>,
    ) -> (CompiledModel, FitData) {
        let b = Basis::new(basis, degree);
        let mut rng = Rng::new(seed);
        let nz = boundaries.len() + 1;
        let zones_def = Zones {
            boundaries_mm: boundaries.clone(),
        };
        let mut zones: Vec<ModelZone> = (0..nz)
            .map(|z| {
                let mut f = |scale: f64| {
                    let mut fld = Field3::zeros(b.len());
                    for c in 0..3 {
                        for t in 0..b.len() {
                            fld.component_mut(c)[t] = rng.normal() * scale / (1.0 + b.term_degree(t) as f64).powi(2);
                        }
                    }
                    fld
                };
                let (position, orientation) = (f(6.0), f(0.01));
                let (lo, hi) = zones_def.range(z);
                ModelZone {
                    index: z,
                    r_min_mm: lo,
                    r_max_mm: hi,
                    centre_mm: [0.0, 500.0, 0.0],
                    scale_mm: [700.0, 500.0, 700.0],
                    box_min_mm: [-1e9; 3],
                    box_max_mm: [1e9; 3],
                    frames: 0,
                    position,
                    orientation,
                }
            })
            .collect();
        for _ in 0..60 {
            let mut model = model_of(basis, degree, zones.clone(), boundaries.clone());
            model.sensor_terms = terms.clone();
            let truth = model.compile();
            let data = measure(&truth, object, poses);
            // box centre of the measured data in zone 0
            let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
            for p in data.p.iter().filter(|p| zones_def.of(p.norm()) == 0) {
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
            let centre = Vec3::from([0, 1, 2].map(|a| (lo[a] + hi[a]) / 2.0));
            let mut phi = vec![0.0; b.len()];
            let (fp, fq) = truth.fields(0, &centre, &mut phi);
            if fp.norm() < 1e-13 && fq.norm() < 1e-16 {
                return (truth, data);
            }
            for c in 0..3 {
                zones[0].position.component_mut(c)[0] -= fp[c];
                zones[0].orientation.component_mut(c)[0] -= fq[c];
            }
        }
        panic!("the synthetic field's constants did not settle")
    }

    /// Largest difference between two models' fields at the data's positions, relative to
    /// the largest field value.
    pub(crate) fn field_error(a: &CompiledModel, b: &CompiledModel, at: &[Vec3]) -> (f64, f64) {
        let (mut pa, mut pb) = (vec![0.0; a.basis.len()], vec![0.0; b.basis.len()]);
        let (mut dp, mut mp, mut dq, mut mq) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for p in at {
            let (fa, qa, _) = a.fields_at(p, &mut pa);
            let (fb, qb, _) = b.fields_at(p, &mut pb);
            dp = dp.max((fa - fb).norm());
            mp = mp.max(fa.norm());
            dq = dq.max((qa - qb).norm());
            mq = mq.max(qa.norm());
        }
        (dp / mp, dq / mq)
    }

    #[test]
    fn the_direct_fit_recovers_a_polynomial_field_with_its_constants() {
        let params = FitParams::default_for(3);
        let (truth, _) = synthetic(BasisKind::Legendre, 3, vec![], &poses(300, 4, 250.0, 700.0), 11);
        let truth = {
            // a constant the pairs could not see: the truth fixes it
            let mut m = truth.model.clone();
            m.zones[0].position.component_mut(0)[0] += 4.0;
            m.compile()
        };
        let data = measure(&truth, &tetra(), &poses(300, 4, 250.0, 700.0));
        let mut phi = vec![0.0; truth.basis.len()];
        let (tp, tq): (Vec<Vec3>, Vec<Quat>) = data
            .p
            .iter()
            .zip(&data.q)
            .map(|(p, q)| {
                let c = truth.correct(p, q, &mut phi);
                (c.p, c.q)
            })
            .unzip();
        let direct = fit_direct(&tetra(), &data, &tp, &tq, &params).unwrap();
        assert!(
            direct.position.rms_after < 1e-6 * direct.position.rms_before,
            "{:?}",
            direct.position
        );
        let fitted = model_of(BasisKind::Legendre, 3, direct.zones, vec![]).compile();
        let (ep, eq) = field_error(&truth, &fitted, &data.p);
        assert!(ep < 1e-6 && eq < 1e-6, "{ep} {eq}");
        // too few sensors for the terms
        let few = FitData {
            k: 4,
            p: data.p[..16].to_vec(),
            q: data.q[..16].to_vec(),
        };
        assert!(matches!(
            fit_direct(&tetra(), &few, &tp[..16], &tq[..16], &params),
            Err(FitError::TooFewFrames { .. })
        ));
    }

    fn fitted_model(f: &Fitted, params: &FitParams) -> CompiledModel {
        let mut m = model_of(
            params.basis,
            params.degree,
            f.zones.clone(),
            params.zones.boundaries_mm.clone(),
        );
        m.straddling = params.straddling;
        m.compile()
    }

    #[test]
    fn constants_frame_moves_every_corrected_pose_rigidly() {
        let (truth, data) = synthetic(BasisKind::Legendre, 3, vec![], &poses(20, 5, 300.0, 600.0), 9);
        let r = UnitQuaternion::from_euler_angles(0.01, -0.02, 0.005);
        let t = Vec3::new(1.5, -2.0, 0.7);
        let mut moved = truth.model.clone();
        moved.constants.frame = Some(crate::model::file::RigidMotion::new(&r, &t));
        // through the model file, as `pipeline apply` reads it
        let moved: crate::model::file::Model = serde_json::from_str(&serde_json::to_string(&moved).unwrap()).unwrap();
        let moved = moved.compile();
        let mut phi = vec![0.0; truth.basis.len()];
        for (p, q) in data.p.iter().zip(&data.q) {
            let (a, b) = (truth.correct(p, q, &mut phi), moved.correct(p, q, &mut phi));
            assert!((b.p - (r * a.p + t)).norm() < 1e-9);
            assert!(angle_deg(&(b.q * (r * a.q).inverse())) < 1e-9);
        }
    }

    #[test]
    fn polynomial_field_is_recovered_exactly_by_both_methods() {
        let poses = poses(600, 1, 250.0, 700.0);
        for (kind, degree) in [
            (BasisKind::Legendre, 4),
            (BasisKind::Monomial, 3),
            (BasisKind::Legendre, 2),
        ] {
            let (truth, data) = synthetic(kind, degree, vec![], &poses, 7);
            for method in [Method::Difference, Method::Gradient] {
                let params = FitParams {
                    basis: kind,
                    method,
                    ..FitParams::default_for(degree)
                };
                let f = fit(&tetra(), &data, &params).unwrap();
                let (ep, eq) = field_error(&truth, &fitted_model(&f, &params), &data.p);
                assert!(
                    ep < 1e-6 && eq < 1e-6,
                    "{kind:?} r={degree} {method:?}: {ep:e} {eq:e} ({:?})",
                    f.orientation.stop
                );
                assert!(
                    f.orientation.rms_after < 1e-7 && f.position.rms_after < 1e-6,
                    "{:?} {:?}",
                    f.orientation,
                    f.position
                );
            }
        }
    }

    #[test]
    fn joint_zones_are_recovered_exactly() {
        let poses = poses(900, 2, 200.0, 720.0);
        let (truth, data) = synthetic(BasisKind::Legendre, 3, vec![420.0], &poses, 3);
        for method in [Method::Difference, Method::Gradient] {
            let params = FitParams {
                method,
                zones: Zones {
                    boundaries_mm: vec![420.0],
                },
                ..FitParams::default_for(3)
            };
            let f = fit(&tetra(), &data, &params).unwrap();
            let (ep, eq) = field_error(&truth, &fitted_model(&f, &params), &data.p);
            assert!(
                ep < 1e-6 && eq < 1e-6,
                "{method:?}: {ep:e} {eq:e}\n{:?}\n{:?}",
                f.orientation,
                f.position
            );
        }
    }

    #[test]
    fn reduction_keeps_the_least_squares_problem() {
        // ‖MΦc − b‖² − ‖(QᵀM)Φc − Qᵀb‖² does not depend on c
        let pairs = tetra().pairs();
        let mut rng = Rng::new(9);
        let w: Vec<f64> = pairs.iter().map(|_| rng.range(0.1, 1.0)).collect();
        let mut m = vec![vec![0.0; 4]; pairs.len()];
        for (i, p) in pairs.iter().enumerate() {
            m[i][p.i] = -w[i].sqrt();
            m[i][p.j] = w[i].sqrt();
        }
        let qt = reduce(&m, 4);
        let b: Vec<f64> = pairs.iter().map(|_| rng.normal()).collect();
        let gap = |x: [f64; 4]| {
            let full: f64 = (0..pairs.len())
                .map(|i| ((0..4).map(|s| m[i][s] * x[s]).sum::<f64>() - b[i]).powi(2))
                .sum();
            let red: f64 = qt
                .iter()
                .map(|q| {
                    let rx: f64 = (0..4)
                        .map(|s| (0..pairs.len()).map(|i| q[i] * m[i][s]).sum::<f64>() * x[s])
                        .sum();
                    let qb: f64 = (0..pairs.len()).map(|i| q[i] * b[i]).sum();
                    (rx - qb).powi(2)
                })
                .sum();
            full - red
        };
        let g1 = gap([0.3, -1.0, 2.0, 0.5]);
        let g2 = gap([-4.0, 0.1, 0.0, 7.0]);
        assert!((g1 - g2).abs() < 1e-9, "{g1} {g2}");
    }

    #[test]
    fn too_few_frames_and_rank_deficiency_are_refused_unless_ridge() {
        let poses = poses(20, 3, 300.0, 600.0);
        let (_, data) = synthetic(BasisKind::Legendre, 4, vec![], &poses, 1);
        // degree 4, K = 4: at least 2·34/3 = 23 frames
        let e = fit(&tetra(), &data, &FitParams::default_for(4)).unwrap_err();
        assert!(
            matches!(
                e,
                FitError::TooFewFrames {
                    frames: 20,
                    needed: 23,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("fit.ridge"), "{e}");
        let ridge = Ridge {
            position: 1e-3,
            orientation: 1e-9,
            degree_weighted: true,
        };
        assert!(
            fit(
                &tetra(),
                &data,
                &FitParams {
                    ridge: Some(ridge),
                    ..FitParams::default_for(4)
                }
            )
            .is_ok()
        );
        // 30 identical frames: enough frames, but four points cannot determine 34 terms
        let same: Vec<(Vec3, Quat)> = (0..30).map(|_| poses[0]).collect();
        let (_, data) = synthetic(BasisKind::Legendre, 4, vec![], &same, 1);
        let e = fit(&tetra(), &data, &FitParams::default_for(4)).unwrap_err();
        assert!(matches!(e, FitError::RankDeficient { .. }), "{e}");
    }

    #[test]
    fn zones_need_frames_and_straddling() {
        let poses = poses(300, 4, 300.0, 500.0);
        let (_, data) = synthetic(BasisKind::Legendre, 2, vec![], &poses, 1);
        let e = fit(
            &tetra(),
            &data,
            &FitParams {
                zones: Zones {
                    boundaries_mm: vec![900.0],
                },
                ..FitParams::default_for(2)
            },
        )
        .unwrap_err();
        assert!(matches!(e, FitError::EmptyZone { zone: 1, .. }), "{e}");
        // two clouds far apart: no frame straddles 600 mm
        let mut two = self::poses(200, 5, 250.0, 350.0);
        two.extend(self::poses(200, 6, 800.0, 900.0));
        let (_, data) = synthetic(BasisKind::Legendre, 2, vec![], &two, 1);
        let e = fit(
            &tetra(),
            &data,
            &FitParams {
                zones: Zones {
                    boundaries_mm: vec![600.0],
                },
                ..FitParams::default_for(2)
            },
        )
        .unwrap_err();
        assert!(matches!(e, FitError::NoStraddling { .. }), "{e}");
        // with straddling: drop, each zone alone
        let params = FitParams {
            zones: Zones {
                boundaries_mm: vec![600.0],
            },
            straddling: Straddling::Drop,
            ..FitParams::default_for(2)
        };
        assert!(fit(&tetra(), &data, &params).is_ok());
    }
}
