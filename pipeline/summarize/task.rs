//! The summarize task: a variant's sessions → `summary.{parquet,csv,md,tex}` and its
//! figures (paths in [`crate::layout`]).
//!
//! Each session's rows come from its observations in memory; the pooled rows (every
//! validation session together, the study tables' headline figures) from
//! [`crate::summarize::pooled::Pooled`], reading the validation sessions again for as many
//! passes as its exact quantiles need, so the memory does not grow with the number of
//! sessions.

use crate::common::provenance::Provenance;
use crate::config::raw::RawRole;
use crate::config::variants::Variant;
use crate::config::{study::Session, study::Study};
use crate::figures::canvas::Canvas;
use crate::io::error::IoError;
use crate::io::json::write_text;
use crate::io::parquet::{error::ParquetError, write::write_table};
use crate::layout;
use crate::summarize::figures::{self, FramePoint};
use crate::summarize::pooled::{CAP, Pooled};
use crate::summarize::read::{self, SessionObs};
use crate::summarize::tables::{self, ABSOLUTE_METRICS, METRICS, POOLED, SummaryRow};
use crate::workspace::Workspace;

/// Version of the summarize stage's output.
pub const STAGE_VERSION: u32 = 1;

/// Why a variant's summary could not be made.
#[derive(Debug, thiserror::Error)]
pub enum SummarizeError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Write(#[from] ParquetError),
}

/// The summary of a variant: its tables and figures; returns the headline text.
pub fn run(study: &Study, variant: &Variant, sessions: &[&Session], ws: &Workspace) -> Result<String, SummarizeError> {
    let (rows, calibration_frames) = rows(variant, sessions, ws)?;
    write_tables(study, variant, &rows, ws)?;
    if variant.stages.figures {
        draw_figures(study, variant, sessions, &rows, &calibration_frames, ws)?;
    }
    Ok(tables::headline(&rows))
}

/// Every session's rows and the pooled validation rows; the calibration sessions' frames
/// for the figures.
#[allow(clippy::type_complexity)]
fn rows(
    variant: &Variant,
    sessions: &[&Session],
    ws: &Workspace,
) -> Result<(Vec<SummaryRow>, Vec<(String, Vec<FramePoint>)>), SummarizeError> {
    let zones = &variant.stages.fit.zones;
    let labels: Vec<String> = (0..zones.count()).map(|z| zones.label(z)).collect();
    let bin_mm = variant.stages.bin_mm;
    let pair_metrics = METRICS.map(|(n, _)| n);
    let mut pooled = Pooled::new(bin_mm, &labels, &pair_metrics, CAP);
    let mut pooled_absolute = Pooled::new(bin_mm, &[], &ABSOLUTE_METRICS, CAP);
    let mut rows: Vec<SummaryRow> = Vec::new();
    let mut calibration_frames = Vec::new();
    let figures = |s: &Session| s.role == RawRole::Calibration && variant.stages.figures;
    // each session's rows, computed as its tables are read
    let session_rows = |s: &Session, o: &SessionObs| {
        let mut rows = tables::session_rows(&s.id, s.role.name(), &o.pairs, bin_mm, &labels);
        if let Some(absolute) = &o.absolute {
            rows.extend(tables::grouped_rows(
                &s.id,
                s.role.name(),
                absolute,
                bin_mm,
                &[],
                &ABSOLUTE_METRICS,
            ));
        }
        rows
    };
    let feed = |pooled: &mut Pooled, pooled_absolute: &mut Pooled, o: &SessionObs| {
        pooled.feed(&o.pairs);
        if let Some(absolute) = &o.absolute {
            pooled_absolute.feed(absolute);
        }
    };
    read::for_each_session(
        ws.out(),
        variant,
        sessions,
        figures,
        session_rows,
        |s, o, session_rows| {
            rows.extend(session_rows);
            if s.role == RawRole::Validation {
                feed(&mut pooled, &mut pooled_absolute, &o);
            }
            if let Some(frames) = o.frames {
                calibration_frames.push((s.id.clone(), frames));
            }
            Ok::<(), SummarizeError>(())
        },
    )?;
    let validation: Vec<&Session> = sessions
        .iter()
        .copied()
        .filter(|s| s.role == RawRole::Validation)
        .collect();
    while !(pooled.end_pass() & pooled_absolute.end_pass()) {
        read::for_each_session(
            ws.out(),
            variant,
            &validation,
            |_| false,
            |_, _| (),
            |_, o, ()| {
                feed(&mut pooled, &mut pooled_absolute, &o);
                Ok::<(), SummarizeError>(())
            },
        )?;
    }
    let role = RawRole::Validation.name();
    rows.extend(pooled.rows(POOLED, role));
    rows.extend(pooled_absolute.rows(POOLED, role));
    Ok((rows, calibration_frames))
}

/// `summary.{csv,parquet,md,tex}`.
fn write_tables(study: &Study, variant: &Variant, rows: &[SummaryRow], ws: &Workspace) -> Result<(), SummarizeError> {
    let out = ws.out();
    let table = tables::to_table(&variant.name, rows);
    let spec = tables::spec();
    write_text(
        &layout::summary(out, &variant.name, "csv"),
        &crate::io::csv::to_csv(&spec, &table),
    )?;
    let config = serde_json::json!({"stage": "summarize", "variant": variant.name, "summarize": variant.raw.summarize});
    let meta = Provenance::tool().study(&study.name).config_hash(&config);
    write_table(&layout::summary(out, &variant.name, "parquet"), &spec, table, &meta)?;
    let title = format!("{} — variant {}", study.name, variant.name);
    write_text(
        &layout::summary(out, &variant.name, "md"),
        &tables::markdown(&title, rows),
    )?;
    let mut tex = String::new();
    for (scope, what) in [("all", "all frames"), ("filtered", "frames kept by the filters")] {
        tex.push_str(&tables::latex(
            &format!(
                "Pair errors before and after correction, {what} ({}, variant {})",
                study.name, variant.name
            ),
            &format!("tab:{}-{}-{scope}", study.name, variant.name),
            rows,
            scope,
        ));
        tex.push('\n');
    }
    write_text(&layout::summary(out, &variant.name, "tex"), &tex)?;
    Ok(())
}

/// The variant's figures: errors by distance, each calibration session's frames by error
/// (and by absolute error, with a truth).
fn draw_figures(
    study: &Study,
    variant: &Variant,
    sessions: &[&Session],
    rows: &[SummaryRow],
    calibration_frames: &[(String, Vec<FramePoint>)],
    ws: &Workspace,
) -> Result<(), SummarizeError> {
    let dir = layout::variant_dir(ws.out(), &variant.name);
    let draw = |c: Canvas, stem: &str| {
        let p = layout::figure(&dir, stem);
        crate::figures::charts::write(&c, &p).map_err(|e| IoError::file(&p.with_extension("svg"), e))
    };
    let title = format!(
        "{}, variant {}: pair errors by distance from the transmitter",
        study.name, variant.name
    );
    if let Some(c) = figures::distance_figure(&title, rows) {
        draw(c, "error-vs-distance")?;
    }
    for (id, frames) in calibration_frames {
        let title = format!("{}, calibration session {id}: frames coloured by error", study.name);
        if let Some(c) = figures::frames_figure(&title, "mean distance error before correction (mm)", frames) {
            draw(c, &format!("frames-{id}"))?;
        }
    }
    // annex VI's map on the absolute error, for calibration sessions with a truth
    for s in sessions.iter().filter(|s| s.role == RawRole::Calibration) {
        let Some(points) = read::absolute_frame_points(ws.out(), variant, s)? else {
            continue;
        };
        let title = format!(
            "{}, calibration session {}: frames coloured by absolute error",
            study.name, s.id
        );
        if let Some(c) = figures::frames_figure(&title, "mean absolute position error before correction (mm)", &points)
        {
            draw(c, &format!("absolute-frames-{}", s.id))?;
        }
    }
    Ok(())
}
