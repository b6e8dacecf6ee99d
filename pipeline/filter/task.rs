//! The filter task: a variant's filters and zones applied to a session's aligned frames
//! → `selection.parquet` and `filter.json` (paths in [`crate::layout`]).
//!
//! The frame-by-frame filters run on the session's chunks in parallel, then in order
//! (data quality compares each frame with the last that passed it, [`rules::Sequence`]);
//! the filters over the whole session's survivors (statistical, straddling, subsampling)
//! follow with one byte per frame in memory, reading the pair errors again when the
//! statistical filter needs them.

use crate::config::raw::RawRole;
use crate::config::study::NoObject;
use crate::config::variants::Variant;
use crate::config::{study::Session, study::Study};
use crate::filter::config::FilterParams;
use crate::filter::rules::{self, FilterInput, FilterReport, SessionInput};
use crate::filter::{partition, selection};
use crate::io::error::IoError;
use crate::io::json::write_json;
use crate::io::parquet::error::ParquetError;
use crate::io::parquet::write::TableWriter;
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
    let t = ws.tables(session)?;
    let zones = &variant.stages.fit.zones;
    let straddling = variant.stages.fit.straddling;
    let params = role_filter(variant, session.role);
    let mut sequence = rules::Sequence::default();
    let (mut fates, mut straddles, mut zone, mut chunks) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    crate::chunks::map_ordered(
        t.chunks(),
        |j| -> Result<_, FilterError> {
            let aligned = t.aligned(mode, j)?;
            let (frames, ok) = (&aligned.0, &aligned.1);
            let errors = t.pair_errors(mode, j, object, frames)?;
            let labels = partition::labels(frames, zones);
            let input = FilterInput {
                frames,
                aligned: ok,
                errors: &errors,
                zones,
                labels: &labels,
                straddling,
                stream: &session.id,
            };
            let c = rules::chunk_fates(&input, params);
            Ok((aligned.clone(), c))
        },
        |_, (aligned, c)| {
            let f = sequence.fates(&aligned.0, &c, params);
            chunks.push(fates.len()..fates.len() + f.len());
            fates.extend(f);
            straddles.extend(c.straddles);
            zone.extend(c.zone);
            Ok(())
        },
    )?;
    let input = SessionInput {
        params,
        straddling,
        stream: &session.id,
        chunks: &chunks,
        straddles: &straddles,
        zone: &zone,
        zones: zones.count(),
    };
    rules::session_filters(&input, &mut fates, |j| -> Result<_, FilterError> {
        let aligned = t.aligned(mode, j)?;
        Ok(t.pair_errors(mode, j, object, &aligned.0)?)
    })?;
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
    let mut w = TableWriter::create(
        &layout::selection(out, &variant.name, &session.id),
        &selection::spec(),
        &meta,
    )?;
    for range in &chunks {
        w.write_row_group(selection::to_table(
            &session.id,
            range.start as u64,
            &fates[range.clone()],
        ))?;
    }
    w.finish()?;
    write_json(&layout::filter_report(out, &variant.name, &session.id), &report)?;
    Ok(report)
}
