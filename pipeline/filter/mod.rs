//! The `filter` stage (`stages.filter`, `stages.partition`): which frames are used, every
//! drop counted by reason, and the zones.

pub mod config;
pub mod partition;
pub mod rules;
pub mod selection;
pub mod task;
