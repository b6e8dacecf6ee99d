//! The run plan and the parallel executor.
//!
//! A study becomes a [`Plan`]: levels of [`Task`]s, each one stage of the closed set
//! [`Stage`] applied to a session, a variant, or both. Levels run one after the other; the
//! tasks of a level run in parallel on a rayon pool of `--jobs` threads:
//!
//! 1. `ingest` — every session;
//! 2. `pairs` — alignment and pair errors, once per calibration/validation session and
//!    alignment mode used by some variant (shared by the variants);
//! 3. `filter` — filters and zones, per variant and calibration/validation session;
//! 4. `fit` — per variant, unless it applies a given model file;
//! 5. `apply` — per variant and session (measurement sessions only when a model exists);
//! 6. `summarize` — per variant;
//! 7. `summarize` of the study — the tables across variants (`combine`), once.
//!
//! Tasks share no mutable state and communicate through files (see `layout`), so the
//! outputs are the same bytes whatever the number of threads; reports are in plan order.
//! A task whose prerequisite failed is skipped with the reason; `fit` and `summarize` use
//! the sessions that succeeded and say which did not. A cancelled run (Ctrl-C) stops
//! starting tasks; the running ones abandon their temporaries.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use rayon::prelude::*;

use crate::config::Study;
use crate::config::raw::RawRole;
use crate::filter::rules::FilterReport;
use crate::ingest::task::{self as ingest, IngestError, IngestOutcome};
use crate::pairs::align::AlignMode;
use crate::run::tasks::{self, ApplyOutcome, FitOutcome, PairsOutcome, StageError};

/// The stages, in the order data flows through them (as `--stage` and `--force-stage`
/// name them).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, clap::ValueEnum)]
pub enum Stage {
    /// Raw file → records, frames, diagnostics.
    Ingest,
    /// Station time alignment and pair errors.
    Pairs,
    /// Filters and zones (the `filter` and `partition` keys).
    Filter,
    /// The model.
    Fit,
    /// Corrected poses and pair errors after correction.
    Apply,
    /// Summary tables.
    Summarize,
}

impl Stage {
    /// The stage's key in the study file (also its module's name).
    pub fn name(self) -> &'static str {
        match self {
            Stage::Ingest => "ingest",
            Stage::Pairs => "pairs",
            Stage::Filter => "filter",
            Stage::Fit => "fit",
            Stage::Apply => "apply",
            Stage::Summarize => "summarize",
        }
    }
}

/// One unit of work.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Task {
    pub stage: Stage,
    /// Index into `study.sessions`.
    pub session: Option<usize>,
    /// Index into `study.variants`.
    pub variant: Option<usize>,
    /// The alignment mode (pairs tasks).
    pub align: Option<AlignMode>,
    /// Tasks (indices into the plan) that must have succeeded.
    pub requires: Vec<usize>,
    /// Tasks whose successes it uses (at least one must have succeeded).
    pub uses: Vec<usize>,
}

impl Task {
    fn new(stage: Stage) -> Task {
        Task {
            stage,
            session: None,
            variant: None,
            align: None,
            requires: Vec::new(),
            uses: Vec::new(),
        }
    }

    /// A label such as `fit default` or `apply default/val_a`.
    pub fn label(&self, study: &Study) -> String {
        let s = self.session.map(|i| study.sessions[i].id.as_str());
        let v = self.variant.map(|i| study.variants[i].name.as_str());
        match (v, s) {
            (Some(v), Some(s)) => format!("{v}/{s}"),
            (Some(v), None) => v.to_string(),
            (None, Some(s)) => match self.align {
                Some(AlignMode::None) => format!("{s} (align none)"),
                _ => s.to_string(),
            },
            (None, None) => "(study)".to_string(),
        }
    }
}

/// The tasks, in levels: a level runs after the previous one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Plan {
    pub tasks: Vec<Task>,
    /// Task indices of each level.
    pub levels: Vec<Vec<usize>>,
}

impl Plan {
    pub fn tasks(&self) -> impl Iterator<Item = &Task> {
        self.tasks.iter()
    }

    fn add(&mut self, level: usize, t: Task) -> usize {
        while self.levels.len() <= level {
            self.levels.push(Vec::new());
        }
        self.tasks.push(t);
        let i = self.tasks.len() - 1;
        self.levels[level].push(i);
        i
    }

    fn find(
        &self,
        stage: Stage,
        session: Option<usize>,
        variant: Option<usize>,
        align: Option<AlignMode>,
    ) -> Option<usize> {
        self.tasks.iter().position(|t| {
            t.stage == stage && t.session == session && t.variant == variant && (align.is_none() || t.align == align)
        })
    }
}

/// The plan of a study.
pub fn plan(study: &Study) -> Plan {
    let mut p = Plan {
        tasks: Vec::new(),
        levels: Vec::new(),
    };
    let mut summaries = Vec::new();
    let n = study.sessions.len();
    for s in 0..n {
        p.add(
            0,
            Task {
                session: Some(s),
                ..Task::new(Stage::Ingest)
            },
        );
    }
    let paired = |s: usize| study.sessions[s].role != RawRole::Measurement && study.object.is_some();
    let modes: BTreeSet<AlignMode> = study.variants.iter().map(|v| v.stages.align).collect();
    for s in (0..n).filter(|&s| paired(s)) {
        for &m in &modes {
            let ing = p.find(Stage::Ingest, Some(s), None, None).expect("ingest planned");
            p.add(
                1,
                Task {
                    session: Some(s),
                    align: Some(m),
                    requires: vec![ing],
                    ..Task::new(Stage::Pairs)
                },
            );
        }
    }
    for (v, variant) in study.variants.iter().enumerate() {
        for s in (0..n).filter(|&s| paired(s)) {
            let pr = p
                .find(Stage::Pairs, Some(s), None, Some(variant.stages.align))
                .expect("pairs planned");
            p.add(
                2,
                Task {
                    session: Some(s),
                    variant: Some(v),
                    requires: vec![pr],
                    ..Task::new(Stage::Filter)
                },
            );
        }
        let cal: Vec<usize> = (0..n)
            .filter(|&s| paired(s) && study.sessions[s].role == RawRole::Calibration)
            .collect();
        let fit = if variant.stages.apply.model.is_none() && !cal.is_empty() {
            let uses = cal
                .iter()
                .map(|&s| p.find(Stage::Filter, Some(s), Some(v), None).expect("filter planned"))
                .collect();
            Some(p.add(
                3,
                Task {
                    variant: Some(v),
                    uses,
                    ..Task::new(Stage::Fit)
                },
            ))
        } else {
            None
        };
        let has_model = fit.is_some() || variant.stages.apply.model.is_some();
        let mut applied = Vec::new();
        for s in 0..n {
            let role = study.sessions[s].role;
            if role == RawRole::Measurement && !has_model {
                continue; // ingest only: nothing to correct it with
            }
            let mut requires: Vec<usize> = fit.into_iter().collect();
            requires.push(if paired(s) {
                p.find(Stage::Filter, Some(s), Some(v), None).expect("filter planned")
            } else {
                p.find(Stage::Ingest, Some(s), None, None).expect("ingest planned")
            });
            let a = p.add(
                4,
                Task {
                    session: Some(s),
                    variant: Some(v),
                    requires,
                    ..Task::new(Stage::Apply)
                },
            );
            if paired(s) {
                applied.push(a);
            }
        }
        if !applied.is_empty() {
            summaries.push(p.add(
                5,
                Task {
                    variant: Some(v),
                    uses: applied,
                    ..Task::new(Stage::Summarize)
                },
            ));
        }
    }
    if !summaries.is_empty() {
        p.add(
            6,
            Task {
                uses: summaries,
                ..Task::new(Stage::Summarize)
            },
        );
    }
    p
}

/// What a finished task produced.
#[derive(Clone, Debug, PartialEq)]
pub enum TaskOutput {
    /// The records, frames and diagnostics, and the optical poses if there is a recording.
    Ingest(IngestOutcome, Option<Box<tasks::OpticalOutcome>>),
    Pairs(PairsOutcome),
    Filter(FilterReport),
    Fit(FitOutcome),
    Apply(ApplyOutcome),
    /// The headline table.
    Summarize(String),
    /// The study tables.
    Combine(crate::study_tables::combine::Combined),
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

/// Why a task failed.
#[derive(Debug, thiserror::Error)]
pub enum TaskError {
    #[error(transparent)]
    Ingest(#[from] IngestError),
    #[error(transparent)]
    Stage(#[from] StageError),
    #[error(transparent)]
    Combine(#[from] crate::study_tables::combine::CombineError),
    #[error("skipped: {0} failed")]
    Skipped(String),
    #[error("interrupted before it started")]
    NotStarted,
    #[error("not in this run ({0})")]
    NotSelected(String),
}

impl TaskError {
    /// Left out by the run's selection (`--stages`, `--shard`) and not fresh.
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
    /// Tasks that failed (not those skipped because of a failure, nor interrupted ones).
    pub fn failed(&self) -> impl Iterator<Item = &TaskReport> {
        self.tasks.iter().filter(|t| {
            t.result
                .as_ref()
                .is_err_and(|e| !e.is_interruption() && !e.is_not_selected())
        })
    }
}

/// Which tasks run whatever their stamps say.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub enum Force {
    /// Only stale tasks run.
    #[default]
    Stale,
    /// Every task (`--force`).
    All,
    /// Every task of these stages (`--force-stage`).
    Stages(Vec<Stage>),
}

/// Which tasks a run does (the others are reused if fresh, else left for another run).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Selection {
    /// Only these stages (empty: all).
    pub stages: Vec<Stage>,
    /// `(i, n)`: only the session tasks of sessions `s` with `s mod n = i` (the study's
    /// order), and no variant-level task (fit, summaries): those run once, after all shards.
    pub shard: Option<(usize, usize)>,
}

impl Selection {
    pub fn selects(&self, task: &Task) -> bool {
        (self.stages.is_empty() || self.stages.contains(&task.stage))
            && match self.shard {
                None => true,
                Some((i, n)) => task.session.is_some_and(|s| s % n == i),
            }
    }
}

impl Force {
    fn forces(&self, stage: Stage) -> bool {
        match self {
            Force::Stale => false,
            Force::All => true,
            Force::Stages(s) => s.contains(&stage),
        }
    }
}

/// The configuration subtree and source files that decide a task's outputs
/// (`crate::run::stamps`): coarse on purpose, so that nothing that matters is left out.
fn task_inputs(study: &Study, task: &Task) -> (serde_json::Value, Vec<(PathBuf, String)>) {
    use serde_json::json;
    let raw = &study.raw;
    let session = task.session.map(|s| &study.sessions[s]);
    let variant = task.variant.map(|v| &study.variants[v]);
    let session_json = session.map(
        |s| json!({"id": s.id, "role": s.role.name(), "file": s.file, "optical": s.optical.as_ref().map(|o| &o.1)}),
    );
    let mut sources = Vec::new();
    let config = match task.stage {
        Stage::Ingest => {
            let s = session.expect("session task");
            sources.push((s.path.clone(), s.file.clone()));
            if let Some((p, shown)) = &s.optical {
                sources.push((p.clone(), shown.clone()));
            }
            json!({
                "ingest": ingest::config_of(s, &study.stages.ingest),
                "optical": raw.optical,
                "object": raw.object,
                "session": session_json,
            })
        }
        Stage::Pairs => json!({
            "align": task.align.map(|a| a.name()),
            "object": raw.object,
            "session": session_json,
        }),
        Stage::Summarize if variant.is_none() => json!({
            "study": study.name,
            "reference": raw.reference,
        }),
        _ => {
            let v = variant.expect("variant task");
            if task.stage == Stage::Apply
                && let Some(m) = &v.stages.apply.model
            {
                sources.push((m.clone(), m.display().to_string()));
            }
            json!({
                "study": study.name,
                "variant": v.name,
                "stages": v.raw,
                "object": raw.object,
                "optical": raw.optical,
                "session": session_json,
            })
        }
    };
    (config, sources)
}

/// A task checked against the stamp its last successful run left.
struct Checked {
    /// Its stamp before it runs (`None` when a source cannot be read).
    stamp: Option<crate::run::stamps::Stamp>,
    previous: Option<crate::run::stamps::Stamp>,
    /// Why it must run (`None`: its stamp holds).
    why: Option<String>,
}

/// Checks a task: `upstream` are the tasks whose outputs it reads, `forced` says it runs
/// whatever its stamp says.
fn check(
    study: &Study,
    task: &Task,
    label: &str,
    upstream: Vec<(String, String)>,
    out: &Path,
    forced: bool,
) -> Checked {
    let (config, files) = task_inputs(study, task);
    let previous = crate::run::stamps::load(out, label);
    // a source that cannot be read: no stamp, the task runs and says what is wrong
    let sources: Option<Vec<_>> = files
        .iter()
        .map(|(path, shown)| crate::run::stamps::source(path, shown, previous.as_ref()).ok())
        .collect();
    let version = match task.stage {
        Stage::Ingest => INGEST_VERSION,
        Stage::Pairs => PAIRS_VERSION,
        Stage::Filter => FILTER_VERSION,
        Stage::Fit => FIT_VERSION,
        Stage::Apply => APPLY_VERSION,
        Stage::Summarize => SUMMARIZE_VERSION,
    };
    let stamp = sources.map(|sources| crate::run::stamps::Stamp::new(label, version, config, sources, upstream));
    let why = match &stamp {
        _ if forced => Some("forced".to_string()),
        Some(st) => crate::run::stamps::stale(previous.as_ref(), st, out),
        None => Some("a source cannot be read".to_string()),
    };
    Checked { stamp, previous, why }
}

/// Per-stage versions: bumped when a stage's outputs change for the same inputs and
/// configuration (a rerun then redoes that stage everywhere).
pub const INGEST_VERSION: u32 = 1;
pub const PAIRS_VERSION: u32 = 1;
pub const FILTER_VERSION: u32 = 1;
pub const FIT_VERSION: u32 = 1;
pub const APPLY_VERSION: u32 = 1;
pub const SUMMARIZE_VERSION: u32 = 1;

/// The label every report and stamp uses for task `i`.
fn label_of(study: &Study, plan: &Plan, i: usize) -> String {
    let task = &plan.tasks[i];
    format!("{} {}", task.stage.name(), task.label(study))
}

/// What a run would do (`pipeline run --dry-run`): every task's label and why it would
/// run, or `None` when its stamp holds (every task is assumed to succeed).
pub fn dry_run(study: &Study, plan: &Plan, out: &Path, force: &Force) -> Vec<(String, Option<String>)> {
    let mut keys: Vec<Option<String>> = vec![None; plan.tasks.len()];
    let mut lines = Vec::new();
    for level in &plan.levels {
        for &i in level {
            let task = &plan.tasks[i];
            let label = label_of(study, plan, i);
            let upstream = task
                .requires
                .iter()
                .chain(&task.uses)
                .filter_map(|&j| keys[j].clone().map(|k| (label_of(study, plan, j), k)))
                .collect();
            let c = check(study, task, &label, upstream, out, force.forces(task.stage));
            keys[i] = c.stamp.map(|st| st.key);
            lines.push((label, c.why));
        }
    }
    lines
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
    execute_with(
        study,
        plan,
        out,
        jobs,
        &Force::Stale,
        &Selection::default(),
        cancel,
        observer,
    )
}

/// [`execute`], with some tasks forced to run.
#[allow(clippy::too_many_arguments)]
pub fn execute_with(
    study: &Study,
    plan: &Plan,
    out: &Path,
    jobs: usize,
    force: &Force,
    select: &Selection,
    cancel: &AtomicBool,
    observer: &dyn Observer,
) -> RunReport {
    let start = Instant::now();
    faer::set_global_parallelism(faer::Par::Seq);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .thread_name(|i| format!("pipeline-{i}"))
        .build()
        .expect("a thread pool");
    let mut done: Vec<Option<bool>> = vec![None; plan.tasks.len()];
    let mut reports: Vec<Option<TaskReport>> = (0..plan.tasks.len()).map(|_| None).collect();
    for level in &plan.levels {
        let results: Vec<(usize, TaskReport)> = pool.install(|| {
            level
                .par_iter()
                .map(|&i| {
                    (
                        i,
                        run_task(study, plan, i, &done, &reports, out, (force, select), cancel, observer),
                    )
                })
                .collect()
        });
        for (i, r) in results {
            done[i] = Some(r.result.is_ok());
            reports[i] = Some(r);
        }
    }
    RunReport {
        out_dir: out.to_path_buf(),
        tasks: reports.into_iter().flatten().collect(),
        interrupted: cancel.load(Ordering::Relaxed),
        elapsed: start.elapsed(),
    }
}

#[allow(clippy::too_many_arguments)]
fn run_task(
    study: &Study,
    plan: &Plan,
    i: usize,
    done: &[Option<bool>],
    reports: &[Option<TaskReport>],
    out: &Path,
    (force, select): (&Force, &Selection),
    cancel: &AtomicBool,
    observer: &dyn Observer,
) -> TaskReport {
    let task = &plan.tasks[i];
    let label = label_of(study, plan, i);
    let t0 = Instant::now();
    let (mut key, mut why) = (None, None);
    if !select.selects(task) {
        // another run's task: reused if fresh, else left for that run
        let upstream = upstream_keys(reports, task.requires.iter().chain(&task.uses));
        let Checked {
            stamp,
            previous,
            why: stale,
        } = check(study, task, &label, upstream, out, false);
        let report = TaskReport {
            task: task.clone(),
            result: match stale {
                None => Ok(TaskOutput::Reused(previous.map(|p| p.note).unwrap_or_default())),
                Some(w) => Err(TaskError::NotSelected(w)),
            },
            label,
            duration: t0.elapsed(),
            key: stamp.map(|s| s.key),
            why: None,
        };
        observer.finished(study, &report);
        return report;
    }
    let name = |j: usize| reports[j].as_ref().map_or_else(String::new, |r| r.label.clone());
    let failed_required = task.requires.iter().find(|&&j| done[j] != Some(true));
    let used: Vec<usize> = task.uses.iter().copied().filter(|&j| done[j] == Some(true)).collect();
    let result = if cancel.load(Ordering::Relaxed) {
        Err(TaskError::NotStarted)
    } else if let Some(&j) = failed_required {
        Err(TaskError::Skipped(name(j)))
    } else if !task.uses.is_empty() && used.is_empty() {
        Err(TaskError::Skipped(
            task.uses.iter().map(|&j| name(j)).collect::<Vec<_>>().join(", "),
        ))
    } else {
        // the tasks whose outputs this one reads, with their keys
        let upstream = upstream_keys(reports, task.requires.iter().chain(&used));
        let c = check(study, task, &label, upstream, out, force.forces(task.stage));
        let (stamp, previous) = (c.stamp, c.previous);
        key = stamp.as_ref().map(|s| s.key.clone());
        why = c.why;
        if why.is_none() {
            let note = previous.map(|p| p.note).unwrap_or_default();
            let report = TaskReport {
                task: task.clone(),
                label,
                result: Ok(TaskOutput::Reused(note)),
                duration: t0.elapsed(),
                key,
                why,
            };
            observer.finished(study, &report);
            return report;
        }
        crate::run::stamps::remove(out, &label);
        observer.started(study, task);
        let (result, written) =
            crate::io::atomic::record(|| run_stage(study, plan, task, done, &used, out, cancel, observer));
        if let (Ok(output), Some(mut st)) = (&result, stamp) {
            st.note = match output {
                TaskOutput::Summarize(headline) => headline.clone(),
                TaskOutput::Combine(c) => c.markdown.clone(),
                _ => String::new(),
            };
            if let Err(e) = crate::run::stamps::write(out, st, written) {
                // the outputs are fine; the next run redoes the task
                eprintln!("warning: {label}: the stamp could not be written: {e}");
            }
        }
        result
    };
    let report = TaskReport {
        task: task.clone(),
        label,
        result,
        duration: t0.elapsed(),
        key,
        why,
    };
    observer.finished(study, &report);
    report
}

/// The labels and keys of tasks `js` (those that have a key).
fn upstream_keys<'a>(reports: &[Option<TaskReport>], js: impl Iterator<Item = &'a usize>) -> Vec<(String, String)> {
    js.filter_map(|&j| {
        reports[j]
            .as_ref()
            .and_then(|r| r.key.clone().map(|k| (r.label.clone(), k)))
    })
    .collect()
}

/// Runs one task's stage.
#[allow(clippy::too_many_arguments)]
fn run_stage(
    study: &Study,
    plan: &Plan,
    task: &Task,
    done: &[Option<bool>],
    used: &[usize],
    out: &Path,
    cancel: &AtomicBool,
    observer: &dyn Observer,
) -> Result<TaskOutput, TaskError> {
    {
        let session = task.session.map(|s| &study.sessions[s]);
        let variant = task.variant.map(|v| &study.variants[v]);
        let sessions_of = |js: &[usize]| -> Vec<&crate::config::Session> {
            js.iter()
                .filter_map(|&j| plan.tasks[j].session)
                .map(|s| &study.sessions[s])
                .collect()
        };
        match task.stage {
            Stage::Ingest => {
                let progress = |d: u64| observer.progress(task, d);
                let session = session.expect("session task");
                ingest::run(session, &study.stages.ingest, out, cancel, &progress)
                    .map_err(TaskError::from)
                    .and_then(|o| {
                        // the optical recording, if any, is part of the session's ingest: if
                        // it cannot be read, the session fails and leaves no output
                        match tasks::optical_task(study, session, out) {
                            Ok(optical) => Ok(TaskOutput::Ingest(o, optical.map(Box::new))),
                            Err(e) => {
                                for p in &o.outputs {
                                    let _ = std::fs::remove_file(p);
                                }
                                Err(TaskError::from(e))
                            }
                        }
                    })
            }
            Stage::Pairs => tasks::pairs_task(study, session.expect("session"), task.align.expect("align"), out)
                .map(TaskOutput::Pairs)
                .map_err(TaskError::from),
            Stage::Filter => tasks::filter_task(study, variant.expect("variant"), session.expect("session"), out)
                .map(TaskOutput::Filter)
                .map_err(TaskError::from),
            Stage::Fit => {
                let missing: Vec<String> = task
                    .uses
                    .iter()
                    .filter(|&&j| done[j] != Some(true))
                    .filter_map(|&j| plan.tasks[j].session)
                    .map(|s| study.sessions[s].id.clone())
                    .collect();
                tasks::fit_task(study, variant.expect("variant"), &sessions_of(used), &missing, out)
                    .map(TaskOutput::Fit)
                    .map_err(TaskError::from)
            }
            Stage::Apply => tasks::apply_task(study, variant.expect("variant"), session.expect("session"), out)
                .map(TaskOutput::Apply)
                .map_err(TaskError::from),
            Stage::Summarize => match variant {
                Some(v) => tasks::summarize_task(study, v, &sessions_of(used), out)
                    .map(TaskOutput::Summarize)
                    .map_err(TaskError::from),
                None => {
                    let variants: Vec<&crate::config::study::Variant> = used
                        .iter()
                        .filter_map(|&j| plan.tasks[j].variant)
                        .map(|v| &study.variants[v])
                        .collect();
                    crate::study_tables::combine::combine(study, &variants, out)
                        .map(TaskOutput::Combine)
                        .map_err(TaskError::from)
                }
            },
        }
    }
}
