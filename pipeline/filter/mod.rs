//! The `filter` stage: which frames a variant uses, every drop counted by reason, and the
//! zones (METHOD.md sections 6–7).
//!
//! - **Keys**: `stages.filter.calibration`, `stages.filter.validation` and
//!   `stages.partition` ([`config`], which holds the defaults).
//! - **Outputs** (`OUT/variants/V/sessions/ID/`): `selection.parquet` ([`selection`]) and
//!   `filter.json` (the counts by reason).
//! - **Core**: [`rules`] (data quality, volume, pair-error thresholds, the statistical
//!   filter, straddling, subsampling), [`partition`] (each station's zone).
//!   **Shell**: [`task`].
//! - **Tests**: unit tests in each file; end to end `tests/correction.rs`,
//!   `tests/variants.rs` (subsampling and repeats).

pub mod config;
pub mod partition;
pub mod rules;
pub mod selection;
pub mod task;
