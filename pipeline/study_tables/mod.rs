//! The `study_tables` stage: the study's tables across variants (`OUT/study/`), after
//! every variant's summary.
//!
//! - **Keys**: `variants`, `sweeps` (`config::variants`) and `reference` (published
//!   figures beside ours).
//! - **Outputs** (`OUT/study/`): `variants.{parquet,csv}`, `repeats.{parquet,csv}`
//!   ([`tables`]), `study.{md,tex}` ([`headline`]), `figures/sweep-NAME.{svg,png}`
//!   ([`figures`]).
//! - **Core**: [`rows`] (every variant's overall rows, the mean and SD across repeats),
//!   [`headline`], [`figures`]. **Shell**: [`task`].
//! - **Tests**: unit tests in `headline`; end to end `tests/variants.rs`.

pub mod figures;
pub mod headline;
pub mod rows;
pub mod tables;
pub mod task;
