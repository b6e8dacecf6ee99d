//! Deterministic fault injection, for the crash-safety and interruption tests (no
//! sleeps, no races): `PIPELINE_FAULT=POINT@N:ACTION[,…]` makes the process fail at the
//! N-th time it passes a named point.
//!
//! Points: `commit` — an atomic write about to rename its temporary over the target (its
//! bytes written and synced): the worst moment for a crash; `chunk` — the ingest having
//! read a chunk of a raw file. Actions: `abort` ends the process at once (as SIGKILL
//! would: no destructor runs, temporaries stay behind); `sigint` sends the process a real
//! SIGINT (the Ctrl-C handler runs) and goes on.
//!
//! A test hook, read once per process; never set it outside the tests.

use std::sync::OnceLock;
use std::sync::atomic::{AtomicU64, Ordering};

/// A place the process can be made to fail.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Point {
    Commit,
    Chunk,
}

impl Point {
    fn name(self) -> &'static str {
        match self {
            Point::Commit => "commit",
            Point::Chunk => "chunk",
        }
    }

    fn counter(self) -> &'static AtomicU64 {
        static COMMIT: AtomicU64 = AtomicU64::new(0);
        static CHUNK: AtomicU64 = AtomicU64::new(0);
        match self {
            Point::Commit => &COMMIT,
            Point::Chunk => &CHUNK,
        }
    }
}

/// What happens there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Action {
    Abort,
    Sigint,
}

/// `(point name, n, action)` of each configured fault.
type Faults = Vec<(String, u64, Action)>;

/// Parses `POINT@N:ACTION[,…]`; a malformed entry is ignored (and said, once).
fn parse(spec: &str) -> Faults {
    spec.split(',')
        .filter(|e| !e.trim().is_empty())
        .filter_map(|e| {
            let parsed = (|| {
                let (point, rest) = e.trim().split_once('@')?;
                let (n, action) = rest.split_once(':')?;
                let action = match action {
                    "abort" => Action::Abort,
                    "sigint" => Action::Sigint,
                    _ => return None,
                };
                Some((point.to_string(), n.parse().ok()?, action))
            })();
            if parsed.is_none() {
                eprintln!("warning: PIPELINE_FAULT entry {e:?} is not POINT@N:ACTION; ignored");
            }
            parsed
        })
        .collect()
}

fn faults() -> &'static Faults {
    static FAULTS: OnceLock<Faults> = OnceLock::new();
    FAULTS.get_or_init(|| std::env::var("PIPELINE_FAULT").map(|s| parse(&s)).unwrap_or_default())
}

/// Passes `point`: fails there if a fault is configured for this pass.
pub fn point(point: Point) {
    let faults = faults();
    if faults.is_empty() {
        return;
    }
    let n = point.counter().fetch_add(1, Ordering::SeqCst) + 1;
    for (name, at, action) in faults {
        if name == point.name() && *at == n {
            match action {
                Action::Abort => std::process::abort(),
                Action::Sigint => {
                    let _ = signal_hook::low_level::raise(signal_hook::consts::SIGINT);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn specs_parse_and_malformed_entries_are_left_out() {
        assert_eq!(
            parse("commit@3:abort, chunk@1:sigint"),
            vec![
                ("commit".to_string(), 3, Action::Abort),
                ("chunk".to_string(), 1, Action::Sigint)
            ]
        );
        assert!(parse("commit@x:abort,commit@1:explode,nothing").is_empty());
        assert!(parse("").is_empty());
    }
}
