//! `pipeline status [STUDY] [--out DIR]`: what the latest run did, from its manifest, and
//! the calibration health history (`history.parquet`) as a table; exit 4 if a task
//! failed, else 5 while the latest run has a health flag.

use std::path::PathBuf;
use std::process::ExitCode;

use super::exit;

#[derive(clap::Args)]
pub struct StatusArgs {
    /// The study file (without it: the embedded default study).
    study: Option<PathBuf>,
    /// Output folder, instead of the study's `output`.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// The runs of the history `status` shows (the latest).
const HISTORY_RUNS: usize = 10;

pub fn exec(args: &StatusArgs) -> ExitCode {
    let out_dir = match &args.out {
        Some(o) => o.clone(),
        None => match exit::load(args.study.as_deref()) {
            Ok(l) => l.study.output_dir,
            Err(e) => return exit::study_error(&e),
        },
    };
    match pipeline::run::manifest::latest(&out_dir) {
        Ok(m) => {
            print!("{}", pipeline::run::manifest::status_text(&m));
            let flagged = match pipeline::health::history::read(&out_dir) {
                Ok(rows) => {
                    print!("{}", pipeline::health::history::status_text(&rows, HISTORY_RUNS));
                    pipeline::health::history::latest_flagged(&rows)
                }
                Err(e) => {
                    eprintln!("warning: the calibration history cannot be read: {e}");
                    false
                }
            };
            if m.tasks.iter().any(|t| t.status == "failed" || t.status == "skipped") {
                ExitCode::from(exit::SESSIONS_FAILED)
            } else if flagged {
                ExitCode::from(exit::RECALIBRATE)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(exit::FAILURE)
        }
    }
}
