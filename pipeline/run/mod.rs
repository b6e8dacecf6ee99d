//! The run machinery: plan, execution, stamps, manifest, lock, Slurm.

pub mod execute;
pub mod manifest;
pub mod slurm;
pub mod stamps;
pub mod tasks;
