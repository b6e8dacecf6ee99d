//! The `ingest` stage (`stages.ingest`): raw logs to records, frames and diagnostics.

pub mod config;
pub mod frames;
pub mod optical;
pub mod task;
