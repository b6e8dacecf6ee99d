//! What a run reports: each task's output or error, and the observers that see them as
//! they happen (the CLI's progress bars and lines).

use std::path::PathBuf;
use std::time::Duration;

use crate::apply::task::{ApplyError, ApplyOutcome};
use crate::config::study::Study;
use crate::filter::rules::FilterReport;
use crate::filter::task::FilterError;
use crate::fit::task::{FitOutcome, FitTaskError};
use crate::ingest::optical::{OpticalError, OpticalOutcome};
use crate::ingest::task::{IngestError, IngestOutcome};
use crate::pairs::task::{PairsError, PairsOutcome};
use crate::run::task::Task;
use crate::study_tables::task::{StudyTables, StudyTablesError};
use crate::summarize::task::SummarizeError;

/// What a finished task produced.
#[derive(Clone, Debug, PartialEq)]
pub enum TaskOutput {
    /// The records, frames and diagnostics, and the optical poses if there is a recording.
    Ingest(IngestOutcome, Option<Box<OpticalOutcome>>),
    Pairs(PairsOutcome),
    Filter(FilterReport),
    Fit(FitOutcome),
    Apply(ApplyOutcome),
    /// The headline table.
    Summarize(String),
    /// The study tables.
    StudyTables(StudyTables),
    /// Not run: its stamp still holds (`crate::run::stamps`); what it printed last time.
    Reused(String),
}

/// How a task ended.
#[derive(Debug)]
pub struct TaskReport {
    pub task: Task,
    /// `ingest cal`, `apply default/val_a`, …
    pub label: String,
    pub result: Result<TaskOutput, TaskError>,
    pub duration: Duration,
    /// Its key (`crate::run::stamps`), when it could be computed.
    pub key: Option<String>,
    /// Why it ran (`new`, `fit.degree changed`, …); `None` when reused or not started.
    pub why: Option<String>,
}

/// Why a task failed (each stage's own error), or why it did not run.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    #[error(transparent)]
    Ingest(#[from] IngestError),
    #[error(transparent)]
    Optical(#[from] OpticalError),
    #[error(transparent)]
    Pairs(#[from] PairsError),
    #[error(transparent)]
    Filter(#[from] FilterError),
    #[error(transparent)]
    Fit(#[from] FitTaskError),
    #[error(transparent)]
    Apply(#[from] ApplyError),
    #[error(transparent)]
    Summarize(#[from] SummarizeError),
    #[error(transparent)]
    StudyTables(#[from] StudyTablesError),
    #[error("skipped: {0} failed")]
    Skipped(String),
    /// An input's task is out of date and left out of this run (`--stage`, `--shard`):
    /// nothing failed, but this task cannot run on outputs that are not current.
    #[error("not run: {0} is out of date and not in this run (run its stage too, or the whole study)")]
    Waiting(String),
    #[error("interrupted before it started")]
    NotStarted,
    #[error("not in this run ({0})")]
    NotSelected(String),
}

impl TaskError {
    /// Left out by the run's selection (`--stage`, `--shard`) and not fresh.
    pub fn is_not_selected(&self) -> bool {
        matches!(self, TaskError::NotSelected(_))
    }

    pub fn is_interruption(&self) -> bool {
        matches!(
            self,
            TaskError::NotStarted | TaskError::Ingest(IngestError::Interrupted)
        )
    }
}

/// Receives task events (progress bars, log lines).
pub trait Observer: Sync {
    fn started(&self, _study: &Study, _task: &Task) {}
    /// Bytes of the task's input read so far (for progress bars).
    fn progress(&self, _task: &Task, _done: u64) {}
    fn finished(&self, _study: &Study, _report: &TaskReport) {}
}

/// An observer that does nothing.
pub struct Silent;
impl Observer for Silent {}

/// The result of a run.
#[derive(Debug)]
pub struct RunReport {
    pub out_dir: PathBuf,
    pub tasks: Vec<TaskReport>,
    pub interrupted: bool,
    pub elapsed: Duration,
}

impl RunReport {
    /// The variants whose summary this run made or reused, in plan order.
    pub fn summarized_variants(&self) -> Vec<usize> {
        self.tasks
            .iter()
            .filter(|t| t.task.stage() == crate::run::stage::Stage::Summarize && t.result.is_ok())
            .filter_map(|t| t.task.variant())
            .collect()
    }

    /// Tasks that failed (not those skipped because of a failure, nor interrupted ones).
    pub fn failed(&self) -> impl Iterator<Item = &TaskReport> {
        self.tasks.iter().filter(|t| {
            t.result
                .as_ref()
                .is_err_and(|e| !e.is_interruption() && !e.is_not_selected())
        })
    }
}
