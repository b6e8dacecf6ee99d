//! The run manifest (issue 6, first part): every run writes `OUT/runs/START-PID.json` and the same bytes to
//! `OUT/manifest.json` (the latest): tool version, study name and hash, host, start and end
//! (Unix seconds), the threads, and per task (stage × session × variant): `ok`, `failed`,
//! `skipped` or `interrupted`, its duration and its error. It is the one file with times and
//! a host in it; the outputs themselves stay independent of both. `pipeline status` reads
//! the latest manifest. The run lock is the `lock` module's.

use std::path::{Path, PathBuf};

use crate::io::error::IoError;
use crate::layout;
use crate::run::lock::{host, now_unix};

use crate::run::report::{RunReport, TaskError};

/// One task's entry.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TaskEntry {
    pub label: String,
    pub stage: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub session: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub variant: Option<String>,
    /// `ran`, `reused` (its stamp held: `crate::run::stamps`), `failed`, `skipped`,
    /// `interrupted` or `not_selected` (left by `--stage`/`--shard` for another run).
    pub status: String,
    /// Why it ran (`new`, `fit.degree changed`, `input changed: …`, `forced`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub why: Option<String>,
    pub duration_s: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// Its key, its source files and the upstream keys it was made from, and what it
    /// wrote (from its stamp).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub key: Option<String>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sources: Vec<crate::run::stamps::Source>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub upstream: Vec<(String, String)>,
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub outputs: Vec<crate::run::stamps::Written>,
}

/// A run's manifest.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Manifest {
    pub format: String,
    pub tool_version: String,
    pub study: String,
    pub study_file: String,
    pub study_hash: String,
    pub host: String,
    pub pid: u32,
    pub started_unix_s: f64,
    pub ended_unix_s: f64,
    pub jobs: usize,
    pub interrupted: bool,
    pub tasks: Vec<TaskEntry>,
}

/// The manifest of a finished run.
pub fn of_run(study: &crate::config::study::Study, report: &RunReport, started: f64, jobs: usize) -> Manifest {
    let tasks = report
        .tasks
        .iter()
        .map(|t| {
            // what the task was made from and wrote, if it succeeded
            let stamp = t
                .result
                .is_ok()
                .then(|| crate::run::stamps::load(&report.out_dir, &t.label))
                .flatten();
            let (status, error) = match &t.result {
                Ok(crate::run::report::TaskOutput::Reused(_)) => ("reused", None),
                Ok(_) => ("ran", None),
                Err(e) if e.is_interruption() => ("interrupted", None),
                Err(e @ (TaskError::Skipped(_) | TaskError::Waiting(_))) => ("skipped", Some(e.to_string())),
                Err(e @ TaskError::NotSelected(_)) => ("not_selected", Some(e.to_string())),
                Err(e) => ("failed", Some(e.to_string())),
            };
            TaskEntry {
                label: t.label.clone(),
                stage: t.task.stage().name().to_string(),
                session: t.task.session().map(|s| study.sessions[s].id.clone()),
                variant: t.task.variant().map(|v| study.variants[v].name.clone()),
                status: status.to_string(),
                why: t.why.clone(),
                duration_s: (t.duration.as_secs_f64() * 1e4).round() / 1e4,
                error,
                key: t.key.clone(),
                sources: stamp.as_ref().map(|s| s.sources.clone()).unwrap_or_default(),
                upstream: stamp.as_ref().map(|s| s.upstream.clone()).unwrap_or_default(),
                outputs: stamp.map(|s| s.outputs).unwrap_or_default(),
            }
        })
        .collect();
    Manifest {
        format: "pipeline-run-manifest".into(),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        study: study.name.clone(),
        study_file: study.file.clone(),
        study_hash: study.hash.clone(),
        host: host(),
        pid: std::process::id(),
        started_unix_s: started,
        ended_unix_s: now_unix(),
        jobs,
        interrupted: report.interrupted,
        tasks,
    }
}

/// Writes the manifest (atomically) under `runs/` and as the latest of its run (`shard`:
/// a shard's runs keep their own latest manifest, since shards of one study run at once);
/// returns its path under `runs/`.
pub fn write(out: &Path, m: &Manifest, shard: Option<(usize, usize)>) -> Result<PathBuf, IoError> {
    let run = layout::run_record(out, m.started_unix_s, m.pid);
    crate::io::json::write_json(&run, m)?;
    crate::io::json::write_json(&layout::manifest(out, shard), m)?;
    Ok(run)
}

/// Why there is no latest manifest to show.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    #[error("{path}: {source} (has the study been run with this output folder?)")]
    Missing { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Unreadable(IoError),
}

/// Reads the latest manifest of an output folder.
pub fn latest(out: &Path) -> Result<Manifest, ManifestError> {
    let path = layout::manifest(out, None);
    if let Err(source) = std::fs::metadata(&path) {
        return Err(ManifestError::Missing { path, source });
    }
    crate::io::json::read_json(&path).map_err(ManifestError::Unreadable)
}

/// What `pipeline status` prints.
pub fn status_text(m: &Manifest) -> String {
    use std::fmt::Write as _;
    let count = |s: &str| m.tasks.iter().filter(|t| t.status == s).count();
    let mut out = format!(
        "study {:?} ({}), hash {}\nlast run: pipeline {} on {} (pid {}), {:.1} s, {} thread(s){}\ntasks: {} ran, {} reused, {} failed, {} skipped, {} interrupted\n",
        m.study,
        m.study_file,
        &m.study_hash[..m.study_hash.len().min(12)],
        m.tool_version,
        m.host,
        m.pid,
        m.ended_unix_s - m.started_unix_s,
        m.jobs,
        if m.interrupted { ", interrupted" } else { "" },
        count("ran"),
        count("reused"),
        count("failed"),
        count("skipped"),
        count("interrupted"),
    );
    for t in m.tasks.iter().filter(|t| t.status == "failed") {
        let _ = writeln!(out, "  FAILED {}: {}", t.label, t.error.as_deref().unwrap_or(""));
    }
    out
}
