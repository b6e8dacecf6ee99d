//! The run machinery: a study becomes a [`plan`] of [`task`]s (each of one [`stage`]);
//! [`execute`] runs it level by level in parallel, checking each task's stamp
//! ([`inputs`], [`stamps`]) and calling its stage ([`dispatch`]); [`report`] is what comes
//! back. [`manifest`] records every run, [`lock`] keeps two runs out of one folder; [`slurm`] writes a cluster
//! submission script over the same plan.

pub mod dispatch;
pub mod execute;
pub mod inputs;
pub mod lock;
pub mod manifest;
pub mod plan;
pub mod report;
pub mod slurm;
pub mod stage;
pub mod stamps;
pub mod task;
