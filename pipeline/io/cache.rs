//! A read-through cache of decoded file parts, owned by a run.
//!
//! Every variant of a study reads the same session inputs again (a sweep of 33 variants
//! reads the calibration session's frames 66 times), and a stage reads a chunk's
//! neighbours (alignment). An entry is a part of a file — a row group, decoded — used only
//! while its file has the same length and modification time. The cache holds at most
//! [`BUDGET`] bytes (each entry's size as its loader estimates it), the oldest dropped
//! first, so it never grows with a session's length: a long session's chunks come and go,
//! a short session's stay for the run. It changes no output: it saves decoding. Entries
//! hold any type (`Arc<dyn Any>`), so one cache serves every loader; a run creates one,
//! and tasks reach it through their workspace (`Workspace` in the crate's `workspace`
//! module) — no process-global state.

use std::any::Any;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use crate::io::error::IoError;

/// Bytes of decoded data the cache keeps.
pub const BUDGET: usize = 64 << 20;

/// What an entry decodes, and which version of the file it was decoded from.
#[derive(Clone, PartialEq)]
struct Key {
    path: PathBuf,
    part: usize,
    id: (u64, std::time::SystemTime),
}

struct Entry {
    key: Key,
    bytes: usize,
    value: Arc<dyn Any + Send + Sync>,
}

/// The cache.
#[derive(Default)]
pub struct ReadCache {
    entries: Mutex<Vec<Entry>>,
}

impl ReadCache {
    pub fn new() -> ReadCache {
        ReadCache::default()
    }

    /// What part `part` of `path` decodes to with `load`, decoded once while the file is
    /// unchanged and the entry has not been pushed out; `bytes` estimates an entry's size.
    /// `T` is part of the key: two loaders of one part do not share entries.
    pub fn get_or_load<T: Any + Send + Sync, E: From<IoError>>(
        &self,
        (path, part): (&Path, usize),
        load: impl FnOnce() -> Result<T, E>,
        bytes: impl Fn(&T) -> usize,
    ) -> Result<Arc<T>, E> {
        let id = std::fs::metadata(path)
            .and_then(|m| Ok((m.len(), m.modified()?)))
            .map_err(|e| IoError::file(path, e))?;
        let key = Key {
            path: path.to_path_buf(),
            part,
            id,
        };
        let found = self
            .entries
            .lock()
            .expect("cache lock")
            .iter()
            .filter(|e| e.key == key)
            .find_map(|e| e.value.clone().downcast::<T>().ok());
        if let Some(v) = found {
            return Ok(v);
        }
        // decoded outside the lock: two tasks may decode the same part once each
        let v = Arc::new(load()?);
        let size = bytes(&v);
        if size > BUDGET / 4 {
            return Ok(v);
        }
        let mut e = self.entries.lock().expect("cache lock");
        e.retain(|x| !(x.key.path == key.path && x.key.part == part && x.value.is::<T>()));
        let mut total: usize = e.iter().map(|x| x.bytes).sum::<usize>() + size;
        while total > BUDGET && !e.is_empty() {
            total -= e.remove(0).bytes;
        }
        e.push(Entry {
            key,
            bytes: size,
            value: v.clone(),
        });
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_part_is_decoded_once_while_unchanged_and_again_when_it_changes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a");
        std::fs::write(&p, b"1").unwrap();
        let cache = ReadCache::new();
        let calls = std::cell::Cell::new(0);
        let load = || -> Result<String, IoError> {
            calls.set(calls.get() + 1);
            Ok(std::fs::read_to_string(&p).unwrap())
        };
        let size = |s: &String| s.len();
        assert_eq!(*cache.get_or_load((&p, 0), load, size).unwrap(), "1");
        assert_eq!(*cache.get_or_load((&p, 0), load, size).unwrap(), "1");
        assert_eq!(calls.get(), 1);
        // another part, or another type of the same part, is another entry
        assert_eq!(*cache.get_or_load((&p, 1), load, size).unwrap(), "1");
        assert_eq!(calls.get(), 2);
        let n: Arc<usize> = cache.get_or_load((&p, 0), || Ok::<_, IoError>(7), |_| 8).unwrap();
        assert_eq!(*n, 7);
        std::fs::write(&p, b"22").unwrap(); // another length
        assert_eq!(*cache.get_or_load((&p, 0), load, size).unwrap(), "22");
        assert_eq!(calls.get(), 3);
        assert!(cache.get_or_load((&dir.path().join("missing"), 0), load, size).is_err());
    }

    #[test]
    fn the_budget_pushes_the_oldest_out() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a");
        std::fs::write(&p, b"1").unwrap();
        let cache = ReadCache::new();
        let calls = std::cell::Cell::new(0);
        let load = || -> Result<u8, IoError> {
            calls.set(calls.get() + 1);
            Ok(0)
        };
        let quarter = |_: &u8| BUDGET / 4;
        for part in 0..4 {
            cache.get_or_load((&p, part), load, quarter).unwrap();
        }
        assert_eq!(calls.get(), 4);
        cache.get_or_load((&p, 3), load, quarter).unwrap();
        assert_eq!(calls.get(), 4, "all four fit");
        cache.get_or_load((&p, 4), load, quarter).unwrap();
        cache.get_or_load((&p, 0), load, quarter).unwrap();
        assert_eq!(calls.get(), 6, "part 0 was pushed out by part 4");
        // too big to keep: decoded every time
        cache.get_or_load((&p, 9), load, |_| BUDGET).unwrap();
        cache.get_or_load((&p, 9), load, |_| BUDGET).unwrap();
        assert_eq!(calls.get(), 8);
    }
}
