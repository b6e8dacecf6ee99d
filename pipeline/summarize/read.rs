//! What the summaries read of a variant's sessions, a chunk at a time: each pair's errors
//! before correction (`pair-errors-MODE.parquet`, midpoints from the aligned frames), after
//! correction, its zone and its bounds (`pairs.parquet`), its frame's fate (`selection.parquet`); the
//! absolute errors when the session has a truth (`absolute.parquet`, short sessions) and,
//! for the figures, each frame's centroid and mean error.

use std::path::Path;

use crate::common::columns::NamedTable;
use crate::common::object::Object;
use crate::config::study::Session;
use crate::config::variants::Variant;
use crate::io::error::IoError;
use crate::io::parquet::read::{ParquetFile, read_columns};
use crate::layout;
use crate::pairs::config::AlignMode;
use crate::summarize::figures::{FramePoint, frame_points};
use crate::summarize::tables::PairObs;
use crate::workspace::{SessionTables, Workspace};

/// The columns of `pairs.parquet` the summaries read.
const AFTER: [&str; 6] = [
    "zone",
    "distance_error_after_mm",
    "vector_error_after_mm",
    "rotation_error_after_deg",
    "distance_error_bound_mm",
    "rotation_error_bound_deg",
];

/// The columns of `pair-errors-MODE.parquet` the summaries read.
const BEFORE: [&str; 3] = ["distance_error_mm", "vector_error_mm", "rotation_error_deg"];

/// One chunk of a session's observations.
pub struct ChunkObs {
    /// The pairs of frames that could be aligned and corrected, in order.
    pub pairs: Vec<PairObs>,
    /// Each of `pairs`' distance and rotation bounds.
    pub bounds: Vec<[f64; 2]>,
    /// Per pair row of the chunk: whether it is one of `pairs`.
    pub included: Vec<bool>,
    /// With figures: every frame's centroid and mean distance error before correction.
    pub frames: Vec<FramePoint>,
}

/// The f64 column `name` of a table read from `path`.
fn f64s<'a>(t: &'a NamedTable, path: &Path, name: &str) -> Result<&'a [f64], IoError> {
    t.f64s(name).map_err(|e| IoError::decode(path, e))
}

/// A session's chunks as the summaries read them.
pub struct SessionReader<'w> {
    tables: SessionTables<'w>,
    pairs: ParquetFile,
    pair_errors: ParquetFile,
    variant: &'w Variant,
    object: &'w Object,
}

impl<'w> SessionReader<'w> {
    pub fn open(
        ws: &'w Workspace,
        variant: &'w Variant,
        object: &'w Object,
        session: &'w Session,
    ) -> Result<SessionReader<'w>, IoError> {
        let tables = ws.tables(session)?;
        let pairs = ParquetFile::open(&layout::pairs(ws.out(), &variant.name, &session.id))?;
        let pair_errors = ParquetFile::open(&layout::pair_errors(ws.out(), &session.id, variant.stages.align))?;
        Ok(SessionReader {
            tables,
            pairs,
            pair_errors,
            variant,
            object,
        })
    }

    pub fn chunks(&self) -> usize {
        self.tables.chunks()
    }

    /// The session's frames, from the footers.
    pub fn frames(&self) -> usize {
        self.tables.frames_per_chunk().iter().sum()
    }

    /// Chunk `j`'s observations (with `figure`, its frame points too).
    pub fn chunk(&self, j: usize, figure: bool) -> Result<ChunkObs, IoError> {
        // the pairs' midpoints: without alignment the frames' positions (three columns
        // of the records), with it the aligned frames
        let mode = self.variant.stages.align;
        let before = match mode {
            AlignMode::None => {
                let p = self.tables.positions(j)?;
                self.tables.pair_errors(mode, j, self.object, &p.0)?
            }
            AlignMode::Interpolate => {
                let aligned = self.tables.aligned(mode, j)?;
                self.tables.pair_errors(mode, j, self.object, &aligned.0)?
            }
        };
        let fates = self.tables.selection(&self.variant.name, j)?;
        let path = self.pairs.path();
        let t = self.pairs.read(Some(&[j]), Some(&AFTER), &["zone"])?;
        let (zone_key, zone_names) = t.labels("zone").map_err(|e| IoError::decode(path, e))?;
        let zone_of: Vec<Option<usize>> = zone_names.iter().map(|z| z.parse().ok()).collect();
        let after = [
            f64s(&t, path, AFTER[1])?,
            f64s(&t, path, AFTER[2])?,
            f64s(&t, path, AFTER[3])?,
        ];
        let bound = [f64s(&t, path, AFTER[4])?, f64s(&t, path, AFTER[5])?];
        let np = before.pairs.len();
        if after[0].len() != before.errors.len() || fates.len() * np != before.errors.len() {
            return Err(IoError::decode(
                path,
                crate::common::columns::DecodeError::NotTable("pairs chunked as their frames"),
            ));
        }
        let included: Vec<bool> = (0..before.errors.len())
            .map(|i| fates[i / np] != Some(crate::filter::rules::DropReason::AlignmentGap) && !after[0][i].is_nan())
            .collect();
        // sized up front (a filtered iterator's vector would grow by doubling, copied)
        let kept_rows = included.iter().filter(|&&b| b).count();
        let (mut pairs, mut bounds) = (Vec::with_capacity(kept_rows), Vec::with_capacity(kept_rows));
        for i in (0..before.errors.len()).filter(|&i| included[i]) {
            let b = &before.errors[i];
            pairs.push(PairObs {
                mid_r_mm: before.midpoint[i].norm(),
                zone: zone_of[zone_key[i] as usize],
                before: [b.distance_mm, b.vector_mm, b.rotation_deg],
                after: [after[0][i], after[1][i], after[2][i]],
                kept: fates[i / np].is_none(),
            });
            bounds.push([bound[0][i], bound[1][i]]);
        }
        let frames = if figure {
            let frame: Vec<u64> = (0..before.errors.len()).map(|i| (i / np) as u64).collect();
            let mid = |a: usize| -> Vec<f64> { before.midpoint.iter().map(|m| m[a]).collect() };
            let d: Vec<f64> = before.errors.iter().map(|e| e.distance_mm).collect();
            frame_points(&frame, [&mid(0), &mid(1), &mid(2)], &d)
        } else {
            Vec::new()
        };
        Ok(ChunkObs {
            pairs,
            bounds,
            included,
            frames,
        })
    }
}

impl SessionReader<'_> {
    /// Value column `i` of the session's observations (metric `i / 2`, before correction
    /// for even `i`, after for odd), the rows of `included` (every chunk's, in order), read
    /// again from the files a chunk at a time.
    pub fn column(&self, i: usize, included: &[bool]) -> Result<Vec<f64>, IoError> {
        let (file, name) = match i % 2 {
            0 => (&self.pair_errors, BEFORE[i / 2]),
            _ => (&self.pairs, AFTER[1 + i / 2]),
        };
        let mut out = Vec::with_capacity(included.iter().filter(|b| **b).count());
        let mut at = 0;
        for j in 0..self.chunks() {
            let t = file.read(Some(&[j]), Some(&[name]), &[])?;
            let v = f64s(&t, file.path(), name)?;
            let mask = included.get(at..at + v.len()).ok_or_else(|| {
                IoError::decode(
                    file.path(),
                    crate::common::columns::DecodeError::NotTable("pairs chunked as their frames"),
                )
            })?;
            out.extend(v.iter().zip(mask).filter(|(_, m)| **m).map(|(x, _)| *x));
            at += v.len();
        }
        Ok(out)
    }
}

/// A session's absolute errors against its truth (`absolute.parquet`): as observations
/// (position and orientation, by the sensor's distance from the transmitter, kept by the
/// frame's fate) and, per frame, its sensors' centroid and mean position error before
/// correction; `None` without a truth. The measured positions are the aligned frames',
/// gathered whole: sessions with an optical truth are short.
#[allow(clippy::type_complexity)]
pub fn absolute(
    ws: &Workspace,
    variant: &Variant,
    s: &Session,
) -> Result<Option<(Vec<PairObs>, Vec<FramePoint>)>, IoError> {
    let path = layout::absolute(ws.out(), &variant.name, &s.id);
    if !path.exists() {
        return Ok(None);
    }
    let t = read_columns(
        &path,
        &[
            "frame",
            "station",
            "position_error_mm",
            "orientation_error_deg",
            "position_error_after_mm",
            "orientation_error_after_deg",
        ],
    )?;
    let frame = t.u64s("frame").map_err(|e| IoError::decode(&path, e))?;
    let station = match t.column("station") {
        Some(crate::common::columns::ColumnData::U8(v)) => v,
        _ => {
            return Err(IoError::decode(
                &path,
                crate::common::columns::DecodeError::NotTable("a u8 station column"),
            ));
        }
    };
    let (pb, ob) = (
        f64s(&t, &path, "position_error_mm")?,
        f64s(&t, &path, "orientation_error_deg")?,
    );
    let (pa, oa) = (
        f64s(&t, &path, "position_error_after_mm")?,
        f64s(&t, &path, "orientation_error_after_deg")?,
    );
    let (frames, _) = ws.aligned_all(s, variant.stages.align)?;
    let fates = ws.selection_all(&variant.name, s)?;
    // each row's frame index and position, joined on frame and station
    let mut at = Vec::with_capacity(frame.len());
    for i in 0..frame.len() {
        let (Ok(f), Some(k)) = (frames.frame.binary_search(&frame[i]), frames.station_index(station[i])) else {
            return Err(IoError::decode(
                &path,
                crate::common::columns::DecodeError::NotTable("frames and stations of the aligned frames"),
            ));
        };
        at.push((f, frames.p[k][f]));
    }
    let obs = (0..frame.len())
        .filter(|&i| !pa[i].is_nan())
        .map(|i| PairObs {
            mid_r_mm: at[i].1.norm(),
            zone: None,
            before: [pb[i], ob[i], f64::NAN],
            after: [pa[i], oa[i], f64::NAN],
            kept: fates[at[i].0].is_none(),
        })
        .collect();
    let coord = |a: usize| -> Vec<f64> { at.iter().map(|(_, p)| p[a]).collect() };
    let points = frame_points(frame, [&coord(0), &coord(1), &coord(2)], pb);
    Ok(Some((obs, points)))
}
