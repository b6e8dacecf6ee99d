//! What a model knows about its own error (issue 13; the method is in ARCHITECTURE.md,
//! "The correction's own error"): the fields' estimation covariance, a pair-noise model by
//! distance from the transmitter, and where the calibration data was. Computed with the
//! fit (`fit::uncertainty`), stored in `model.json`, used by apply and `export-field`
//! without a refit.
//!
//! * **Covariance.** Per least-squares problem of the fit (a *block*: one zone, or the
//!   zones fitted jointly) and per field, the grouped jackknife over `F` folds of
//!   consecutive calibration frames: `Cov(x_c) = Σ_f d_fc d_fcᵀ`, where `d_fc` is the
//!   change of component `c`'s coefficients when fold `f` is left out, times
//!   `√((F − 1)/F)`. At a sensor, the field's error `δf_c = J·δx_c` with `J` the derivative
//!   of the field value with respect to the block's columns (including the gauge: the
//!   reference zone's field is zero at its centre), so `Var δf_c = Σ_f (J·d_fc)²`; a pair's
//!   difference uses `J_j − J_i`.
//! * **Bounds** (95 %), stored to 1 µm and 0.2″ ([`stored`]). A scalar: `1.96 σ`. The norm of a 3-vector with independent
//!   components of variances `v_c`: Satterthwaite's scaled χ² (`a χ²_ν`, `a = Σv²/Σv`,
//!   `ν = (Σv)²/Σv²`) with the Wilson–Hilferty quantile. A rotation bound is
//!   `2 |δv|` (the error quaternion's vector part is half the rotation vector), in degrees.
//! * **Noise.** The 95 % quantiles of the calibration's own pair errors after correction in
//!   bins of the distance of the pair's (measured) midpoint from the transmitter; beyond the last bin they grow
//!   as a power of the distance fitted to the bins.
//! * **Coverage.** The calibration sensors' positions, as occupied cubic cells (a bitset,
//!   zstd-compressed, base64); a pose is *extrapolated* when no occupied cell's centre is
//!   within the apply's `extrapolation_mm` of its own cell's centre.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::common::geometry::Vec3;

mod project;
pub use crate::model::coverage::{CellsError, Coverage, DistanceField, Reach};
use project::{Project, ProjectBoth};

/// The confidence of every bound.
pub const CONFIDENCE: f64 = 0.95;
/// The two-sided normal quantile of [`CONFIDENCE`].
const Z_TWO_SIDED: f64 = 1.959_963_984_540_054;
/// The one-sided normal quantile of [`CONFIDENCE`] (for χ² upper quantiles).
const Z_ONE_SIDED: f64 = 1.644_853_626_951_472_7;

/// The model's knowledge of its own error.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Uncertainty {
    /// How it was computed, in words.
    pub method: String,
    /// The confidence of every bound (0.95).
    pub confidence: f64,
    /// Folds of consecutive calibration frames of the jackknife.
    pub folds: usize,
    /// Per fitted block, the orientation field's covariance (quaternion vector-part units).
    pub orientation: Vec<BlockCovariance>,
    /// Per fitted block, the position field's covariance (mm).
    pub position: Vec<BlockCovariance>,
    pub noise: NoiseModel,
    pub coverage: Coverage,
    pub widening: Widening,
}

/// Where a zone's terms are among a block's columns: term `t ≥ skip` at `offset + t − skip`
/// (`skip` 1: the block's reference zone, whose constant is fixed by the gauge).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BlockZone {
    pub zone: usize,
    pub offset: usize,
    pub skip: usize,
}

/// One field's estimation covariance over one block's columns, as the jackknife's scaled
/// fold-out changes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct BlockCovariance {
    /// The block's zones, the first the reference of the gauge.
    pub zones: Vec<BlockZone>,
    pub columns: usize,
    /// Calibration frames of the block, and folds left out (a fold whose frames alone
    /// determine some coefficient cannot be left out: it is counted in `folds_skipped`).
    pub frames: usize,
    pub folds_skipped: usize,
    /// The folds (0-based, in time order) of the stored changes: the others were skipped.
    pub left_out: Vec<usize>,
    /// Per component (x, y, z), per fold: `√((F − 1)/F) (x_(−f) − x)`, `columns` values.
    pub x: Vec<Vec<f64>>,
    pub y: Vec<Vec<f64>>,
    pub z: Vec<Vec<f64>>,
}

impl BlockCovariance {
    pub fn component(&self, c: usize) -> &Vec<Vec<f64>> {
        [&self.x, &self.y, &self.z][c]
    }
}

/// The calibration's pair errors after correction, by distance from the transmitter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct NoiseModel {
    /// Bin edges of the distance of the pair's measured midpoint from the transmitter, mm
    /// (`n + 1`).
    pub edges_mm: Vec<f64>,
    /// Calibration pairs per bin.
    pub pairs: Vec<usize>,
    /// 95 % quantile of the distance error after correction per bin, mm.
    pub distance_mm: Vec<f64>,
    /// 95 % quantile of the rotation error after correction per bin, degrees.
    pub rotation_deg: Vec<f64>,
    /// Outside the bins both grow as a power of the distance, fitted to the bins on that
    /// side of their smallest value (clamped to 0–4): below the first edge as
    /// `(first edge / r)^inner`, beyond the last as `(r / last edge)^outer`; `[inner,
    /// outer]`.
    pub distance_exponents: [f64; 2],
    pub rotation_exponents: [f64; 2],
}

/// How much wider the correction's own bounds are beyond the calibration data, by a
/// sensor's distance to it (a pair: the larger of its two sensors' factors), calibrated
/// on the calibration itself (`fit::uncertainty::widening`; ARCHITECTURE.md, "Beyond the
/// data"): how much larger errors are, relative to their unwidened bounds, than those of
/// held-out pairs within the data. Two tables, as a position lies within the volume the
/// calibration was filtered to or beyond it: within, from each fold's frames corrected by
/// the model fitted without them, by their distance to the other folds' data (gaps
/// between passes); beyond, also from the calibration frames the volume filters dropped,
/// corrected by the model, by their distance to the data (beyond the data's faces). The
/// factor multiplies the correction's own (record) bounds and the pair bounds' correction
/// term; 1 in and near the data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Widening {
    /// Cell edge of the distances (between cell centres, [`Coverage::distances`]), mm.
    pub cell_mm: f64,
    /// Distances are counted up to this, mm (farther: as far).
    pub cap_mm: f64,
    /// Within the calibration's volume (everywhere, without volume filters): from the
    /// held-out folds; `pairs` are held-out pairs.
    pub within: Steps,
    /// Beyond the calibration's volume; none without volume filters or without frames
    /// they dropped (then `within` holds everywhere).
    pub beyond: Option<Beyond>,
}

/// Factors by distance to the calibration data, in bins.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Steps {
    /// Bin edges of the distance, mm (`n + 1`; none: no widening).
    pub edges_mm: Vec<f64>,
    /// The pairs measured per bin (a measured bin spanning several of these is counted in
    /// its first).
    pub pairs: Vec<usize>,
    /// Per bin, the factor of the position bounds (and of the pair distance's) and of the
    /// orientation bounds (and of the pair rotation's): ≥ 1, non-decreasing.
    pub position: Vec<f64>,
    pub orientation: Vec<f64>,
}

/// The widening beyond the volume the calibration was filtered to.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Beyond {
    pub volume: Volume,
    /// `pairs`: those of the frames the volume filters dropped; the factors: the larger
    /// of theirs and the held-out folds' (`within`) per bin, non-decreasing.
    pub steps: Steps,
}

/// The volume a calibration was filtered to (`stages.filter.calibration`'s
/// `max_radius_mm` and `half_space`, transmitter frame, mm).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Volume {
    pub max_radius_mm: Option<f64>,
    /// Points with `normal · p > offset_mm` are outside.
    pub half_space: Option<Plane>,
}

/// A plane `normal · p = offset_mm`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Plane {
    pub normal: [f64; 3],
    pub offset_mm: f64,
}

impl Volume {
    /// Whether `p` passes the volume filters.
    pub fn contains(&self, p: &Vec3) -> bool {
        self.max_radius_mm.is_none_or(|r| p.norm() <= r)
            && self
                .half_space
                .is_none_or(|h| Vec3::from(h.normal).dot(p) <= h.offset_mm)
    }
}

/// Cell edge of the widening's distances to the calibration data, mm, and the distance
/// they are counted to (what the fit writes; a model file says its own).
pub const WIDENING_CELL_MM: f64 = 20.0;
pub const WIDENING_CAP_MM: f64 = 200.0;

impl Widening {
    /// No widening (a model without held-out folds), on the fit's grid.
    pub fn none() -> Widening {
        Widening {
            cell_mm: WIDENING_CELL_MM,
            cap_mm: WIDENING_CAP_MM,
            within: Steps::default(),
            beyond: None,
        }
    }

    /// The tables: within, then beyond if any.
    fn tables(&self) -> impl Iterator<Item = &Steps> {
        std::iter::once(&self.within).chain(self.beyond.as_ref().map(|b| &b.steps))
    }

    /// The factors `[position, orientation]` at `d_mm` from the calibration data, within
    /// the calibration's volume or beyond it.
    pub fn factors(&self, d_mm: f64, within: bool) -> [f64; 2] {
        match (&self.beyond, within) {
            (Some(b), false) => b.steps.factors(d_mm),
            _ => self.within.factors(d_mm),
        }
    }
}

impl Steps {
    /// The factors `[position, orientation]` at `d_mm`.
    pub fn factors(&self, d_mm: f64) -> [f64; 2] {
        let n = self.position.len();
        if n == 0 || !self.is_consistent() {
            return [1.0; 2];
        }
        let i = self.edges_mm[1..n].partition_point(|&e| e <= d_mm);
        [self.position[i], self.orientation[i]]
    }

    /// Whether every bin has its edges, pairs and factors.
    fn is_consistent(&self) -> bool {
        let n = self.edges_mm.len().saturating_sub(1);
        self.pairs.len() == n && self.position.len() == n && self.orientation.len() == n
    }

    /// The last bin's low edge (beyond it the factor holds): none without bins.
    fn last_low_edge(&self) -> Option<f64> {
        (self.edges_mm.len() >= 2).then(|| self.edges_mm[self.edges_mm.len() - 2])
    }
}

/// Why a model's uncertainty cannot be used.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum UncertaintyError {
    #[error("uncertainty: a block of {columns} columns has a fold change of {found} values")]
    Fold { columns: usize, found: usize },
    #[error("uncertainty: zone {0} is in no block (or in two)")]
    Zone(usize),
    #[error("uncertainty: the noise bins' lengths do not match their {0} edges")]
    Noise(usize),
    #[error(transparent)]
    Cells(#[from] CellsError),
    #[error("uncertainty: the widening's bins do not match their {0} edges (or its cell is not > 0 mm)")]
    Widening(usize),
}

/// The 95 % bound of `|e|` for `e` normal with independent components of variances `v`.
pub fn norm_bound(v: &[f64]) -> f64 {
    let s: f64 = v.iter().sum();
    let s2: f64 = v.iter().map(|x| x * x).sum();
    if s.is_nan() || s <= 0.0 {
        return 0.0;
    }
    let (a, nu) = (s2 / s, s * s / s2);
    let c = 2.0 / (9.0 * nu);
    let chi2 = nu * (1.0 - c + Z_ONE_SIDED * c.sqrt()).powi(3);
    (a * chi2).sqrt()
}

/// `(t_ν / z)²` at the two-sided 95 % level: how much a variance estimated with `ν`
/// degrees of freedom is widened for a normal bound (Cornish–Fisher's expansion of
/// Student's quantile, within 0.1 % for `ν ≥ 5`); 1 without degrees of freedom to speak of.
pub fn student_inflation(nu: usize) -> f64 {
    if nu < 2 {
        return 1.0;
    }
    let (z, n) = (Z_TWO_SIDED, nu as f64);
    let t = z + (z.powi(3) + z) / (4.0 * n) + (5.0 * z.powi(5) + 16.0 * z.powi(3) + 3.0 * z) / (96.0 * n * n);
    (t / z).powi(2)
}

/// A bound as stored: millimetres to `2⁻¹⁰` mm (1 µm), degrees to `2⁻¹⁴`° (0.2″). A bound
/// has two or three significant digits; so stored, its low mantissa bytes are zero and the
/// columns compress to a fraction of their size (issue 12's output budget).
pub fn stored(x: f64, degrees: bool) -> f64 {
    let q = if degrees { 16384.0 } else { 1024.0 };
    (x * q).round() / q
}

/// The 95 % bound of `|e|` for a scalar `e` normal of variance `v`.
pub fn scalar_bound(v: f64) -> f64 {
    Z_TWO_SIDED * v.max(0.0).sqrt()
}

impl NoiseModel {
    fn at(&self, values: &[f64], exponents: [f64; 2], r: f64) -> f64 {
        let n = values.len();
        if n == 0 {
            return 0.0;
        }
        let (first, last) = (self.edges_mm[0], self.edges_mm[n]);
        if r >= last {
            return values[n - 1] * (r / last).powf(exponents[1]);
        }
        if r < first && r > 0.0 {
            return values[0] * (first / r).powf(exponents[0]);
        }
        let i = self.edges_mm[1..n].partition_point(|&e| e <= r);
        values[i]
    }

    /// The noise bounds `(distance mm, rotation deg)` of a pair at mean distance `r` mm.
    pub fn bounds(&self, r: f64) -> (f64, f64) {
        (
            self.at(&self.distance_mm, self.distance_exponents, r),
            self.at(&self.rotation_deg, self.rotation_exponents, r),
        )
    }
}

/// One field's covariance, ready to evaluate.
#[derive(Clone, Debug, PartialEq)]
struct Compiled {
    blocks: Vec<CompiledBlock>,
    /// Per zone: its block.
    block_of: Vec<usize>,
}

/// One block's fold changes, term-major: term `t`'s row holds `d_fc[t]` for every
/// component `c` and fold `f` (component-major, `width = 3F` values, padded with zeros to
/// `stride`, a multiple of the widest vector), so that the projections of a `J` are a sum
/// of rows scaled by `J_t`. In single precision: a projection is a sum of 34 products, its
/// relative error ~1e-7, and the bounds are stored to 1 µm.
#[derive(Clone, Debug, PartialEq)]
struct CompiledBlock {
    columns: usize,
    zones: Vec<BlockZone>,
    width: usize,
    stride: usize,
    rows: Vec<f32>,
    /// The gauge's part of every projection, `Σ_{t≥1} φ_t(0) d_fc[t]` of the reference
    /// zone's rows (zeros when its constant is a column).
    gauge: Vec<f32>,
}

/// Rows are padded to a multiple of this many values (16 single-precision lanes: AVX-512).
const LANES: usize = 16;

impl Compiled {
    fn new(covs: &[BlockCovariance], zones: usize, phi0: &[f64]) -> Result<Compiled, UncertaintyError> {
        let mut block_of = vec![usize::MAX; zones];
        let mut blocks = Vec::new();
        for (b, c) in covs.iter().enumerate() {
            let n = c.columns;
            let changes: Vec<&Vec<f64>> = (0..3).flat_map(|k| c.component(k)).collect();
            if let Some(d) = changes.iter().find(|d| d.len() != n) {
                return Err(UncertaintyError::Fold {
                    columns: n,
                    found: d.len(),
                });
            }
            let width = changes.len();
            let stride = width.div_ceil(LANES) * LANES;
            let mut rows = vec![0.0f32; n * stride];
            for (k, d) in changes.iter().enumerate() {
                for (t, &x) in d.iter().enumerate() {
                    rows[t * stride + k] = x as f32;
                }
            }
            for z in &c.zones {
                if z.zone >= zones || block_of[z.zone] != usize::MAX || z.offset + 1 > n + z.skip {
                    return Err(UncertaintyError::Zone(z.zone));
                }
                block_of[z.zone] = b;
            }
            let mut gauge = vec![0.0f32; stride];
            let reference = &c.zones[0];
            if reference.skip == 1 && phi0.len() > 1 {
                let terms = (phi0.len() - 1).min(n - reference.offset);
                pulp::Arch::new().dispatch(Project {
                    rows: &rows[reference.offset * stride..],
                    stride,
                    v: &phi0[1..1 + terms],
                    out: &mut gauge,
                });
            }
            blocks.push(CompiledBlock {
                columns: n,
                zones: c.zones.clone(),
                width,
                stride,
                rows,
                gauge,
            });
        }
        if let Some(z) = block_of.iter().position(|&b| b == usize::MAX) {
            return Err(UncertaintyError::Zone(z));
        }
        Ok(Compiled { blocks, block_of })
    }

    /// `J`, the derivative of a zone-`z` sensor's field value (basis values `phi`; `phi0`
    /// at 0) with respect to its block's columns, into `j`; returns the block. (What
    /// [`Self::project_phi`] projects without forming it.)
    #[cfg(test)]
    fn jacobian(&self, z: usize, phi: &[f64], phi0: &[f64], j: &mut Vec<f64>) -> usize {
        let b = self.block_of[z];
        let block = &self.blocks[b];
        j.clear();
        j.resize(block.columns, 0.0);
        let reference = &block.zones[0];
        for bz in block.zones.iter().filter(|bz| bz.zone == z) {
            for t in bz.skip..phi.len() {
                j[bz.offset + t - bz.skip] += phi[t];
            }
        }
        if reference.skip == 1 {
            // the gauge: the reference zone's constant follows its other terms
            for t in 1..phi.len() {
                j[reference.offset + t - 1] -= phi0[t];
            }
        }
        b
    }

    /// `d_fc · J` of a zone-`z` sensor with basis values `phi`, without forming `J`: its
    /// zone's rows of the fold changes scaled by `φ_t`, less the gauge's part; into `out`
    /// (`stride` values, the first `width` meaningful); returns the block.
    fn project_phi(&self, z: usize, phi: &[f64], out: &mut Vec<f32>) -> usize {
        let b = self.block_of[z];
        let block = &self.blocks[b];
        out.clear();
        out.extend(block.gauge.iter().map(|g| -g));
        let arch = pulp::Arch::new();
        for bz in block.zones.iter().filter(|bz| bz.zone == z) {
            arch.dispatch(Project {
                rows: &block.rows[bz.offset * block.stride..],
                stride: block.stride,
                v: &phi[bz.skip..],
                out,
            });
        }
        b
    }

    /// [`Self::project_phi`] of both fields at once, when each has one part for zone `z`,
    /// with the same terms and rows of the same length (the default models): one pass over
    /// the terms, twice the independent sums in flight, the same bits. `None` otherwise
    /// (nothing written).
    fn project_phi_both(fields: [&Compiled; 2], z: usize, phi: &[f64], out: &mut [Vec<f32>; 2]) -> Option<[usize; 2]> {
        let b = fields.map(|f| f.block_of[z]);
        let blocks = [0, 1].map(|k| &fields[k].blocks[b[k]]);
        let part = |k: usize| {
            let mut of_zone = blocks[k].zones.iter().filter(|bz| bz.zone == z);
            match (of_zone.next(), of_zone.next()) {
                (Some(bz), None) => Some(bz),
                _ => None,
            }
        };
        let (p0, p1) = (part(0)?, part(1)?);
        if p0.skip != p1.skip || blocks[0].stride != blocks[1].stride {
            return None;
        }
        let stride = blocks[0].stride;
        for k in 0..2 {
            out[k].clear();
            out[k].extend(blocks[k].gauge.iter().map(|g| -g));
        }
        let [o0, o1] = out;
        pulp::Arch::new().dispatch(ProjectBoth {
            rows: [
                &blocks[0].rows[p0.offset * stride..],
                &blocks[1].rows[p1.offset * stride..],
            ],
            stride,
            v: &phi[p0.skip..],
            out: [o0, o1],
        });
        Some(b)
    }

    /// `d_fc · v` for every component `c` and fold `f` (component-major), `v` over block
    /// `b`'s columns, into `out` (`width` values).
    #[cfg(test)]
    fn project(&self, b: usize, v: &[f64], out: &mut Vec<f32>) {
        let block = &self.blocks[b];
        out.clear();
        out.resize(block.stride, 0.0);
        pulp::Arch::new().dispatch(Project {
            rows: &block.rows,
            stride: block.stride,
            v,
            out,
        });
        out.truncate(block.width);
    }

    /// The variance per component of projections from [`Self::project`] (`3F` values),
    /// inflated by `(t_{F−1} / z)²` for the jackknife's `F − 1` degrees of freedom (so that
    /// a normal bound from it is Student's).
    fn variance(p: &[f32]) -> [f64; 3] {
        let k = p.len() / 3;
        let inflation = student_inflation(k.saturating_sub(1));
        [0, 1, 2].map(|c| {
            inflation
                * p[c * k..(c + 1) * k]
                    .iter()
                    .map(|&x| f64::from(x) * f64::from(x))
                    .sum::<f64>()
        })
    }
}

/// A model's uncertainty, ready to evaluate at poses and pairs.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluator {
    /// The position and orientation fields' covariances (none for a direct fit).
    fields: Option<(Compiled, Compiled)>,
    noise: NoiseModel,
    phi0: Vec<f64>,
    widening: Widening,
    coverage: Coverage,
    /// The distance to the calibration data on the widening's grid, made at first use.
    distances: std::sync::OnceLock<std::sync::Arc<DistanceField>>,
}

/// What the evaluator needs of one sensor: per field its block and the projections of its
/// derivative `J` on the fold changes (the variances are sums of their squares, and a
/// pair's of their differences').
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sensor {
    block: [usize; 2],
    /// Per field, its projections (`width` values, then padding).
    proj: [Vec<f32>; 2],
    width: [usize; 2],
}

impl Sensor {
    /// Field `k`'s (0 position, 1 orientation) block.
    pub fn block(&self, k: usize) -> usize {
        self.block[k]
    }

    /// Field `k`'s projections on the fold changes (component-major, then fold).
    pub fn proj(&self, k: usize) -> &[f32] {
        &self.proj[k][..self.width[k]]
    }
}

impl Evaluator {
    /// The evaluator of `u`, for a model of `zones` zones whose basis is `0` at `phi0`.
    pub fn new(u: &Uncertainty, zones: usize, phi0: Vec<f64>) -> Result<Evaluator, UncertaintyError> {
        let n = &u.noise;
        let bins = n.edges_mm.len().saturating_sub(1);
        if n.pairs.len() != bins || n.distance_mm.len() != bins || n.rotation_deg.len() != bins {
            return Err(UncertaintyError::Noise(n.edges_mm.len()));
        }
        let w = &u.widening;
        if let Some(t) = w.tables().find(|t| !t.is_consistent()) {
            return Err(UncertaintyError::Widening(t.edges_mm.len()));
        }
        if w.cell_mm <= 0.0 {
            return Err(UncertaintyError::Widening(w.within.edges_mm.len()));
        }
        // the coverage decodes (its distance field is made when first needed)
        u.coverage.bits()?;
        let fields = match (u.position.is_empty(), u.orientation.is_empty()) {
            (true, true) => None,
            _ => Some((
                Compiled::new(&u.position, zones, &phi0)?,
                Compiled::new(&u.orientation, zones, &phi0)?,
            )),
        };
        Ok(Evaluator {
            fields,
            noise: u.noise.clone(),
            phi0,
            widening: u.widening.clone(),
            coverage: u.coverage.clone(),
            distances: std::sync::OnceLock::new(),
        })
    }

    /// Whether the fields' covariance is known (not for a direct fit).
    pub fn has_covariance(&self) -> bool {
        self.fields.is_some()
    }

    /// A sensor of zone `z` with basis values `phi`, into `out`; false without a
    /// covariance.
    pub fn sensor(&self, z: usize, phi: &[f64], out: &mut Sensor) -> bool {
        let Some((position, orientation)) = &self.fields else {
            return false;
        };
        let fields = [position, orientation];
        match Compiled::project_phi_both(fields, z, phi, &mut out.proj) {
            Some(b) => out.block = b,
            None => {
                for (k, field) in fields.into_iter().enumerate() {
                    out.block[k] = field.project_phi(z, phi, &mut out.proj[k]);
                }
            }
        }
        for (k, field) in fields.into_iter().enumerate() {
            out.width[k] = field.blocks[out.block[k]].width;
        }
        true
    }

    /// The calibration's coverage.
    pub fn coverage(&self) -> &Coverage {
        &self.coverage
    }

    /// The widening factors `[position, orientation]` of the correction's own bounds at a
    /// measured position ([`Widening`]).
    pub fn widening_at(&self, p: &Vec3) -> [f64; 2] {
        let w = &self.widening;
        // beyond a table's last low edge its factor is its last: no need to measure farther
        let Some(last) = w.tables().filter_map(Steps::last_low_edge).max_by(f64::total_cmp) else {
            return [1.0; 2];
        };
        let field = self.distances.get_or_init(|| {
            self.coverage
                .shared_distances(w.cell_mm, w.cap_mm.min(last))
                .expect("the coverage was checked by Evaluator::new")
        });
        let within = w.beyond.as_ref().is_none_or(|b| b.volume.contains(p));
        w.factors(field.at(p), within)
    }

    /// The 95 % bounds of the correction's own error at a sensor: position (mm) and
    /// rotation (degrees), widened by `widen` ([`Self::widening_at`]); NaN without a
    /// covariance.
    pub fn record(&self, s: &Sensor, widen: [f64; 2]) -> (f64, f64) {
        if self.fields.is_none() {
            return (f64::NAN, f64::NAN);
        }
        let vp = Compiled::variance(s.proj(0));
        let vq = Compiled::variance(s.proj(1));
        (
            stored(widen[0] * norm_bound(&vp), false),
            stored(widen[1] * 2.0 * norm_bound(&vq).to_degrees(), true),
        )
    }

    /// The variance of `δf(p_j) − δf(p_i)` per component (sensors of independent blocks:
    /// the sum of both).
    fn pair_variance(field: usize, i: &Sensor, j: &Sensor) -> [f64; 3] {
        let (pi, pj) = (i.proj(field), j.proj(field));
        if i.block[field] == j.block[field] {
            let k = pi.len() / 3;
            let inflation = student_inflation(k.saturating_sub(1));
            [0, 1, 2].map(|c| {
                inflation
                    * pi[c * k..(c + 1) * k]
                        .iter()
                        .zip(&pj[c * k..(c + 1) * k])
                        .map(|(&a, &b)| (f64::from(b) - f64::from(a)).powi(2))
                        .sum::<f64>()
            })
        } else {
            let (a, b) = (Compiled::variance(pi), Compiled::variance(pj));
            [0, 1, 2].map(|k| a[k] + b[k])
        }
    }

    /// The parts of a pair's 95 % prediction bounds, unwidened: `[noise, correction]` of
    /// the distance (mm) and of the rotation (degrees); `direction` the unit vector from
    /// sensor i to j, `r_mm` the distance of the pair's midpoint from the transmitter.
    /// None without a covariance.
    pub fn pair_parts(&self, i: &Sensor, j: &Sensor, direction: &Vec3, r_mm: f64) -> Option<[[f64; 2]; 2]> {
        self.fields.as_ref()?;
        let vp = Self::pair_variance(0, i, j);
        let vd = (0..3).map(|c| direction[c] * direction[c] * vp[c]).sum::<f64>();
        let vq = Self::pair_variance(1, i, j);
        let (nd, nr) = self.noise.bounds(r_mm);
        Some([[nd, scalar_bound(vd)], [nr, 2.0 * norm_bound(&vq).to_degrees()]])
    }

    /// The 95 % prediction bounds of a pair's errors after correction: distance (mm) and
    /// rotation (degrees), the noise in quadrature with the correction's own bound, widened
    /// by `widen` (the larger of its sensors' factors; [`Self::pair_parts`]). NaN without
    /// a covariance.
    pub fn pair(&self, i: &Sensor, j: &Sensor, direction: &Vec3, r_mm: f64, widen: [f64; 2]) -> (f64, f64) {
        match self.pair_parts(i, j, direction, r_mm) {
            None => (f64::NAN, f64::NAN),
            Some([[nd, cd], [nr, cr]]) => (
                stored(nd.hypot(widen[0] * cd), false),
                stored(nr.hypot(widen[1] * cr), true),
            ),
        }
    }
}

#[cfg(test)]
mod tests;
