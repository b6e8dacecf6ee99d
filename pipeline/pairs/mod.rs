//! The `pairs` stage (`stages.pairs`): station time alignment and the pair errors
//! before correction, once per session and alignment mode.

pub mod align;
pub mod config;
pub mod errors;
pub mod scale;
pub mod tables;
pub mod task;
