//! The summarize task: a variant's sessions → `summary.{parquet,csv,md,tex}` and its
//! figures (paths in [`crate::layout`]).
//!
//! A session at a time, its chunks read in parallel and consumed in order: each session's
//! rows come from its pairs' group keys ([`crate::summarize::columns`], 12 bytes a
//! pair) and each value column read again when its statistics are computed; the pooled rows (every validation session together, the study tables'
//! headline figures) from [`crate::summarize::pooled::Pooled`], fed a chunk at a time and
//! reading the validation sessions again for as many passes as its exact quantiles need,
//! so the memory does not grow with the number of sessions.

use rayon::prelude::*;

use crate::common::provenance::Provenance;
use crate::config::raw::RawRole;
use crate::config::variants::Variant;
use crate::config::{study::Session, study::Study};
use crate::figures::canvas::Canvas;
use crate::io::error::IoError;
use crate::io::json::write_text;
use crate::io::parquet::{error::ParquetError, write::write_table};
use crate::layout;
use crate::summarize::columns::ObsColumns;
use crate::summarize::coverage::{self, Coverage, CoverageRow};
use crate::summarize::figures::{self, FramePoint, FrameSample};
use crate::summarize::pooled::{CAP, Pooled};
use crate::summarize::read::{self, SessionReader};
use crate::summarize::tables::{self, ABSOLUTE_METRICS, METRICS, POOLED, SummaryRow};
use crate::workspace::Workspace;

/// Version of the summarize stage's output.
pub const STAGE_VERSION: u32 = 2;

/// Why a variant's summary could not be made.
#[derive(Debug, thiserror::Error)]
pub enum SummarizeError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Write(#[from] ParquetError),
    #[error(transparent)]
    NoObject(#[from] crate::config::study::NoObject),
}

/// The summary of a variant: its tables and figures; returns the headline text.
pub fn run(study: &Study, variant: &Variant, sessions: &[&Session], ws: &Workspace) -> Result<String, SummarizeError> {
    let (rows, frames, coverage) = rows(study, variant, sessions, ws)?;
    write_tables(study, variant, &rows, &coverage, ws)?;
    if variant.stages.figures {
        draw_figures(study, variant, &rows, &frames, ws)?;
    }
    Ok(tables::headline(&rows))
}

/// The calibration sessions' frames the figures draw: coloured by their pair errors, and by
/// their absolute errors (sessions with a truth).
#[derive(Default)]
struct FrameFigures {
    pairs: Vec<(String, FrameSample)>,
    absolute: Vec<(String, FrameSample)>,
}

/// Every session's rows and the pooled validation rows; the calibration sessions' frames
/// for the figures.
fn rows(
    study: &Study,
    variant: &Variant,
    sessions: &[&Session],
    ws: &Workspace,
) -> Result<(Vec<SummaryRow>, FrameFigures, Vec<CoverageRow>), SummarizeError> {
    let object = study.object()?;
    let zones = &variant.stages.fit.zones;
    let labels: Vec<String> = (0..zones.count()).map(|z| zones.label(z)).collect();
    let bin_mm = variant.stages.bin_mm;
    let pair_metrics = METRICS.map(|(n, _)| n);
    let mut pooled = Pooled::new(bin_mm, &labels, &pair_metrics, CAP);
    let mut pooled_absolute = Pooled::new(bin_mm, &[], &ABSOLUTE_METRICS, CAP);
    let mut rows: Vec<SummaryRow> = Vec::new();
    let mut figures = FrameFigures::default();
    let mut coverage = Coverage::new(bin_mm);
    for s in sessions {
        let reader = SessionReader::open(ws, variant, object, s)?;
        let figure = s.role == RawRole::Calibration && variant.stages.figures;
        let validation = s.role == RawRole::Validation;
        // the pairs' group keys (and the figure's frames, the pooled rows' first pass) a
        // chunk at a time; then each value column, read again, one or two at a time
        let mut columns = ObsColumns::keys_only();
        let rows_upper = reader.frames() * object.pairs().len();
        columns.reserve(rows_upper);
        let mut included = Vec::with_capacity(rows_upper);
        let mut sample = figure.then(|| FrameSample::new(reader.frames()));
        crate::chunks::map_ordered(
            reader.chunks(),
            |j| reader.chunk(j, figure),
            |_, c| {
                columns.extend(&c.pairs, bin_mm);
                coverage.feed(&s.id, s.role.name(), &c.pairs, &c.bounds);
                included.extend_from_slice(&c.included);
                if validation {
                    pooled.feed(&c.pairs);
                }
                if let Some(sample) = sample.as_mut() {
                    sample.extend(&c.frames);
                }
                Ok::<(), IoError>(())
            },
        )?;
        let column = |i: usize| reader.column(i, &included).map(std::borrow::Cow::Owned);
        rows.extend(columns.rows_from(&s.id, s.role.name(), bin_mm, &labels, &pair_metrics, &column)?);
        drop(columns);
        if let Some((absolute, points)) = read::absolute(ws, variant, s)? {
            if figure {
                figures.absolute.push((s.id.clone(), FrameSample::of(&points)));
            }
            let mut columns = ObsColumns::new(ABSOLUTE_METRICS.len());
            columns.extend(&absolute, bin_mm);
            rows.extend(columns.rows(&s.id, s.role.name(), bin_mm, &[], &ABSOLUTE_METRICS));
            if validation {
                pooled_absolute.feed(&absolute);
            }
        }
        if let Some(sample) = sample {
            figures.pairs.push((s.id.clone(), sample));
        }
    }
    // the pooled rows' further passes, over the validation sessions again
    while !(pooled.end_pass() & pooled_absolute.end_pass()) {
        for s in sessions.iter().filter(|s| s.role == RawRole::Validation) {
            let reader = SessionReader::open(ws, variant, object, s)?;
            crate::chunks::map_ordered(
                reader.chunks(),
                |j| reader.chunk(j, false),
                |_, c| {
                    pooled.feed(&c.pairs);
                    Ok::<(), IoError>(())
                },
            )?;
            if let Some((absolute, _)) = read::absolute(ws, variant, s)? {
                pooled_absolute.feed(&absolute);
            }
        }
    }
    let role = RawRole::Validation.name();
    rows.extend(pooled.rows(POOLED, role));
    rows.extend(pooled_absolute.rows(POOLED, role));
    Ok((rows, figures, coverage.rows()))
}

/// `summary.{csv,parquet,md,tex}`.
fn write_tables(
    study: &Study,
    variant: &Variant,
    rows: &[SummaryRow],
    coverage: &[CoverageRow],
    ws: &Workspace,
) -> Result<(), SummarizeError> {
    let out = ws.out();
    let table = tables::to_table(&variant.name, rows);
    let spec = tables::spec();
    write_text(
        &layout::summary(out, &variant.name, "csv"),
        &crate::io::csv::to_csv(&spec, &table),
    )?;
    // the health check reads the summaries, it does not change them
    let summarize = crate::summarize::config::RawSummarize {
        health: Default::default(),
        ..variant.raw.summarize.clone()
    };
    let config = serde_json::json!({"stage": "summarize", "variant": variant.name, "summarize": summarize});
    let meta = Provenance::tool().study(&study.name).config_hash(&config);
    write_table(&layout::summary(out, &variant.name, "parquet"), &spec, table, &meta)?;
    let (cspec, ctable) = (coverage::spec(), coverage::to_table(&variant.name, coverage));
    write_text(
        &layout::coverage(out, &variant.name, "csv"),
        &crate::io::csv::to_csv(&cspec, &ctable),
    )?;
    write_table(&layout::coverage(out, &variant.name, "parquet"), &cspec, ctable, &meta)?;
    let title = format!("{} — variant {}", study.name, variant.name);
    // which object the errors after correction are measured against
    let refined = crate::apply::task::model_for(variant, ws)
        .ok()
        .and_then(|m| m.object_refined)
        .is_some();
    let note = refined.then_some(
        "Errors before correction are measured against the study's object; after correction, against the object the fit refined (`object_refined` in model.json).",
    );
    let md = tables::markdown(&title, note, rows);
    write_text(
        &layout::summary(out, &variant.name, "md"),
        &(md + &coverage::markdown(coverage)),
    )?;
    let mut tex =
        crate::common::latex::preamble_comment(&format!("{}, variant {}: pair errors", study.name, variant.name));
    for (scope, what) in [("all", "all frames"), ("filtered", "frames kept by the filters")] {
        tex.push_str(&tables::latex(
            &format!(
                "Pair errors before and after correction, {what} ({}, variant {}){}",
                study.name,
                variant.name,
                if refined {
                    "; after correction against the object refined by the fit"
                } else {
                    ""
                }
            ),
            &format!("tab:{}-{}-{scope}", study.name, variant.name),
            rows,
            scope,
        ));
        tex.push('\n');
    }
    if !coverage.is_empty() {
        tex.push_str(&coverage::latex(
            &format!(
                "Coverage of the 95\\% prediction bounds of the pair errors after correction, frames kept by the filters ({}, variant {})",
                crate::common::latex::escape(&study.name),
                crate::common::latex::escape(&variant.name)
            ),
            &format!("tab:{}-{}-coverage", study.name, variant.name),
            coverage,
        ));
    }
    write_text(&layout::summary(out, &variant.name, "tex"), &tex)?;
    Ok(())
}

/// The variant's figures: errors by distance, each calibration session's frames by error
/// (and by absolute error, with a truth).
fn draw_figures(
    study: &Study,
    variant: &Variant,
    rows: &[SummaryRow],
    frames: &FrameFigures,
    ws: &Workspace,
) -> Result<(), SummarizeError> {
    let dir = layout::variant_dir(ws.out(), &variant.name);
    // the canvases first, then drawn (SVG and PNG) in parallel: each is its own files
    let mut canvases: Vec<(Canvas, String)> = Vec::new();
    let title = format!(
        "{}, variant {}: pair errors by distance from the transmitter",
        study.name, variant.name
    );
    if let Some(c) = figures::distance_figure(&title, rows) {
        canvases.push((c, "error-vs-distance".into()));
    }
    for (id, sample) in &frames.pairs {
        let title = format!("{}, calibration session {id}: frames coloured by error", study.name);
        if let Some(c) = figures::frames_figure(&title, "mean distance error before correction (mm)", sample) {
            canvases.push((c, format!("frames-{id}")));
        }
    }
    // where the correction holds: its own uncertainty over the calibration box
    let model = crate::apply::task::model_for(variant, ws).ok().map(|m| m.compile());
    if let Some(model) = &model {
        let points: Vec<FramePoint> = frames.pairs.iter().flat_map(|(_, s)| s.shown.iter().copied()).collect();
        let title = format!("{}, variant {}: where the correction holds", study.name, variant.name);
        if let Some(c) = figures::uncertainty_figure(&title, model, &points, variant.stages.map_bound_mm) {
            canvases.push((c, "uncertainty-map".into()));
        }
    }
    // annex VI's map on the absolute error, for calibration sessions with a truth
    for (id, sample) in &frames.absolute {
        let title = format!(
            "{}, calibration session {id}: frames coloured by absolute error",
            study.name
        );
        if let Some(c) = figures::frames_figure(&title, "mean absolute position error before correction (mm)", sample) {
            canvases.push((c, format!("absolute-frames-{id}")));
        }
    }
    // drawn in parallel, written here in drawing order: on this thread, where the task's
    // outputs are recorded for its stamp (a file committed on another thread would be
    // missing from it, or in another task's)
    let drawn: Vec<(crate::figures::charts::Rendered, String)> = canvases
        .into_par_iter()
        .map(|(c, stem)| (crate::figures::charts::render(&c), stem))
        .collect();
    for (figure, stem) in drawn {
        let p = layout::figure(&dir, &stem);
        figure
            .write(&p)
            .map_err(|e| IoError::file(&p.with_extension("svg"), e))?;
    }
    Ok(())
}
