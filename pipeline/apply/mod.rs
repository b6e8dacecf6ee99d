//! The `apply` stage (`stages.apply`): every record of a session corrected with a model,
//! in a study ([`task`]) and with `pipeline apply` outside one ([`command`]). The core is
//! [`correct`] (records and frames in memory); [`truth`] adds the absolute errors of
//! sessions with an optical truth. `pairs.parquet`'s contract is the pair table's
//! (`crate::pairs::tables::spec`).

pub mod command;
pub mod config;
pub mod correct;
pub mod task;
pub mod truth;
