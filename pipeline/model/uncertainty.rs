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

/// The calibration sensors' positions as occupied cells.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Coverage {
    /// Cell edge, mm.
    pub cell_mm: f64,
    /// The low corner of cell (0, 0, 0), mm (a multiple of `cell_mm`).
    pub origin_mm: [f64; 3],
    /// Cells along x, y, z.
    pub dims: [usize; 3],
    /// Occupied cells.
    pub occupied: usize,
    /// Bitset of the cells (x fastest, then y, then z; bit `i % 8` of byte `i / 8`),
    /// zstd-compressed, base64.
    pub cells: String,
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
    #[error("uncertainty: coverage cells are not a zstd bitset of {0} cells")]
    Cells(usize),
}

/// The `q` quantile (type 7) of `v`, which it sorts.
pub fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let h = (v.len() - 1) as f64 * q;
    let (lo, hi) = (h.floor() as usize, h.ceil() as usize);
    v[lo] + (h - lo as f64) * (v[hi] - v[lo])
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

impl Coverage {
    /// The occupied cells of these positions (cells of `cell_mm` on a grid through 0).
    pub fn of(positions: &[Vec3], cell_mm: f64) -> Coverage {
        let finite: Vec<&Vec3> = positions.iter().filter(|p| p.iter().all(|x| x.is_finite())).collect();
        if finite.is_empty() {
            return Coverage {
                cell_mm,
                origin_mm: [0.0; 3],
                dims: [0; 3],
                occupied: 0,
                cells: crate::common::base64::encode(&zstd::encode_all(&[][..], 19).unwrap_or_default()),
            };
        }
        let lo = [0, 1, 2].map(|a| {
            finite
                .iter()
                .map(|p| (p[a] / cell_mm).floor())
                .fold(f64::INFINITY, f64::min)
        });
        let hi = [0, 1, 2].map(|a| {
            finite
                .iter()
                .map(|p| (p[a] / cell_mm).floor())
                .fold(f64::NEG_INFINITY, f64::max)
        });
        let dims = [0, 1, 2].map(|a| (hi[a] - lo[a]) as usize + 1);
        let mut bits = vec![0u8; (dims[0] * dims[1] * dims[2]).div_ceil(8)];
        for p in finite {
            let c = [0, 1, 2].map(|a| ((p[a] / cell_mm).floor() - lo[a]) as usize);
            let i = c[0] + dims[0] * (c[1] + dims[1] * c[2]);
            bits[i / 8] |= 1 << (i % 8);
        }
        let occupied = bits.iter().map(|b| b.count_ones() as usize).sum();
        Coverage {
            cell_mm,
            origin_mm: lo.map(|l| l * cell_mm),
            dims,
            occupied,
            cells: crate::common::base64::encode(&zstd::encode_all(&bits[..], 9).unwrap_or_default()),
        }
    }

    fn bits(&self) -> Result<Vec<u8>, UncertaintyError> {
        let n = self.dims.iter().product::<usize>();
        let bad = || UncertaintyError::Cells(n);
        let packed = crate::common::base64::decode(&self.cells).ok_or_else(bad)?;
        let bits = zstd::decode_all(&packed[..]).map_err(|_| bad())?;
        if bits.len() != n.div_ceil(8) {
            return Err(bad());
        }
        Ok(bits)
    }

    /// Which cells have an occupied cell's centre within `reach_mm` of their own centre:
    /// the occupied cells dilated by a ball of that radius, once (distances are measured
    /// between cell centres, to the cell's resolution).
    pub fn reach(&self, reach_mm: f64) -> Result<Reach, UncertaintyError> {
        let bits = self.bits()?;
        let cell = self.cell_mm;
        let pad = (reach_mm / cell).ceil().max(0.0) as usize;
        let dims = self.dims.map(|d| d + 2 * pad);
        let mut out = vec![false; dims[0] * dims[1] * dims[2]];
        // the offsets of the ball: cells whose centre is within reach of a centre
        let r2 = (reach_mm / cell).powi(2);
        let p = pad as i64;
        let mut ball = Vec::new();
        for dz in -p..=p {
            for dy in -p..=p {
                for dx in -p..=p {
                    if ((dx * dx + dy * dy + dz * dz) as f64) <= r2 + 1e-9 {
                        ball.push((dx, dy, dz));
                    }
                }
            }
        }
        let [nx, ny, _] = self.dims;
        for (i, _) in (0..nx * ny * self.dims[2])
            .map(|i| (i, bits[i / 8] >> (i % 8) & 1))
            .filter(|&(_, b)| b == 1)
        {
            let (x, y, z) = (
                (i % nx) as i64 + p,
                ((i / nx) % ny) as i64 + p,
                (i / (nx * ny)) as i64 + p,
            );
            for &(dx, dy, dz) in &ball {
                let j = (x + dx) as usize + dims[0] * ((y + dy) as usize + dims[1] * (z + dz) as usize);
                out[j] = true;
            }
        }
        Ok(Reach {
            origin: [0, 1, 2].map(|a| self.origin_mm[a] - pad as f64 * cell),
            cell,
            dims,
            within: out,
        })
    }
}

/// The calibration coverage dilated by the extrapolation distance.
#[derive(Clone, Debug, PartialEq)]
pub struct Reach {
    origin: [f64; 3],
    cell: f64,
    dims: [usize; 3],
    within: Vec<bool>,
}

impl Reach {
    /// True when no calibration cell's centre is within the reach of the cell of `p`.
    pub fn extrapolated(&self, p: &Vec3) -> bool {
        let mut idx = 0;
        let mut stride = 1;
        for a in 0..3 {
            let c = ((p[a] - self.origin[a]) / self.cell).floor();
            if !(c >= 0.0 && (c as usize) < self.dims[a]) {
                return true;
            }
            idx += c as usize * stride;
            stride *= self.dims[a];
        }
        !self.within[idx]
    }
}

/// One field's covariance, ready to evaluate.
#[derive(Clone, Debug, PartialEq)]
struct Compiled {
    /// Per block: its size, its zones, and its fold changes term-major: term `t`'s row holds
    /// `d_fc[t]` for every component `c` and fold `f` (component-major), so that the
    /// projections of a `J` are a sum of rows scaled by `J_t`.
    blocks: Vec<(usize, Vec<BlockZone>, Vec<f64>)>,
    /// Per zone: its block.
    block_of: Vec<usize>,
}

impl Compiled {
    fn new(covs: &[BlockCovariance], zones: usize) -> Result<Compiled, UncertaintyError> {
        let mut block_of = vec![usize::MAX; zones];
        let mut blocks = Vec::new();
        for (b, c) in covs.iter().enumerate() {
            let n = c.columns;
            let rows: Vec<&Vec<f64>> = (0..3).flat_map(|k| c.component(k)).collect();
            if let Some(d) = rows.iter().find(|d| d.len() != n) {
                return Err(UncertaintyError::Fold {
                    columns: n,
                    found: d.len(),
                });
            }
            let width = rows.len();
            let mut flat = vec![0.0; n * width];
            for (k, d) in rows.iter().enumerate() {
                for (t, &x) in d.iter().enumerate() {
                    flat[t * width + k] = x;
                }
            }
            for z in &c.zones {
                if z.zone >= zones || block_of[z.zone] != usize::MAX || z.offset + 1 > n + z.skip {
                    return Err(UncertaintyError::Zone(z.zone));
                }
                block_of[z.zone] = b;
            }
            blocks.push((n, c.zones.clone(), flat));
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
        let (n, zones, _) = &self.blocks[b];
        j.clear();
        j.resize(*n, 0.0);
        let reference = &zones[0];
        for bz in zones.iter().filter(|bz| bz.zone == z) {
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

    /// `d_fc · J` of a zone-`z` sensor with basis values `phi` (`phi0` at 0), without
    /// forming `J`: its zone's rows of the fold changes scaled by `φ_t`, less the gauge's
    /// (the reference zone's rows scaled by `φ_t(0)`); returns the block.
    fn project_phi(&self, z: usize, phi: &[f64], phi0: &[f64], out: &mut Vec<f64>) -> usize {
        let b = self.block_of[z];
        let (n, zones, flat) = &self.blocks[b];
        let width = flat.len() / (*n).max(1);
        out.clear();
        out.resize(width, 0.0);
        let arch = pulp::Arch::new();
        for bz in zones.iter().filter(|bz| bz.zone == z) {
            arch.dispatch(Project {
                rows: &flat[bz.offset * width..],
                width,
                v: &phi[bz.skip..],
                scale: 1.0,
                out,
            });
        }
        let reference = &zones[0];
        if reference.skip == 1 {
            arch.dispatch(Project {
                rows: &flat[reference.offset * width..],
                width,
                v: &phi0[1..],
                scale: -1.0,
                out,
            });
        }
        b
    }

    /// `d_fc · v` for every component `c` and fold `f` (component-major), `v` over block
    /// `b`'s columns, into `out`.
    #[cfg(test)]
    fn project(&self, b: usize, v: &[f64], out: &mut Vec<f64>) {
        let (n, _, flat) = &self.blocks[b];
        let width = flat.len() / (*n).max(1);
        out.clear();
        out.resize(width, 0.0);
        pulp::Arch::new().dispatch(Project {
            rows: flat,
            width,
            v,
            scale: 1.0,
            out,
        });
    }

    /// The variance per component of projections from [`Self::project`], inflated by
    /// `(t_{F−1} / z)²` for the jackknife's `F − 1` degrees of freedom (so that a normal
    /// bound from it is Student's).
    fn variance(p: &[f64]) -> [f64; 3] {
        let k = p.len() / 3;
        let inflation = student_inflation(k.saturating_sub(1));
        [0, 1, 2].map(|c| inflation * p[c * k..(c + 1) * k].iter().map(|x| x * x).sum::<f64>())
    }
}

/// `out += scale Σ_t v_t rows[t]` (rows of `width` values), in vectors of the
/// processor's width (chosen at run time by `pulp`, as the fit's kernels).
struct Project<'a> {
    rows: &'a [f64],
    width: usize,
    v: &'a [f64],
    scale: f64,
    out: &'a mut [f64],
}

impl pulp::WithSimd for Project<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, simd: S) {
        let (oh, ot) = S::as_mut_simd_f64s(self.out);
        for (t, &vt) in self.v.iter().enumerate() {
            if vt == 0.0 {
                continue;
            }
            let vt = self.scale * vt;
            let row = &self.rows[t * self.width..(t + 1) * self.width];
            let (rh, rt) = S::as_simd_f64s(row);
            let w = simd.splat_f64s(vt);
            for (o, r) in oh.iter_mut().zip(rh) {
                *o = simd.mul_add_e_f64s(w, *r, *o);
            }
            for (o, r) in ot.iter_mut().zip(rt) {
                *o += vt * *r;
            }
        }
    }
}

/// A model's uncertainty, ready to evaluate at poses and pairs.
#[derive(Clone, Debug, PartialEq)]
pub struct Evaluator {
    /// The position and orientation fields' covariances (none for a direct fit).
    fields: Option<(Compiled, Compiled)>,
    noise: NoiseModel,
    phi0: Vec<f64>,
}

/// What the evaluator needs of one sensor: per field its block and the projections of its
/// derivative `J` on the fold changes (the variances are sums of their squares, and a
/// pair's of their differences').
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Sensor {
    block: [usize; 2],
    proj: [Vec<f64>; 2],
}

impl Evaluator {
    /// The evaluator of `u`, for a model of `zones` zones whose basis is `0` at `phi0`.
    pub fn new(u: &Uncertainty, zones: usize, phi0: Vec<f64>) -> Result<Evaluator, UncertaintyError> {
        let n = &u.noise;
        let bins = n.edges_mm.len().saturating_sub(1);
        if n.pairs.len() != bins || n.distance_mm.len() != bins || n.rotation_deg.len() != bins {
            return Err(UncertaintyError::Noise(n.edges_mm.len()));
        }
        let fields = match (u.position.is_empty(), u.orientation.is_empty()) {
            (true, true) => None,
            _ => Some((
                Compiled::new(&u.position, zones)?,
                Compiled::new(&u.orientation, zones)?,
            )),
        };
        Ok(Evaluator {
            fields,
            noise: u.noise.clone(),
            phi0,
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
        for (k, field) in [position, orientation].into_iter().enumerate() {
            out.block[k] = field.project_phi(z, phi, &self.phi0, &mut out.proj[k]);
        }
        true
    }

    /// The 95 % bounds of the correction's own error at a sensor: position (mm) and
    /// rotation (degrees); NaN without a covariance.
    pub fn record(&self, s: &Sensor) -> (f64, f64) {
        if self.fields.is_none() {
            return (f64::NAN, f64::NAN);
        }
        let vp = Compiled::variance(&s.proj[0]);
        let vq = Compiled::variance(&s.proj[1]);
        (
            stored(norm_bound(&vp), false),
            stored(2.0 * norm_bound(&vq).to_degrees(), true),
        )
    }

    /// The variance of `δf(p_j) − δf(p_i)` per component (sensors of independent blocks:
    /// the sum of both).
    fn pair_variance(field: usize, i: &Sensor, j: &Sensor) -> [f64; 3] {
        let (pi, pj) = (&i.proj[field], &j.proj[field]);
        if i.block[field] == j.block[field] {
            let k = pi.len() / 3;
            [0, 1, 2].map(|c| {
                pi[c * k..(c + 1) * k]
                    .iter()
                    .zip(&pj[c * k..(c + 1) * k])
                    .map(|(a, b)| (b - a) * (b - a))
                    .sum()
            })
        } else {
            let (a, b) = (Compiled::variance(pi), Compiled::variance(pj));
            [0, 1, 2].map(|k| a[k] + b[k])
        }
    }

    /// The 95 % prediction bounds of a pair's errors after correction: distance (mm) and
    /// rotation (degrees); `direction` the unit vector from sensor i to j, `r_mm` the distance
    /// of the pair's midpoint from the transmitter.
    /// NaN without a covariance.
    pub fn pair(&self, i: &Sensor, j: &Sensor, direction: &Vec3, r_mm: f64) -> (f64, f64) {
        if self.fields.is_none() {
            return (f64::NAN, f64::NAN);
        }
        let vp = Self::pair_variance(0, i, j);
        let vd = (0..3).map(|c| direction[c] * direction[c] * vp[c]).sum::<f64>();
        let vq = Self::pair_variance(1, i, j);
        let (nd, nr) = self.noise.bounds(r_mm);
        let corr_d = scalar_bound(vd);
        let corr_r = 2.0 * norm_bound(&vq).to_degrees();
        (stored(nd.hypot(corr_d), false), stored(nr.hypot(corr_r), true))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn norm_bounds_match_chi_square_quantiles() {
        // exact: sqrt(χ²_3(0.95)) = 2.7955, sqrt(χ²_1(0.95)) = 1.9600
        let b3 = norm_bound(&[1.0, 1.0, 1.0]);
        assert!((b3 - 2.7955).abs() < 0.01, "{b3}");
        let b1 = norm_bound(&[4.0, 0.0, 0.0]);
        assert!((b1 / 2.0 - 1.96).abs() < 0.03, "{b1}");
        assert_eq!(norm_bound(&[0.0; 3]), 0.0);
        assert!((scalar_bound(4.0) - 3.92).abs() < 1e-3);
        // t_9 = 2.262, t_30 = 2.042 (two-sided 95 %)
        assert!((student_inflation(9).sqrt() * 1.96 - 2.262).abs() < 0.005);
        assert!((student_inflation(30).sqrt() * 1.96 - 2.042).abs() < 0.002);
    }

    #[test]
    fn a_monte_carlo_norm_is_within_its_bound_95_percent_of_the_time() {
        let mut rng = crate::common::random::Rng::derived(7, "norm-bound");
        let v = [4.0, 1.0, 0.25];
        let b = norm_bound(&v);
        let n = 100_000;
        let inside = (0..n)
            .filter(|_| v.iter().map(|s| (rng.normal() * s.sqrt()).powi(2)).sum::<f64>().sqrt() <= b)
            .count();
        let frac = inside as f64 / n as f64;
        assert!((frac - 0.95).abs() < 0.006, "{frac}");
    }

    #[test]
    fn coverage_round_trips_and_reach_is_a_ball() {
        let pts = vec![Vec3::new(5.0, 5.0, 5.0), Vec3::new(-95.0, 205.0, 5.0)];
        let c = Coverage::of(&pts, 10.0);
        assert_eq!(c.occupied, 2);
        assert_eq!(c.origin_mm, [-100.0, 0.0, 0.0]);
        let json = serde_json::to_string(&c).unwrap();
        let back: Coverage = serde_json::from_str(&json).unwrap();
        let reach = back.reach(30.0).unwrap();
        // the first cell's centre is (5, 5, 5); distances are between cell centres
        assert!(!reach.extrapolated(&Vec3::new(5.0, 5.0, 5.0)));
        assert!(!reach.extrapolated(&Vec3::new(39.0, 5.0, 5.0))); // centre 35: 30 mm
        assert!(reach.extrapolated(&Vec3::new(41.0, 5.0, 5.0))); // centre 45: 40 mm
        assert!(!reach.extrapolated(&Vec3::new(29.0, 29.0, 5.0))); // centre 25, 25: 28 mm
        assert!(reach.extrapolated(&Vec3::new(31.0, 31.0, 5.0))); // centre 35, 35: 42 mm
        assert!(reach.extrapolated(&Vec3::new(1000.0, 0.0, 0.0)));
        assert!(!reach.extrapolated(&Vec3::new(-95.0, 205.0, 30.0)));
        let mut broken = back.clone();
        broken.dims[0] += 1;
        assert_eq!(broken.reach(30.0).unwrap_err(), UncertaintyError::Cells(12 * 21));
    }

    #[test]
    fn noise_is_piecewise_by_bin_and_grows_beyond() {
        let n = NoiseModel {
            edges_mm: vec![100.0, 200.0, 300.0],
            pairs: vec![10, 10],
            distance_mm: vec![1.0, 2.0],
            rotation_deg: vec![0.1, 0.2],
            distance_exponents: [1.0, 2.0],
            rotation_exponents: [0.0, 0.0],
        };
        assert_eq!(n.bounds(50.0), (2.0, 0.1));
        assert_eq!(n.bounds(100.0), (1.0, 0.1));
        assert_eq!(n.bounds(150.0), (1.0, 0.1));
        assert_eq!(n.bounds(250.0), (2.0, 0.2));
        assert_eq!(n.bounds(600.0), (8.0, 0.2));
    }

    /// A one-zone block of two columns (terms 1 and 2) and two folds: the variance at a
    /// sensor is `Σ_f (d_f · J)²` with `J = φ_t − φ_t(0)`.
    #[test]
    fn the_jackknife_variance_keeps_the_gauge() {
        let cov = BlockCovariance {
            zones: vec![BlockZone {
                zone: 0,
                offset: 0,
                skip: 1,
            }],
            columns: 2,
            frames: 10,
            folds_skipped: 0,
            x: vec![vec![1.0, 0.0], vec![0.0, 2.0]],
            y: vec![vec![0.0, 0.0], vec![0.0, 0.0]],
            z: vec![vec![1.0, 1.0], vec![1.0, -1.0]],
        };
        let c = Compiled::new(std::slice::from_ref(&cov), 1).unwrap();
        let mut j = Vec::new();
        // φ = (1, 3, 5), φ(0) = (1, 1, 1): J = (2, 4)
        assert_eq!(c.jacobian(0, &[1.0, 3.0, 5.0], &[1.0, 1.0, 1.0], &mut j), 0);
        assert_eq!(j, vec![2.0, 4.0]);
        // x: 2² + 8²; y: 0; z: 6² + 2²
        let mut p = Vec::new();
        c.project(0, &j, &mut p);
        assert_eq!(p, vec![2.0, 8.0, 0.0, 0.0, 6.0, -2.0]);
        let v = Compiled::variance(&p);
        assert_eq!(v.map(|x| x / student_inflation(1)), [68.0, 0.0, 40.0]);
        // at the gauge's point J = 0
        c.jacobian(0, &[1.0, 1.0, 1.0], &[1.0, 1.0, 1.0], &mut j);
        c.project(0, &j, &mut p);
        assert_eq!(Compiled::variance(&p), [0.0; 3]);
        // without forming J: the same projections
        for phi in [[1.0, 3.0, 5.0], [0.5, -2.0, 7.0]] {
            c.jacobian(0, &phi, &[1.0, 1.0, 1.0], &mut j);
            c.project(0, &j, &mut p);
            let mut q = Vec::new();
            assert_eq!(c.project_phi(0, &phi, &[1.0, 1.0, 1.0], &mut q), 0);
            assert_eq!(p, q);
        }
        let mut bad = cov;
        bad.x[1].push(0.0);
        assert_eq!(
            Compiled::new(&[bad], 1).unwrap_err(),
            UncertaintyError::Fold { columns: 2, found: 3 }
        );
    }
}
