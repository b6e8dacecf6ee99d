//! What the summaries read of a variant's sessions: each session's pair errors before and
//! after correction (`pairs.parquet`), its absolute errors when it has a truth
//! (`absolute.parquet`) and, for the figures, its frames. Read a few sessions at a time,
//! so that the memory does not grow with the number of sessions.

use std::path::Path;

use crate::common::columns::NamedTable;
use crate::config::study::Session;
use crate::config::variants::Variant;
use crate::io::error::IoError;
use crate::io::parquet::read::read_columns;
use crate::layout;
use crate::summarize::figures::{FramePoint, frame_points};
use crate::summarize::tables::PairObs;

/// What the summaries read of one session of a variant.
pub struct SessionObs {
    pub pairs: Vec<PairObs>,
    /// The absolute errors, with an optical truth.
    pub absolute: Option<Vec<PairObs>>,
    /// The frames, coloured by error (calibration sessions' figures).
    pub frames: Option<Vec<FramePoint>>,
}

/// The f64 column `name` of a table read from `path`.
fn f64s<'a>(t: &'a NamedTable, path: &Path, name: &str) -> Result<&'a [f64], IoError> {
    t.f64s(name).map_err(|e| IoError::decode(path, e))
}

/// A session's absolute errors (`absolute.parquet`) as observations: position and
/// orientation, by the sensor's distance from the transmitter.
fn absolute_obs(path: &Path) -> Result<Vec<PairObs>, IoError> {
    let t = read_columns(
        path,
        &[
            "r_mm",
            "position_error_mm",
            "orientation_error_deg",
            "position_error_after_mm",
            "orientation_error_after_deg",
            "kept",
        ],
    )?;
    let kept = t.bools("kept").map_err(|e| IoError::decode(path, e))?;
    let (r, pb, ob) = (
        f64s(&t, path, "r_mm")?,
        f64s(&t, path, "position_error_mm")?,
        f64s(&t, path, "orientation_error_deg")?,
    );
    let (pa, oa) = (
        f64s(&t, path, "position_error_after_mm")?,
        f64s(&t, path, "orientation_error_after_deg")?,
    );
    Ok((0..r.len())
        .filter(|&i| !pa[i].is_nan())
        .map(|i| PairObs {
            mid_r_mm: r[i],
            zone: None,
            before: [pb[i], ob[i], f64::NAN],
            after: [pa[i], oa[i], f64::NAN],
            kept: kept[i],
        })
        .collect())
}

/// Reads a session's pairs (and absolute errors, and with `frames` its frame points).
pub fn session_obs(out: &Path, variant: &Variant, s: &Session, frames: bool) -> Result<SessionObs, IoError> {
    let path = layout::pairs(out, &variant.name, &s.id);
    let mut columns = vec![
        "mid_r_mm",
        "zone",
        "status",
        "distance_error_mm",
        "vector_error_mm",
        "rotation_error_deg",
        "distance_error_after_mm",
        "vector_error_after_mm",
        "rotation_error_after_deg",
    ];
    if frames {
        columns.extend(["frame", "mid_x_mm", "mid_y_mm", "mid_z_mm"]);
    }
    let t = read_columns(&path, &columns)?;
    let f = |name: &str| f64s(&t, &path, name);
    let st = |name: &str| t.strs(name).map_err(|e| IoError::decode(&path, e));
    let (r, zone, status) = (f("mid_r_mm")?, st("zone")?, st("status")?);
    let before = [f("distance_error_mm")?, f("vector_error_mm")?, f("rotation_error_deg")?];
    let after = [
        f("distance_error_after_mm")?,
        f("vector_error_after_mm")?,
        f("rotation_error_after_deg")?,
    ];
    let pairs = (0..r.len())
        .filter(|&i| status[i] != "alignment_gap" && !after[0][i].is_nan())
        .map(|i| PairObs {
            mid_r_mm: r[i],
            zone: zone[i].parse().ok(),
            before: [before[0][i], before[1][i], before[2][i]],
            after: [after[0][i], after[1][i], after[2][i]],
            kept: status[i] == "kept",
        })
        .collect();
    let frames = if frames {
        let frame = t.u64s("frame").map_err(|e| IoError::decode(&path, e))?;
        let (x, y, z) = (f("mid_x_mm")?, f("mid_y_mm")?, f("mid_z_mm")?);
        Some(frame_points(frame, [x, y, z], before[0]))
    } else {
        None
    };
    let absolute = layout::absolute(out, &variant.name, &s.id);
    let absolute = if absolute.exists() {
        Some(absolute_obs(&absolute)?)
    } else {
        None
    };
    Ok(SessionObs {
        pairs,
        absolute,
        frames,
    })
}

/// A calibration session's frames coloured by their absolute error before correction
/// (`absolute.parquet`), if it has a truth.
pub fn absolute_frame_points(out: &Path, variant: &Variant, s: &Session) -> Result<Option<Vec<FramePoint>>, IoError> {
    let path = layout::absolute(out, &variant.name, &s.id);
    if !path.exists() {
        return Ok(None);
    }
    let t = read_columns(&path, &["frame", "x_mm", "y_mm", "z_mm", "position_error_mm"])?;
    let frame = t.u64s("frame").map_err(|e| IoError::decode(&path, e))?;
    let f = |name: &str| f64s(&t, &path, name);
    let (x, y, z, e) = (f("x_mm")?, f("y_mm")?, f("z_mm")?, f("position_error_mm")?);
    Ok(Some(frame_points(frame, [x, y, z], e)))
}

/// Reads `sessions` a few at a time (as many as there are threads, in parallel, with
/// `prepare` of each) and hands each to `each` in order: memory bounded whatever the number
/// of sessions.
pub fn for_each_session<T: Send, E: From<IoError> + Send>(
    out: &Path,
    variant: &Variant,
    sessions: &[&Session],
    frames: impl Fn(&Session) -> bool + Sync,
    prepare: impl Fn(&Session, &SessionObs) -> T + Sync,
    mut each: impl FnMut(&Session, SessionObs, T) -> Result<(), E>,
) -> Result<(), E> {
    use rayon::prelude::*;
    for chunk in sessions.chunks(rayon::current_num_threads().max(1)) {
        let read: Vec<Result<(SessionObs, T), IoError>> = chunk
            .par_iter()
            .map(|s| {
                let o = session_obs(out, variant, s, frames(s))?;
                let t = prepare(s, &o);
                Ok((o, t))
            })
            .collect();
        for (s, r) in chunk.iter().zip(read) {
            let (o, t) = r?;
            each(s, o, t)?;
        }
    }
    Ok(())
}
