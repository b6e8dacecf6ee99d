//! The parallel executor: runs a [`Plan`] level by level, the tasks of a level in
//! parallel on a rayon pool of `--jobs` threads.
//!
//! Tasks share no mutable state but the run's read cache (decoded inputs, which changes
//! no output) and communicate through files (see `layout`), so the outputs are the same
//! bytes whatever the number of threads; reports are in plan order. A task whose
//! prerequisite failed is skipped with the reason; the fit and the summaries use the
//! sessions that succeeded and say which did not. Before a task runs its stamp is checked
//! ([`crate::run::inputs::check`]): a fresh task is reused. A cancelled run (Ctrl-C) stops
//! starting tasks; the running ones abandon their temporaries.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use rayon::prelude::*;

use crate::config::study::Study;
use crate::run::dispatch::{self, Context};
use crate::run::inputs::{Checked, check};
use crate::run::plan::Plan;
use crate::run::report::{Observer, RunReport, TaskError, TaskOutput, TaskReport};
use crate::run::stage::Stage;
use crate::run::task::Task;
use crate::workspace::Workspace;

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

impl Force {
    fn forces(&self, stage: Stage) -> bool {
        match self {
            Force::Stale => false,
            Force::All => true,
            Force::Stages(s) => s.contains(&stage),
        }
    }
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
        (self.stages.is_empty() || self.stages.contains(&task.stage()))
            && match self.shard {
                None => true,
                Some((i, n)) => task.session().is_some_and(|s| s % n == i),
            }
    }
}

/// How a run goes: threads, forced tasks, selection.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Options {
    pub jobs: usize,
    pub force: Force,
    pub select: Selection,
}

impl Options {
    /// Every stale task, on `jobs` threads.
    pub fn jobs(jobs: usize) -> Options {
        Options {
            jobs,
            force: Force::Stale,
            select: Selection::default(),
        }
    }
}

/// What a run would do (`pipeline run --dry-run`): every task's label and why it would
/// run, or `None` when its stamp holds (every task is assumed to succeed).
pub fn dry_run(study: &Study, plan: &Plan, out: &Path, force: &Force) -> Vec<(String, Option<String>)> {
    let mut keys: Vec<Option<String>> = vec![None; plan.tasks.len()];
    let mut lines = Vec::new();
    for level in &plan.levels {
        for &i in level {
            let t = &plan.tasks[i];
            let label = t.task.label(study);
            let upstream = t
                .requires
                .iter()
                .chain(&t.uses)
                .filter_map(|&j| keys[j].clone().map(|k| (plan.tasks[j].task.label(study), k)))
                .collect();
            let c = check(study, &t.task, &label, upstream, out, force.forces(t.task.stage()));
            keys[i] = c.stamp.map(|st| st.key);
            lines.push((label, c.why));
        }
    }
    lines
}

/// Runs `plan` under `options`, writing under `out`.
pub fn execute(
    study: &Study,
    plan: &Plan,
    out: &Path,
    options: &Options,
    cancel: &AtomicBool,
    observer: &dyn Observer,
) -> RunReport {
    let start = Instant::now();
    faer::set_global_parallelism(faer::Par::Seq);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(options.jobs.max(1))
        .thread_name(|i| format!("pipeline-{i}"))
        .build()
        .expect("a thread pool");
    let ws = Workspace::new(out);
    let mut done: Vec<Option<bool>> = vec![None; plan.tasks.len()];
    let mut reports: Vec<Option<TaskReport>> = (0..plan.tasks.len()).map(|_| None).collect();
    for level in &plan.levels {
        let cx = Context {
            study,
            plan,
            done: &done,
            ws: &ws,
            cancel,
            observer,
        };
        let results: Vec<(usize, TaskReport)> = pool.install(|| {
            level
                .par_iter()
                .map(|&i| (i, run_task(&cx, i, &reports, options)))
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

/// Runs task `i` (or reuses it, or says why it cannot run) and tells the observer.
fn run_task(cx: &Context, i: usize, reports: &[Option<TaskReport>], options: &Options) -> TaskReport {
    let planned = &cx.plan.tasks[i];
    let task = planned.task;
    let label = task.label(cx.study);
    let t0 = Instant::now();
    let report = |result, key, why| TaskReport {
        task,
        label: label.clone(),
        result,
        duration: t0.elapsed(),
        key,
        why,
    };
    if !options.select.selects(&task) {
        // another run's task: reused if fresh, else left for that run
        let upstream = upstream_keys(reports, planned.requires.iter().chain(&planned.uses));
        let Checked { stamp, previous, why } = check(cx.study, &task, &label, upstream, cx.ws.out(), false);
        let result = match why {
            None => Ok(TaskOutput::Reused(previous.map(|p| p.note).unwrap_or_default())),
            Some(w) => Err(TaskError::NotSelected(w)),
        };
        let r = report(result, stamp.map(|s| s.key), None);
        cx.observer.finished(cx.study, &r);
        return r;
    }
    let name = |j: usize| reports[j].as_ref().map_or_else(String::new, |r| r.label.clone());
    // an input left out of this run and not fresh (not a failure)
    let left_out = |j: usize| {
        reports[j]
            .as_ref()
            .is_some_and(|r| matches!(r.result, Err(TaskError::NotSelected(_)) | Err(TaskError::Waiting(_))))
    };
    let failed_required = planned.requires.iter().find(|&&j| cx.done[j] != Some(true));
    let used: Vec<usize> = planned
        .uses
        .iter()
        .copied()
        .filter(|&j| cx.done[j] == Some(true))
        .collect();
    let r = if cx.cancel.load(Ordering::Relaxed) {
        report(Err(TaskError::NotStarted), None, None)
    } else if let Some(&j) = failed_required {
        let e = if left_out(j) {
            TaskError::Waiting(name(j))
        } else {
            TaskError::Skipped(name(j))
        };
        report(Err(e), None, None)
    } else if !planned.uses.is_empty() && used.is_empty() {
        let names = planned.uses.iter().map(|&j| name(j)).collect::<Vec<_>>().join(", ");
        let e = if planned.uses.iter().all(|&j| left_out(j)) {
            TaskError::Waiting(names)
        } else {
            TaskError::Skipped(names)
        };
        report(Err(e), None, None)
    } else {
        // the tasks whose outputs this one reads, with their keys
        let upstream = upstream_keys(reports, planned.requires.iter().chain(&used));
        let forced = options.force.forces(task.stage());
        let c = check(cx.study, &task, &label, upstream, cx.ws.out(), forced);
        let key = c.stamp.as_ref().map(|s| s.key.clone());
        match c.why {
            None => {
                let note = c.previous.map(|p| p.note).unwrap_or_default();
                report(Ok(TaskOutput::Reused(note)), key, None)
            }
            Some(why) => {
                let result = run_stale(cx, i, &label, c.stamp, &used);
                report(result, key, Some(why))
            }
        }
    };
    cx.observer.finished(cx.study, &r);
    r
}

/// Runs a stale task: its stamp removed first, written after its outputs (crash safety).
fn run_stale(
    cx: &Context,
    i: usize,
    label: &str,
    stamp: Option<crate::run::stamps::Stamp>,
    used: &[usize],
) -> Result<TaskOutput, TaskError> {
    let out = cx.ws.out();
    crate::run::stamps::remove(out, label);
    cx.observer.started(cx.study, &cx.plan.tasks[i].task);
    let (result, written) = crate::io::atomic::record(|| dispatch::run(cx, i, used));
    if let (Ok(output), Some(mut st)) = (&result, stamp) {
        st.note = match output {
            TaskOutput::Summarize(headline) => headline.clone(),
            TaskOutput::StudyTables(c) => c.markdown.clone(),
            _ => String::new(),
        };
        if let Err(e) = crate::run::stamps::write(out, st, written) {
            // the outputs are fine; the next run redoes the task
            eprintln!("warning: {label}: the stamp could not be written: {e}");
        }
    }
    result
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
