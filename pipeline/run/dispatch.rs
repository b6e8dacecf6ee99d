//! Runs one task: calls its stage's task shell with exactly what it needs.

use std::sync::atomic::AtomicBool;

use crate::config::{study::Session, study::Study};
use crate::run::plan::Plan;
use crate::run::report::{Observer, TaskError, TaskOutput};
use crate::run::task::Task;
use crate::workspace::Workspace;

/// What a task needs besides its own keys: the study and plan, which of the tasks it uses
/// succeeded, the output folder, the cancel flag and the observer.
pub struct Context<'a> {
    pub study: &'a Study,
    pub plan: &'a Plan,
    /// Per task of the plan: `Some(true)` once it succeeded.
    pub done: &'a [Option<bool>],
    pub ws: &'a Workspace,
    pub cancel: &'a AtomicBool,
    pub observer: &'a dyn Observer,
}

impl Context<'_> {
    /// The sessions of the tasks `js` (those that have one).
    fn sessions_of(&self, js: &[usize]) -> Vec<&Session> {
        js.iter()
            .filter_map(|&j| self.plan.tasks[j].task.session())
            .map(|s| &self.study.sessions[s])
            .collect()
    }
}

/// Runs `task`, which uses the plan's tasks `used` (those of its `uses` that succeeded).
pub fn run(cx: &Context, i: usize, used: &[usize]) -> Result<TaskOutput, TaskError> {
    let (study, ws) = (cx.study, cx.ws);
    let planned = &cx.plan.tasks[i];
    match planned.task {
        Task::Ingest { session } => ingest(cx, &planned.task, &study.sessions[session]),
        Task::Pairs { session, align } => Ok(TaskOutput::Pairs(crate::pairs::task::run(
            study,
            &study.sessions[session],
            align,
            ws,
        )?)),
        Task::Filter { variant, session } => Ok(TaskOutput::Filter(crate::filter::task::run(
            study,
            &study.variants[variant],
            &study.sessions[session],
            ws,
        )?)),
        Task::Fit { variant } => {
            let missing: Vec<String> = planned
                .uses
                .iter()
                .filter(|&&j| cx.done[j] != Some(true))
                .filter_map(|&j| cx.plan.tasks[j].task.session())
                .map(|s| study.sessions[s].id.clone())
                .collect();
            let sessions = cx.sessions_of(used);
            Ok(TaskOutput::Fit(crate::fit::task::run(
                study,
                &study.variants[variant],
                &sessions,
                &missing,
                ws,
            )?))
        }
        Task::Apply { variant, session } => Ok(TaskOutput::Apply(crate::apply::task::run(
            study,
            &study.variants[variant],
            &study.sessions[session],
            ws,
        )?)),
        Task::Summarize { variant } => {
            let sessions = cx.sessions_of(used);
            Ok(TaskOutput::Summarize(crate::summarize::task::run(
                study,
                &study.variants[variant],
                &sessions,
                ws,
            )?))
        }
        Task::StudyTables => {
            let variants: Vec<_> = used
                .iter()
                .filter_map(|&j| cx.plan.tasks[j].task.variant())
                .map(|v| &study.variants[v])
                .collect();
            Ok(TaskOutput::StudyTables(crate::study_tables::task::run(
                study, &variants, ws,
            )?))
        }
    }
}

/// A session's ingest: the raw log, then its optical recording if any (part of the same
/// task: if the recording cannot be read, the session fails and leaves no output).
fn ingest(cx: &Context, task: &Task, session: &Session) -> Result<TaskOutput, TaskError> {
    let progress = |d: u64| cx.observer.progress(task, d);
    let o = crate::ingest::task::run(session, &cx.study.stages.ingest, cx.ws.out(), cx.cancel, &progress)?;
    match crate::ingest::optical::run(cx.study, session, cx.ws) {
        Ok(optical) => Ok(TaskOutput::Ingest(o, optical.map(Box::new))),
        Err(e) => {
            for p in &o.outputs {
                let _ = crate::io::atomic::remove(p);
            }
            Err(e.into())
        }
    }
}
