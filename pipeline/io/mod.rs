//! The IO layer: the only place that writes and deletes files. Stage cores hand it
//! in-memory tables; it writes them atomically (temporary then rename), as Parquet, CSV,
//! JSON or text, and reads them back.

pub mod atomic;
pub mod cache;
pub mod csv;
pub mod error;
pub mod fault;
pub mod json;
pub mod parquet;
