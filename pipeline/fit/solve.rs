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
//! **Numerics.** Householder QR ([`crate::fit::qr`], row chunk by row chunk) or SVD (faer) of the
//! design, never the normal equations;
//! the singular values and rank are reported. Optional ridge on the non-constant
//! coefficients (`λ Σ c_t²`, or `λ Σ (deg_t² c_t)²` degree-weighted) as extra rows;
//! optional Huber loss by iteratively reweighted least squares (threshold `k` times the
//! median pair residual). Without ridge, a design that is rank-deficient, or a zone with
//! fewer than `2(R − 1)/(K − 1)` frames, is refused with what to do about it.

use faer::Mat;
use faer::linalg::solvers::SolveLstsq;
use nalgebra::{Quaternion, UnitQuaternion};

use crate::common::geometry::{Quat, Vec3, angle_deg, canonical};
use crate::common::object::{Object, Pair};
use crate::common::zones::{Straddling, Zones};
use crate::fit::qr::TallQr;
use crate::model::basis::{Basis, BasisKind, LANES, term_count};
use crate::model::file::{Field3, ModelZone, Shape, StageReport};

/// Which rows the fit uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Exact differences `φ(u_j) − φ(u_i)` (the default).
    Difference,
    /// The thesis' midpoint gradients `∇φ(u_m) · (u_j − u_i)`, iterated.
    Gradient,
    /// The prior work's fit of the errors against an optical truth, sensor by sensor
    /// (Ikits et al. 2001, METHOD.md section 8): needs calibration sessions with an
    /// optical recording; for comparison with the object-only methods.
    Direct,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Difference => "difference",
            Method::Gradient => "gradient",
            Method::Direct => "direct",
        }
    }
}

/// How the least-squares problems are solved.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Solver {
    /// Householder QR.
    Qr,
    /// Singular value decomposition.
    Svd,
}

/// Ridge regularisation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ridge {
    /// λ_p, for the position coefficients (mm²).
    pub position: f64,
    /// λ_q, for the orientation coefficients (quaternion units²).
    pub orientation: f64,
    /// Weight each coefficient by its term's degree squared.
    pub degree_weighted: bool,
}

/// Parameters of the fit.
#[derive(Clone, Debug, PartialEq)]
pub struct FitParams {
    pub basis: BasisKind,
    pub degree: usize,
    pub method: Method,
    pub solver: Solver,
    pub ridge: Option<Ridge>,
    /// Huber threshold in median pair residuals, if robust.
    pub huber_k: Option<f64>,
    pub max_iterations: usize,
    pub tolerance: f64,
    pub zones: Zones,
    pub straddling: Straddling,
}

impl FitParams {
    /// The defaults of METHOD.md: degree 4, difference rows, QR, no ridge, no robust loss,
    /// 30 iterations, tolerance 1e-6, one zone.
    pub fn default_for(degree: usize) -> FitParams {
        FitParams {
            basis: BasisKind::Legendre,
            degree,
            method: Method::Difference,
            solver: Solver::Qr,
            ridge: None,
            huber_k: None,
            max_iterations: 30,
            tolerance: 1e-6,
            zones: Zones::one(),
            straddling: Straddling::Joint,
        }
    }

    /// The model's shape these parameters fit.
    pub fn shape(&self) -> Shape<'_> {
        Shape {
            basis: self.basis,
            degree: self.degree,
            zones: &self.zones,
            straddling: self.straddling,
            method: self.method.name(),
        }
    }
}

/// Calibration frames: `k` sensors per frame (the object's stations, in object order),
/// frame-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FitData {
    pub k: usize,
    pub p: Vec<Vec3>,
    pub q: Vec<Quat>,
}

impl FitData {
    pub fn frames(&self) -> usize {
        self.p.len().checked_div(self.k).unwrap_or(0)
    }
}

/// Why a fit was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("no calibration frame is left to fit (check the calibration sessions and their filters)")]
    NoFrames,
    #[error(
        "zone {zone} ({label}) has no calibration frame; move or remove the boundary, or widen the calibration sweep"
    )]
    EmptyZone { zone: usize, label: String },
    #[error(
        "zone {zone} ({label}) has {frames} calibration frames; a degree-{degree} fit ({terms} terms) needs at least {needed} without ridge (METHOD.md 5.5: 2(R-1)/(K-1)). Record more frames, lower fit.degree, or add fit.ridge"
    )]
    TooFewFrames {
        zone: usize,
        label: String,
        frames: usize,
        needed: usize,
        degree: usize,
        terms: usize,
    },
    #[error(
        "no calibration frame straddles the boundary at {boundary_mm} mm, so the offset between the zones is undetermined; sweep across it, or use partition.straddling: drop"
    )]
    NoStraddling { boundary_mm: f64 },
    #[error(
        "the {stage} design is rank-deficient (rank {rank} of {columns}, smallest singular value {smallest:.3e}){hint}; add fit.ridge, lower fit.degree, or record frames that cover the volume"
    )]
    RankDeficient {
        stage: &'static str,
        rank: usize,
        columns: usize,
        smallest: f64,
        hint: String,
    },
    #[error("the fit failed numerically: {0}")]
    Numerical(String),
    #[error("{0}")]
    Unsupported(String),
}

/// The fitted zones and the fit's diagnostics.
#[derive(Clone, Debug, PartialEq)]
pub struct Fitted {
    pub zones: Vec<ModelZone>,
    pub orientation: StageReport,
    pub position: StageReport,
    pub frames: usize,
    pub pairs: usize,
    pub warnings: Vec<String>,
}

/// One least-squares problem: the zones it solves for and where their columns are.
struct Block {
    zones: Vec<usize>,
    /// Column of term `t` of zone `z`: `offset[z] + t - skip[z]` for `t >= skip[z]`.
    offset: Vec<Option<usize>>,
    /// 1 when the zone's constant is fixed (no column), else 0.
    skip: Vec<usize>,
    ncols: usize,
    frames: Vec<usize>,
}

/// Everything per sensor that does not change during the fit.
struct Prepared {
    k: usize,
    basis: Basis,
    r: usize,
    pairs: Vec<Pair>,
    /// `q R_sᵀ` of every sensor (frame-major): its measured rotation times its station's
    /// inverse, the object's rotation as the uncorrected sensor sees it.
    q_obj: Vec<Quat>,
    /// `t_j − t_i` of each pair, object frame.
    d_obj: Vec<Vec3>,
    zone: Vec<usize>,
    /// The sensors (frame-major indices) of each zone.
    by_zone: Vec<Vec<usize>>,
    /// `u` of `by_zone`'s sensors, [`LANES`] at a time, axis-major (the last chunk padded).
    lanes: Vec<Vec<[[f64; LANES]; 3]>>,
    /// Normalised positions (in the sensor's zone).
    u: Vec<[f64; 3]>,
    zones: Vec<ModelZone>,
}

fn prepare(object: &Object, data: &FitData, params: &FitParams) -> Result<Prepared, FitError> {
    let k = data.k;
    let basis = Basis::new(params.basis, params.degree);
    let r = basis.len();
    let nz = params.zones.count();
    let zone: Vec<usize> = data.p.iter().map(|p| params.zones.of(p.norm())).collect();
    let mut lo = vec![[f64::INFINITY; 3]; nz];
    let mut hi = vec![[f64::NEG_INFINITY; 3]; nz];
    let mut frames_in = vec![0usize; nz];
    for f in 0..data.frames() {
        let mut seen = vec![false; nz];
        for s in 0..k {
            let (p, z) = (data.p[f * k + s], zone[f * k + s]);
            seen[z] = true;
            for a in 0..3 {
                lo[z][a] = lo[z][a].min(p[a]);
                hi[z][a] = hi[z][a].max(p[a]);
            }
        }
        for z in 0..nz {
            frames_in[z] += usize::from(seen[z]);
        }
    }
    let mut zones = Vec::with_capacity(nz);
    for z in 0..nz {
        if frames_in[z] == 0 {
            return Err(FitError::EmptyZone {
                zone: z,
                label: params.zones.label(z),
            });
        }
        let centre = [0, 1, 2].map(|a| (lo[z][a] + hi[z][a]) / 2.0);
        let scale = [0, 1, 2].map(|a| ((hi[z][a] - lo[z][a]) / 2.0).max(1.0));
        let (r_min_mm, r_max_mm) = params.zones.range(z);
        zones.push(ModelZone {
            index: z,
            r_min_mm,
            r_max_mm,
            centre_mm: centre,
            scale_mm: scale,
            box_min_mm: lo[z],
            box_max_mm: hi[z],
            frames: frames_in[z],
            position: Field3::zeros(r),
            orientation: Field3::zeros(r),
        });
    }
    let mut by_zone = vec![Vec::new(); nz];
    let mut u = Vec::with_capacity(data.p.len());
    for (i, p) in data.p.iter().enumerate() {
        let zz = &zones[zone[i]];
        u.push([0, 1, 2].map(|a| (p[a] - zz.centre_mm[a]) / zz.scale_mm[a]));
        by_zone[zone[i]].push(i);
    }
    let pairs = object.pairs();
    let rho_inv: Vec<Quat> = object.stations.iter().map(|st| st.r.inverse()).collect();
    let q_obj = data.q.iter().enumerate().map(|(i, q)| q * rho_inv[i % k]).collect();
    let d_obj = pairs
        .iter()
        .map(|pr| object.stations[pr.j].t - object.stations[pr.i].t)
        .collect();
    Ok(Prepared {
        k,
        basis,
        r,
        pairs,
        q_obj,
        d_obj,
        zone,
        lanes: by_zone
            .iter()
            .map(|sensors| {
                sensors
                    .chunks(LANES)
                    .map(|chunk| {
                        let mut l = [[0.0; LANES]; 3];
                        for (j, &i) in chunk.iter().enumerate() {
                            for a in 0..3 {
                                l[a][j] = u[i][a];
                            }
                        }
                        l
                    })
                    .collect()
            })
            .collect(),
        by_zone,
        u,
        zones,
    })
}

/// An orthonormal basis of the column space of `m` (`rows × cols`, rank `cols − 1`): the
/// first `cols − 1` columns by modified Gram–Schmidt, twice. Returns `Qᵀ` (`(cols−1) × rows`).
fn reduce(m: &[Vec<f64>], cols: usize) -> Vec<Vec<f64>> {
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

/// A factored design: the matrix's factorisation, the square roots of the pair weights it
/// was built with (none when they are all 1) and, for difference rows, each frame's
/// reduction `Qᵀ` (shared by all frames when the weights are uniform).
struct Design {
    factor: Factor,
    singular_values: Vec<f64>,
    reductions: Vec<Vec<Vec<f64>>>,
    sqrt_w: Option<Vec<f64>>,
    rows: usize,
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

/// Rows of the design built (and factored) at a time: the whole matrix never exists at once.
const DESIGN_BLOCK: usize = 8192;

impl Prepared {
    fn npairs(&self) -> usize {
        self.pairs.len()
    }

    fn straddles(&self, f: usize) -> bool {
        (1..self.k).any(|s| self.zone[f * self.k + s] != self.zone[f * self.k])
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
                    u[a][l] = self.u[i][a];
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

    /// Builds and factors the design of `block` for these pair weights (`None`: all 1).
    fn design(
        &self,
        block: &Block,
        method: Method,
        weights: Option<&[f64]>,
        ridge: Option<(f64, bool)>,
        solver: Solver,
    ) -> Result<Design, FitError> {
        let (k, r, np, ncols) = (self.k, self.r, self.npairs(), block.ncols);
        let reduced = method == Method::Difference;
        let per_frame = if reduced { k - 1 } else { np };
        let sqrt_w: Option<Vec<f64>> = weights.map(|w| w.iter().map(|x| x.sqrt()).collect());
        let sw = sqrt_w.as_deref();
        // QᵀM: how each reduced row combines the frame's sensors
        let combine = |qt: &[Vec<f64>], mm: &[Vec<f64>]| -> Vec<Vec<f64>> {
            qt.iter()
                .map(|qrow| (0..k).map(|s| (0..np).map(|pi| qrow[pi] * mm[pi][s]).sum()).collect())
                .collect()
        };
        let mut reductions = Vec::new();
        // one reduction for all frames when the weights are uniform
        let shared = if reduced && sw.is_none() {
            let mm = self.incidence(block.frames[0], None);
            reductions.push(reduce(&mm, k));
            Some(combine(&reductions[0], &mm))
        } else {
            None
        };
        let mut grad = vec![0.0; r];
        // the frame's rows, row-major, appended to `out`; `phi`: its sensors' basis values
        // (difference method only)
        let mut emit = |f: usize, phi: &[f64], out: &mut Vec<f64>, reductions: &mut Vec<Vec<Vec<f64>>>| {
            let base = out.len();
            out.resize(base + per_frame * ncols, 0.0);
            let rows = &mut out[base..];
            if reduced {
                let own;
                let comb = match &shared {
                    Some(c) => c,
                    None => {
                        let mm = self.incidence(f, sw);
                        let qt = reduce(&mm, k);
                        own = combine(&qt, &mm);
                        reductions.push(qt);
                        &own
                    }
                };
                for (crow, row) in comb.iter().zip(rows.chunks_exact_mut(ncols)) {
                    for s in 0..k {
                        let coef = crow[s];
                        let z = self.zone[f * k + s];
                        let (off, sk) = (block.offset[z].expect("zone in block"), block.skip[z]);
                        let (ph, dst) = (&phi[s * r + sk..(s + 1) * r], &mut row[off..off + r - sk]);
                        for (d, p) in dst.iter_mut().zip(ph) {
                            *d += coef * p;
                        }
                    }
                }
            } else {
                let straddling = self.straddles(f);
                for ((pi, pr), row) in self.pairs.iter().enumerate().zip(rows.chunks_exact_mut(ncols)) {
                    let w = sw.map_or(1.0, |s| s[f * np + pi]);
                    let (si, sj) = (f * k + pr.i, f * k + pr.j);
                    let (zi, zj) = (self.zone[si], self.zone[sj]);
                    if straddling || zi != zj {
                        for (sensor, z, sign) in [(si, zi, -w), (sj, zj, w)] {
                            let (off, sk) = (block.offset[z].expect("zone in block"), block.skip[z]);
                            self.basis.eval(self.u[sensor], &mut grad);
                            for t in sk..r {
                                row[off + t - sk] += sign * grad[t];
                            }
                        }
                    } else {
                        let (ui, uj) = (self.u[si], self.u[sj]);
                        let um = [0, 1, 2].map(|x| (ui[x] + uj[x]) / 2.0);
                        let du = [0, 1, 2].map(|x| uj[x] - ui[x]);
                        self.basis.eval_directional(um, du, &mut grad);
                        let (off, sk) = (block.offset[zi].expect("zone in block"), block.skip[zi]);
                        for t in sk..r {
                            row[off + t - sk] = w * grad[t];
                        }
                    }
                }
            }
        };
        let mut ridge_rows = Vec::new();
        if let Some((lambda, by_degree)) = ridge {
            for &z in &block.zones {
                let (off, sk) = (block.offset[z].expect("zone in block"), block.skip[z]);
                for t in sk..r {
                    let mut row = vec![0.0; ncols];
                    // the other zones' constants are not penalised (their row stays empty)
                    if t > 0 {
                        let d = self.basis.term_degree(t) as f64;
                        row[off + t - sk] = lambda.sqrt() * if by_degree { d * d } else { 1.0 };
                    }
                    ridge_rows.extend(row);
                }
            }
        }
        let numerical = |e: &dyn std::fmt::Debug| FitError::Numerical(format!("{e:?}"));
        let (factor, singular_values, rows) = match solver {
            Solver::Qr => {
                let mut qr = TallQr::new(ncols, block.frames.len() * per_frame + ridge_rows.len() / ncols);
                let mut buf = Vec::with_capacity(DESIGN_BLOCK * ncols);
                let mut phi = Vec::new();
                for chunk in block.frames.chunks(DESIGN_BLOCK.div_ceil(per_frame)) {
                    buf.clear();
                    if reduced {
                        self.basis_of_frames(chunk, &mut phi);
                    }
                    for (fi, &f) in chunk.iter().enumerate() {
                        emit(
                            f,
                            phi.get(fi * k * r..(fi + 1) * k * r).unwrap_or(&[]),
                            &mut buf,
                            &mut reductions,
                        );
                    }
                    qr.push(&buf);
                }
                qr.push(&ridge_rows);
                let sv = qr.r().singular_values().map_err(|e| numerical(&e))?;
                let rows = qr.rows();
                (Factor::Qr(qr), sv, rows)
            }
            Solver::Svd => {
                let mut buf = Vec::with_capacity(block.frames.len() * per_frame * ncols + ridge_rows.len());
                let mut phi = Vec::new();
                if reduced {
                    self.basis_of_frames(&block.frames, &mut phi);
                }
                for (fi, &f) in block.frames.iter().enumerate() {
                    emit(
                        f,
                        phi.get(fi * k * r..(fi + 1) * k * r).unwrap_or(&[]),
                        &mut buf,
                        &mut reductions,
                    );
                }
                buf.extend_from_slice(&ridge_rows);
                let rows = buf.len() / ncols;
                let svd = faer::MatRef::from_row_major_slice(&buf, rows, ncols)
                    .thin_svd()
                    .map_err(|e| numerical(&e))?;
                let s: Vec<f64> = svd.S().column_vector().iter().copied().collect();
                let factor = Factor::Svd {
                    u: svd.U().to_owned(),
                    s: s.clone(),
                    v: svd.V().to_owned(),
                };
                (factor, s, rows)
            }
        };
        debug_assert_eq!(rows, block.frames.len() * per_frame + ridge_rows.len() / ncols);
        Ok(Design {
            factor,
            singular_values,
            reductions,
            sqrt_w,
            rows,
        })
    }

    /// The right-hand sides for these targets (with ridge also the current coefficients:
    /// the penalty is on the total coefficient while the solve is for an increment).
    fn rhs(
        &self,
        d: &Design,
        block: &Block,
        method: Method,
        targets: &[Vec3],
        ridge: Option<(f64, bool)>,
        coefs: &Coefs,
    ) -> Mat<f64> {
        let (r, np) = (self.r, self.npairs());
        let m = d.rows;
        let mut b = Mat::<f64>::zeros(m, 3);
        let mut row = 0;
        let sw = |f: usize, pi: usize| d.sqrt_w.as_ref().map_or(1.0, |s| s[f * np + pi]);
        for (fi, &f) in block.frames.iter().enumerate() {
            let y = &targets[f * np..(f + 1) * np];
            if method == Method::Difference {
                let qt = &d.reductions[if d.sqrt_w.is_none() { 0 } else { fi }];
                for qrow in qt {
                    let mut acc = [0.0; 3];
                    for pi in 0..np {
                        let w = qrow[pi] * sw(f, pi);
                        for c in 0..3 {
                            acc[c] += w * y[pi][c];
                        }
                    }
                    for c in 0..3 {
                        b[(row, c)] = acc[c];
                    }
                    row += 1;
                }
            } else {
                for pi in 0..np {
                    let w = sw(f, pi);
                    for c in 0..3 {
                        b[(row, c)] = w * y[pi][c];
                    }
                    row += 1;
                }
            }
        }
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

impl Design {
    fn solve(&self, b: &Mat<f64>) -> Mat<f64> {
        match &self.factor {
            Factor::Qr(qr) => qr.solve(b),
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
                x
            }
        }
    }

    fn rank(&self) -> usize {
        let smax = self.singular_values.iter().cloned().fold(0.0, f64::max);
        self.singular_values.iter().filter(|&&x| x > 1e-10 * smax).count()
    }
}

/// Which of the two fields a stage fits.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Target {
    Orientation,
    Position,
}

impl Target {
    fn name(self) -> &'static str {
        match self {
            Target::Orientation => "orientation",
            Target::Position => "position",
        }
    }
}

/// Coefficients of every zone: `coefs[z][t]` = the 3 components of term `t`.
type Coefs = Vec<Vec<[f64; 3]>>;

/// Every sensor's field value, zone by zone, [`LANES`] sensors at a time, compiled for the
/// widest vector instructions the processor has (chosen at run time by `pulp`; the
/// arithmetic, and so the result, is the same on every path).
/// Written into `out` (reused across iterations: fresh buffers of this size cost their page
/// faults every time).
fn field_values(prep: &Prepared, coefs: &Coefs, out: &mut Vec<Vec3>) {
    out.clear();
    out.resize(prep.u.len(), Vec3::zeros());
    if coefs.iter().flatten().all(|c| *c == [0.0; 3]) {
        return;
    }
    pulp::Arch::new().dispatch(FieldValues {
        fused: fused_multiply_add(),
        prep,
        coefs,
        out,
    })
}

struct FieldValues<'a> {
    /// Fused multiply–adds: what `pulp` dispatches to has them.
    fused: bool,
    prep: &'a Prepared,
    coefs: &'a Coefs,
    out: &'a mut [Vec3],
}

impl pulp::WithSimd for FieldValues<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let (prep, out) = (self.prep, self.out);
        for (z, sensors) in prep.by_zone.iter().enumerate() {
            for (chunk, u) in sensors.chunks(LANES).zip(&prep.lanes[z]) {
                let v = if self.fused {
                    prep.basis.field_lanes::<true>(u, &self.coefs[z])
                } else {
                    prep.basis.field_lanes::<false>(u, &self.coefs[z])
                };
                for (l, &i) in chunk.iter().enumerate() {
                    out[i] = Vec3::new(v[0][l], v[1][l], v[2][l]);
                }
            }
        }
    }
}

/// Whether the processor has fused multiply–adds where `pulp` dispatches (x86-64-v3, which
/// `pulp` chooses whenever the processor has AVX2 and FMA; every AArch64 processor).
fn fused_multiply_add() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        pulp::x86::V3::try_new().is_some()
    }
    #[cfg(target_arch = "aarch64")]
    {
        true
    }
    #[cfg(not(any(target_arch = "x86_64", target_arch = "aarch64")))]
    {
        false
    }
}

fn error_rotation(v: &Vec3) -> Option<Quat> {
    let n2 = v.norm_squared();
    (n2 < 1.0).then(|| UnitQuaternion::new_unchecked(Quaternion::new((1.0 - n2).sqrt(), v.x, v.y, v.z)))
}

/// The per-pair residual targets for these sensor field values (`vp` only for the
/// position stage).
/// Written into `out`; `None` when `|f_q| >= 1` at some sensor.
fn targets(
    prep: &Prepared,
    data: &FitData,
    which: Target,
    vq: &[Vec3],
    vp: &[Vec3],
    out: &mut Vec<Vec3>,
) -> Option<()> {
    let (k, np) = (prep.k, prep.npairs());
    let n = data.frames();
    out.clear();
    out.reserve(n * np);
    // each sensor's corrected orientation times its station's inverse: the object's
    // orientation as that sensor sees it, so that `q_i r_ij q_jᵀ = w_i w_jᵀ` and
    // `(q_i t_ij − q_j t_ji)/2 = (w_i + w_j) d_ij / 2` with `d_ij = t_j − t_i`
    let mut w = vec![Quat::identity(); k];
    let mut wm = vec![nalgebra::Matrix3::<f64>::identity(); k];
    let mut corrected_p = vec![Vec3::zeros(); k];
    for f in 0..n {
        for s in 0..k {
            let i = f * k + s;
            w[s] = error_rotation(&vq[i])? * prep.q_obj[i];
            if which == Target::Position {
                // residual targets at the current coefficients: with corrected positions
                // the difference rows' residual is exactly y₀ − A c, so both methods
                // iterate on increments
                wm[s] = *w[s].to_rotation_matrix().matrix();
                corrected_p[s] = data.p[i] + vp[i];
            }
        }
        for (pi, pr) in prep.pairs.iter().enumerate() {
            let y = match which {
                Target::Orientation => {
                    let d = canonical(w[pr.i] * w[pr.j].inverse());
                    Vec3::new(d.i, d.j, d.k)
                }
                Target::Position => {
                    let expect = (wm[pr.i] + wm[pr.j]) * prep.d_obj[pi] / 2.0;
                    expect - (corrected_p[pr.j] - corrected_p[pr.i])
                }
            };
            out.push(y);
        }
    }
    Some(())
}

fn huber_weights(res: &[f64], k: f64) -> Vec<f64> {
    let mut s = res.to_vec();
    s.sort_by(f64::total_cmp);
    let med = s[s.len() / 2].max(1e-300);
    let c = k * med;
    res.iter().map(|&r| if r <= c { 1.0 } else { c / r }).collect()
}

fn objective(y: &[Vec3], w: &[f64]) -> f64 {
    y.iter().zip(w).map(|(v, w)| w * v.norm_squared()).sum()
}

fn rms(values: impl Iterator<Item = f64>) -> f64 {
    let (mut s, mut n) = (0.0, 0usize);
    for v in values {
        s += v * v;
        n += 1;
    }
    (s / n.max(1) as f64).sqrt()
}

/// RMS of the stage's residuals over a block's frames, in reporting units (degrees or mm).
fn residual_rms(y: &[Vec3], frames: &[usize], np: usize, which: Target) -> f64 {
    let of = frames.iter().flat_map(|&f| &y[f * np..(f + 1) * np]);
    match which {
        Target::Orientation => rms(of.map(|v| (2.0 * v.norm().min(1.0).asin()).to_degrees())),
        Target::Position => rms(of.map(|v| v.norm())),
    }
}

/// Fixes the reference zone's constant so that its field is zero at its centre. The other
/// zones' constants were solved relative to it, so they move by the same amount: a common
/// constant is exactly what the pairs cannot see, and the offsets between zones are kept.
fn fix_constants(prep: &Prepared, block: &Block, coefs: &mut Coefs) {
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

/// The coefficients of both fields, zone by zone.
struct FieldCoefs {
    q: Coefs,
    p: Coefs,
}

/// Runs one stage (orientation or position) on one block.
fn stage(
    prep: &Prepared,
    data: &FitData,
    block: &Block,
    which: Target,
    params: &FitParams,
    coefs: &mut FieldCoefs,
    reuse: Option<Design>,
) -> Result<(StageReport, Design), FitError> {
    let FieldCoefs { q: q_coefs, p: p_coefs } = coefs;
    let np = prep.npairs();
    let gradient = params.method == Method::Gradient;
    let ridge = params.ridge.map(|r| {
        (
            if which == Target::Orientation {
                r.orientation
            } else {
                r.position
            },
            r.degree_weighted,
        )
    });
    // the position stage does not change the rotations: their field is evaluated once
    let fixed_vq = (which == Target::Position).then(|| {
        let mut v = Vec::new();
        field_values(prep, q_coefs, &mut v);
        v
    });
    let mut field = Vec::new();
    let mut targets_at = |q: &Coefs, p: &Coefs, out: &mut Vec<Vec3>| match &fixed_vq {
        Some(vq) => {
            field_values(prep, p, &mut field);
            targets(prep, data, which, vq, &field, out)
        }
        None => {
            field_values(prep, q, &mut field);
            targets(prep, data, which, &field, &[], out)
        }
    };
    let mine = |q: &Coefs, p: &Coefs| {
        if which == Target::Orientation {
            q.clone()
        } else {
            p.clone()
        }
    };
    let penalty = |c: &Coefs| -> f64 {
        let Some((lambda, by_degree)) = ridge else { return 0.0 };
        let mut sum = 0.0;
        for &z in &block.zones {
            for t in 1..prep.r {
                let d = prep.basis.term_degree(t) as f64;
                let w = if by_degree { d * d } else { 1.0 };
                sum += lambda * w * w * (c[z][t][0].powi(2) + c[z][t][1].powi(2) + c[z][t][2].powi(2));
            }
        }
        sum
    };
    let objective_of = |y: &[Vec3], w: &[f64], c: &Coefs| -> f64 {
        block
            .frames
            .iter()
            .map(|&f| objective(&y[f * np..(f + 1) * np], &w[f * np..(f + 1) * np]))
            .sum::<f64>()
            + penalty(c)
    };
    let reweight = |y: &[Vec3], w: &mut [f64]| {
        if let Some(k) = params.huber_k {
            let norms: Vec<f64> = block
                .frames
                .iter()
                .flat_map(|&f| y[f * np..(f + 1) * np].iter().map(|v| v.norm()))
                .collect();
            let hw = huber_weights(&norms, k);
            for (i, &f) in block.frames.iter().enumerate() {
                w[f * np..(f + 1) * np].copy_from_slice(&hw[i * np..(i + 1) * np]);
            }
        }
    };

    let (mut y, mut y_new) = (Vec::new(), Vec::new());
    targets_at(q_coefs, p_coefs, &mut y)
        .ok_or_else(|| FitError::Numerical("|f_q| >= 1 at a calibration sensor".into()))?;
    let rms_before = residual_rms(&y, &block.frames, np, which);
    let mut weights = vec![1.0; y.len()];
    reweight(&y, &mut weights);
    let uniform = params.huber_k.is_none();
    // the design is fixed unless the IRLS weights change: factor it once (or take the
    // orientation stage's, when it is the same matrix)
    let mut design = match reuse {
        Some(d) => d,
        None => prep.design(
            block,
            params.method,
            (!uniform).then_some(&weights[..]),
            ridge,
            params.solver,
        )?,
    };
    let (sv, rank) = (design.singular_values.clone(), design.rank());
    if rank < block.ncols {
        let smallest = sv.iter().cloned().fold(f64::INFINITY, f64::min);
        let hint = if block.zones.len() > 1 {
            format!(" (zones {:?} fitted jointly)", block.zones)
        } else {
            String::new()
        };
        return Err(FitError::RankDeficient {
            stage: which.name(),
            rank,
            columns: block.ncols,
            smallest,
            hint,
        });
    }
    let linear = which == Target::Position && !gradient && params.huber_k.is_none();
    let mut obj = objective_of(&y, &weights, &mine(q_coefs, p_coefs));
    let mut iterations = 0;
    let mut stop = String::from("iteration limit reached");
    for it in 1..=params.max_iterations {
        iterations = it;
        let current = mine(q_coefs, p_coefs);
        let b = prep.rhs(&design, block, params.method, &y, ridge, &current);
        let dx = design.solve(&b);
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
        let (q_new, p_new) = if which == Target::Orientation {
            (cand.clone(), p_coefs.clone())
        } else {
            (q_coefs.clone(), cand.clone())
        };
        let Some(()) = targets_at(&q_new, &p_new, &mut y_new) else {
            stop = "the increment made |f_q| >= 1 (previous iterate kept)".into();
            break;
        };
        let obj_new = objective_of(&y_new, &weights, &cand);
        if obj_new > obj && !linear {
            stop = "the objective increased (previous iterate kept)".into();
            break;
        }
        let decrease = (obj - obj_new) / obj.max(1e-300);
        if which == Target::Orientation {
            *q_coefs = cand;
        } else {
            *p_coefs = cand;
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
            reweight(&y, &mut weights);
            design = prep.design(block, params.method, Some(&weights), ridge, params.solver)?;
            obj = objective_of(&y, &weights, &mine(q_coefs, p_coefs));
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
    Ok((report, design))
}

fn merge(reports: Vec<StageReport>) -> StageReport {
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

/// Fits the model's zones from calibration frames.
pub fn fit(object: &Object, data: &FitData, params: &FitParams) -> Result<Fitted, FitError> {
    if params.method == Method::Direct {
        return Err(FitError::Unsupported(
            "fit.method: direct fits against an optical truth: it needs calibration sessions with `optical` recordings (and cannot be used by fit.select)".into(),
        ));
    }
    let n = data.frames();
    if n == 0 {
        return Err(FitError::NoFrames);
    }
    let prep = prepare(object, data, params)?;
    let (k, r) = (prep.k, prep.r);
    let nz = params.zones.count();
    let mut warnings = Vec::new();
    // which frames each solve uses
    let blocks: Vec<Block> = match params.straddling {
        Straddling::Joint => {
            for b in 0..nz - 1 {
                let tied = (0..n).any(|f| {
                    let zs = &prep.zone[f * k..(f + 1) * k];
                    zs.contains(&b) && zs.contains(&(b + 1))
                });
                if !tied {
                    return Err(FitError::NoStraddling {
                        boundary_mm: params.zones.boundaries_mm[b],
                    });
                }
            }
            let mut offset = vec![None; nz];
            let mut skip = vec![0; nz];
            let mut col = 0;
            for z in 0..nz {
                offset[z] = Some(col);
                skip[z] = usize::from(z == 0);
                col += r - skip[z];
            }
            vec![Block {
                zones: (0..nz).collect(),
                offset,
                skip,
                ncols: col,
                frames: (0..n).collect(),
            }]
        }
        Straddling::Drop => (0..nz)
            .map(|z| {
                let mut offset = vec![None; nz];
                offset[z] = Some(0);
                let mut skip = vec![0; nz];
                skip[z] = 1;
                let frames: Vec<usize> = (0..n).filter(|&f| (0..k).all(|s| prep.zone[f * k + s] == z)).collect();
                Block {
                    zones: vec![z],
                    offset,
                    skip,
                    ncols: r - 1,
                    frames,
                }
            })
            .collect(),
    };
    // METHOD.md 5.5: the frame-count rule, per zone
    let needed = (2 * (r - 1)).div_ceil(k - 1);
    let warn_below = 5 * (r - 1) / (k - 1);
    for b in &blocks {
        for &z in &b.zones {
            let frames = match params.straddling {
                Straddling::Joint => prep.zones[z].frames,
                Straddling::Drop => b.frames.len(),
            };
            if frames == 0 {
                return Err(FitError::EmptyZone {
                    zone: z,
                    label: params.zones.label(z),
                });
            }
            if params.ridge.is_none() && frames < needed {
                return Err(FitError::TooFewFrames {
                    zone: z,
                    label: params.zones.label(z),
                    frames,
                    needed,
                    degree: params.degree,
                    terms: term_count(params.degree),
                });
            }
            if frames < warn_below {
                warnings.push(format!(
                    "zone {z} ({}) has {frames} frames, fewer than {warn_below} = 5(R-1)/(K-1): a fit just above the minimum generalises poorly",
                    params.zones.label(z)
                ));
            }
        }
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
    for b in &blocks {
        let (report, design) = stage(&prep, data, b, Target::Orientation, params, &mut coefs, None)?;
        reports_q.push(report);
        designs.push(same_design.then_some(design));
    }
    let mut reports_p = Vec::new();
    for (b, d) in blocks.iter().zip(designs) {
        reports_p.push(stage(&prep, data, b, Target::Position, params, &mut coefs, d)?.0);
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
    })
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
        return Err(FitError::Numerical(format!(
            "{} true poses for {} measured ones",
            truth_p.len(),
            data.p.len()
        )));
    }
    if params.ridge.is_some() || params.huber_k.is_some() {
        return Err(FitError::Unsupported(
            "fit.method: direct is plain least squares, as in Ikits et al.: remove fit.ridge and fit.huber_k".into(),
        ));
    }
    if data.frames() == 0 {
        return Err(FitError::NoFrames);
    }
    let prep = prepare(object, data, params)?;
    let r = prep.r;
    let mut zones = prep.zones.clone();
    let mut phi = vec![0.0; r];
    let (mut sv_min, mut sv_max) = (f64::INFINITY, 0.0f64);
    // squared residuals before (the raw errors) and after, position and orientation
    let (mut before, mut after) = ([0.0; 2], [0.0; 2]);
    for (z, sensors) in prep.by_zone.iter().enumerate() {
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
        let mut a = Mat::<f64>::zeros(n, r);
        let mut b = Mat::<f64>::zeros(n, 6);
        for (row, &i) in sensors.iter().enumerate() {
            prep.basis.eval(prep.u[i], &mut phi);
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
            before[0] += dp.norm_squared();
            before[1] += angle_deg(&e).powi(2);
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
        sv_min = sv.iter().cloned().fold(sv_min, f64::min);
        sv_max = sv_max.max(smax);
        let x = a.qr().solve_lstsq(&b);
        for c in 0..3 {
            *zones[z].position.component_mut(c) = (0..r).map(|t| x[(t, c)]).collect();
            *zones[z].orientation.component_mut(c) = (0..r).map(|t| x[(t, 3 + c)]).collect();
        }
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
            after[0] += dp.norm_squared();
            // the vector part's residual, as an angle (2 asin |v|)
            after[1] += (2.0 * dq.norm().min(1.0).asin()).to_degrees().powi(2);
        }
    }
    let m = data.p.len() as f64;
    let report = |which: usize| StageReport {
        iterations: 1,
        stop: "linear least squares against the truth (one exact solve)".into(),
        rms_before: (before[which] / m).sqrt(),
        rms_after: (after[which] / m).sqrt(),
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
    })
}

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
    use crate::model::file::{CompiledModel, Model};

    pub(crate) fn tetra() -> Object {
        crate::simulate::tetrahedron(200.0)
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
                // p_meas + f_p(p_meas) = p_true, by fixed point; a piecewise field that jumps
                // at a zone boundary can have no solution there: such poses are skipped
                let mut pm = pt;
                for _ in 0..60 {
                    let (fp, _, _) = truth.fields_at(&pm, &mut phi);
                    pm = pt - fp;
                }
                let (fp, v, _) = truth.fields_at(&pm, &mut phi);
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
        let object = tetra();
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
            let truth = model_of(basis, degree, zones.clone(), boundaries.clone()).compile();
            let data = measure(&truth, &object, poses);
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
