//! The `apply` stage (`stages.apply`): corrected records and frames, in a study and with
//! `pipeline apply` outside one.

pub mod command;
pub mod correct;
