//! What decides a task's outputs, for its stamp (`crate::run::stamps`): the configuration
//! subtree and the source files. Coarse on purpose, so that nothing that matters is left
//! out: session tasks depend on the session's entry, the ingest parameters, the object and
//! the optical block; variant tasks on the variant's whole `stages` block, the object and
//! the optical block; the study tables on the study's name and published reference.

use std::path::{Path, PathBuf};

use serde_json::json;

use crate::config::study::Study;
use crate::run::stamps::{self, Stamp};
use crate::run::task::Task;

/// The configuration subtree and source files `(path, as the study names it)` of a task.
pub fn task_inputs(study: &Study, task: &Task) -> (serde_json::Value, Vec<(PathBuf, String)>) {
    let raw = &study.raw;
    let session = task.session().map(|s| &study.sessions[s]);
    let session_json = session.map(
        |s| json!({"id": s.id, "role": s.role.name(), "file": s.file, "optical": s.optical.as_ref().map(|o| &o.1)}),
    );
    let mut sources = Vec::new();
    let config = match *task {
        Task::Ingest { session } => {
            let s = &study.sessions[session];
            sources.push((s.path.clone(), s.file.clone()));
            if let Some((p, shown)) = &s.optical {
                sources.push((p.clone(), shown.clone()));
            }
            json!({
                "ingest": crate::ingest::task::config_of(s, &study.stages.ingest),
                "optical": raw.optical,
                "object": raw.object,
                "session": session_json,
            })
        }
        Task::Pairs { align, .. } => json!({
            "align": align.name(),
            "object": raw.object,
            "session": session_json,
        }),
        Task::StudyTables => json!({
            "study": study.name,
            "reference": raw.reference,
        }),
        Task::Filter { variant, .. }
        | Task::Fit { variant }
        | Task::Apply { variant, .. }
        | Task::Summarize { variant } => {
            let v = &study.variants[variant];
            if let (Task::Apply { .. }, Some(m), Some(shown)) =
                (task, &v.stages.apply.model, &v.stages.apply.model_file)
            {
                sources.push((m.clone(), shown.clone()));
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
pub struct Checked {
    /// Its stamp before it runs (`None` when a source cannot be read).
    pub stamp: Option<Stamp>,
    pub previous: Option<Stamp>,
    /// Why it must run (`None`: its stamp holds).
    pub why: Option<String>,
}

/// Checks a task: `upstream` are the labels and keys of the tasks whose outputs it reads,
/// `forced` says it runs whatever its stamp says.
pub fn check(
    study: &Study,
    task: &Task,
    label: &str,
    upstream: Vec<(String, String)>,
    out: &Path,
    forced: bool,
) -> Checked {
    let (config, files) = task_inputs(study, task);
    let previous = stamps::load(out, label);
    // a source that cannot be read: no stamp, the task runs and says what is wrong
    let sources: Option<Vec<_>> = files
        .iter()
        .map(|(path, shown)| stamps::source(path, shown, previous.as_ref()).ok())
        .collect();
    let stamp = sources.map(|sources| Stamp::new(label, task.stage().version(), config, sources, upstream));
    let why = match &stamp {
        _ if forced => Some("forced".to_string()),
        Some(st) => stamps::stale(previous.as_ref(), st, out),
        None => Some("a source cannot be read".to_string()),
    };
    Checked { stamp, previous, why }
}
