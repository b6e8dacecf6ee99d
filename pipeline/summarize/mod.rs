//! The `summarize` stage: a variant's statistics tables and figures.
//!
//! - **Keys**: `stages.summarize` ([`config`]: `bin_mm`, `figures`).
//! - **Outputs** (`OUT/variants/V/`): `summary.{parquet,csv,md,tex}` ([`tables`]),
//!   `coverage.{parquet,csv}` (the pair bounds' coverage, [`coverage`]; also in
//!   `summary.md` and `.tex`) and `figures/` ([`figures`]).
//! - **Core**: [`tables`] (N, mean, SD, RMS, median, P95, max before and after, per
//!   session, scope, metric and group), [`columns`] (the same rows from a session's
//!   pairs held as their group keys, the values handed over a column at a time),
//!   [`pooled`] (the same of every validation session together, exactly, in bounded
//!   memory), [`figures`]. **Shell**: [`task`], which reads
//!   the sessions a chunk at a time ([`read`]).
//! - **Tests**: unit tests in `tables` and `pooled`; end to end `tests/correction.rs`.

pub mod columns;
pub mod config;
pub mod coverage;
pub mod figures;
pub mod grouped;
pub mod pooled;
pub mod read;
pub mod tables;
pub mod task;
