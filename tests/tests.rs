//! Integration tests: the real `pipeline` binary run on temporary folders.

mod check;
mod configs;
mod correction;
mod golden;
mod incremental;
mod ingest;
mod inspect;
mod interop;
mod manifest;
mod optical;
mod real_data;
mod simulate;
mod util;
mod variants;
