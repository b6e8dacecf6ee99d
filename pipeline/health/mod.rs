//! Calibration health (issue 15): after every run (without `--shard`), one row per variant
//! and validation session is appended to `OUT/history.parquet`, and a validation session
//! whose error after correction exceeds its baseline by more than
//! `stages.summarize.health.max_ratio` is flagged ("recalibrate"; `pipeline run` and
//! `pipeline status` then exit 5).
//!
//! - **Keys**: `stages.summarize.health: {enabled, max_ratio, baseline}` ([`config`]).
//! - **Outputs**: `OUT/history.parquet` ([`history`]: atomically rewritten, a corrupt file
//!   set aside as `history.corrupt-UNIX.parquet` with a warning).
//! - **Core**: [`check`] (the rows of a run and their flags, from the variants' summaries
//!   and the earlier rows). **Shell**: [`record`] (reads the summaries, appends the rows).
//! - **Tests**: unit tests in `check` and `history`; end to end `tests/health.rs`.

pub mod check;
pub mod config;
pub mod history;
pub mod record;

pub use check::HealthRow;
