//! The pairs task: a session's frames → `pair-errors-MODE.parquet` and, when aligning,
//! `aligned-MODE.parquet` (paths in [`crate::layout`]), a chunk at a time, the chunks in
//! parallel ([`crate::chunks`]). Aligning a chunk needs the records of the cycles next to
//! it ([`HALO_CYCLES`] on each side), read from its neighbours (through the run's cache).

use crate::common::frameset::FrameSet;
use crate::common::object::{MissingStation, Object};
use crate::config::study::NoObject;
use crate::config::{study::Session, study::Study};
use crate::formats::records::RecordBuf;
use crate::io::error::IoError;
use crate::io::parquet::error::ParquetError;
use crate::io::parquet::write::{EncodedRowGroup, TableWriter};
use crate::layout;
use crate::pairs::align;
use crate::pairs::config::AlignMode;
use crate::pairs::{errors, tables};
use crate::workspace::SessionTables;
use crate::workspace::Workspace;

/// Version of the pairs stage's output; bumped when the same input would give other rows.
pub const STAGE_VERSION: u32 = 3;

/// Cycles of a chunk's neighbours its alignment reads: the four samples of a station
/// around a frame's time lie within two cycles of it (more would be a gap).
pub const HALO_CYCLES: u64 = 4;

/// What the pairs task produced.
#[derive(Clone, Debug, PartialEq)]
pub struct PairsOutcome {
    pub frames: usize,
    pub aligned: usize,
}

/// Why the pairs of a session could not be computed.
#[derive(Debug, thiserror::Error)]
pub enum PairsError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Write(#[from] ParquetError),
    #[error(transparent)]
    NoObject(#[from] NoObject),
    #[error(transparent)]
    Stations(#[from] MissingStation),
    #[error(transparent)]
    Scale(#[from] crate::pairs::scale::ScaleError),
}

/// Chunk `j`'s records with those of the last and first [`HALO_CYCLES`] cycles of its
/// neighbours; the session's index of the first.
fn records_around(t: &SessionTables, j: usize) -> Result<(u64, RecordBuf), IoError> {
    let own = t.records(j)?;
    let (Some(&c0), Some(&c1)) = (own.cycle.first(), own.cycle.last()) else {
        return Ok((t.first_record(j), (*own).clone()));
    };
    let mut out = RecordBuf::default();
    let mut first = t.first_record(j);
    if j > 0 {
        let prev = t.records(j - 1)?;
        let from = prev.cycle.partition_point(|&c| c + HALO_CYCLES < c0);
        out.extend_from(&prev, from..prev.len());
        first -= (prev.len() - from) as u64;
    }
    out.extend_from(&own, 0..own.len());
    if j + 1 < t.chunks() {
        let next = t.records(j + 1)?;
        let to = next.cycle.partition_point(|&c| c <= c1 + HALO_CYCLES);
        out.extend_from(&next, 0..to);
    }
    Ok((first, out))
}

/// A chunk's aligned frames and flags, and their pair errors' row group (and aligned
/// row group).
struct ChunkOut {
    frames: usize,
    aligned: usize,
    /// Every pair's distance and rotation errors, for [`ErrorSums`].
    distance: Vec<f64>,
    rotation: Vec<f64>,
    errors: EncodedRowGroup,
    aligned_rows: Option<EncodedRowGroup>,
}

/// Aligns a session's frames and computes their pair errors.
pub fn run(study: &Study, session: &Session, mode: AlignMode, ws: &Workspace) -> Result<PairsOutcome, PairsError> {
    let object = study.object()?;
    let t = ws.tables(session)?;
    if t.chunks() > 0 {
        scale_check(object, session, &*t.frames(0)?)?;
    }
    let config = serde_json::json!({"stage": "pairs", "stage_version": STAGE_VERSION, "align": mode.name(), "object": study.raw.object});
    let meta = study.provenance(session, "pairs", &config);
    let out = ws.out();
    let mut errors_w = TableWriter::create(
        &layout::pair_errors(out, &session.id, mode),
        &tables::pair_errors_spec(),
        &meta,
    )?;
    let mut aligned_w = match mode {
        AlignMode::None => None,
        AlignMode::Interpolate => Some(TableWriter::create(
            &layout::aligned(out, &session.id, mode),
            &tables::aligned_spec(&session.tracker.stations),
            &meta,
        )?),
    };
    let (errors_enc, aligned_enc) = (errors_w.encoder(), aligned_w.as_ref().map(TableWriter::encoder));
    let mut outcome = PairsOutcome { frames: 0, aligned: 0 };
    let mut sums = ErrorSums::default();
    crate::chunks::map_ordered(
        t.chunks(),
        |j| -> Result<ChunkOut, PairsError> {
            let frames = t.frames(j)?;
            let (aligned, ok, rows) = match mode {
                AlignMode::None => (None, vec![true; frames.len()], None),
                AlignMode::Interpolate => {
                    let (first, recs) = records_around(&t, j)?;
                    let (a, ok) = align::align(&frames, first, &recs);
                    let table = tables::aligned_table(&session.id, &a, &ok);
                    let enc = aligned_enc.as_ref().expect("aligning").encode(table)?;
                    (Some(a), ok, Some(enc))
                }
            };
            let aligned = aligned.as_ref().unwrap_or(&frames);
            let e = errors::pair_table(object, aligned)?;
            Ok(ChunkOut {
                frames: aligned.len(),
                aligned: ok.iter().filter(|b| **b).count(),
                distance: e.errors.iter().map(|e| e.distance_mm).collect(),
                rotation: e.errors.iter().map(|e| e.rotation_deg).collect(),
                errors: errors_enc.encode(tables::pair_errors_table(&session.id, aligned, &e))?,
                aligned_rows: rows,
            })
        },
        |_, c| {
            errors_w.append(c.errors)?;
            if let (Some(w), Some(rows)) = (aligned_w.as_mut(), c.aligned_rows) {
                w.append(rows)?;
            }
            outcome.frames += c.frames;
            outcome.aligned += c.aligned;
            sums.add(&c.distance, &c.rotation);
            Ok(())
        },
    )?;
    if let Some(w) = aligned_w {
        w.finish()?;
    }
    errors_w.metadata(ErrorSums::KEY, serde_json::to_string(&sums).expect("serialisable"));
    errors_w.finish()?;
    Ok(outcome)
}

/// The sums of a session's pair errors before correction (NaN left out), summed in the
/// rows' order, kept in `pair-errors-MODE.parquet`'s metadata (`pipeline.error_sums`):
/// the apply task's means before correction, without reading the errors again.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ErrorSums {
    pub distance_mm: f64,
    pub distance_n: u64,
    pub rotation_deg: f64,
    pub rotation_n: u64,
}

impl Default for ErrorSums {
    fn default() -> Self {
        // the empty sum (-0.0), as `Iterator::sum` starts
        let zero: f64 = std::iter::empty::<f64>().sum();
        ErrorSums {
            distance_mm: zero,
            distance_n: 0,
            rotation_deg: zero,
            rotation_n: 0,
        }
    }
}

impl ErrorSums {
    pub const KEY: &'static str = "pipeline.error_sums";

    /// Adds the next pairs' errors, in order.
    pub fn add(&mut self, distance: &[f64], rotation: &[f64]) {
        for &x in distance.iter().filter(|x| !x.is_nan()) {
            self.distance_mm += x;
            self.distance_n += 1;
        }
        for &x in rotation.iter().filter(|x| !x.is_nan()) {
            self.rotation_deg += x;
            self.rotation_n += 1;
        }
    }

    /// The means (distance, rotation); 0 / 1 without errors.
    pub fn means(&self) -> [f64; 2] {
        [
            self.distance_mm / self.distance_n.max(1) as f64,
            self.rotation_deg / self.rotation_n.max(1) as f64,
        ]
    }
}

/// A wrong declared unit shows in the object's distances: say so here, by name (on the
/// session's first chunk, some sixteen thousand frames).
fn scale_check(object: &Object, session: &Session, frames: &FrameSet) -> Result<(), PairsError> {
    let map = object.station_map(&frames.stations)?;
    if let Some(ratio) = crate::pairs::scale::distance_ratio(object, frames, &map) {
        let declared = match &session.tracker.table {
            None => session.tracker.units,
            Some(_) => None,
        };
        crate::pairs::scale::check(&session.id, ratio, declared)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn error_sums_skip_nan_keep_their_order_and_survive_json() {
        let mut s = ErrorSums::default();
        assert_eq!(s.means(), [0.0, 0.0]);
        s.add(&[1.0, f64::NAN, 0.1], &[2.0, 4.0, f64::NAN]);
        s.add(&[0.2], &[]);
        // in order: (1.0 + 0.1) + 0.2, not 1.0 + (0.1 + 0.2)
        assert_eq!(s.distance_mm.to_bits(), ((1.0f64 + 0.1) + 0.2).to_bits());
        assert_eq!((s.distance_n, s.rotation_n), (3, 2));
        assert_eq!(s.means()[1], 3.0);
        let back: ErrorSums = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!(back, s);
        let empty: ErrorSums = serde_json::from_str(&serde_json::to_string(&ErrorSums::default()).unwrap()).unwrap();
        assert!(empty.distance_mm == 0.0 && empty.distance_mm.is_sign_negative());
    }
}
