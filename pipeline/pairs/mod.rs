//! The `pairs` stage: station time alignment and the pair errors before correction, once
//! per session and alignment mode some variant uses (METHOD.md sections 2–3).
//!
//! - **Keys**: `stages.pairs` ([`config`]: `align`).
//! - **Outputs** (`OUT/sessions/ID/`): `pair-errors-MODE.parquet` and,
//!   when aligning, `aligned-interpolate.parquet` ([`tables`], which also holds `pairs.parquet`'s contract,
//!   written by apply).
//! - **Core**: [`align`] (cubic positions, spherical orientations), [`errors`] (the pair
//!   errors of every frame), [`scale`] (a wrong declared unit, named). **Shell**: [`task`].
//! - **Tests**: unit tests in each file; end to end `tests/correction.rs` (alignment,
//!   units).

pub mod align;
pub mod config;
pub mod errors;
pub mod scale;
pub mod tables;
pub mod task;
