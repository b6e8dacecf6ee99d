//! A read-through cache of decoded files, owned by a run.
//!
//! Every variant of a study reads the same session inputs again (a sweep of 33 variants
//! reads the calibration session's aligned frames 66 times). An entry is used only while
//! its file has the same length and modification time; a few entries are kept, the
//! oldest dropped first. It changes no output: it saves decoding. Entries hold any type
//! (`Arc<dyn Any>`), so one cache serves every loader; a run creates one, and tasks reach
//! it through their workspace (`Workspace` in the crate's `workspace` module) — no
//! process-global state.

use std::any::Any;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use crate::io::error::IoError;

/// Entries kept (each a decoded session table: a few MB to a few hundred).
pub const ENTRIES: usize = 24;

/// A file, its (length, modification time) when it was read, and what it decoded to.
type Entry = (PathBuf, (u64, std::time::SystemTime), Arc<dyn Any + Send + Sync>);

/// The cache.
#[derive(Default)]
pub struct ReadCache {
    entries: Mutex<Vec<Entry>>,
}

impl ReadCache {
    pub fn new() -> ReadCache {
        ReadCache::default()
    }

    /// What `path` decodes to with `load`, decoded once while the file is unchanged.
    /// `T` is part of the key: two loaders of one file do not share entries.
    pub fn get_or_load<T: Any + Send + Sync, E: From<IoError>>(
        &self,
        path: &Path,
        load: impl FnOnce() -> Result<T, E>,
    ) -> Result<Arc<T>, E> {
        let id = std::fs::metadata(path)
            .and_then(|m| Ok((m.len(), m.modified()?)))
            .map_err(|e| IoError::file(path, e))?;
        let found = self
            .entries
            .lock()
            .expect("cache lock")
            .iter()
            .filter(|(p, i, _)| p == path && *i == id)
            .find_map(|(_, _, v)| v.clone().downcast::<T>().ok());
        if let Some(v) = found {
            return Ok(v);
        }
        // decoded outside the lock: two tasks may decode the same file once each
        let v = Arc::new(load()?);
        let mut e = self.entries.lock().expect("cache lock");
        e.retain(|(p, _, old)| !(p == path && old.is::<T>()));
        if e.len() >= ENTRIES {
            e.remove(0);
        }
        e.push((path.to_path_buf(), id, v.clone()));
        Ok(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_file_is_decoded_once_while_unchanged_and_again_when_it_changes() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("a");
        std::fs::write(&p, b"1").unwrap();
        let cache = ReadCache::new();
        let calls = std::cell::Cell::new(0);
        let load = || -> Result<String, IoError> {
            calls.set(calls.get() + 1);
            Ok(std::fs::read_to_string(&p).unwrap())
        };
        assert_eq!(*cache.get_or_load(&p, load).unwrap(), "1");
        assert_eq!(*cache.get_or_load(&p, load).unwrap(), "1");
        assert_eq!(calls.get(), 1);
        // another type of the same file is another entry
        let n: Arc<usize> = cache.get_or_load(&p, || Ok::<_, IoError>(7)).unwrap();
        assert_eq!(*n, 7);
        std::fs::write(&p, b"22").unwrap(); // another length
        assert_eq!(*cache.get_or_load(&p, load).unwrap(), "22");
        assert_eq!(calls.get(), 2);
        assert!(cache.get_or_load(&dir.path().join("missing"), load).is_err());
    }
}
