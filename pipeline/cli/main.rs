//! The `pipeline` command: the CLI, the one place that knows clap. One module per
//! subcommand (its arguments and what it does); this file parses and dispatches, and
//! [`exit`] owns the exit codes (documented in the README):
//!
//! | code | meaning |
//! |---|---|
//! | 0 | success |
//! | 1 | the command could not run (unwritable output folder, unreadable input, …) |
//! | 2 | bad usage (unknown option, missing argument) — clap's own code |
//! | 3 | the study file is invalid (`check` found problems) |
//! | 4 | the run finished but some sessions failed |
//! | 5 | the run finished, but the calibration health check flagged a validation session |
//! | 130 | interrupted (Ctrl-C) |

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod apply;
mod check;
mod cpu;
mod exit;
mod export_field;
mod inspect;
mod lines;
mod memory;
mod progress;
mod run;
mod schemas;
mod simulate;
mod slurm;
mod status;

/// Distortion correction of Polhemus FASTRAK recordings with a rigid calibration object.
#[derive(Parser)]
#[command(name = "pipeline", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run a study (without STUDY: the embedded default study on sample_sessions/).
    Run(run::RunArgs),
    /// Write a Slurm submission script for a study: job arrays (one task per shard of
    /// sessions) for the per-session work and the corrections, single jobs for the fits
    /// and the summaries, each after the previous (`afterok`).
    Slurm(slurm::SlurmArgs),
    /// What the latest run of a study did (its manifest): tasks ok, failed, skipped; and
    /// the calibration health history.
    Status(status::StatusArgs),
    /// Validate a study without reading any data; report every problem.
    Check(check::CheckArgs),
    /// Write simulated sessions (a synthetic distortion field; see `simulate --help`).
    Simulate(Box<simulate::SimulateArgs>),
    /// Correct recordings with a model file (outside any study).
    Apply(apply::ApplyArgs),
    /// Export a model's correction on a regular grid as NRRD (3D Slicer, ITK, pynrrd).
    ExportField(export_field::ExportFieldArgs),
    /// Describe a raw log or one of the pipeline's Parquet files.
    Inspect(inspect::InspectArgs),
    /// Write the JSON Schemas of the study file and of the tables into a folder.
    Schemas(schemas::SchemasArgs),
}

fn main() -> ExitCode {
    // before any code compiled for instructions the processor may lack
    cpu::require_compiled_features();
    run_command()
}

/// The command line parsed and run (not inlined into `main`, so that nothing of it runs
/// before the processor check).
#[inline(never)]
fn run_command() -> ExitCode {
    memory::tune();
    match Cli::parse().command {
        Command::Run(args) => run::exec(&args),
        Command::Check(args) => check::exec(&args),
        Command::Status(args) => status::exec(&args),
        Command::Slurm(args) => slurm::exec(&args),
        Command::Simulate(args) => simulate::exec(&args),
        Command::Inspect(args) => inspect::exec(&args),
        Command::Apply(args) => apply::exec(&args),
        Command::Schemas(args) => schemas::exec(&args),
        Command::ExportField(args) => export_field::exec(&args),
    }
}
