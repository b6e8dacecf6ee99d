//! Atomic file writes: every output is written to a hidden temporary file in the target's
//! folder, flushed to disk, and renamed over the target only when complete (a long file's
//! write-back starts behind its writer, every 16 MiB, so that the final flush has little
//! left to wait for). A crash, a kill or a Ctrl-C leaves either the previous file or the
//! new one, never half of one;
//! an abandoned temporary (`.NAME.tmp-PID`) is removed when its writer is dropped, and
//! [`remove_stale_temporaries`] sweeps those a killed process left behind.

use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Marker in temporary file names.
pub const TMP_MARK: &str = ".tmp-";

/// Bytes written between two write-backs started behind a long file's writer: the data
/// goes to disk while the file is still being written, and the commit's own sync waits
/// only for the rest.
const SYNC_BEHIND_BYTES: u64 = 16 << 20;

/// A file being written atomically.
pub struct AtomicFile {
    target: PathBuf,
    tmp: PathBuf,
    file: Option<BufWriter<File>>,
    /// The bytes written so far, hashed (for [`record`]).
    hasher: blake3::Hasher,
    bytes: u64,
    /// Bytes handed to the last write-back behind the writer, and that write-back (a
    /// `sync_data` of another handle to the file, on a thread of its own).
    synced: u64,
    syncing: Option<std::thread::JoinHandle<io::Result<()>>>,
}

/// A committed output, as [`record`] reports it.
#[derive(Clone, Debug, PartialEq)]
pub struct Committed {
    pub path: PathBuf,
    pub bytes: u64,
    pub blake3: String,
}

thread_local! {
    static RECORDER: std::cell::RefCell<Option<Vec<Committed>>> = const { std::cell::RefCell::new(None) };
}

/// Runs `f`, returning what it returned and every file committed on this thread meanwhile
/// (a task's outputs, for its stamp: a task commits its outputs on its own thread, though
/// it may read in parallel). Calls nest: a task that rayon runs on this thread while
/// another waits in a parallel loop (the summaries read sessions so) records its own
/// outputs, and the waiting task's record resumes after it.
pub fn record<T>(f: impl FnOnce() -> T) -> (T, Vec<Committed>) {
    let outer = RECORDER.with(|r| r.borrow_mut().replace(Vec::new()));
    let value = f();
    let written = RECORDER
        .with(|r| std::mem::replace(&mut *r.borrow_mut(), outer))
        .unwrap_or_default();
    (value, written)
}

impl AtomicFile {
    /// Creates the temporary file next to `target` (creating the folder if needed).
    pub fn create(target: &Path) -> io::Result<AtomicFile> {
        let dir = target
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        fs::create_dir_all(dir)?;
        let name = target
            .file_name()
            .ok_or_else(|| io::Error::other("target has no file name"))?;
        let tmp = dir.join(format!(".{}{TMP_MARK}{}", name.to_string_lossy(), std::process::id()));
        let file = File::create(&tmp)?;
        Ok(AtomicFile {
            target: target.to_path_buf(),
            tmp,
            file: Some(BufWriter::with_capacity(1 << 20, file)),
            hasher: blake3::Hasher::new(),
            bytes: 0,
            synced: 0,
            syncing: None,
        })
    }

    /// The path the file will have once committed.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Flushes, syncs and renames the temporary over the target.
    pub fn commit(mut self) -> io::Result<()> {
        let w = self.file.take().expect("not committed twice");
        let f = w.into_inner().map_err(|e| e.into_error())?;
        self.wait_for_sync()?;
        f.sync_all()?;
        drop(f);
        crate::io::fault::point(crate::io::fault::Point::Commit);
        fs::rename(&self.tmp, &self.target)?;
        let (target, bytes, hash) = (self.target.clone(), self.bytes, self.hasher.finalize());
        RECORDER.with(|r| {
            if let Some(v) = r.borrow_mut().as_mut() {
                v.push(Committed {
                    path: target,
                    bytes,
                    blake3: hash.to_hex().to_string(),
                });
            }
        });
        if let Some(dir) = self.target.parent().filter(|d| !d.as_os_str().is_empty())
            && let Ok(d) = File::open(dir)
        {
            // make the rename itself durable; not all platforms allow syncing a folder
            let _ = d.sync_all();
        }
        Ok(())
    }

    /// Starts writing what was written so far to disk, behind the writer (once the last
    /// such write-back is done): the commit's sync then has little left to wait for. Only
    /// the commit's own sync makes the file durable; this one just starts early.
    fn sync_behind(&mut self) -> io::Result<()> {
        if self.syncing.as_ref().is_some_and(|h| !h.is_finished()) {
            return Ok(());
        }
        self.wait_for_sync()?;
        let w = self.file.as_mut().expect("open");
        w.flush()?;
        let other = w.get_ref().try_clone()?;
        // a thread that cannot be started leaves it all to the commit's sync
        self.syncing = std::thread::Builder::new()
            .name("write-back".into())
            .spawn(move || other.sync_data())
            .ok();
        self.synced = self.bytes;
        Ok(())
    }

    /// The last write-back behind the writer, finished (its error, if any).
    fn wait_for_sync(&mut self) -> io::Result<()> {
        match self.syncing.take() {
            Some(h) => h
                .join()
                .unwrap_or_else(|_| Err(io::Error::other("the write-back thread panicked"))),
            None => Ok(()),
        }
    }
}

impl Write for AtomicFile {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.file.as_mut().expect("open").write(buf)?;
        self.hasher.update(&buf[..n]);
        self.bytes += n as u64;
        if self.bytes - self.synced >= SYNC_BEHIND_BYTES {
            self.sync_behind()?;
        }
        Ok(n)
    }
    fn flush(&mut self) -> io::Result<()> {
        self.file.as_mut().expect("open").flush()
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if self.file.take().is_some() {
            let _ = fs::remove_file(&self.tmp);
        }
    }
}

/// Writes `bytes` to `target` atomically.
pub fn write_atomic(target: &Path, bytes: &[u8]) -> io::Result<()> {
    let mut f = AtomicFile::create(target)?;
    f.write_all(bytes)?;
    f.commit()
}

/// [`write_atomic`], not reported to [`record`] (a task's stamp is not its output).
pub fn write_atomic_unrecorded(target: &Path, bytes: &[u8]) -> io::Result<()> {
    let (result, _) = record(|| write_atomic(target, bytes));
    result
}

/// Creates a folder (and its parents) if it does not exist.
pub fn ensure_dir(path: &Path) -> io::Result<()> {
    fs::create_dir_all(path)
}

/// Creates `path` with `bytes` only if it does not exist yet (an `AlreadyExists` error
/// otherwise): a lock file. Not atomic in content, but created exclusively.
pub fn create_new(path: &Path, bytes: &[u8]) -> io::Result<()> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        fs::create_dir_all(dir)?;
    }
    let mut f = fs::OpenOptions::new().write(true).create_new(true).open(path)?;
    f.write_all(bytes)?;
    f.sync_all()
}

/// Removes a file that must not outlive a failure or no longer holds (a failed session's
/// outputs, a stale stamp, a released lock); a file already gone is not an error.
pub fn remove(path: &Path) -> io::Result<()> {
    match fs::remove_file(path) {
        Err(e) if e.kind() != io::ErrorKind::NotFound => Err(e),
        _ => Ok(()),
    }
}

/// Moves a file aside (a corrupt history kept for inspection, not deleted).
pub fn set_aside(path: &Path, to: &Path) -> io::Result<()> {
    fs::rename(path, to)
}

/// Removes temporaries left by processes that were killed, under `dir` (recursively).
/// Returns how many were removed.
pub fn remove_stale_temporaries(dir: &Path) -> io::Result<usize> {
    let mut removed = 0;
    if !dir.is_dir() {
        return Ok(0);
    }
    for entry in fs::read_dir(dir)? {
        let entry = entry?;
        let path = entry.path();
        let name = entry.file_name().to_string_lossy().to_string();
        if entry.file_type()?.is_dir() {
            removed += remove_stale_temporaries(&path)?;
        } else if name.starts_with('.') && name.contains(TMP_MARK) {
            fs::remove_file(&path)?;
            removed += 1;
        }
    }
    Ok(removed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn records_nest_as_tasks_run_inside_a_waiting_task() {
        let dir = tempfile::tempdir().unwrap();
        let p = |n: &str| dir.path().join(n);
        let ((), outer) = record(|| {
            write_atomic(&p("a"), b"a").unwrap();
            // another task, run on this thread meanwhile
            let ((), inner) = record(|| write_atomic(&p("b"), b"bb").unwrap());
            assert_eq!(inner.len(), 1);
            assert_eq!((inner[0].path.clone(), inner[0].bytes), (p("b"), 2));
            write_atomic(&p("c"), b"c").unwrap();
        });
        let paths: Vec<PathBuf> = outer.into_iter().map(|c| c.path).collect();
        assert_eq!(paths, [p("a"), p("c")]);
    }

    /// A file long enough for write-backs behind its writer (40 MiB, in pieces of odd
    /// sizes): the same bytes, and the recorded size and hash are those of the bytes.
    #[test]
    fn a_long_file_written_while_it_syncs_behind_has_its_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("long.bin");
        let piece: Vec<u8> = (0..999_983u32).map(|i| (i % 251) as u8).collect();
        let mut want = Vec::new();
        let ((), written) = record(|| {
            let mut f = AtomicFile::create(&target).unwrap();
            while want.len() < 40 << 20 {
                f.write_all(&piece).unwrap();
                want.extend_from_slice(&piece);
            }
            assert!(f.synced > 0, "a write-back started behind the writer");
            f.commit().unwrap();
        });
        assert_eq!(fs::read(&target).unwrap(), want);
        assert_eq!(written.len(), 1);
        assert_eq!(written[0].bytes, want.len() as u64);
        assert_eq!(written[0].blake3, blake3::hash(&want).to_hex().to_string());
    }

    #[test]
    fn commit_renames_and_drop_cleans_up() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("sub/out.txt");
        write_atomic(&target, b"v1").unwrap();
        assert_eq!(fs::read(&target).unwrap(), b"v1");
        {
            let mut f = AtomicFile::create(&target).unwrap();
            f.write_all(b"half").unwrap();
            // dropped without commit: the old file stays, no temporary remains
        }
        assert_eq!(fs::read(&target).unwrap(), b"v1");
        let names: Vec<_> = fs::read_dir(dir.path().join("sub"))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1);
    }

    #[test]
    fn stale_temporaries_are_swept() {
        let dir = tempfile::tempdir().unwrap();
        fs::create_dir_all(dir.path().join("a")).unwrap();
        fs::write(dir.path().join("a/.x.parquet.tmp-123"), b"junk").unwrap();
        fs::write(dir.path().join("a/x.parquet"), b"ok").unwrap();
        assert_eq!(remove_stale_temporaries(dir.path()).unwrap(), 1);
        assert!(dir.path().join("a/x.parquet").exists());
    }
}
