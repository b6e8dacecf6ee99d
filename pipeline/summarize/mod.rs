//! The `summarize` stage: a variant's statistics tables and figures.
//!
//! - **Keys**: `stages.summarize` ([`config`]: `bin_mm`, `figures`).
//! - **Outputs** (`OUT/variants/V/`): `summary.{parquet,csv,md,tex}` ([`tables`]) and
//!   `figures/` ([`figures`]).
//! - **Core**: [`tables`] (N, mean, SD, RMS, median, P95, max before and after, per
//!   session, scope, metric and group), [`columns`] (the same rows from a session held
//!   as columns, a value column at a time: a long session's pairs in 11 + 48 bytes each),
//!   [`pooled`] (the same of every validation session
//!   together, exactly, in bounded memory), [`figures`]. **Shell**: [`task`], which reads
//!   the sessions a chunk at a time ([`read`]).
//! - **Tests**: unit tests in `tables` and `pooled`; end to end `tests/correction.rs`.

pub mod columns;
pub mod config;
pub mod figures;
pub mod pooled;
pub mod read;
pub mod tables;
pub mod task;
