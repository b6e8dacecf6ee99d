//! Incremental runs (issue 6): every task that succeeds leaves a stamp
//! (`OUT/stamps/TASK.json`) saying what it was made from and what it wrote, and a rerun
//! does only the tasks whose stamp no longer matches.
//!
//! A task's **key** is the blake3 of: its stage and the stage's version constant, the
//! tool version, the canonical JSON of the study subtree that affects it, the blake3 of
//! its source files (raw logs, optical recordings, a given model file) and the keys of
//! the tasks whose outputs it reads. Decisions are by content, not file times: a source's
//! size and modification time only decide whether its stored hash can be trusted without
//! reading it again (the cheap pre-check). Since outputs are deterministic functions of
//! the key, a task whose upstream reran with the same key stays fresh.
//!
//! A task is **fresh** when its stamp has the same key and every output it recorded is
//! still there with the size it had; otherwise it runs, and the reason is the first of:
//! no stamp (`new`), tool or stage version changed, a configuration path changed (named:
//! `filter.calibration.max_rotation_error_deg changed`), a source changed, an upstream
//! task changed, an output missing or changed.
//!
//! **Crash safety.** The stamp is removed before a task runs and written (atomically)
//! only after all its outputs are: a task killed half-way has no stamp and reruns. Outputs
//! are recorded as [`crate::io::atomic`] commits them, on the task's thread.
//!
//! The configuration subtrees are deliberately coarse where finer would risk reusing a
//! stale output: a variant's tasks depend on the variant's whole `stages` block (so any
//! change to a variant reruns that variant from its filters on, and never the sessions'
//! ingest or pairs).

use std::path::Path;

use serde::{Deserialize, Serialize};

/// A source file as hashed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Source {
    pub path: String,
    pub bytes: u64,
    /// Modification time, nanoseconds since the epoch (the pre-check only).
    pub mtime_ns: u128,
    pub blake3: String,
}

/// An output as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Written {
    /// Relative to the output folder.
    pub path: String,
    pub bytes: u64,
    pub blake3: String,
}

/// What a task was made from and what it wrote.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Stamp {
    pub task: String,
    pub key: String,
    pub stage_version: u32,
    pub tool_version: String,
    pub config: serde_json::Value,
    pub sources: Vec<Source>,
    /// The upstream tasks' labels and keys.
    pub upstream: Vec<(String, String)>,
    pub outputs: Vec<Written>,
    /// What the task printed at the end (a summary's headline table), for reruns that
    /// reuse it.
    #[serde(default)]
    pub note: String,
}

impl Stamp {
    /// The stamp of a task about to be checked or run (no outputs yet).
    pub fn new(
        task: &str,
        stage_version: u32,
        config: serde_json::Value,
        sources: Vec<Source>,
        upstream: Vec<(String, String)>,
    ) -> Stamp {
        let tool_version = env!("CARGO_PKG_VERSION").to_string();
        let canonical = serde_json::json!({
            "task": task,
            "stage_version": stage_version,
            "tool_version": tool_version,
            "config": config,
            "sources": sources.iter().map(|s| &s.blake3).collect::<Vec<_>>(),
            "upstream": upstream.iter().map(|u| &u.1).collect::<Vec<_>>(),
        });
        Stamp {
            task: task.to_string(),
            key: blake3::hash(canonical.to_string().as_bytes()).to_hex().to_string(),
            stage_version,
            tool_version,
            config,
            sources,
            upstream,
            outputs: Vec::new(),
            note: String::new(),
        }
    }
}

/// The stamp a previous run left, if readable.
pub fn load(out: &Path, task: &str) -> Option<Stamp> {
    let text = std::fs::read_to_string(crate::layout::stamp(out, task)).ok()?;
    serde_json::from_str(&text).ok()
}

/// A source file, hashed unless `previous` has the same path, size and modification time.
pub fn source(path: &Path, shown: &str, previous: Option<&Stamp>) -> std::io::Result<Source> {
    let md = std::fs::metadata(path)?;
    let mtime_ns = md
        .modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map_or(0, |d| d.as_nanos());
    if let Some(s) = previous.and_then(|p| p.sources.iter().find(|s| s.path == shown))
        && s.bytes == md.len()
        && s.mtime_ns == mtime_ns
        && mtime_ns != 0
    {
        return Ok(s.clone());
    }
    let mut hasher = blake3::Hasher::new();
    hasher.update_reader(std::fs::File::open(path)?)?;
    Ok(Source {
        path: shown.to_string(),
        bytes: md.len(),
        mtime_ns,
        blake3: hasher.finalize().to_hex().to_string(),
    })
}

/// Why a task must run, or `None` when its stamp still holds.
pub fn stale(previous: Option<&Stamp>, new: &Stamp, out: &Path) -> Option<String> {
    let Some(p) = previous else {
        return Some("new".into());
    };
    if p.tool_version != new.tool_version {
        return Some(format!(
            "tool version changed ({} → {})",
            p.tool_version, new.tool_version
        ));
    }
    if p.stage_version != new.stage_version {
        return Some(format!(
            "stage version changed ({} → {})",
            p.stage_version, new.stage_version
        ));
    }
    if p.config != new.config {
        return Some(format!(
            "{} changed",
            first_difference(&p.config, &new.config, "").unwrap_or_else(|| "configuration".into())
        ));
    }
    for s in &new.sources {
        match p.sources.iter().find(|x| x.path == s.path) {
            Some(x) if x.blake3 == s.blake3 => {}
            Some(_) => return Some(format!("input changed: {}", s.path)),
            None => return Some(format!("new input: {}", s.path)),
        }
    }
    if p.sources.len() != new.sources.len() {
        return Some("inputs changed".into());
    }
    if p.upstream != new.upstream {
        let changed = new.upstream.iter().find(|u| !p.upstream.contains(u)).map_or_else(
            || "an upstream task was removed".to_string(),
            |u| format!("{} changed", u.0),
        );
        return Some(changed);
    }
    if p.key != new.key {
        return Some("key changed".into());
    }
    for w in &p.outputs {
        match std::fs::metadata(out.join(&w.path)) {
            Ok(md) if md.len() == w.bytes => {}
            Ok(_) => return Some(format!("output changed: {}", w.path)),
            Err(_) => return Some(format!("output missing: {}", w.path)),
        }
    }
    None
}

/// The first dotted path at which two JSON values differ.
pub fn first_difference(a: &serde_json::Value, b: &serde_json::Value, at: &str) -> Option<String> {
    use serde_json::Value;
    let join = |k: &str| {
        if at.is_empty() {
            k.to_string()
        } else {
            format!("{at}.{k}")
        }
    };
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                match (x.get(k), y.get(k)) {
                    (Some(u), Some(v)) => {
                        if let Some(d) = first_difference(u, v, &join(k)) {
                            return Some(d);
                        }
                    }
                    _ => return Some(join(k)),
                }
            }
            None
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (u, v))| first_difference(u, v, &format!("{at}[{i}]"))),
        _ => (a != b).then(|| {
            if at.is_empty() {
                "configuration".into()
            } else {
                at.to_string()
            }
        }),
    }
}

/// Writes a task's stamp with what it wrote (paths made relative to `out`).
pub fn write(out: &Path, mut stamp: Stamp, written: Vec<crate::io::atomic::Committed>) -> std::io::Result<()> {
    let mut outputs: Vec<Written> = written
        .into_iter()
        .map(|w| Written {
            path: w
                .path
                .strip_prefix(out)
                .unwrap_or(&w.path)
                .to_string_lossy()
                .into_owned(),
            bytes: w.bytes,
            blake3: w.blake3,
        })
        .collect();
    outputs.sort_by(|a, b| a.path.cmp(&b.path));
    outputs.dedup_by(|a, b| a.path == b.path);
    stamp.outputs = outputs;
    let text = serde_json::to_string_pretty(&stamp).expect("serialisable");
    crate::io::atomic::write_atomic_unrecorded(&crate::layout::stamp(out, &stamp.task), text.as_bytes())
}

/// Removes a task's stamp (before it runs: a task killed half-way must rerun).
pub fn remove(out: &Path, task: &str) {
    let _ = crate::io::atomic::remove(&crate::layout::stamp(out, task));
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_first_difference_is_named_by_its_path() {
        let a = serde_json::json!({"filter": {"calibration": {"max_rotation_error_deg": 10, "sd_k": null}}, "fit": {"degree": 4}});
        let mut b = a.clone();
        b["filter"]["calibration"]["max_rotation_error_deg"] = serde_json::json!(5);
        assert_eq!(
            first_difference(&a, &b, "").as_deref(),
            Some("filter.calibration.max_rotation_error_deg")
        );
        assert_eq!(first_difference(&a, &a, ""), None);
        let c = serde_json::json!({"fit": {"degree": 4}});
        assert_eq!(first_difference(&a, &c, "").as_deref(), Some("filter"));
    }

    #[test]
    fn keys_follow_config_sources_and_upstream() {
        let s = |h: &str| Source {
            path: "a.log".into(),
            bytes: 1,
            mtime_ns: 1,
            blake3: h.into(),
        };
        let base = Stamp::new("ingest a", 1, serde_json::json!({"x": 1}), vec![s("h1")], vec![]);
        let same = Stamp::new("ingest a", 1, serde_json::json!({"x": 1}), vec![s("h1")], vec![]);
        assert_eq!(base.key, same.key);
        for other in [
            Stamp::new("ingest a", 2, serde_json::json!({"x": 1}), vec![s("h1")], vec![]),
            Stamp::new("ingest a", 1, serde_json::json!({"x": 2}), vec![s("h1")], vec![]),
            Stamp::new("ingest a", 1, serde_json::json!({"x": 1}), vec![s("h2")], vec![]),
            Stamp::new(
                "ingest a",
                1,
                serde_json::json!({"x": 1}),
                vec![s("h1")],
                vec![("u".into(), "k".into())],
            ),
        ] {
            assert_ne!(base.key, other.key);
        }
        let dir = tempfile::tempdir().unwrap();
        assert_eq!(stale(None, &base, dir.path()).as_deref(), Some("new"));
        assert_eq!(stale(Some(&base), &same, dir.path()), None);
        let changed = Stamp::new("ingest a", 1, serde_json::json!({"x": 1}), vec![s("h2")], vec![]);
        assert_eq!(
            stale(Some(&base), &changed, dir.path()).as_deref(),
            Some("input changed: a.log")
        );
    }
}
