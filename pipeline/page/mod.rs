//! The study's report page (issue 15): `OUT/study/report.html`, written by every run
//! (without `--shard`) after its manifest and health history: one self-contained page —
//! style sheet and SVG figures inline, no request — with, in order, the verdict (sessions
//! ok and failed, health warnings), the headline table, the per-session tables, the
//! models, the filters' drops by reason, the ingest diagnostics by reason, the figures
//! (with the health trend of each validation session) and the provenance.
//!
//! Deterministic: the only time in it is the run date in the header (the manifest's
//! start); no duration, host or path outside the study's own. Variants beyond
//! [`write::MAX_VARIANTS`] are in the headline table only (their tables and figures stay
//! in their folders: a sweep of 57 variants would otherwise make a page of 100 figures).
//!
//! - **Core**: [`sections`] (the page from [`sections::PageData`]), [`html`] (escaping,
//!   tables, data URIs, CSS), [`trend`] (the health trend figure).
//! - **Shell**: [`write`] (gathers the data from the run's files, writes the page).
//! - **Tests**: unit tests in `html`; end to end `tests/report.rs` (headless Chromium:
//!   not blank, every figure decoded).

pub mod html;
pub mod sections;
pub mod trend;
pub mod write;

pub use write::write;
