//! The `filter` stage (METHOD.md section 6): which frames of a session are used. Each
//! filter drops whole frames; every frame keeps the first reason that dropped it, and the
//! report counts frames by reason.
//!
//! In order: frames that could not be aligned; data quality (tracker status flags, frames
//! whose time does not increase, exact duplicates of the previous frame — a resting sensor);
//! volume (a sensor farther than `max_radius_mm`, or beyond a half-space); pair-error
//! thresholds, reduced over the frame's pairs by `max` (any pair) or `mean` (the frame's
//! mean error, the thesis' "erreur moyenne"); the statistical filter (any pair above
//! mean + k·SD of the pairs that survived so far, per metric — annex VI); frames straddling
//! zones when `partition.straddling` is `drop`; and seeded random subsampling (N frames, or
//! N per zone, a frame's zone being its centroid's).
//!
//! Pair-error filters select on the errors *before* correction: they bias the "before"
//! statistics and remove the frames the correction is for. Validation is therefore
//! reported both with and without its filters, and a robust fit is preferable for
//! calibration.

use std::collections::BTreeMap;

use crate::common::frameset::FrameSet;
use crate::common::geometry::{Quat, Vec3};
use crate::common::metrics::PairErrors;
use crate::common::random::Rng;
use crate::common::zones::{Straddling, Zones};
use crate::filter::config::{FilterParams, Reduce};
use crate::filter::partition::{frame_zone, straddles};
use crate::pairs::errors::PairErrorTable;

/// Why a frame was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum DropReason {
    AlignmentGap,
    Flagged,
    OutOfOrder,
    Duplicate,
    Radius,
    HalfSpace,
    DistanceError,
    RotationError,
    Statistical,
    Straddling,
    Subsample,
}

impl DropReason {
    pub const ALL: [DropReason; 11] = [
        DropReason::AlignmentGap,
        DropReason::Flagged,
        DropReason::OutOfOrder,
        DropReason::Duplicate,
        DropReason::Radius,
        DropReason::HalfSpace,
        DropReason::DistanceError,
        DropReason::RotationError,
        DropReason::Statistical,
        DropReason::Straddling,
        DropReason::Subsample,
    ];

    pub fn name(self) -> &'static str {
        match self {
            DropReason::AlignmentGap => "alignment_gap",
            DropReason::Flagged => "status_flag",
            DropReason::OutOfOrder => "out_of_order",
            DropReason::Duplicate => "duplicate",
            DropReason::Radius => "radius",
            DropReason::HalfSpace => "half_space",
            DropReason::DistanceError => "distance_error",
            DropReason::RotationError => "rotation_error",
            DropReason::Statistical => "statistical",
            DropReason::Straddling => "straddling",
            DropReason::Subsample => "subsample",
        }
    }
}

/// A frame's fate: kept (`None`) or why it was dropped.
pub type Fate = Option<DropReason>;

/// The name of a fate for tables: `kept` or the reason.
pub fn fate_name(f: Fate) -> &'static str {
    f.map_or("kept", DropReason::name)
}

/// Frames by fate.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct FilterReport {
    pub frames: usize,
    pub kept: usize,
    pub dropped: BTreeMap<String, usize>,
}

impl FilterReport {
    pub fn of(fates: &[Fate]) -> FilterReport {
        let mut dropped = BTreeMap::new();
        for f in fates.iter().flatten() {
            *dropped.entry(f.name().to_string()).or_insert(0) += 1;
        }
        FilterReport {
            frames: fates.len(),
            kept: fates.iter().filter(|f| f.is_none()).count(),
            dropped,
        }
    }
}

/// Everything the frame-by-frame filters look at, in a chunk of frames (or a whole
/// session in memory).
pub struct FilterInput<'a> {
    pub frames: &'a FrameSet,
    /// Per frame: could it be aligned.
    pub aligned: &'a [bool],
    /// Pair errors before correction.
    pub errors: &'a PairErrorTable,
    pub zones: &'a Zones,
    /// `labels[k][f]`: zone of station `k` in frame `f`.
    pub labels: &'a [Vec<usize>],
    pub straddling: Straddling,
    /// Label of the random stream (the session id), so sessions draw independently.
    pub stream: &'a str,
}

/// Applies the filters in order — data quality, volume and pair errors frame by frame,
/// then the statistical filter over the survivors, straddling frames (with `drop`) and
/// subsampling — and returns each frame's fate: [`chunk_fates`], [`Sequence`] and
/// [`session_filters`] over one chunk, the whole input.
pub fn filter(inp: &FilterInput, params: &FilterParams) -> Vec<Fate> {
    let c = chunk_fates(inp, params);
    let mut fates = Sequence::default().fates(inp.frames, &c, params);
    let chunks = std::slice::from_ref(&(0..fates.len())).to_vec();
    let r: Result<(), std::convert::Infallible> = session_filters(
        &SessionInput {
            params,
            straddling: inp.straddling,
            stream: inp.stream,
            chunks: &chunks,
            straddles: &c.straddles,
            zone: &c.zone,
            zones: inp.zones.count(),
        },
        &mut fates,
        |_| Ok(std::sync::Arc::new(inp.errors.clone())),
    );
    r.expect("infallible");
    fates
}

/// What a chunk of frames alone tells the filters: each frame's fate by its alignment and
/// flags (`early`) and by its volume and pair errors (`late`), whether it straddles zones
/// and its centroid's zone. Frames of different chunks are independent here.
pub struct ChunkFates {
    early: Vec<Fate>,
    late: Vec<Fate>,
    pub straddles: Vec<bool>,
    pub zone: Vec<u8>,
}

/// The frame-by-frame filters that need no other frame.
pub fn chunk_fates(inp: &FilterInput, params: &FilterParams) -> ChunkFates {
    let fs = inp.frames;
    let n = fs.len();
    let early = (0..n)
        .map(|f| {
            if !inp.aligned[f] {
                Some(DropReason::AlignmentGap)
            } else if params.drop_flagged && fs.status.iter().any(|s| s[f] != b' ') {
                Some(DropReason::Flagged)
            } else {
                None
            }
        })
        .collect();
    let late = (0..n).map(|f| late_fate(inp, params, f)).collect();
    ChunkFates {
        early,
        late,
        straddles: (0..n).map(|f| straddles(inp.labels, f)).collect(),
        zone: (0..n).map(|f| frame_zone(fs, inp.zones, f) as u8).collect(),
    }
}

/// Frame `f`'s fate by its volume and pair errors.
fn late_fate(inp: &FilterInput, params: &FilterParams, f: usize) -> Fate {
    let fs = inp.frames;
    if params
        .max_radius_mm
        .is_some_and(|r| fs.p.iter().any(|ps| ps[f].norm() > r))
    {
        Some(DropReason::Radius)
    } else if params.half_space.is_some_and(|h| {
        let nrm = crate::common::geometry::Vec3::from(h.normal);
        fs.p.iter().any(|ps| nrm.dot(&ps[f]) > h.offset_mm)
    }) {
        Some(DropReason::HalfSpace)
    } else {
        error_fate(params, inp.errors.frame(f))
    }
}

/// The pair-error filters' fate of a frame with pair errors `e` (`None`: it passes them).
pub fn error_fate(params: &FilterParams, e: &[PairErrors]) -> Fate {
    let reduce = |g: fn(&PairErrors) -> f64| match params.reduce {
        Reduce::Max => e.iter().map(g).fold(0.0, f64::max),
        Reduce::Mean => e.iter().map(g).sum::<f64>() / e.len() as f64,
    };
    if params
        .max_distance_error_mm
        .is_some_and(|m| reduce(|x| x.distance_mm) > m)
    {
        Some(DropReason::DistanceError)
    } else if params
        .max_rotation_error_deg
        .is_some_and(|m| reduce(|x| x.rotation_deg) > m)
    {
        Some(DropReason::RotationError)
    } else {
        None
    }
}

/// Data quality in the frames' order, chunk after chunk: time order and duplicates
/// compare a frame with the last frame that passed data quality, maybe in an earlier
/// chunk.
#[derive(Default)]
pub struct Sequence {
    /// The last frame that passed data quality: its time and poses.
    prev: Option<(f64, Vec<Vec3>, Vec<Quat>)>,
}

impl Sequence {
    /// The fates of a chunk's frames (the next chunk in order).
    pub fn fates(&mut self, fs: &FrameSet, c: &ChunkFates, params: &FilterParams) -> Vec<Fate> {
        let k = fs.stations.len();
        (0..fs.len())
            .map(|f| {
                let reason = if c.early[f].is_some() {
                    c.early[f]
                } else if self.prev.as_ref().is_some_and(|(t, _, _)| fs.time_s[f] <= *t) {
                    Some(DropReason::OutOfOrder)
                } else if params.drop_duplicates
                    && self
                        .prev
                        .as_ref()
                        .is_some_and(|(_, p, q)| (0..k).all(|s| fs.p[s][f] == p[s] && fs.q[s][f] == q[s]))
                {
                    Some(DropReason::Duplicate)
                } else {
                    c.late[f]
                };
                if !matches!(
                    reason,
                    Some(
                        DropReason::AlignmentGap | DropReason::Flagged | DropReason::OutOfOrder | DropReason::Duplicate
                    )
                ) {
                    self.prev = Some((
                        fs.time_s[f],
                        (0..k).map(|s| fs.p[s][f]).collect(),
                        (0..k).map(|s| fs.q[s][f]).collect(),
                    ));
                }
                reason
            })
            .collect()
    }
}

/// What the filters over a whole session's survivors need besides the pair errors.
pub struct SessionInput<'a> {
    pub params: &'a FilterParams,
    pub straddling: Straddling,
    /// Label of the random stream (the session id).
    pub stream: &'a str,
    /// The frames of each chunk (indices into the fates).
    pub chunks: &'a [std::ops::Range<usize>],
    /// Per frame: does it straddle zones.
    pub straddles: &'a [bool],
    /// Per frame: its centroid's zone.
    pub zone: &'a [u8],
    /// Zones of the partition.
    pub zones: usize,
}

/// The filters after the frame-by-frame ones, over the whole session: the statistical
/// filter (annex VI: `errors(j)` gives chunk `j`'s pair errors, read in order, three
/// times), straddling frames with `drop`, seeded subsampling. `fates` holds every frame's
/// fate (one byte a frame: what these filters keep of a session).
pub fn session_filters<E>(
    s: &SessionInput,
    fates: &mut [Fate],
    errors: impl Fn(usize) -> Result<std::sync::Arc<PairErrorTable>, E>,
) -> Result<(), E> {
    if let Some(k) = s.params.sd_k {
        statistical(s.chunks, k, fates, errors)?;
    }
    if s.straddling == Straddling::Drop {
        for f in 0..fates.len() {
            if fates[f].is_none() && s.straddles[f] {
                fates[f] = Some(DropReason::Straddling);
            }
        }
    }
    if let Some(sub) = s.params.subsample {
        subsample(s, &sub, fates);
    }
    Ok(())
}

/// The metrics of a pair, in the statistical filter's order.
fn metrics(e: &PairErrors) -> [f64; 3] {
    [e.distance_mm, e.vector_mm, e.rotation_deg]
}

/// Annex VI's statistical filter: per metric, the mean and SD over the surviving frames'
/// pairs (summed in the frames' order, as over the survivors' values in memory); a frame
/// with a pair above mean + k·SD is dropped.
fn statistical<E>(
    chunks: &[std::ops::Range<usize>],
    k: f64,
    fate: &mut [Fate],
    errors: impl Fn(usize) -> Result<std::sync::Arc<PairErrorTable>, E>,
) -> Result<(), E> {
    let zero: f64 = std::iter::empty::<f64>().sum();
    // pass over the survivors' pairs, in order
    let pass = |fate: &[Fate], each: &mut dyn FnMut(usize, &[PairErrors])| -> Result<(), E> {
        for (j, range) in chunks.iter().enumerate() {
            let e = errors(j)?;
            for f in range.clone().filter(|&f| fate[f].is_none()) {
                each(f, e.frame(f - range.start));
            }
        }
        Ok(())
    };
    let (mut n, mut sum) = (0usize, [zero; 3]);
    pass(fate, &mut |_, e| {
        for x in e {
            n += 1;
            for (s, v) in sum.iter_mut().zip(metrics(x)) {
                *s += v;
            }
        }
    })?;
    let nf = n as f64;
    let mean = sum.map(|s| s / nf.max(1.0));
    let mut dev = [zero; 3];
    pass(fate, &mut |_, e| {
        for x in e {
            for ((d, v), m) in dev.iter_mut().zip(metrics(x)).zip(mean) {
                *d += (v - m) * (v - m);
            }
        }
    })?;
    let sd = dev.map(|d| (d / (nf - 1.0).max(1.0)).sqrt());
    let mut over = Vec::new();
    pass(fate, &mut |f, e| {
        if e.iter().any(|x| (0..3).any(|m| metrics(x)[m] > mean[m] + k * sd[m])) {
            over.push(f);
        }
    })?;
    for f in over {
        fate[f] = Some(DropReason::Statistical);
    }
    Ok(())
}

/// Keeps `s.frames` surviving frames chosen at random (or that many per zone), seeded by
/// the subsample's seed and the session's stream.
fn subsample(inp: &SessionInput, s: &crate::filter::config::Subsample, fate: &mut [Fate]) {
    let n = fate.len();
    let mut rng = Rng::derived(s.seed, inp.stream);
    let groups: Vec<Vec<usize>> = if s.per_zone {
        let mut g = vec![Vec::new(); inp.zones];
        for f in (0..n).filter(|&f| fate[f].is_none()) {
            g[inp.zone[f] as usize].push(f);
        }
        g
    } else {
        vec![(0..n).filter(|&f| fate[f].is_none()).collect()]
    };
    for g in groups {
        let chosen: std::collections::BTreeSet<usize> = rng
            .sample_indices(g.len(), s.frames)
            .into_iter()
            .map(|i| g[i])
            .collect();
        for f in g {
            if !chosen.contains(&f) {
                fate[f] = Some(DropReason::Subsample);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::geometry::{Quat, Vec3};
    use crate::common::metrics::PairErrors;
    use crate::common::object::Pair;
    use crate::filter::config::{HalfSpace, Subsample};

    fn setup(n: usize) -> (FrameSet, PairErrorTable) {
        let mut fs = FrameSet::empty(&[1, 2]);
        for f in 0..n {
            fs.frame.push(f as u64);
            fs.time_s.push(f as f64);
            for k in 0..2 {
                fs.p[k].push(Vec3::new(100.0 * (f as f64 + 1.0), 10.0 * k as f64, f as f64));
                fs.q[k].push(Quat::identity());
                fs.status[k].push(b' ');
                fs.record[k].push(0);
                fs.record_time[k].push(f as f64);
            }
        }
        let e = (0..n)
            .map(|f| PairErrors {
                distance_mm: f as f64,
                vector_mm: f as f64,
                rotation_deg: 0.1 * f as f64,
            })
            .collect();
        let t = PairErrorTable {
            pairs: vec![Pair {
                i: 0,
                j: 1,
                t_ij: Vec3::zeros(),
                r_ij: Quat::identity(),
                l_ij: 10.0,
            }],
            station_index: vec![0, 1],
            n_frames: n,
            errors: e,
            midpoint: vec![Vec3::zeros(); n],
        };
        (fs, t)
    }

    fn run(fs: &FrameSet, e: &PairErrorTable, p: &FilterParams, zones: &Zones, straddling: Straddling) -> Vec<Fate> {
        let aligned = vec![true; fs.len()];
        let labels = crate::filter::partition::labels(fs, zones);
        filter(
            &FilterInput {
                frames: fs,
                aligned: &aligned,
                errors: e,
                zones,
                labels: &labels,
                straddling,
                stream: "s",
            },
            p,
        )
    }

    #[test]
    fn each_filter_has_its_reason_and_the_first_wins() {
        let (mut fs, e) = setup(10);
        fs.status[1][1] = b'D';
        fs.p[0][3] = fs.p[0][2];
        fs.p[1][3] = fs.p[1][2];
        fs.time_s[4] = 1.5; // before frame 3's time
        let p = FilterParams {
            max_distance_error_mm: Some(7.5),
            max_radius_mm: Some(900.0),
            half_space: Some(HalfSpace {
                normal: [0.0, 0.0, 1.0],
                offset_mm: 6.5,
            }),
            ..FilterParams::none()
        };
        let fates = run(&fs, &e, &p, &Zones::one(), Straddling::Joint);
        let names: Vec<&str> = fates.iter().map(|f| fate_name(*f)).collect();
        assert_eq!(
            names,
            [
                "kept",
                "status_flag",
                "kept",
                "duplicate",
                "out_of_order",
                "kept",
                "kept",
                "half_space",
                "radius",
                "radius"
            ]
        );
        let r = FilterReport::of(&fates);
        assert_eq!((r.frames, r.kept, r.dropped["radius"]), (10, 4, 2));
    }

    #[test]
    fn mean_and_max_reductions_differ() {
        let (fs, mut e) = setup(3);
        // two pairs per frame: errors (1, 9): mean 5, max 9
        e.pairs.push(e.pairs[0].clone());
        e.errors = (0..3)
            .flat_map(|_| [1.0, 9.0])
            .map(|d| PairErrors {
                distance_mm: d,
                vector_mm: 0.0,
                rotation_deg: 0.0,
            })
            .collect();
        let p = |reduce| FilterParams {
            max_distance_error_mm: Some(6.0),
            reduce,
            ..FilterParams::none()
        };
        assert!(
            run(&fs, &e, &p(Reduce::Mean), &Zones::one(), Straddling::Joint)
                .iter()
                .all(|f| f.is_none())
        );
        assert!(
            run(&fs, &e, &p(Reduce::Max), &Zones::one(), Straddling::Joint)
                .iter()
                .all(|f| *f == Some(DropReason::DistanceError))
        );
    }

    #[test]
    fn statistical_straddling_and_seeded_subsampling() {
        let (fs, mut e) = setup(50);
        for (f, x) in e.errors.iter_mut().enumerate() {
            x.distance_mm = if f == 20 { 100.0 } else { 1.0 + (f % 3) as f64 };
            x.vector_mm = 0.0;
            x.rotation_deg = 0.0;
        }
        let p = FilterParams {
            sd_k: Some(3.0),
            ..FilterParams::none()
        };
        let fates = run(&fs, &e, &p, &Zones::one(), Straddling::Joint);
        assert_eq!(fates.iter().filter(|f| f.is_some()).count(), 1);
        assert_eq!(fates[20], Some(DropReason::Statistical));
        // frame 9: the stations are 1000.04 and 1000.09 mm from the transmitter
        let zones = Zones {
            boundaries_mm: vec![1000.06],
        };
        let fates = run(&fs, &e, &FilterParams::none(), &zones, Straddling::Drop);
        let dropped: Vec<usize> = (0..50).filter(|&f| fates[f].is_some()).collect();
        assert_eq!(dropped, vec![9]);
        assert_eq!(fates[9], Some(DropReason::Straddling));
        assert!(
            run(&fs, &e, &FilterParams::none(), &zones, Straddling::Joint)
                .iter()
                .all(|f| f.is_none())
        );
        // subsampling: reproducible, N kept
        let p = FilterParams {
            subsample: Some(Subsample {
                frames: 7,
                per_zone: false,
                seed: 42,
            }),
            ..FilterParams::none()
        };
        let a = run(&fs, &e, &p, &Zones::one(), Straddling::Joint);
        let b = run(&fs, &e, &p, &Zones::one(), Straddling::Joint);
        assert_eq!(a, b);
        assert_eq!(a.iter().filter(|f| f.is_none()).count(), 7);
        let p = FilterParams {
            subsample: Some(Subsample {
                frames: 3,
                per_zone: true,
                seed: 42,
            }),
            ..FilterParams::none()
        };
        let z = Zones {
            boundaries_mm: vec![2500.0],
        };
        let c = run(&fs, &e, &p, &z, Straddling::Joint);
        assert_eq!(c.iter().filter(|f| f.is_none()).count(), 6, "3 per zone, 2 zones");
    }
}
