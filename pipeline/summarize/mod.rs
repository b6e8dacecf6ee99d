//! The `summarize` stage (`stages.summarize`): per-variant statistics tables and figures.

pub mod figures;
pub mod pooled;
pub mod tables;
