//! Integration tests: the real `pipeline` binary run on temporary folders.

mod check;
mod configs;
mod correction;
mod cpu;
mod export;
mod golden;
mod health;
mod incremental;
mod ingest;
mod inspect;
mod interop;
mod latex;
mod manifest;
mod optical;
mod physics;
mod real_data;
mod report;
mod simulate;
mod uncertainty;
mod util;
mod variants;
