//! The fit's input, gathered from the output folder: every kept frame of the calibration
//! sessions (their aligned poses, the object's stations in object order) and, for the
//! direct fit, each sensor's registered truth; and the frames the volume filters alone
//! dropped, on which the fit measures how its bounds widen beyond the data
//! (`fit::uncertainty::widening`).

use crate::common::geometry::{Quat, Vec3};
use crate::common::metrics::{PairErrors, pair_errors};
use crate::common::object::MissingStation;
use crate::config::study::Session;
use crate::config::variants::Variant;
use crate::filter::rules::{DropReason, error_fate};
use crate::fit::data::FitData;
use crate::io::error::IoError;
use crate::io::parquet::read::read_metadata;
use crate::layout;
use crate::model::file::SourceSession;
use crate::truth::registration::Registration;
use crate::workspace::{SensorTruth, Workspace};

/// The calibration frames of a fit, with what they came from.
#[derive(Clone, Debug, Default)]
pub struct Calibration {
    pub data: FitData,
    /// The direct fit's truth per sensor (transmitter frame, registered by the ingest's
    /// transform: the fit's constants absorb what that registration misses); empty for
    /// object-only fits.
    pub truth_p: Vec<Vec3>,
    pub truth_q: Vec<Quat>,
    /// Each session, its source file and the frames it gave.
    pub sources: Vec<SourceSession>,
    /// The frames dropped for where they are (`radius`, `half_space`) that the pair-error
    /// thresholds would have kept (their errors before correction; the statistical filter,
    /// which needs the whole session, is not applied to them): measured beyond the fitted volume, never fitted; thinned to
    /// at most [`BEYOND_FRAMES`] (every `stride`-th, the stride doubling as they come: the
    /// memory stays bounded whatever the sessions' length). Empty for a direct fit.
    pub beyond: FitData,
    thinning: Thinning,
    /// The direct fit's sessions: what refining their clock and registration needs
    /// (`fit::direct`). Empty for object-only fits.
    pub direct: Vec<DirectSession>,
}

/// A calibration session of the direct fit: its kept frames' times, where they are in
/// [`Calibration::data`], its optical track, and the clock offset and registration its
/// truth is at.
#[derive(Clone, Debug)]
pub struct DirectSession {
    pub id: String,
    /// The tracker times of its kept frames, in the order of `data`.
    pub times: Vec<f64>,
    /// Its first frame in `data`.
    pub first: usize,
    pub track: crate::truth::track::Track,
    pub offset_s: f64,
    pub registration: Registration,
}

/// The most frames [`Calibration::beyond`] holds (twice what the widening uses of them).
pub const BEYOND_FRAMES: usize = 8192;

/// Which frames beyond the volume are kept: every `stride`-th of those seen (so the
/// `f`-th kept is the `f · stride`-th seen).
#[derive(Clone, Debug, Default)]
struct Thinning {
    stride: usize,
    seen: usize,
}

impl Calibration {
    /// Offers the next frame beyond the volume (`k` sensors); keeps it if its index is a
    /// multiple of the stride, and halves what is kept (doubling the stride: the kept
    /// frames of even rank) when full.
    fn offer_beyond(&mut self, p: &[Vec3], q: &[Quat]) {
        let (t, k) = (&mut self.thinning, p.len());
        t.stride = t.stride.max(1);
        if t.seen.is_multiple_of(t.stride) {
            self.beyond.p.extend_from_slice(p);
            self.beyond.q.extend_from_slice(q);
            if self.beyond.p.len() / k.max(1) > BEYOND_FRAMES {
                t.stride *= 2;
                keep_even_frames(&mut self.beyond.p, k);
                keep_even_frames(&mut self.beyond.q, k);
            }
        }
        t.seen += 1;
    }
}

/// Keeps the frames (of `k` values) of even rank of `v`, in order.
fn keep_even_frames<T: Copy>(v: &mut Vec<T>, k: usize) {
    let frames = v.len() / k.max(1);
    for (out, f) in (0..frames).step_by(2).enumerate() {
        v.copy_within(f * k..(f + 1) * k, out * k);
    }
    v.truncate(frames.div_ceil(2) * k);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_frames_beyond_the_volume_are_thinned_to_a_bound_evenly() {
        let mut c = Calibration::default();
        let n = 3 * BEYOND_FRAMES + 5;
        for f in 0..n {
            let p = [Vec3::new(f as f64, 0.0, 0.0), Vec3::new(f as f64, 1.0, 0.0)];
            c.offer_beyond(&p, &[Quat::identity(); 2]);
        }
        // 24,581 seen: every 4th kept (6,146 frames), each frame's two sensors together
        let kept: Vec<usize> = c.beyond.p.chunks_exact(2).map(|f| f[0].x as usize).collect();
        assert_eq!(kept, (0..n).step_by(4).collect::<Vec<_>>());
        assert!(c.beyond.p.chunks_exact(2).all(|f| f[0].x == f[1].x && f[1].y == 1.0));
        assert_eq!(c.beyond.q.len(), c.beyond.p.len());
        // under the bound nothing is dropped
        let mut few = Calibration::default();
        for f in 0..100 {
            few.offer_beyond(&[Vec3::new(f as f64, 0.0, 0.0)], &[Quat::identity()]);
        }
        assert_eq!(few.beyond.p.len(), 100);
    }
}

/// Why the calibration frames cannot be gathered.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Metadata(#[from] crate::io::parquet::error::ParquetError),
    #[error(transparent)]
    Stations(#[from] MissingStation),
    #[error("fit.method: direct needs an optical truth for every calibration session; {session} has {why}")]
    NoTruth { session: String, why: &'static str },
}

/// Gathers the kept frames of `sessions` for `variant`'s fit (`direct`: with their truth).
pub fn gather(
    ws: &Workspace,
    variant: &Variant,
    sessions: &[&Session],
    object: &crate::common::object::Object,
    direct: bool,
) -> Result<Calibration, CalibrationError> {
    let mut c = Calibration {
        data: FitData {
            k: object.stations.len(),
            ..FitData::default()
        },
        beyond: FitData {
            k: object.stations.len(),
            ..FitData::default()
        },
        ..Calibration::default()
    };
    for s in sessions {
        let kept = if direct {
            gather_direct(ws, variant, s, object, &mut c)?
        } else {
            gather_kept(ws, variant, s, object, &mut c)?
        };
        let md = read_metadata(&layout::records(ws.out(), &s.id))?.kv;
        c.sources.push(SourceSession {
            id: s.id.clone(),
            file: s.file.clone(),
            blake3: md.get("pipeline.source.blake3").cloned().unwrap_or_default(),
            bytes: md
                .get("pipeline.source.bytes")
                .and_then(|b| b.parse().ok())
                .unwrap_or(0),
            frames_used: kept,
        });
    }
    // the kept frames grew by doubling: up to twice their size held through the fit
    // (12 MB of the long bench's 61 MB)
    c.data.p.shrink_to_fit();
    c.data.q.shrink_to_fit();
    Ok(c)
}

/// Appends a session's kept frames (the object's stations in object order) to the fit's
/// data, and its frames beyond the volume to [`Calibration::beyond`], chunk by chunk;
/// returns how many kept.
fn gather_kept(
    ws: &Workspace,
    variant: &Variant,
    s: &Session,
    object: &crate::common::object::Object,
    c: &mut Calibration,
) -> Result<usize, CalibrationError> {
    let t = ws.tables(s)?;
    let params = &variant.stages.filter_calibration;
    let pairs = object.pairs();
    let mut kept = 0;
    crate::chunks::map_ordered(
        t.chunks(),
        |j| -> Result<[FitData; 2], CalibrationError> {
            let aligned = t.aligned(variant.stages.align, j)?;
            let frames = &aligned.0;
            let fates = t.selection(&variant.name, j)?;
            let map = object.station_map(&frames.stations)?;
            let mut out: [FitData; 2] = Default::default();
            for (f, fate) in fates.iter().enumerate().take(frames.len()) {
                let to = match fate {
                    None => 0,
                    Some(DropReason::Radius | DropReason::HalfSpace) => {
                        let e: Vec<PairErrors> = pairs
                            .iter()
                            .map(|pr| {
                                let (i, j) = (map[pr.i], map[pr.j]);
                                pair_errors(pr, &frames.p[i][f], &frames.q[i][f], &frames.p[j][f], &frames.q[j][f])
                            })
                            .collect();
                        if error_fate(params, &e).is_some() {
                            continue;
                        }
                        1
                    }
                    Some(_) => continue,
                };
                for &i in &map {
                    out[to].p.push(frames.p[i][f]);
                    out[to].q.push(frames.q[i][f]);
                }
            }
            Ok(out)
        },
        |_, [a, b]| {
            kept += a.p.len() / object.stations.len().max(1);
            c.data.p.extend(a.p);
            c.data.q.extend(a.q);
            let k = object.stations.len().max(1);
            for (p, q) in b.p.chunks_exact(k).zip(b.q.chunks_exact(k)) {
                c.offer_beyond(p, q);
            }
            Ok(())
        },
    )?;
    Ok(kept)
}

/// Appends a session's kept frames that have a truth, and their truth, to the direct
/// fit's data (sessions with an optical recording: held whole); returns how many.
fn gather_direct(
    ws: &Workspace,
    variant: &Variant,
    s: &Session,
    object: &crate::common::object::Object,
    c: &mut Calibration,
) -> Result<usize, CalibrationError> {
    if !ws.has_truth(s) {
        return Err(CalibrationError::NoTruth {
            session: s.id.clone(),
            why: if s.optical.is_none() {
                "no `optical` recording"
            } else {
                "an optical recording whose clock or registration could not be estimated (see its ingest)"
            },
        });
    }
    let aligned = ws.aligned_all(s, variant.stages.align)?;
    let frames = &aligned.0;
    let fates = ws.selection_all(&variant.name, s)?;
    let map = object.station_map(&frames.stations)?;
    let SensorTruth { ingest, poses, track } = ws.sensor_truth(s, object, frames)?;
    let reg = Registration::from_ingest(&ingest);
    let kept: Vec<usize> = (0..frames.len())
        .filter(|&f| fates[f].is_none() && poses[f].is_some())
        .collect();
    c.direct.push(DirectSession {
        id: s.id.clone(),
        times: kept.iter().map(|&f| frames.time_s[f]).collect(),
        first: c.data.frames(),
        track,
        offset_s: ingest.offset_s,
        registration: reg.clone(),
    });
    for &f in &kept {
        for (p, q) in poses[f].as_ref().expect("kept") {
            let (p, q) = reg.map(p, q);
            c.truth_p.push(p);
            c.truth_q.push(q);
        }
    }
    for &f in &kept {
        for &i in &map {
            c.data.p.push(frames.p[i][f]);
            c.data.q.push(frames.q[i][f]);
        }
    }
    Ok(kept.len())
}
