//! The `ingest` stage: a session's raw log (and optical recording) into Parquet.
//!
//! - **Keys**: `stages.ingest` ([`config`]: `resplit_fused_lines`, `max_defective_fraction`);
//!   the tracker settings are the study's (`config::tracker`).
//! - **Outputs** (`OUT/sessions/ID/`): `records.parquet` (`formats::records::spec`),
//!   `frames.parquet` ([`frames::spec`]), `diagnostics.parquet`
//!   (`formats::diagnostics::spec`); with an optical recording `optical-poses.parquet` and
//!   `truth.json` ([`optical`]).
//! - **Core**: the readers of `crate::formats` (pure state machines) and the frame
//!   assembler ([`frames`]). **Shell**: [`task`] streams the file through them into the
//!   writers; [`optical`] reads the Vicon recording, fits the object's pose per optical
//!   frame and estimates the clock and the registration (`crate::truth`).
//! - **Tests**: unit tests in each file, the readers' properties in `formats`; end to end
//!   `tests/ingest.rs`, `tests/real_data.rs`, `tests/optical.rs`.

pub mod config;
pub mod frames;
pub mod optical;
pub mod task;
