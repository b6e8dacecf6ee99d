//! The model file: what the fit writes and apply reads (schema
//! `schemas/model.schema.json`), its basis and its evaluation.

pub mod basis;
pub mod file;
