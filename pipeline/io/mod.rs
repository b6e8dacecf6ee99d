//! The IO layer: the only place that writes files. Stage cores hand it in-memory tables;
//! it writes them atomically (temporary then rename), as Parquet or text.

pub mod atomic;
pub mod csv;
pub mod parquet;
