//! The study tables task: every summarized variant → `OUT/study/`:
//!
//! - `variants.{parquet,csv}`: per variant × session × scope × metric, the overall
//!   statistics before and after correction, the calibration frames used, the overridden
//!   parameters;
//! - `repeats.{parquet,csv}` (when some variant has repeats): per variant group × session ×
//!   scope × metric, the mean and SD across repeats of the statistics after correction;
//! - `study.md`, `study.tex`: the headline ([`crate::study_tables::headline`]);
//! - `figures/sweep-NAME.{svg,png}` per sweep ([`crate::study_tables::figures`]).
//!
//! It reads what the summaries wrote (`variants/V/summary.parquet`, `variants/V/model.json`).
//! Its files record the whole study's hash (`pipeline.config_hash`): they are made from
//! every variant.

use crate::common::provenance::Provenance;
use crate::config::study::Study;
use crate::config::variants::Variant;
use crate::io::error::IoError;
use crate::io::json::write_text;
use crate::io::parquet::{error::ParquetError, read::read_table, write::write_table};
use crate::layout;
use crate::study_tables::rows::{self, RepeatRow, VariantRow};
use crate::study_tables::{figures, headline, tables};
use crate::workspace::Workspace;

/// Version of the study tables' output.
pub const STAGE_VERSION: u32 = 1;

/// What the study tables task wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct StudyTables {
    pub variants: usize,
    pub rows: Vec<VariantRow>,
    pub repeats: Vec<RepeatRow>,
    /// `study.md`.
    pub markdown: String,
}

/// Why the study tables could not be made.
#[derive(Debug, thiserror::Error)]
pub enum StudyTablesError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Write(#[from] ParquetError),
}

/// The overall rows of the variants' summaries, read back.
pub fn read_rows(ws: &Workspace, variants: &[&Variant]) -> Result<Vec<VariantRow>, IoError> {
    let mut all = Vec::new();
    for v in variants {
        let path = layout::summary(ws.out(), &v.name, "parquet");
        let t = read_table(&path)?;
        // a variant applying a given model has no model file of its own
        let model = std::fs::read_to_string(layout::model(ws.out(), &v.name))
            .ok()
            .and_then(|text| serde_json::from_str::<serde_json::Value>(&text).ok());
        all.extend(rows::rows_of(v, &t, model.as_ref()).map_err(|e| IoError::decode(&path, e))?);
    }
    Ok(all)
}

/// Writes the study tables for the variants that were summarized.
pub fn run(study: &Study, variants: &[&Variant], ws: &Workspace) -> Result<StudyTables, StudyTablesError> {
    let out = ws.out();
    let rows = read_rows(ws, variants)?;
    let meta = Provenance::tool()
        .study(&study.name)
        .with("config_hash", study.hash.clone());
    let spec = tables::variants_spec();
    let t = tables::variants_table(&rows);
    write_text(
        &layout::study_table(out, "variants", "csv"),
        &crate::io::csv::to_csv(&spec, &t),
    )?;
    write_table(&layout::study_table(out, "variants", "parquet"), &spec, t, &meta)?;
    let repeats = rows::repeat_rows(&rows);
    if variants.iter().any(|v| v.repeats > 1) {
        let spec = tables::repeats_spec();
        let t = tables::repeats_table(&repeats);
        write_text(
            &layout::study_table(out, "repeats", "csv"),
            &crate::io::csv::to_csv(&spec, &t),
        )?;
        write_table(&layout::study_table(out, "repeats", "parquet"), &spec, t, &meta)?;
    }
    let mut sweeps: Vec<&str> = variants.iter().filter_map(|v| v.sweep.as_deref()).collect();
    sweeps.dedup();
    for sw in sweeps {
        if let Some(c) = figures::sweep_figure(&study.name, sw, variants, &rows) {
            let p = layout::figure(&layout::study_dir(out), &format!("sweep-{sw}"));
            crate::figures::charts::write(&c, &p).map_err(|e| IoError::file(&p.with_extension("svg"), e))?;
        }
    }
    let (md, tex) = headline::headline_tables(&study.name, &rows, &repeats, study.raw.reference.as_ref());
    write_text(&layout::study_table(out, "study", "md"), &md)?;
    write_text(&layout::study_table(out, "study", "tex"), &tex)?;
    Ok(StudyTables {
        variants: variants.len(),
        rows,
        repeats,
        markdown: md,
    })
}
