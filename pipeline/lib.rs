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

pub mod align;
pub mod apply;
pub mod apply_command;
pub mod basis;
pub mod clock;
pub mod columns;
pub mod combine;
pub mod config;
pub mod diagnostics;
pub mod figures;
pub mod filter;
pub mod fit;
pub mod formats;
pub mod frames;
pub mod frameset;
pub mod geometry;
pub mod ingest;
pub mod inspect;
pub mod io;
pub mod layout;
pub mod manifest;
pub mod metrics;
pub mod model;
pub mod object;
pub mod pairs;
pub mod partition;
pub mod plots;
pub mod pooled;
pub mod qr;
pub mod random;
pub mod records;
pub mod rigid;
pub mod run;
pub mod schemas;
pub mod select;
pub mod simulate;
pub mod slurm;
pub mod stamps;
pub mod summarize;
pub mod tasks;
pub mod truth;
