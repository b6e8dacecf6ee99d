//! The `summarize` stage (`stages.summarize`): per-variant statistics tables and figures.
//! [`task`] reads the sessions ([`read`]), computes the rows ([`tables`]: statistics per
//! session, scope, metric and group; [`pooled`]: the same of every validation session
//! together, in bounded memory) and draws the figures ([`figures`]).

pub mod config;
pub mod figures;
pub mod pooled;
pub mod read;
pub mod tables;
pub mod task;
