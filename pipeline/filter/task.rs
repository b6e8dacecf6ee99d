//! The filter task: a variant's filters and zones applied to a session's aligned frames
//! → `selection.parquet` and `filter.json` (paths in [`crate::layout`]).

use crate::config::raw::RawRole;
use crate::config::study::NoObject;
use crate::config::variants::Variant;
use crate::config::{study::Session, study::Study};
use crate::filter::config::FilterParams;
use crate::filter::rules::{self, FilterInput, FilterReport};
use crate::filter::{partition, selection};
use crate::io::error::IoError;
use crate::io::json::write_json;
use crate::io::parquet::{error::ParquetError, write::write_table};
use crate::layout;
use crate::workspace::Workspace;

/// Version of the filter stage's output.
pub const STAGE_VERSION: u32 = 1;

/// Why a session could not be filtered.
#[derive(Debug, thiserror::Error)]
pub enum FilterError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Write(#[from] ParquetError),
    #[error(transparent)]
    NoObject(#[from] NoObject),
}

/// The filters a role uses in a variant (`stages.filter.calibration` or `.validation`).
pub fn role_filter(variant: &Variant, role: RawRole) -> &FilterParams {
    if role == RawRole::Calibration {
        &variant.stages.filter_calibration
    } else {
        &variant.stages.filter_validation
    }
}

/// Applies a variant's filters and partition to a session.
pub fn run(study: &Study, variant: &Variant, session: &Session, ws: &Workspace) -> Result<FilterReport, FilterError> {
    let object = study.object()?;
    let mode = variant.stages.align;
    let aligned = ws.aligned(session, mode)?;
    let (frames, ok) = (&aligned.0, &aligned.1);
    let errors = ws.pair_errors(session, mode, object, frames)?;
    let zones = &variant.stages.fit.zones;
    let labels = partition::labels(frames, zones);
    let input = FilterInput {
        frames,
        aligned: ok,
        errors: &errors,
        zones,
        labels: &labels,
        straddling: variant.stages.fit.straddling,
        stream: &session.id,
    };
    let fates = rules::filter(&input, role_filter(variant, session.role));
    let report = FilterReport::of(&fates);
    let calibration = session.role == RawRole::Calibration;
    let config = serde_json::json!({
        "stage": "filter",
        "variant": variant.name,
        "align": mode.name(),
        "filter": if calibration { &variant.raw.filter.calibration } else { &variant.raw.filter.validation },
        "role": if calibration { "calibration" } else { "validation" },
        "partition": variant.raw.partition,
    });
    let meta = study.provenance(session, "filter", &config);
    let out = ws.out();
    write_table(
        &layout::selection(out, &variant.name, &session.id),
        &selection::spec(),
        selection::to_table(&session.id, frames, &fates),
        &meta,
    )?;
    write_json(&layout::filter_report(out, &variant.name, &session.id), &report)?;
    Ok(report)
}
