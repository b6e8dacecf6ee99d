//! The pairs task: a session's frames → `aligned-MODE.parquet` and
//! `pair-errors-MODE.parquet` (paths in [`crate::layout`]).

use crate::common::object::MissingStation;
use crate::config::study::NoObject;
use crate::config::{study::Session, study::Study};
use crate::io::error::IoError;
use crate::io::parquet::{error::ParquetError, write::write_table};
use crate::layout;
use crate::pairs::align;
use crate::pairs::config::AlignMode;
use crate::pairs::{errors, tables};
use crate::workspace::Workspace;

/// Version of the pairs stage's output; bumped when the same input would give other rows.
pub const STAGE_VERSION: u32 = 1;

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

/// Aligns a session's frames and computes their pair errors.
pub fn run(study: &Study, session: &Session, mode: AlignMode, ws: &Workspace) -> Result<PairsOutcome, PairsError> {
    let object = study.object()?;
    let frames = ws.frames(session)?;
    // a wrong declared unit shows in the object's distances: say so here, by name
    let map = object.station_map(&frames.stations)?;
    if let Some(ratio) = crate::pairs::scale::distance_ratio(object, &frames, &map) {
        let declared = match &session.tracker.table {
            None => session.tracker.units,
            Some(_) => None,
        };
        crate::pairs::scale::check(&session.id, ratio, declared)?;
    }
    let (aligned, ok) = match mode {
        AlignMode::None => (frames.clone(), vec![true; frames.len()]),
        AlignMode::Interpolate => align::align(&frames, &ws.records(session)?),
    };
    let errors = errors::pair_table(object, &aligned)?;
    let config = serde_json::json!({"stage": "pairs", "stage_version": STAGE_VERSION, "align": mode.name(), "object": study.raw.object});
    let meta = study.provenance(session, "pairs", &config);
    let out = ws.out();
    write_table(
        &layout::aligned(out, &session.id, mode),
        &tables::aligned_spec(&session.tracker.stations),
        tables::aligned_table(&session.id, &aligned, &ok),
        &meta,
    )?;
    write_table(
        &layout::pair_errors(out, &session.id, mode),
        &tables::pair_errors_spec(),
        tables::pair_errors_table(&session.id, &aligned, &errors),
        &meta,
    )?;
    Ok(PairsOutcome {
        frames: aligned.len(),
        aligned: ok.iter().filter(|b| **b).count(),
    })
}
