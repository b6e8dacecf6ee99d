//! `pipeline slurm STUDY`: writes a Slurm submission script (`pipeline::run::slurm`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use super::exit;

#[derive(clap::Args)]
pub struct SlurmArgs {
    /// The study file.
    study: PathBuf,
    /// Output folder the jobs write to (default: the study's `output`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Largest job array (Slurm's default MaxArraySize allows 1,000 tasks).
    #[arg(long, default_value_t = 1000)]
    max_array: usize,
    /// CPUs per job (`--cpus-per-task`; the jobs' `--jobs` follows it).
    #[arg(long, default_value_t = 2)]
    cpus_per_task: usize,
    /// An extra sbatch option for every job (`--partition=short`, `--time=1:00:00`);
    /// repeatable.
    #[arg(long = "sbatch-arg", value_name = "ARG", allow_hyphen_values = true)]
    sbatch_args: Vec<String>,
    /// The `pipeline` binary the jobs run (default: this one).
    #[arg(long)]
    pipeline: Option<PathBuf>,
    /// Write the script here (default: standard output).
    #[arg(long)]
    script: Option<PathBuf>,
}

pub fn exec(args: &SlurmArgs) -> ExitCode {
    let loaded = match exit::load(Some(&args.study)) {
        Ok(l) => l,
        Err(e) => return exit::study_error(&e),
    };
    let s = &loaded.study;
    let absolute = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let exe = args.pipeline.as_deref().map_or_else(
        || std::env::current_exe().unwrap_or_else(|_| "pipeline".into()),
        absolute,
    );
    let text = pipeline::run::slurm::script(&pipeline::run::slurm::SlurmParams {
        pipeline: exe.display().to_string(),
        study: absolute(&args.study).display().to_string(),
        out: absolute(args.out.as_deref().unwrap_or(&s.output_dir))
            .display()
            .to_string(),
        sessions: s.sessions.len(),
        max_array: args.max_array,
        cpus_per_task: args.cpus_per_task.max(1),
        sbatch_args: args.sbatch_args.clone(),
    });
    match &args.script {
        None => {
            print!("{text}");
            ExitCode::SUCCESS
        }
        Some(p) => match pipeline::io::json::write_text(p, &text) {
            Ok(()) => {
                eprintln!("wrote {} (submit with: bash {})", p.display(), p.display());
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {e}");
                ExitCode::from(exit::FAILURE)
            }
        },
    }
}
