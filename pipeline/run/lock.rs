//! The run lock: a run holds `OUT/run.lock` (created exclusively; it records the owner's
//! pid, host and start). A second run on the same output folder refuses while the owner
//! lives, naming it; a lock left by a process that no longer exists on this host (a crash,
//! a kill) is taken over, and said. A lock from another host is respected: that run may
//! be alive on a shared file system. Each shard of a study takes its own lock.

use std::path::{Path, PathBuf};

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

/// A held run lock; released when dropped.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
    /// Set when a stale lock was taken over: whose it was.
    pub took_over: Option<String>,
}

impl Drop for RunLock {
    fn drop(&mut self) {
        let _ = crate::io::atomic::remove(&self.path);
    }
}

/// Why the lock cannot be taken.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    #[error(
        "another run holds {} ({owner}): wait for it to finish, or remove the file if that process is gone",
        path.display()
    )]
    Held { path: PathBuf, owner: String },
    #[error("{}: {source}", path.display())]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{}: could not take the lock", path.display())]
    Contended { path: PathBuf },
}

/// Whether process `pid` exists on this host.
fn alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
}

/// Takes the run lock of `out` (`shard`: that shard's), or says who holds it.
pub fn lock(out: &Path, shard: Option<(usize, usize)>) -> Result<RunLock, LockError> {
    let path = crate::layout::lock(out, shard);
    let me = format!("pid {} host {} since {:.0}\n", std::process::id(), host(), now_unix());
    let mut took_over = None;
    let io = |source| LockError::Io {
        path: path.clone(),
        source,
    };
    for _ in 0..2 {
        match crate::io::atomic::create_new(&path, me.as_bytes()) {
            Ok(()) => return Ok(RunLock { path, took_over }),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                let owner = std::fs::read_to_string(&path).unwrap_or_default();
                let words: Vec<&str> = owner.split_whitespace().collect();
                let pid: Option<u32> = words.get(1).and_then(|p| p.parse().ok());
                let same_host = words.get(3).is_some_and(|h| *h == host());
                match pid {
                    Some(pid) if same_host && !alive(pid) => {
                        took_over = Some(owner.trim().to_string());
                        crate::io::atomic::remove(&path).map_err(io)?;
                    }
                    _ => {
                        return Err(LockError::Held {
                            path,
                            owner: owner.trim().to_string(),
                        });
                    }
                }
            }
            Err(e) => return Err(io(e)),
        }
    }
    Err(LockError::Contended { path })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_live_lock_refuses_and_a_dead_one_is_taken_over() {
        let dir = tempfile::tempdir().unwrap();
        let held = lock(dir.path(), None).unwrap();
        let e = lock(dir.path(), None).unwrap_err().to_string();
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
        let l = lock(dir.path(), None).unwrap();
        assert!(l.took_over.as_deref().unwrap().starts_with("pid 4000000000"));
        drop(l);
        // another host's lock is respected
        std::fs::write(dir.path().join("run.lock"), "pid 1 host elsewhere since 0\n").unwrap();
        assert!(
            lock(dir.path(), None)
                .unwrap_err()
                .to_string()
                .contains("host elsewhere")
        );
    }
}
