//! Exit codes, error printing and loading the study: what every subcommand shares.

use std::path::Path;
use std::process::ExitCode;

use pipeline::config::{self, load::Loaded, load::StudyError};

pub const FAILURE: u8 = 1;
pub const USAGE: u8 = 2;
pub const INVALID_STUDY: u8 = 3;
pub const SESSIONS_FAILED: u8 = 4;
/// The run finished, but the calibration health check flagged a validation session.
pub const RECALIBRATE: u8 = 5;
pub const INTERRUPTED: u8 = 130;

/// Prints an error and its chain of causes.
pub fn print_error(e: &dyn std::error::Error) {
    eprintln!("error: {e}");
    let mut cause = e.source();
    while let Some(c) = cause {
        eprintln!("  caused by: {c}");
        cause = c.source();
    }
}

/// Success, or the error printed and exit code 1.
pub fn report<E: std::error::Error>(r: Result<(), E>) -> ExitCode {
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            print_error(&e);
            ExitCode::from(FAILURE)
        }
    }
}

/// The study at `study`, or the embedded default study.
pub fn load(study: Option<&Path>) -> Result<Loaded, StudyError> {
    match study {
        Some(p) => config::load::load(p),
        None => config::load::load_default(),
    }
}

/// Prints why a study cannot be used; exit 1 (unreadable) or 3 (invalid).
pub fn study_error(e: &StudyError) -> ExitCode {
    match e {
        StudyError::Read { .. } => {
            print_error(e);
            ExitCode::from(FAILURE)
        }
        StudyError::Invalid { problems, .. } => {
            eprintln!("{}", e.render());
            eprintln!("\n{} problem(s): the study is invalid.", problems.len());
            ExitCode::from(INVALID_STUDY)
        }
    }
}
