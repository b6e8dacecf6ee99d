//! The `apply` stage: every record of a session corrected with a model (METHOD.md
//! section 4), in a study and with `pipeline apply` outside one.
//!
//! - **Keys**: `stages.apply` ([`config`]: `model`, `blend_mm`, `csv`,
//!   `allow_other_tracker_settings`, `records`).
//! - **Outputs** (`OUT/variants/V/sessions/ID/`): `corrected.parquet` (and `.csv`;
//!   [`correct::spec`]), `pairs.parquet` (each pair's zone and errors after correction;
//!   before: `pair-errors-MODE.parquet`, the fate: `selection.parquet`;
//!   `crate::pairs::tables::spec`), `apply.json`; with an optical
//!   truth `absolute.parquet` and `truth.json` ([`truth`]).
//! - **Core**: [`correct`] (records and frames in memory, tracker settings compared).
//!   **Shell**: [`task`]; [`command`] is `pipeline apply`.
//! - **Tests**: unit tests in `correct` and in `crate::model`; end to end
//!   `tests/correction.rs`, `tests/optical.rs`.

pub mod command;
pub mod config;
pub mod correct;
pub mod task;
pub mod truth;
