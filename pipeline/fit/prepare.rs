//! What a fit prepares once: every calibration sensor's zone and normalised position, the
//! zones' boxes and normalisations, the object's pair geometry, and the least-squares
//! problems (blocks) the zones are solved in, with the frame-count rule of METHOD.md 5.5.

use crate::common::geometry::{Quat, Vec3};
use crate::common::object::{Object, Pair};
use crate::common::zones::Straddling;
use crate::fit::config::FitParams;
use crate::fit::data::{FitData, FitError};
use crate::model::basis::{Basis, LANES, term_count};
use crate::model::file::{Field3, ModelZone};

/// Folds of the jackknife (ARCHITECTURE.md says how it was chosen): contiguous runs of a
/// block's frames, [`fold_len`] each (the last may be shorter).
pub const FOLDS: usize = 10;

/// Frames of each jackknife fold of a block of `frames` frames.
pub(crate) fn fold_len(frames: usize) -> usize {
    frames.div_ceil(FOLDS).max(1)
}

/// One least-squares problem: the zones it solves for and where their columns are.
pub(crate) struct Block {
    pub(crate) zones: Vec<usize>,
    /// Column of term `t` of zone `z`: `offset[z] + t - skip[z]` for `t >= skip[z]`.
    pub(crate) offset: Vec<Option<usize>>,
    /// 1 when the zone's constant is fixed (no column), else 0.
    pub(crate) skip: Vec<usize>,
    pub(crate) ncols: usize,
    pub(crate) frames: Vec<usize>,
}

/// Everything per sensor that does not change during the fit.
pub(crate) struct Prepared {
    pub(crate) k: usize,
    pub(crate) basis: Basis,
    pub(crate) r: usize,
    pub(crate) pairs: Vec<Pair>,
    /// Each station's inverse rotation `R_sᵀ` (see [`Prepared::q_obj`]).
    pub(crate) rho_inv: Vec<Quat>,
    /// `t_j − t_i` of each pair, object frame.
    pub(crate) d_obj: Vec<Vec3>,
    /// Each sensor's zone ([`Prepared::zone`]; two bytes, not eight: 21 MB for 872k kept
    /// frames).
    zone_of: Vec<u16>,
    /// The sensors (frame-major indices) of each zone.
    pub(crate) by_zone: Vec<Vec<usize>>,
    /// `u` of `by_zone`'s sensors, [`LANES`] at a time, axis-major (the last chunk padded).
    pub(crate) lanes: Vec<Vec<[[f64; LANES]; 3]>>,
    /// Each sensor's place in its zone's `by_zone` (and `lanes`): its normalised position
    /// is read there ([`Prepared::u`]), not held twice (21 MB for the long bench's 218k
    /// frames).
    pub(crate) slot: Vec<u32>,
    pub(crate) zones: Vec<ModelZone>,
}

/// Normalises the calibration sensors zone by zone and evaluates what the iterations reuse.
pub(crate) fn prepare(object: &Object, data: &FitData, params: &FitParams) -> Result<Prepared, FitError> {
    let k = data.k;
    let basis = Basis::new(params.basis, params.degree);
    let r = basis.len();
    let nz = params.zones.count();
    if nz > usize::from(u16::MAX) {
        return Err(FitError::Numerical(format!("{nz} zones: at most {}", u16::MAX)));
    }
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
    // each zone's list at its size (grown by doubling, one zone's was up to twice that)
    let mut counts = vec![0usize; nz];
    for &z in &zone {
        counts[z] += 1;
    }
    let mut by_zone: Vec<Vec<usize>> = counts.iter().map(|&c| Vec::with_capacity(c)).collect();
    let mut slot = Vec::with_capacity(data.p.len());
    for i in 0..data.p.len() {
        slot.push(u32::try_from(by_zone[zone[i]].len()).map_err(|_| {
            FitError::Numerical(format!(
                "{} calibration sensors in one zone: at most 2^32",
                data.p.len()
            ))
        })?);
        by_zone[zone[i]].push(i);
    }
    let u = |i: usize| {
        let (p, zz) = (&data.p[i], &zones[zone[i]]);
        [0, 1, 2].map(|a| (p[a] - zz.centre_mm[a]) / zz.scale_mm[a])
    };
    let lanes = by_zone
        .iter()
        .map(|sensors| {
            sensors
                .chunks(LANES)
                .map(|chunk| {
                    let mut l = [[0.0; LANES]; 3];
                    for (j, &i) in chunk.iter().enumerate() {
                        let ui = u(i);
                        for a in 0..3 {
                            l[a][j] = ui[a];
                        }
                    }
                    l
                })
                .collect()
        })
        .collect();
    let pairs = object.pairs();
    let rho_inv: Vec<Quat> = object.stations.iter().map(|st| st.r.inverse()).collect();
    let d_obj = pairs
        .iter()
        .map(|pr| object.stations[pr.j].t - object.stations[pr.i].t)
        .collect();
    Ok(Prepared {
        k,
        basis,
        r,
        pairs,
        rho_inv,
        d_obj,
        zone_of: zone.iter().map(|&z| z as u16).collect(),
        lanes,
        by_zone,
        slot,
        zones,
    })
}

impl Prepared {
    /// Takes the station poses of `object` (same stations, e.g. refined ones) for the
    /// residual targets: `rho_inv`, `d_obj` and the pairs.
    pub(crate) fn set_object(&mut self, object: &Object) {
        self.rho_inv = object.stations.iter().map(|st| st.r.inverse()).collect();
        self.pairs = object.pairs();
        for (d, pr) in self.d_obj.iter_mut().zip(&self.pairs) {
            *d = object.stations[pr.j].t - object.stations[pr.i].t;
        }
    }

    /// `q R_sᵀ` of sensor `i` (frame-major) of `data`: its measured rotation times its
    /// station's inverse, the object's rotation as the uncorrected sensor sees it. Computed
    /// where it is used, not held (32 bytes a sensor: 111 MB for 872k kept frames).
    #[inline]
    pub(crate) fn q_obj(&self, data: &FitData, i: usize) -> Quat {
        data.q[i] * self.rho_inv[i % self.k]
    }

    /// Sensor `i`'s zone.
    #[inline]
    pub(crate) fn zone(&self, i: usize) -> usize {
        usize::from(self.zone_of[i])
    }

    /// Sensor `i`'s normalised position (in its zone).
    #[inline]
    pub(crate) fn u(&self, i: usize) -> [f64; 3] {
        let s = self.slot[i] as usize;
        let l = &self.lanes[self.zone(i)][s / LANES];
        let j = s % LANES;
        [l[0][j], l[1][j], l[2][j]]
    }

    /// How many calibration sensors (frames × stations).
    pub(crate) fn sensors(&self) -> usize {
        self.slot.len()
    }

    pub(crate) fn npairs(&self) -> usize {
        self.pairs.len()
    }

    pub(crate) fn frames(&self) -> usize {
        self.zone_of.len() / self.k
    }

    /// Whether frame `f`'s sensors fall in different zones.
    pub(crate) fn straddles(&self, f: usize) -> bool {
        (1..self.k).any(|s| self.zone_of[f * self.k + s] != self.zone_of[f * self.k])
    }
}

/// The least-squares problems of a fit: with joint zones one block of every frame (each
/// boundary must be straddled), else one block per zone of the frames wholly inside it.
pub(crate) fn blocks(prep: &Prepared, params: &FitParams) -> Result<Vec<Block>, FitError> {
    let (k, r, n) = (prep.k, prep.r, prep.frames());
    let nz = params.zones.count();
    Ok(match params.straddling {
        Straddling::Joint => {
            for b in 0..nz - 1 {
                let tied = (0..n).any(|f| {
                    let zs = &prep.zone_of[f * k..(f + 1) * k];
                    zs.contains(&(b as u16)) && zs.contains(&(b as u16 + 1))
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
                let frames: Vec<usize> = (0..n).filter(|&f| (0..k).all(|s| prep.zone(f * k + s) == z)).collect();
                Block {
                    zones: vec![z],
                    offset,
                    skip,
                    ncols: r - 1,
                    frames,
                }
            })
            .collect(),
    })
}

/// METHOD.md 5.5, per zone: without ridge, fewer than `2(R−1)/(K−1)` frames are refused;
/// fewer than `5(R−1)/(K−1)` give a warning (returned).
pub(crate) fn frame_count_rule(prep: &Prepared, blocks: &[Block], params: &FitParams) -> Result<Vec<String>, FitError> {
    let (k, r) = (prep.k, prep.r);
    let needed = (2 * (r - 1)).div_ceil(k - 1);
    let warn_below = 5 * (r - 1) / (k - 1);
    let mut warnings = Vec::new();
    for b in blocks {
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
    Ok(warnings)
}
