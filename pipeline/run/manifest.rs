//! The run manifest and the run lock (issue 6, first part).
//!
//! **Manifest.** Every run writes `OUT/runs/START-PID.json` and the same bytes to
//! `OUT/manifest.json` (the latest): tool version, study name and hash, host, start and end
//! (Unix seconds), the threads, and per task (stage × session × variant): `ok`, `failed`,
//! `skipped` or `interrupted`, its duration and its error. It is the one file with times and
//! a host in it; the outputs themselves stay independent of both. `pipeline status` reads
//! the latest manifest.
//!
//! **Lock.** A run holds `OUT/run.lock` (created exclusively; it records the owner's pid,
//! host and start). A second run on the same output folder refuses while the owner lives,
//! naming it; a lock left by a process that no longer exists on this host (a crash, a kill)
//! is taken over, and said. A lock from another host is respected: that run may be alive.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use crate::run::execute::{RunReport, TaskError};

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

/// The host name (`/proc/sys/kernel/hostname`, or `HOSTNAME`, or `unknown`).
pub fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .ok()
        .filter(|s| !s.is_empty())
        .or_else(|| std::env::var("HOSTNAME").ok())
        .unwrap_or_else(|| "unknown".into())
}

/// Seconds since the Unix epoch.
pub fn now_unix() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0.0, |d| d.as_secs_f64())
}

/// The manifest of a finished run.
pub fn of_run(study: &crate::config::Study, report: &RunReport, started: f64, jobs: usize) -> Manifest {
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
                Ok(crate::run::execute::TaskOutput::Reused(_)) => ("reused", None),
                Ok(_) => ("ran", None),
                Err(e) if e.is_interruption() => ("interrupted", None),
                Err(e @ TaskError::Skipped(_)) => ("skipped", Some(e.to_string())),
                Err(e @ TaskError::NotSelected(_)) => ("not_selected", Some(e.to_string())),
                Err(e) => ("failed", Some(e.to_string())),
            };
            TaskEntry {
                label: t.label.clone(),
                stage: t.task.stage.name().to_string(),
                session: t.task.session.map(|s| study.sessions[s].id.clone()),
                variant: t.task.variant.map(|v| study.variants[v].name.clone()),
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

/// Writes the manifest (atomically) as the latest and under `runs/`; returns its path.
pub fn write(out: &Path, m: &Manifest) -> std::io::Result<PathBuf> {
    write_as(out, m, "manifest.json")
}

/// [`write`], the latest under `latest` (a shard's runs keep their own latest manifest:
/// shards of one study run at once).
pub fn write_as(out: &Path, m: &Manifest, latest: &str) -> std::io::Result<PathBuf> {
    let mut text = serde_json::to_string_pretty(m).expect("serialisable");
    text.push('\n');
    let run = out
        .join("runs")
        .join(format!("{:.0}-{}.json", m.started_unix_s * 1000.0, m.pid));
    crate::io::atomic::write_atomic(&run, text.as_bytes())?;
    crate::io::atomic::write_atomic(&out.join(latest), text.as_bytes())?;
    Ok(run)
}

/// Reads the latest manifest of an output folder.
pub fn latest(out: &Path) -> Result<Manifest, String> {
    let p = out.join("manifest.json");
    let text = std::fs::read_to_string(&p)
        .map_err(|e| format!("{}: {e} (has the study been run with this output folder?)", p.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))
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

/// A held run lock; released when dropped.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
    /// Set when a stale lock was taken over: whose it was.
    pub took_over: Option<String>,
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Whether process `pid` exists on this host.
fn alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// Takes `OUT/run.lock`, or says who holds it.
pub fn lock(out: &Path) -> Result<RunLock, String> {
    lock_as(out, "run.lock")
}

/// [`lock`] under another name (each shard of a study takes its own).
pub fn lock_as(out: &Path, name: &str) -> Result<RunLock, String> {
    let path = out.join(name);
    let me = format!("pid {} host {} since {:.0}\n", std::process::id(), host(), now_unix());
    let mut took_over = None;
    for _ in 0..2 {
        match std::fs::OpenOptions::new().write(true).create_new(true).open(&path) {
            Ok(mut f) => {
                f.write_all(me.as_bytes())
                    .map_err(|e| format!("{}: {e}", path.display()))?;
                return Ok(RunLock { path, took_over });
            }
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let owner = std::fs::read_to_string(&path).unwrap_or_default();
                let words: Vec<&str> = owner.split_whitespace().collect();
                let pid: Option<u32> = words.get(1).and_then(|p| p.parse().ok());
                let same_host = words.get(3).is_some_and(|h| *h == host());
                match pid {
                    Some(pid) if same_host && !alive(pid) => {
                        took_over = Some(owner.trim().to_string());
                        let _ = std::fs::remove_file(&path);
                    }
                    _ => {
                        return Err(format!(
                            "another run holds {} ({}): wait for it to finish, or remove the file if that process is gone",
                            path.display(),
                            owner.trim()
                        ));
                    }
                }
            }
            Err(e) => return Err(format!("{}: {e}", path.display())),
        }
    }
    Err(format!("{}: could not take the lock", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_live_lock_refuses_and_a_dead_one_is_taken_over() {
        let dir = tempfile::tempdir().unwrap();
        let held = lock(dir.path()).unwrap();
        let e = lock(dir.path()).unwrap_err();
        assert!(
            e.contains("another run holds") && e.contains(&format!("pid {}", std::process::id())),
            "{e}"
        );
        drop(held);
        assert!(!dir.path().join("run.lock").exists());
        // a crashed run's lock: a pid that does not exist
        std::fs::write(
            dir.path().join("run.lock"),
            format!("pid 4000000000 host {} since 0\n", host()),
        )
        .unwrap();
        let l = lock(dir.path()).unwrap();
        assert!(l.took_over.as_deref().unwrap().starts_with("pid 4000000000"));
        drop(l);
        // another host's lock is respected
        std::fs::write(dir.path().join("run.lock"), "pid 1 host elsewhere since 0\n").unwrap();
        assert!(lock(dir.path()).unwrap_err().contains("host elsewhere"));
    }
}
