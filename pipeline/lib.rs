//! # pipeline
//!
//! Distortion correction of Polhemus FASTRAK recordings with a rigid calibration object,
//! after the method of the reference thesis (see `METHOD.md` in the shared docs and
//! `ARCHITECTURE.md` in the repository).
//!
//! The data's path: raw logs → [`ingest`] (records, diagnostics and frames, in Parquet) →
//! filter → partition → fit → apply → summarize. Stage cores take and return in-memory
//! types; Parquet and text IO live in [`io`].

// Numerical code indexes several parallel arrays (frames × stations × terms) with the same
// loop variable; iterator zips over four arrays read worse than the index.
#![allow(clippy::needless_range_loop)]

pub mod apply;
pub mod chunks;
pub mod common;
pub mod config;
pub mod export;
pub mod figures;
pub mod filter;
pub mod fit;
pub mod formats;
pub mod health;
pub mod ingest;
pub mod inspect;
pub mod io;
pub mod layout;
pub mod model;
pub mod page;
pub mod pairs;
pub mod run;
pub mod schemas;
pub mod simulate;
pub mod study_tables;
pub mod summarize;
pub mod truth;
pub mod workspace;
