//! The fields during a fit: every calibration sensor's field value for the current
//! coefficients (8 sensors at a time, in kernels chosen at run time), and the per-pair
//! residual targets of the orientation and position stages (METHOD.md 5.1–5.2).

use nalgebra::{Quaternion, UnitQuaternion};

use crate::common::geometry::{Quat, Vec3, canonical};
use crate::fit::data::FitData;
use crate::fit::design::Coefs;
use crate::fit::prepare::Prepared;
use crate::model::basis::LANES;

/// Which of the two fields a stage fits.
#[derive(Clone, Copy, PartialEq, Eq)]
pub(crate) enum Target {
    Orientation,
    Position,
}

impl Target {
    pub(crate) fn name(self) -> &'static str {
        match self {
            Target::Orientation => "orientation",
            Target::Position => "position",
        }
    }
}

/// Sensors of a zone whose field values one task computes (a multiple of [`LANES`]).
const FIELD_BLOCK: usize = 512 * LANES;

/// Frames whose targets one task computes.
const TARGET_FRAMES: usize = 2048;

/// `out` made `n` zeros, written by the pool's threads: what `out.clear(); out.resize(n,
/// zero)` gives, the memset (and on fresh pages their faults) shared by the cores rather
/// than made by one while the others wait.
fn refill(out: &mut Vec<Vec3>, n: usize) {
    use rayon::prelude::*;
    out.clear();
    out.par_extend(rayon::iter::repeat_n(Vec3::zeros(), n));
}

/// Every sensor's field value, zone by zone, [`LANES`] sensors at a time, compiled for the
/// widest vector instructions the processor has (chosen at run time by `pulp`; the
/// arithmetic, and so the result, is the same on every path). Blocks of a zone's sensors
/// are computed in parallel, each by its own dispatch of the kernel (a closure inside a
/// kernel would be compiled without the kernel's instructions), lane group by lane group
/// as one pass would: the same bits on any number of threads.
/// Written into `out` (reused across iterations: fresh buffers of this size cost their page
/// faults every time).
pub(crate) fn field_values(prep: &Prepared, coefs: &Coefs, out: &mut Vec<Vec3>) {
    use rayon::prelude::*;
    refill(out, prep.sensors());
    if coefs.iter().flatten().all(|c| *c == [0.0; 3]) {
        return;
    }
    let fused = fused_multiply_add();
    let blocks: Vec<(usize, usize)> = (0..prep.by_zone.len())
        .flat_map(|z| (0..prep.by_zone[z].len().div_ceil(FIELD_BLOCK)).map(move |b| (z, b)))
        .collect();
    let values: Vec<Vec<Vec3>> = blocks
        .par_iter()
        .map(|&(z, b)| {
            let sensors = &prep.by_zone[z][b * FIELD_BLOCK..((b + 1) * FIELD_BLOCK).min(prep.by_zone[z].len())];
            let lanes = &prep.lanes[z][b * FIELD_BLOCK / LANES..];
            let mut v = Vec::with_capacity(sensors.len());
            pulp::Arch::new().dispatch(FieldValues {
                fused,
                basis: &prep.basis,
                sensors,
                lanes,
                coefs: &coefs[z],
                out: &mut v,
            });
            v
        })
        .collect();
    for (&(z, b), v) in blocks.iter().zip(values) {
        for (&i, value) in prep.by_zone[z][b * FIELD_BLOCK..].iter().zip(v) {
            out[i] = value;
        }
    }
}

/// The field values of a zone's `sensors` (`lanes`: their positions from the first).
struct FieldValues<'a> {
    /// Fused multiply–adds: what `pulp` dispatches to has them.
    fused: bool,
    basis: &'a crate::model::basis::Basis,
    sensors: &'a [usize],
    lanes: &'a [[[f64; LANES]; 3]],
    coefs: &'a [[f64; 3]],
    out: &'a mut Vec<Vec3>,
}

impl pulp::WithSimd for FieldValues<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        for (chunk, u) in self.sensors.chunks(LANES).zip(self.lanes) {
            let v = if self.fused {
                self.basis.field_lanes::<true>(u, self.coefs)
            } else {
                self.basis.field_lanes::<false>(u, self.coefs)
            };
            for l in 0..chunk.len() {
                self.out.push(Vec3::new(v[0][l], v[1][l], v[2][l]));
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

pub(crate) fn error_rotation(v: &Vec3) -> Option<Quat> {
    let n2 = v.norm_squared();
    (n2 < 1.0).then(|| UnitQuaternion::new_unchecked(Quaternion::new((1.0 - n2).sqrt(), v.x, v.y, v.z)))
}

/// The per-pair residual targets for these sensor field values (`vp` only for the
/// position stage).
/// Written into `out`; `None` when `|f_q| >= 1` at some sensor.
pub(crate) fn targets(
    prep: &Prepared,
    data: &FitData,
    which: Target,
    vq: &[Vec3],
    vp: &[Vec3],
    out: &mut Vec<Vec3>,
) -> Option<()> {
    targets_and_slopes(prep, data, which, (vq, vp), out, None)
}

/// [`targets`], and for each pair the matrix `M` of how its target moves with the
/// object's stations (`fit::refine`): with station `s` turned by `δa_s` (object frame,
/// `R_s ← exp(δa_s) R_s`) in the orientation stage, or moved by `δt_s` in the position
/// stage, the pair `(i, j)`'s target becomes `y + M (δ_j − δ_i)` to first order.
/// Orientation: `w_s ← w_s exp(−δa_s)`, so `D = w_i w_jᵀ ← (1 + [W_i (δa_j − δa_i)]×) D`,
/// whose vector part moves by `½ (s I − [v]×) W_i (δa_j − δa_i)` for `D = (s, v)`.
/// Position: `M = (W_i + W_j)/2`, the matrix of the expected vector.
pub(crate) fn targets_and_slopes(
    prep: &Prepared,
    data: &FitData,
    which: Target,
    fields: (&[Vec3], &[Vec3]),
    out: &mut Vec<Vec3>,
    slopes: Option<&mut Vec<nalgebra::Matrix3<f64>>>,
) -> Option<()> {
    use rayon::prelude::*;
    let np = prep.npairs();
    let n = data.frames() * np;
    refill(out, n);
    // the frames in parallel chunks, each pair's target computed alone: the same bits on
    // any number of threads
    let chunk = TARGET_FRAMES * np;
    let ok = match slopes {
        None => out
            .par_chunks_mut(chunk)
            .enumerate()
            .all(|(c, o)| frame_targets(prep, data, which, fields, c * TARGET_FRAMES, o, None)),
        Some(m) => {
            m.clear();
            m.resize(n, nalgebra::Matrix3::zeros());
            out.par_chunks_mut(chunk)
                .zip(m.par_chunks_mut(chunk))
                .enumerate()
                .all(|(c, (o, m))| frame_targets(prep, data, which, fields, c * TARGET_FRAMES, o, Some(m)))
        }
    };
    ok.then_some(())
}

/// The targets (and slopes) of the frames from `first` on, one per pair, into `out`;
/// `false` when `|f_q| >= 1` at some sensor.
fn frame_targets(
    prep: &Prepared,
    data: &FitData,
    which: Target,
    (vq, vp): (&[Vec3], &[Vec3]),
    first: usize,
    out: &mut [Vec3],
    mut slopes: Option<&mut [nalgebra::Matrix3<f64>]>,
) -> bool {
    let (k, np) = (prep.k, prep.npairs());
    let slope = slopes.is_some();
    // each sensor's corrected orientation times its station's inverse: the object's
    // orientation as that sensor sees it, so that `q_i r_ij q_jᵀ = w_i w_jᵀ` and
    // `(q_i t_ij − q_j t_ji)/2 = (w_i + w_j) d_ij / 2` with `d_ij = t_j − t_i`
    let mut w = vec![Quat::identity(); k];
    let mut wm = vec![nalgebra::Matrix3::<f64>::identity(); k];
    let mut corrected_p = vec![Vec3::zeros(); k];
    for (fo, o) in out.chunks_exact_mut(np).enumerate() {
        let f = first + fo;
        for s in 0..k {
            let i = f * k + s;
            let Some(e) = error_rotation(&vq[i]) else {
                return false;
            };
            w[s] = e * prep.q_obj(data, i);
            if which == Target::Position || slope {
                // residual targets at the current coefficients: with corrected positions
                // the difference rows' residual is exactly y₀ − A c, so both methods
                // iterate on increments
                wm[s] = *w[s].to_rotation_matrix().matrix();
            }
            if which == Target::Position {
                corrected_p[s] = data.p[i] + vp[i];
            }
        }
        for (pi, pr) in prep.pairs.iter().enumerate() {
            o[pi] = match which {
                Target::Orientation => {
                    let d = canonical(w[pr.i] * w[pr.j].inverse());
                    let v = Vec3::new(d.i, d.j, d.k);
                    if let Some(m) = slopes.as_deref_mut() {
                        let a = nalgebra::Matrix3::from_diagonal_element(d.w) - v.cross_matrix();
                        m[fo * np + pi] = a * wm[pr.i] / 2.0;
                    }
                    v
                }
                Target::Position => {
                    let wp = (wm[pr.i] + wm[pr.j]) / 2.0;
                    if let Some(m) = slopes.as_deref_mut() {
                        m[fo * np + pi] = wp;
                    }
                    wp * prep.d_obj[pi] - (corrected_p[pr.j] - corrected_p[pr.i])
                }
            };
        }
    }
    true
}
