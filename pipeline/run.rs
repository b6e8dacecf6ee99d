//! The run plan and the parallel executor.
//!
//! A study becomes a [`Plan`]: levels of [`Task`]s, each task one stage of the closed set
//! [`Stage`] applied to one session. Levels run one after the other (a level depends only
//! on the ones before it); the tasks of a level run in parallel on a rayon pool of
//! `--jobs` threads. Tasks share no mutable state: each writes its own session folder, so
//! the outputs are the same bytes whatever the number of threads, and results are
//! reported in plan order (sessions sorted by id).
//!
//! One task failing never stops the others; a cancelled run (Ctrl-C) stops starting new
//! tasks, lets the running ones abandon their temporaries, and says what finished.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rayon::prelude::*;

use crate::config::Study;
use crate::ingest::{self, IngestError, IngestOutcome};

/// The stages, in the order data flows through them.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Stage {
    /// Raw file → records, frames, diagnostics.
    Ingest,
}

impl Stage {
    /// The stage's key in the study file (also its module's name).
    pub fn name(self) -> &'static str {
        match self {
            Stage::Ingest => "ingest",
        }
    }
}

/// One unit of work.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Task {
    pub stage: Stage,
    /// Index into `study.sessions`.
    pub session: usize,
}

/// Levels of tasks; a level runs after the previous one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Plan {
    pub levels: Vec<Vec<Task>>,
}

impl Plan {
    pub fn tasks(&self) -> impl Iterator<Item = &Task> {
        self.levels.iter().flatten()
    }
}

/// The plan of a study.
pub fn plan(study: &Study) -> Plan {
    let ingest = (0..study.sessions.len())
        .map(|session| Task {
            stage: Stage::Ingest,
            session,
        })
        .collect();
    Plan { levels: vec![ingest] }
}

/// What a finished task produced.
#[derive(Clone, Debug, PartialEq)]
pub enum TaskOutput {
    Ingest(IngestOutcome),
}

/// How a task ended.
#[derive(Debug)]
pub struct TaskReport {
    pub task: Task,
    pub session_id: String,
    pub result: Result<TaskOutput, TaskError>,
    pub duration: Duration,
}

/// Why a task failed.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    #[error(transparent)]
    Ingest(#[from] IngestError),
    #[error("interrupted before it started")]
    NotStarted,
}

impl TaskError {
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
    pub fn failed(&self) -> impl Iterator<Item = &TaskReport> {
        self.tasks
            .iter()
            .filter(|t| t.result.as_ref().is_err_and(|e| !e.is_interruption()))
    }
}

/// Runs `plan` with `jobs` threads, writing under `out`.
pub fn execute(
    study: &Study,
    plan: &Plan,
    out: &Path,
    jobs: usize,
    cancel: &AtomicBool,
    observer: &dyn Observer,
) -> RunReport {
    let start = Instant::now();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .thread_name(|i| format!("pipeline-{i}"))
        .build()
        .expect("a thread pool");
    let mut reports = Vec::new();
    for level in &plan.levels {
        let level_reports: Vec<TaskReport> = pool.install(|| {
            level
                .par_iter()
                .map(|task| run_task(study, task, out, cancel, observer))
                .collect()
        });
        reports.extend(level_reports);
    }
    RunReport {
        out_dir: out.to_path_buf(),
        tasks: reports,
        interrupted: cancel.load(Ordering::Relaxed),
        elapsed: start.elapsed(),
    }
}

fn run_task(study: &Study, task: &Task, out: &Path, cancel: &AtomicBool, observer: &dyn Observer) -> TaskReport {
    let session = &study.sessions[task.session];
    let t0 = Instant::now();
    let result = if cancel.load(Ordering::Relaxed) {
        Err(TaskError::NotStarted)
    } else {
        observer.started(study, task);
        match task.stage {
            Stage::Ingest => {
                let progress = |done: u64| observer.progress(task, done);
                ingest::run(session, study, out, cancel, &progress)
                    .map(TaskOutput::Ingest)
                    .map_err(TaskError::from)
            }
        }
    };
    let report = TaskReport {
        task: task.clone(),
        session_id: session.id.clone(),
        result,
        duration: t0.elapsed(),
    };
    observer.finished(study, &report);
    report
}
