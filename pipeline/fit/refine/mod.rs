//! `stages.fit.refine_object`: the object's station poses estimated jointly with the
//! fields (issue 14; the derivation and the gauge are in ARCHITECTURE.md, "The object
//! refined with the field").
//!
//! **Parameters.** Each station after the first has a rotation `a_s` (object frame,
//! `R_s ← exp(a_s) R_s`) and a translation `t_s`: `6(K − 1)` parameters. The first station's
//! pose is the object frame's gauge (the pairs see only relative poses); the object's
//! *size* (the root sum of squares of the stations' offsets `d_s = t_s − t_1`) is kept at
//! the nominal one, because a uniformly larger object is exactly a position field linear in
//! `p`.
//!
//! **Each stage, Gauss–Newton with the stations as extra columns.** The orientation stage
//! solves `[A | J_a] [δc_q; δa] ≈ y_q`, the position stage `[A | J_t | j_α] [δc_p; δt; δα] ≈
//! y_p`, with `A` the stage's design (its factorisation is the plain fit's, reused) and `J`
//! the targets' slopes (`fit::field::targets_and_slopes`). The station columns are
//! eliminated by a Schur complement: `X_k = A⁺ J_k` through the same factorisation, then
//! `(JᵀWJ − (RX)ᵀ(RX)) δs = JᵀWy − (RX)ᵀ(RX_y)` (`RᵀR = AᵀWA`, ridge rows included;
//! `JᵀWJ` and `JᵀWy` over the pairs themselves, so the per-frame reduction of the
//! difference rows loses nothing), and `δc = X_y − Σ_k δs_k X_k`.
//!
//! **The twist.** Stations turned in proportion to their offset (`a_s = α d_s`) with the
//! orientation field `α (p − c)/2` leave every orientation target unchanged to first order:
//! the orientation stage cannot see `α` and holds it (its increments are orthogonal to
//! `(d_s)`). The position stage sees it (the object's orientation then turns with its
//! position, which no position field reproduces) and estimates it with one more column:
//! the targets' derivative along the twist (stations turned, and the orientation field
//! moved by its least-squares response to the turn), by central differences. Each stage
//! refuses a step that would increase its objective. The two stages alternate until the
//! stations settle (a change below [`SETTLED_MM`]).
//!
//! **Standard errors.** The same grouped jackknife as the fields' (`fit::uncertainty`):
//! leaving fold `f` out moves the stations by `−H⁻¹ u_f`, `H` the Schur complement and
//! `u_f = (J_f − A_f X)ᵀ W y_f` the fold's profiled scores; the fields' fold-out changes
//! then include the stations' (`−Σ_k X_k δs_k`). A rotation's error adds the twist's
//! (`d_s² Var(α)`, the two stages taken as independent).
//!
//! **Sensor terms.** With `stages.fit.sensor_terms` the same driver carries each station's
//! coil-error terms as more extra columns, after the stations' (or alone, without
//! `refine_object`: then one pass of the two stages suffices, the orientation stage not
//! depending on the position one); their columns, gauge and step are [`sensors`]'s.
//!
//! **The nuisance field** (`nuisance`). A field that cannot follow the distortion leaves
//! a misfit, and the stations and terms, estimated jointly with it, take up the part of
//! that misfit they can: on a simulated scene without either effect, with the default
//! degree-4 field, the stations moved 0.1–0.2 mm and the validation errors rose by
//! +3.7 % / +2.6 %. So they are estimated jointly with a field of degree
//! `fit.nuisance_degree` (default 6, the highest this tool fits; the fit's own when that
//! is higher), on every n-th calibration frame (at most `fit.nuisance_frames`, default
//! 4096: its cost bounded), and then **held** while the study's field is fitted on every
//! frame. The study's field's covariance still carries their fold-out changes: the last
//! linearisation has their columns, with the nuisance fit's fold-out changes in place of
//! its own (fold `f` of `F` taking the nuisance fit's fold `⌊f F_n / F⌋`, the same span of
//! the recording). Their standard errors are the nuisance fit's (of an estimate from
//! fewer frames: honest for the values written). `model.json`'s `fit.nuisance` says which
//! field and frames. With `nuisance_degree` at or below the study's degree, one joint fit
//! as below.
//!
//! **Refusal.** When the object's orientations do not vary, a mounting rotation or offset
//! is exactly a linear field: the Schur complement is singular. A smallest eigenvalue below
//! [`SEPARABLE`] of the largest (in the stations' constrained directions) is refused, with
//! the axis the object turned least about.

use nalgebra::{DMatrix, Matrix3};

use crate::common::geometry::Vec3;
use crate::common::object::Object;
use crate::fit::config::FitParams;
use crate::fit::data::{FieldCovariance, FitData, FitError, Fitted};
use crate::fit::design::{Coefs, Design};
use crate::fit::field::{Target, field_values, targets_and_slopes};
use crate::fit::prepare::{Block, Prepared, fold_len};
use crate::fit::stage::{
    FieldCoefs, check_rank, fix_constants, huber_weights, merge, objective, penalty, residual_rms, stage_ridge, step,
};
use crate::fit::uncertainty::block_covariance;
use crate::model::file::{NuisanceReport, StageReport};
use crate::model::uncertainty::BlockCovariance;

use geometry::{Geometry, complement, constrained_step, orientation_spread};
use nuisance::Held;
pub(crate) use nuisance::fit;
use schur::{Linear, Schur};
use sensors::{COMPONENTS, Terms};

/// The stations have settled when an alternation moves none by more than this (mm, or mm
/// at the object's size for a rotation).
pub const SETTLED_MM: f64 = 1e-7;
/// Alternations of the two stages at most.
pub const MAX_ALTERNATIONS: usize = 30;
/// The smallest eigenvalue of the stations' information, relative to the largest, below
/// which their poses cannot be told from the field. On exact synthetic data (the unit
/// tests), an object turned at random by as little as 1° about every axis gives 0.11 and
/// recovers the stations exactly, while one turned about a single axis (by 0 to 90°) gives
/// 1e-3 down to 5e-7 and misses them by 1 mm: the position field's own gradient breaks the
/// degeneracy a little, and turning about one axis leaves a direction unseen.
pub const SEPARABLE: f64 = 1e-2;

/// The refined object and what the fit knows of it.
#[derive(Clone, Debug, PartialEq)]
pub struct RefinedObject {
    /// The stations' refined poses, in the study's object frame (the first station's pose
    /// and the size are the nominal ones).
    pub object: Object,
    /// Per station, the standard errors of its position (mm, object axes) and of its
    /// rotation (degrees, the object-frame rotation vector's components); zero for the
    /// first (the gauge).
    pub position_se_mm: Vec<[f64; 3]>,
    pub rotation_se_deg: Vec<[f64; 3]>,
    /// Alternations of the two stages.
    pub alternations: usize,
    /// The stations' information, smallest eigenvalue over largest: orientation stage,
    /// position stage (translations).
    pub separability: [f64; 2],
}

/// A stage's covariance at the end of the joint fit.
struct Finished {
    covariance: Vec<BlockCovariance>,
    /// Per block, the extra columns' fold-out changes (`√((F−1)/F) δs_f`), fold by fold.
    station_folds: Vec<Vec<Vec<f64>>>,
    /// The stations' separability, the sensor terms' (infinite when not estimated).
    separability: [f64; 2],
    /// The orientation field's response to a unit twist at the final state (zero without
    /// the stations, and in the position stage).
    twist: Coefs,
}

impl Finished {
    /// The fold-out changes of extra column `i`, squared and summed over every fold.
    fn var(&self, i: usize) -> f64 {
        self.station_folds.iter().flatten().map(|d| d[i] * d[i]).sum()
    }
}

/// The stations' step of one linearisation: the step `δs`, the Schur complement `H` in
/// the constrained directions `basis` (columns), and the separability checked (the
/// orientation stage's; the position stage's translations').
struct StationStep {
    ds: Vec<f64>,
    h: DMatrix<f64>,
    basis: DMatrix<f64>,
    separability: [f64; 2],
}

/// A stage's pair weights (its last IRLS weights) and the designs factored with them.
struct Weighted {
    weights: Vec<f64>,
    designs: Vec<Design>,
}

/// The joint fit's state.
struct Joint<'a> {
    prep: Prepared,
    data: &'a FitData,
    blocks: &'a [Block],
    params: &'a FitParams,
    geo: Geometry,
    coefs: FieldCoefs,
    /// Per stage (orientation, position), the weights and designs the last alternation left.
    cache: [Option<Weighted>; 2],
    /// The stations are estimated (`refine_object`).
    stations: bool,
    /// The sensor terms' columns per stage (`sensor_terms`), and their current values.
    beta: Option<[Vec<[Vec3; COMPONENTS]>; 2]>,
    terms: [Terms; 2],
    /// The sensor terms are estimated (else, with `beta`, held at `terms`).
    term_columns: bool,
}

/// The joint fit; with `held`, the stations and terms are held at the nuisance fit's and
/// only the fields move (their covariance still carries the held ones' fold-out changes).
/// Returns what a study's fit would hold of this one, too.
fn joint(
    object: &Object,
    data: &FitData,
    params: &FitParams,
    prep: Prepared,
    blocks: &[Block],
    warnings: Vec<String>,
    held: Option<Held>,
) -> Result<(Fitted, Held), FitError> {
    let (r, nz, k) = (prep.r, params.zones.count(), prep.k);
    let mut j = Joint {
        prep,
        data,
        blocks,
        params,
        geo: Geometry::new(held.as_ref().map_or(object, |h| &h.object)),
        coefs: FieldCoefs {
            q: vec![vec![[0.0; 3]; r]; nz],
            p: vec![vec![[0.0; 3]; r]; nz],
        },
        cache: [None, None],
        stations: params.refine_object && held.is_none(),
        beta: params.sensor_terms.then(|| sensors::columns(data)),
        terms: held.as_ref().map_or_else(
            || [vec![[0.0; COMPONENTS]; k], vec![[0.0; COMPONENTS]; k]],
            |h| h.terms.clone(),
        ),
        term_columns: held.is_none(),
    };
    if held.is_some() {
        j.prep.set_object(&j.geo.object);
    }
    let mut first: Option<(f64, f64)> = None;
    let mut alternations = 0;
    let mut settled = false;
    let mut last = None;
    let mut iterations = [0usize; 2];
    while alternations < MAX_ALTERNATIONS && !settled {
        alternations += 1;
        let before = j.geo.clone();
        let (o, twist) = j.stage(Target::Orientation, None)?;
        let twist = twist.expect("orientation stage");
        let (p, _) = j.stage(Target::Position, j.stations.then_some(&twist))?;
        iterations[0] += o.iterations;
        iterations[1] += p.iterations;
        first.get_or_insert((o.rms_before, p.rms_before));
        // without the stations the orientation stage does not depend on the position one
        settled = !j.stations || j.geo.distance(&before) < SETTLED_MM;
        last = Some((o, p, twist));
    }
    let (o, p, twist) = last.expect("one alternation");
    let (first_o, first_p) = first.expect("one alternation");
    let stop = match (j.stations, settled, &held) {
        (_, _, Some(h)) => Some(format!(
            "{} held at those of a degree-{} field on {} frames",
            params.extra_parameters(),
            h.report.degree,
            h.report.frames
        )),
        (false, _, None) => None,
        (true, true, None) => Some(format!(
            "stations settled after {alternations} alternations with the other stage"
        )),
        (true, false, None) => Some(format!(
            "{MAX_ALTERNATIONS} alternations with the other stage without the stations settling"
        )),
    };
    let report = |s: &StageReport, rms_before: f64, it: usize| StageReport {
        iterations: it,
        stop: stop.as_ref().map_or(s.stop.clone(), |t| format!("{}; {t}", s.stop)),
        rms_before,
        ..s.clone()
    };
    // the covariance with every extra column, held or not
    if let Some(h) = &held {
        j.stations = h.stations;
        j.term_columns = true;
    }
    let folds = |stage: usize| held.as_ref().map(|h| &h.folds[stage][..]);
    let o_end = j.finish(Target::Orientation, None, folds(0))?;
    let twist = if held.is_some() { o_end.twist.clone() } else { twist };
    let p_end = j.finish(Target::Position, j.stations.then_some(&twist), folds(1))?;
    let (refined, sensor_terms) = match &held {
        Some(h) => (h.refined.clone(), h.sensor_terms.clone()),
        None => (
            j.stations.then(|| j.refined(&o_end, &p_end, alternations)),
            j.beta.is_some().then(|| j.sensor_fit(&o_end, &p_end)),
        ),
    };
    let mut zones = j.prep.zones.clone();
    for (z, zone) in zones.iter_mut().enumerate() {
        for c in 0..3 {
            *zone.orientation.component_mut(c) = (0..r).map(|t| j.coefs.q[z][t][c]).collect();
            *zone.position.component_mut(c) = (0..r).map(|t| j.coefs.p[z][t][c]).collect();
        }
    }
    let used: usize = blocks.iter().map(|b| b.frames.len()).sum();
    let mine = Held {
        object: j.geo.object.clone(),
        terms: j.terms.clone(),
        stations: j.stations,
        folds: [o_end.station_folds.clone(), p_end.station_folds.clone()],
        refined: refined.clone(),
        sensor_terms: sensor_terms.clone(),
        report: NuisanceReport {
            degree: params.degree,
            frames: data.frames(),
            stride: 1,
        },
    };
    let fitted = Fitted {
        zones,
        orientation: report(&o, first_o, iterations[0]),
        position: report(&p, first_p, iterations[1]),
        frames: used,
        pairs: used * j.prep.npairs(),
        warnings,
        covariance: Some(FieldCovariance {
            orientation: o_end.covariance,
            position: p_end.covariance,
            blocks: blocks.iter().map(|b| b.frames.clone()).collect(),
        }),
        refined,
        sensor_terms,
        nuisance: held.map(|h| h.report),
    };
    Ok((fitted, mine))
}

impl Joint<'_> {
    /// The stations' columns (`3(K − 1)`, none without `refine_object`).
    fn ms(&self) -> usize {
        if self.stations { 3 * (self.prep.k - 1) } else { 0 }
    }

    /// The first sensor-term column: after the stations' and, in the position stage, the
    /// twist's.
    fn base(&self, which: Target) -> usize {
        self.ms() + usize::from(self.stations && which == Target::Position)
    }

    /// The stage's extra columns.
    fn m(&self, which: Target) -> usize {
        self.base(which)
            + self
                .beta
                .as_ref()
                .filter(|_| self.term_columns)
                .map_or(0, |_| sensors::columns_per_station(which) * self.prep.k)
    }

    fn field(&self, which: Target, c: &Coefs, terms: &Terms) -> Vec<Vec3> {
        let mut v = Vec::new();
        field_values(&self.prep, c, &mut v);
        if let Some(beta) = &self.beta {
            sensors::add(&mut v, &beta[usize::from(which == Target::Position)], terms);
        }
        v
    }

    /// The targets at these coefficients and sensor terms, the current geometry (`None`:
    /// `|f_q| ≥ 1`).
    fn targets(
        &self,
        which: Target,
        (q, p): (&Coefs, &Coefs),
        terms: &[Terms; 2],
        slopes: Option<&mut Vec<Matrix3<f64>>>,
    ) -> Option<Vec<Vec3>> {
        let vq = self.field(Target::Orientation, q, &terms[0]);
        let vp = if which == Target::Position {
            self.field(Target::Position, p, &terms[1])
        } else {
            Vec::new()
        };
        let mut y = Vec::new();
        targets_and_slopes(&self.prep, self.data, which, (&vq, &vp), &mut y, slopes).map(|()| y)
    }

    /// The orientation field moved by `h` times the twist response, constants fixed.
    fn q_twisted(&self, q: &Coefs, response: &Coefs, h: f64) -> Coefs {
        let mut out = q.clone();
        for (zo, zr) in out.iter_mut().zip(response) {
            for (o, r) in zo.iter_mut().zip(zr) {
                for c in 0..3 {
                    o[c] += h * r[c];
                }
            }
        }
        for b in self.blocks {
            fix_constants(&self.prep, b, &mut out);
        }
        out
    }

    /// The position targets' derivative along the twist, `−∂y/∂β` with `β = α L` (a
    /// rotation in radians at the object's size), by central differences.
    fn twist_column(&mut self, response: &Coefs) -> Option<Vec<Vec3>> {
        let h = 1e-6;
        let alpha = h / self.geo.size;
        let mut ys = Vec::with_capacity(2);
        for sign in [1.0, -1.0] {
            let g = self.geo.twisted(sign * alpha);
            self.prep.set_object(&g.object);
            let q = self.q_twisted(&self.coefs.q, response, sign * alpha);
            ys.push(self.targets(Target::Position, (&q, &self.coefs.p), &self.terms, None));
        }
        self.prep.set_object(&self.geo.object);
        let (yp, ym) = (ys[0].as_ref()?, ys[1].as_ref()?);
        Some(yp.iter().zip(ym).map(|(a, b)| -(a - b) / (2.0 * h)).collect())
    }

    fn design(&self, b: &Block, which: Target, weights: Option<&[f64]>) -> Result<Design, FitError> {
        let d = self.prep.design(
            b,
            self.params.method,
            weights,
            stage_ridge(self.params, which),
            self.params.solver,
        )?;
        check_rank(&d, b, which)?;
        Ok(d)
    }

    fn objective(&self, which: Target, y: &[Vec3], w: &[f64], c: &Coefs) -> f64 {
        let np = self.prep.npairs();
        let ridge = stage_ridge(self.params, which);
        self.blocks
            .iter()
            .map(|b| {
                b.frames
                    .iter()
                    .map(|&f| objective(&y[f * np..(f + 1) * np], &w[f * np..(f + 1) * np]))
                    .sum::<f64>()
                    + penalty(&self.prep, b, ridge, c)
            })
            .sum()
    }

    fn reweight(&self, y: &[Vec3], w: &mut [f64]) {
        let Some(k) = self.params.huber_k else { return };
        let np = self.prep.npairs();
        for b in self.blocks {
            let norms: Vec<f64> = b
                .frames
                .iter()
                .flat_map(|&f| y[f * np..(f + 1) * np].iter().map(|v| v.norm()))
                .collect();
            let hw = huber_weights(&norms, k);
            for (i, &f) in b.frames.iter().enumerate() {
                w[f * np..(f + 1) * np].copy_from_slice(&hw[i * np..(i + 1) * np]);
            }
        }
    }

    /// The stage's pair weights and designs: those the previous alternation left (its
    /// last IRLS weights), else at the current residuals.
    fn weights_and_designs(&mut self, which: Target, y: &[Vec3]) -> Result<Weighted, FitError> {
        let slot = usize::from(which == Target::Position);
        if let Some(w) = self.cache[slot].take() {
            return Ok(w);
        }
        let mut weights = vec![1.0; y.len()];
        self.reweight(y, &mut weights);
        let designs = self.designs(which, &weights)?;
        Ok(Weighted { weights, designs })
    }

    fn designs(&self, which: Target, weights: &[f64]) -> Result<Vec<Design>, FitError> {
        let uniform = self.params.huber_k.is_none();
        self.blocks
            .iter()
            .map(|b| self.design(b, which, (!uniform).then_some(weights)))
            .collect()
    }

    /// The step of a linearisation in the constrained directions (the stations' gauge,
    /// the sensor terms'), refused when the stations cannot be told from the field, with
    /// what the covariance needs.
    fn station_step(&self, which: Target, sys: &Schur) -> Result<StationStep, FitError> {
        let (ms, base, m) = (self.ms(), self.base(which), self.m(which));
        let station_basis = self.stations.then(|| {
            let mut constraint = self.geo.stacked();
            constraint.resize(base, 0.0);
            complement(&constraint)
        });
        let sensor_basis = self
            .beta
            .as_ref()
            .filter(|_| self.term_columns)
            .map(|_| sensors::basis(which, self.prep.k));
        let basis = sensors::block_diagonal(station_basis.clone(), sensor_basis.clone());
        if m == 0 {
            // everything held: the fields alone move
            return Ok(StationStep {
                ds: Vec::new(),
                h: DMatrix::zeros(0, 0),
                basis,
                separability: [f64::INFINITY; 2],
            });
        }
        let (ds, h, _) = constrained_step(&sys.s, &sys.g, &basis);
        debug_assert_eq!(ds.len(), m);
        let sub = |from: usize, to: usize, n: &DMatrix<f64>| {
            let s = sys.s.view((from, from), (to - from, to - from)).into_owned();
            constrained_step(&s, &sys.g[from..to], n).2
        };
        let mut separability = f64::INFINITY;
        if let Some(n) = &station_basis {
            let checked = match which {
                Target::Position => sub(0, ms, &complement(&self.geo.stacked())),
                Target::Orientation => sub(0, base, n),
            };
            if checked < SEPARABLE {
                return Err(FitError::ObjectInseparable {
                    stage: which.name(),
                    ratio: checked,
                    limit: SEPARABLE,
                    motion: orientation_spread(&self.prep, self.data),
                });
            }
            separability = checked;
        }
        // the sensor terms are told from the field by the stations' differences even when
        // the object never turns (each station's term is its own function of position,
        // the field is common): their information is reported, not refused
        let sensor_separability = sensor_basis.as_ref().map_or(f64::INFINITY, |n| sub(base, m, n));
        Ok(StationStep {
            ds,
            h,
            basis,
            separability: [separability, sensor_separability],
        })
    }

    /// The linearisation at the current state.
    fn linearise(
        &mut self,
        which: Target,
        twist: Option<&Coefs>,
        y: &[Vec3],
        slopes: &[Matrix3<f64>],
        w: &Weighted,
    ) -> Result<Schur, FitError> {
        let column = match twist {
            Some(t) => Some(self.twist_column(t).ok_or(FitError::OrientationOutOfRange)?),
            None => None,
        };
        let lin = Linear {
            y,
            slopes,
            weights: &w.weights,
            twist: column.as_deref(),
        };
        self.schur(which, &w.designs, &lin)
    }

    /// One stage over every block, the extra columns with the field's (module docs): its
    /// report and, for the orientation stage, the field's response to a unit twist.
    fn stage(&mut self, which: Target, twist: Option<&Coefs>) -> Result<(StageReport, Option<Coefs>), FitError> {
        let np = self.prep.npairs();
        let (ms, base) = (self.ms(), self.base(which));
        let slot = usize::from(which == Target::Position);
        let uniform = self.params.huber_k.is_none();
        if which == Target::Position {
            sensors::share(&mut self.terms);
        }
        // the slopes make the stations' columns: none while everything is held
        let with_slopes = self.m(which) > 0;
        let mut slopes = Vec::new();
        let mut y = self
            .targets(
                which,
                (&self.coefs.q, &self.coefs.p),
                &self.terms,
                with_slopes.then_some(&mut slopes),
            )
            .ok_or(FitError::OrientationOutOfRange)?;
        let frames: Vec<usize> = self.blocks.iter().flat_map(|b| b.frames.iter().copied()).collect();
        let rms_before = residual_rms(&y, &frames, np, which);
        let mut w = self.weights_and_designs(which, &y)?;
        let mine = |c: &FieldCoefs| match which {
            Target::Orientation => c.q.clone(),
            Target::Position => c.p.clone(),
        };
        let mut obj = self.objective(which, &y, &w.weights, &mine(&self.coefs));
        let mut stop = String::from("iteration limit reached");
        let mut iterations = 0;
        let mut response = None;
        for it in 1..=self.params.max_iterations {
            iterations = it;
            let sys = self.linearise(which, twist, &y, &slopes, &w)?;
            let ds = self.station_step(which, &sys)?.ds;
            if which == Target::Orientation {
                response = Some(self.twist_response(&sys));
            }
            // candidate fields, geometry and sensor terms
            let mut cand = mine(&self.coefs);
            for (b, x) in self.blocks.iter().zip(&sys.x) {
                let mut dx = x.y.clone();
                for (kk, xk) in x.cols.iter().enumerate() {
                    for i in 0..dx.nrows() {
                        for c in 0..3 {
                            dx[(i, c)] -= ds[kk] * xk[(i, c)];
                        }
                    }
                }
                cand = step(&self.prep, b, &cand, &dx);
            }
            let (geo, q) = match (self.stations, which) {
                (false, Target::Orientation) => (self.geo.clone(), cand.clone()),
                (false, Target::Position) => (self.geo.clone(), self.coefs.q.clone()),
                (true, Target::Orientation) => (self.geo.rotated(&ds[..ms]), cand.clone()),
                (true, Target::Position) => {
                    let alpha = ds[ms] / self.geo.size;
                    let q = self.q_twisted(&self.coefs.q, twist.expect("position"), alpha);
                    (self.geo.translated(&ds[..ms]).twisted(alpha), q)
                }
            };
            let p = if which == Target::Position {
                cand.clone()
            } else {
                self.coefs.p.clone()
            };
            let mut terms = self.terms.clone();
            if self.beta.is_some() && self.term_columns {
                sensors::step(which, &mut terms[slot], &ds[base..]);
            }
            self.prep.set_object(&geo.object);
            let mut slopes_new = Vec::new();
            let Some(y_new) = self.targets(which, (&q, &p), &terms, with_slopes.then_some(&mut slopes_new)) else {
                self.prep.set_object(&self.geo.object);
                stop = "the increment made |f_q| >= 1 (previous iterate kept)".into();
                break;
            };
            let obj_new = self.objective(which, &y_new, &w.weights, &cand);
            if obj_new > obj {
                self.prep.set_object(&self.geo.object);
                stop = "the objective increased (previous iterate kept)".into();
                break;
            }
            let decrease = (obj - obj_new) / obj.max(1e-300);
            self.geo = geo;
            self.coefs = FieldCoefs { q, p };
            self.terms = terms;
            y = y_new;
            slopes = slopes_new;
            obj = obj_new;
            if decrease < self.params.tolerance {
                stop = format!("relative decrease below {:e}", self.params.tolerance);
                break;
            }
            if !uniform {
                self.reweight(&y, &mut w.weights);
                w.designs = self.designs(which, &w.weights)?;
                obj = self.objective(which, &y, &w.weights, &mine(&self.coefs));
            }
        }
        let sv: Vec<f64> = w
            .designs
            .iter()
            .flat_map(|d| d.singular_values.iter().copied())
            .collect();
        let reports: Vec<StageReport> = self
            .blocks
            .iter()
            .zip(&w.designs)
            .map(|(b, d)| StageReport {
                iterations,
                stop: stop.clone(),
                rms_before,
                rms_after: residual_rms(&y, &b.frames, np, which),
                columns: b.ncols,
                rank: d.rank(),
                smallest_singular_value: sv.iter().cloned().fold(f64::INFINITY, f64::min),
                largest_singular_value: sv.iter().cloned().fold(0.0, f64::max),
            })
            .collect();
        let mut report = merge(reports);
        report.rms_before = rms_before;
        report.rms_after = residual_rms(&y, &frames, np, which);
        self.cache[slot] = Some(w);
        Ok((report, response))
    }

    /// δc for a unit twist (`δa = d`): `−Σ_k d_k X_k`, zone by zone.
    fn twist_response(&self, sys: &Schur) -> Coefs {
        let v = self.geo.stacked();
        let (r, ms) = (self.prep.r, if self.stations { v.len() } else { 0 });
        let mut resp = vec![vec![[0.0; 3]; r]; self.prep.zones.len()];
        for (b, x) in self.blocks.iter().zip(&sys.x) {
            for &z in &b.zones {
                let (off, sk) = (b.offset[z].expect("zone in block"), b.skip[z]);
                for t in sk..r {
                    for c in 0..3 {
                        resp[z][t][c] = -(0..ms).map(|kk| v[kk] * x.cols[kk][(off + t - sk, c)]).sum::<f64>();
                    }
                }
            }
        }
        resp
    }

    /// A stage's covariance at the final state (its last weights and designs): the fields'
    /// fold-out changes with the extra columns', and those columns' own (`held`: the
    /// nuisance fit's, per block, its folds mapped onto this fit's by their place in time).
    fn finish(
        &mut self,
        which: Target,
        twist: Option<&Coefs>,
        held: Option<&[Vec<Vec<f64>>]>,
    ) -> Result<Finished, FitError> {
        let m = self.m(which);
        let uniform = self.params.huber_k.is_none();
        let mut slopes = Vec::new();
        let y = self
            .targets(which, (&self.coefs.q, &self.coefs.p), &self.terms, Some(&mut slopes))
            .ok_or(FitError::OrientationOutOfRange)?;
        let w = self.weights_and_designs(which, &y)?;
        let sys = self.linearise(which, twist, &y, &slopes, &w)?;
        let StationStep {
            h, basis, separability, ..
        } = self.station_step(which, &sys)?;
        let hinv = h
            .clone()
            .try_inverse()
            .unwrap_or_else(|| DMatrix::zeros(h.nrows(), h.ncols()));
        let weights = (!uniform).then_some(&w.weights[..]);
        let mut covariance = Vec::new();
        let mut station_folds = Vec::new();
        for (bi, ((b, d), x)) in self.blocks.iter().zip(&w.designs).zip(&sys.x).enumerate() {
            let mut cov = block_covariance(&self.prep, b, self.params.method, d, &y, weights);
            let per = fold_len(b.frames.len());
            let scores = self.prep.scores(b, self.params.method, weights, &y, per);
            let folds = scores.len();
            let scale = ((folds.saturating_sub(1)) as f64 / folds.max(1) as f64).sqrt();
            let mut by_fold = Vec::with_capacity(folds);
            if let Some(h) = held {
                let given = &h[bi];
                by_fold.extend((0..folds).map(|f| given[f * given.len() / folds].clone()));
            }
            for (f, sc) in scores.iter().enumerate().filter(|_| held.is_none()) {
                // the fold's profiled scores
                let u: Vec<f64> = (0..m)
                    .map(|kk| {
                        let xk = &x.cols[kk];
                        let ax: f64 = (0..xk.nrows())
                            .map(|i| (0..3).map(|c| xk[(i, c)] * sc[i][c]).sum::<f64>())
                            .sum();
                        x.fold_scores[f][kk] - ax
                    })
                    .collect();
                let ur = basis.transpose() * nalgebra::DVector::from_column_slice(&u);
                let dz = -(&hinv * ur);
                by_fold.push((&basis * dz).iter().map(|v| v * scale).collect::<Vec<f64>>());
            }
            // the fields' fold-out changes include the stations' (`δc = −Σ_k X_k δs_k`)
            for (slot, &f) in cov.left_out.clone().iter().enumerate() {
                for c in 0..3 {
                    let comp = match c {
                        0 => &mut cov.x,
                        1 => &mut cov.y,
                        _ => &mut cov.z,
                    };
                    for (kk, xk) in x.cols.iter().enumerate() {
                        for i in 0..xk.nrows() {
                            comp[slot][i] -= xk[(i, c)] * by_fold[f][kk];
                        }
                    }
                }
            }
            station_folds.push(by_fold);
            covariance.push(cov);
        }
        let twist = match which {
            Target::Orientation => self.twist_response(&sys),
            Target::Position => vec![vec![[0.0; 3]; self.prep.r]; self.prep.zones.len()],
        };
        Ok(Finished {
            covariance,
            station_folds,
            separability,
            twist,
        })
    }
}

mod geometry;
mod nuisance;
mod results;
mod schur;
pub mod sensors;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod tests_nuisance;
#[cfg(test)]
mod tests_sensors;
