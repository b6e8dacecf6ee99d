//! The study tables (`OUT/study/`): every variant side by side ([`rows`], [`tables`]), the
//! mean and SD across repeats, the headline in Markdown and LaTeX ([`headline`]) and the
//! sweep figures ([`figures`]); [`task`] reads the variants' summaries and writes them.

pub mod figures;
pub mod headline;
pub mod rows;
pub mod tables;
pub mod task;
