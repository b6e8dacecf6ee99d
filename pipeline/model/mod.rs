//! The model file: what the fit writes and apply reads (schema
//! `schemas/model.schema.json`, format `pipeline-distortion-model`, versioned): its types
//! and checks ([`file`]), its basis ([`basis`]) and its evaluation (`CompiledModel` in
//! [`file`]), and reading it from disk ([`load`]).

pub mod basis;
pub mod file;
pub mod load;
