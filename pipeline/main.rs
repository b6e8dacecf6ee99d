//! The `pipeline` command. A thin shell: it parses arguments, calls the library, prints
//! reports and owns the exit codes (documented in the README):
//!
//! | code | meaning |
//! |---|---|
//! | 0 | success |
//! | 1 | the command could not run (unwritable output folder, unreadable input, …) |
//! | 2 | bad usage (unknown option, missing argument) — clap's own code |
//! | 3 | the study file is invalid (`check` found problems) |
//! | 4 | the run finished but some sessions failed |
//! | 130 | interrupted (Ctrl-C) |

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use clap::{Parser, Subcommand, ValueEnum};

use pipeline::config::{self, Loaded, StudyError};
use pipeline::run::execute::{self as run, Observer, TaskOutput, TaskReport};

const EXIT_FAILURE: u8 = 1;
const EXIT_USAGE: u8 = 2;
const EXIT_INVALID_STUDY: u8 = 3;
const EXIT_SESSIONS_FAILED: u8 = 4;
const EXIT_INTERRUPTED: u8 = 130;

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
    Run {
        /// The study file.
        study: Option<PathBuf>,
        /// Worker threads (default: the number of cores).
        #[arg(long, short)]
        jobs: Option<usize>,
        /// Output folder, instead of the study's `output`.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Progress display.
        #[arg(long, value_enum, default_value_t = ProgressMode::Auto)]
        progress: ProgressMode,
        /// Run only this variant (a name, a variant group without its repeat suffix, or a
        /// sweep's name); repeatable. `pipeline check` lists them.
        #[arg(long = "variant", value_name = "NAME")]
        variants: Vec<String>,
        /// List what would run and why (new session, a changed parameter, a changed
        /// input), run nothing.
        #[arg(long)]
        dry_run: bool,
        /// Run every task, whatever its stamp says.
        #[arg(long)]
        force: bool,
        /// Run every task of this stage (ingest, pairs, filter, fit, apply, summarize);
        /// repeatable.
        #[arg(long = "force-stage", value_name = "STAGE")]
        force_stage: Vec<run::Stage>,
        /// Run only the tasks of these stages (the others are reused when fresh, else left
        /// for another run); repeatable.
        #[arg(long = "stage", value_name = "STAGE")]
        stages: Vec<run::Stage>,
        /// Run only the I-th of N shards of the per-session tasks (0 ≤ I < N; sessions in
        /// study order, session k in shard k mod N); the fit and the summaries are left
        /// for a run without `--shard`, after all shards. For cluster job arrays.
        #[arg(long, value_name = "I/N", value_parser = parse_shard)]
        shard: Option<(usize, usize)>,
    },
    /// Write a Slurm submission script for a study: job arrays (one task per shard of
    /// sessions) for the per-session work and the corrections, single jobs for the fits
    /// and the summaries, each after the previous (`afterok`).
    Slurm {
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
    },
    /// What the latest run of a study did (its manifest): tasks ok, failed, skipped.
    Status {
        /// The study file (without it: the embedded default study).
        study: Option<PathBuf>,
        /// Output folder, instead of the study's `output`.
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Validate a study without reading any data; report every problem.
    Check {
        /// The study file (without it: the embedded default study).
        study: Option<PathBuf>,
    },
    /// Write simulated sessions (a synthetic distortion field; see `simulate --help`).
    Simulate(Box<pipeline::simulate::cli::SimulateArgs>),
    /// Correct recordings with a model file (outside any study).
    Apply(pipeline::apply::command::ApplyArgs),
    /// Describe a raw log or one of the pipeline's Parquet files.
    Inspect(pipeline::inspect::InspectArgs),
    /// Write the JSON Schemas of the study file and of the tables into a folder.
    Schemas {
        /// Target folder.
        #[arg(default_value = "schemas")]
        dir: PathBuf,
        /// Only compare with the files there; exit 1 if they differ.
        #[arg(long)]
        check: bool,
    },
}

#[derive(Clone, Copy, PartialEq, Eq, ValueEnum)]
enum ProgressMode {
    /// Bars on a terminal, lines otherwise.
    Auto,
    Bars,
    Lines,
    None,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Run {
            study,
            jobs,
            out,
            progress,
            variants,
            dry_run,
            force,
            force_stage,
            stages,
            shard,
        } => {
            let select = run::Selection { stages, shard };
            let force = if force {
                run::Force::All
            } else if !force_stage.is_empty() {
                run::Force::Stages(force_stage)
            } else {
                run::Force::Stale
            };
            cmd_run(
                study.as_deref(),
                jobs,
                out,
                progress,
                &variants,
                dry_run,
                (&force, &select),
            )
        }
        Command::Check { study } => cmd_check(study.as_deref()),
        Command::Status { study, out } => cmd_status(study.as_deref(), out),
        Command::Slurm {
            study,
            out,
            max_array,
            cpus_per_task,
            sbatch_args,
            pipeline,
            script,
        } => cmd_slurm(&study, out, max_array, cpus_per_task, sbatch_args, pipeline, script),
        Command::Simulate(args) => report(pipeline::simulate::cli::run(&args)),
        Command::Inspect(args) => report(pipeline::inspect::run(&args).map(|text| print!("{text}"))),
        Command::Apply(args) => match pipeline::apply::command::run(&args) {
            Ok(r) => {
                for l in &r.lines {
                    println!("{l}");
                }
                if r.failed > 0 {
                    eprintln!("{} of {} file(s) failed", r.failed, args.files.len());
                    ExitCode::from(EXIT_SESSIONS_FAILED)
                } else {
                    ExitCode::SUCCESS
                }
            }
            Err(e) => {
                print_error(&e);
                ExitCode::from(EXIT_FAILURE)
            }
        },
        Command::Schemas { dir, check } => cmd_schemas(&dir, check),
    }
}

/// Prints an error and its chain of causes.
fn print_error(e: &dyn std::error::Error) {
    eprintln!("error: {e}");
    let mut cause = e.source();
    while let Some(c) = cause {
        eprintln!("  caused by: {c}");
        cause = c.source();
    }
}

fn report<E: std::error::Error>(r: Result<(), E>) -> ExitCode {
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            print_error(&e);
            ExitCode::from(EXIT_FAILURE)
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn cmd_slurm(
    study: &Path,
    out: Option<PathBuf>,
    max_array: usize,
    cpus_per_task: usize,
    sbatch_args: Vec<String>,
    pipeline: Option<PathBuf>,
    script: Option<PathBuf>,
) -> ExitCode {
    let loaded = match load(Some(study)) {
        Ok(l) => l,
        Err(e) => return print_study_error(&e),
    };
    let s = &loaded.study;
    let absolute = |p: &Path| std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let exe = pipeline.map_or_else(
        || std::env::current_exe().unwrap_or_else(|_| "pipeline".into()),
        |p| absolute(&p),
    );
    let text = pipeline::run::slurm::script(&pipeline::run::slurm::SlurmParams {
        pipeline: exe.display().to_string(),
        study: absolute(study).display().to_string(),
        out: absolute(&out.unwrap_or_else(|| s.output_dir.clone()))
            .display()
            .to_string(),
        sessions: s.sessions.len(),
        max_array,
        cpus_per_task: cpus_per_task.max(1),
        sbatch_args,
    });
    match script {
        None => {
            print!("{text}");
            ExitCode::SUCCESS
        }
        Some(p) => match pipeline::io::atomic::write_atomic(&p, text.as_bytes()) {
            Ok(()) => {
                eprintln!("wrote {} (submit with: bash {})", p.display(), p.display());
                ExitCode::SUCCESS
            }
            Err(e) => {
                eprintln!("error: {}: {e}", p.display());
                ExitCode::from(EXIT_FAILURE)
            }
        },
    }
}

fn load(study: Option<&Path>) -> Result<Loaded, StudyError> {
    match study {
        Some(p) => config::load(p),
        None => config::load_default(),
    }
}

fn print_study_error(e: &StudyError) -> ExitCode {
    match e {
        StudyError::Read { .. } => {
            print_error(e);
            ExitCode::from(EXIT_FAILURE)
        }
        StudyError::Invalid { problems, .. } => {
            eprintln!("{}", e.render());
            eprintln!("\n{} problem(s): the study is invalid.", problems.len());
            ExitCode::from(EXIT_INVALID_STUDY)
        }
    }
}

fn cmd_status(study: Option<&Path>, out: Option<PathBuf>) -> ExitCode {
    let out_dir = match out {
        Some(o) => o,
        None => match load(study) {
            Ok(l) => l.study.output_dir,
            Err(e) => return print_study_error(&e),
        },
    };
    match pipeline::run::manifest::latest(&out_dir) {
        Ok(m) => {
            print!("{}", pipeline::run::manifest::status_text(&m));
            if m.tasks.iter().any(|t| t.status == "failed" || t.status == "skipped") {
                ExitCode::from(EXIT_SESSIONS_FAILED)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::from(EXIT_FAILURE)
        }
    }
}

fn cmd_check(study: Option<&Path>) -> ExitCode {
    let loaded = match load(study) {
        Ok(l) => l,
        Err(e) => return print_study_error(&e),
    };
    let s = &loaded.study;
    for w in &loaded.warnings {
        eprintln!("{}", w.render(&s.file));
    }
    for p in &loaded.file_problems {
        eprintln!("{}", p.render(&s.file));
    }
    println!("study {:?} ({}): {} session(s)", s.name, s.file, s.sessions.len());
    for sess in &s.sessions {
        let t = &sess.tracker;
        let lists: Vec<String> = {
            let mut distinct: Vec<&Vec<u16>> = t.lists.values().collect();
            distinct.dedup();
            distinct.iter().map(|l| format!("{l:?}")).collect()
        };
        println!(
            "  {:<16} {:<12} {:<40} {} list {} {}",
            sess.id,
            sess.role.name(),
            sess.file,
            t.format.name(),
            lists.join("/"),
            t.units.map_or("", |u| u.name())
        );
    }
    println!("{} variant(s):", s.variants.len());
    for v in &s.variants {
        let params: Vec<String> = v.params.iter().map(|(k, val)| format!("{k}={val}")).collect();
        println!(
            "  {:<40} {}{}",
            v.name,
            v.sweep.as_ref().map_or(String::new(), |w| format!("[sweep {w}] ")),
            if params.is_empty() {
                "(the stages as written)".to_string()
            } else {
                params.join(" ")
            }
        );
    }
    println!("output: {}", s.output_dir.display());
    if loaded.file_problems.is_empty() {
        println!("ok");
        ExitCode::SUCCESS
    } else {
        eprintln!("\n{} file problem(s).", loaded.file_problems.len());
        ExitCode::from(EXIT_INVALID_STUDY)
    }
}

fn cmd_schemas(dir: &Path, check: bool) -> ExitCode {
    let files = pipeline::schemas::all();
    let mut differ = Vec::new();
    for (name, text) in &files {
        let path = dir.join(name);
        if check {
            if std::fs::read_to_string(&path).ok().as_deref() != Some(text.as_str()) {
                differ.push(path);
            }
        } else if let Err(e) = pipeline::io::atomic::write_atomic(&path, text.as_bytes()) {
            eprintln!("error: {}: {e}", path.display());
            return ExitCode::from(EXIT_FAILURE);
        }
    }
    if check && !differ.is_empty() {
        for p in &differ {
            eprintln!(
                "out of date: {} (run `pipeline schemas {}`)",
                p.display(),
                dir.display()
            );
        }
        return ExitCode::from(EXIT_FAILURE);
    }
    if !check {
        println!("wrote {} schema(s) to {}", files.len(), dir.display());
    }
    ExitCode::SUCCESS
}

/// Progress as one line per finished task.
struct Lines;

impl Observer for Lines {
    fn finished(&self, _study: &pipeline::config::Study, r: &TaskReport) {
        eprintln!("{}", task_line(r));
    }
}

type BarKey = (
    run::Stage,
    Option<usize>,
    Option<usize>,
    Option<pipeline::pairs::align::AlignMode>,
);

fn bar_key(t: &run::Task) -> BarKey {
    (t.stage, t.session, t.variant, t.align)
}

/// Progress as indicatif bars, one per running task.
struct Bars {
    multi: indicatif::MultiProgress,
    overall: indicatif::ProgressBar,
    bars: std::sync::Mutex<std::collections::HashMap<BarKey, indicatif::ProgressBar>>,
}

impl Bars {
    fn new(total: u64) -> Bars {
        let multi = indicatif::MultiProgress::new();
        let overall = multi.add(indicatif::ProgressBar::new(total));
        overall.set_style(
            indicatif::ProgressStyle::with_template("{prefix:>9} [{bar:30}] {pos}/{len} tasks {elapsed}")
                .expect("template")
                .progress_chars("=> "),
        );
        overall.set_prefix("run");
        Bars {
            multi,
            overall,
            bars: Default::default(),
        }
    }
}

impl Observer for Bars {
    fn started(&self, study: &pipeline::config::Study, task: &run::Task) {
        let bar = if task.stage == run::Stage::Ingest {
            let s = &study.sessions[task.session.expect("ingest tasks have a session")];
            let len = std::fs::metadata(&s.path).map(|m| m.len()).unwrap_or(0);
            let bar = self
                .multi
                .insert_before(&self.overall, indicatif::ProgressBar::new(len));
            bar.set_style(
                indicatif::ProgressStyle::with_template(
                    "{prefix:>9} {msg:<24} [{bar:30}] {bytes}/{total_bytes} {bytes_per_sec}",
                )
                .expect("template")
                .progress_chars("=> "),
            );
            bar
        } else {
            let bar = self
                .multi
                .insert_before(&self.overall, indicatif::ProgressBar::new_spinner());
            bar.set_style(
                indicatif::ProgressStyle::with_template("{prefix:>9} {msg:<24} {spinner} {elapsed}").expect("template"),
            );
            bar.enable_steady_tick(std::time::Duration::from_millis(120));
            bar
        };
        bar.set_prefix(task.stage.name());
        bar.set_message(task.label(study));
        self.bars.lock().expect("lock").insert(bar_key(task), bar);
    }
    fn progress(&self, task: &run::Task, done: u64) {
        if let Some(b) = self.bars.lock().expect("lock").get(&bar_key(task)) {
            b.set_position(done);
        }
    }
    fn finished(&self, _study: &pipeline::config::Study, r: &TaskReport) {
        if let Some(b) = self.bars.lock().expect("lock").remove(&bar_key(&r.task)) {
            b.finish_and_clear();
        }
        self.multi.suspend(|| eprintln!("{}", task_line(r)));
        self.overall.inc(1);
    }
}

/// A clock offset less certain than this gets a warning at ingest, s.
const CLOCK_WARNING_S: f64 = 5e-3;

fn thousands(n: u64) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

fn task_line(r: &TaskReport) -> String {
    let head = format!("{:<34}", r.label);
    let secs = r.duration.as_secs_f64();
    let line = match &r.result {
        Ok(TaskOutput::Reused(_)) => return format!("{head} reused (unchanged)"),
        Ok(TaskOutput::Ingest(o, optical)) => format!(
            "{head} ok  {:>9} records {:>8} frames {:>5} defective lines{}  {secs:.2} s",
            thousands(o.records),
            thousands(o.frames.frames),
            o.defective,
            optical.as_ref().map_or(String::new(), |x| format!(
                "; optical: {} frames at {} Hz, {} markers, dropped {} (too few markers) + {} (residual){}",
                thousands(x.frames as u64),
                x.rate_hz,
                x.markers,
                thousands(x.too_few_markers as u64),
                thousands(x.residual as u64),
                match (&x.truth, &x.truth_problem) {
                    (Some(t), _) => format!(
                        "; clock offset {:.4} ± {:.4} s{}; registration residual {:.2} mm over {} sensor positions",
                        t.offset_s,
                        t.offset_uncertainty_s,
                        if t.offset_uncertainty_s > CLOCK_WARNING_S {
                            " (the recording's parts disagree by more than 5 ms: do the clocks drift? check them, or set optical.offset_s)"
                        } else {
                            ""
                        },
                        t.registration_residual_mm,
                        t.registration_sensors
                    ),
                    (None, Some(p)) => format!("; no clock or registration: {p}"),
                    (None, None) => String::new(),
                }
            ))
        ),
        Ok(TaskOutput::Pairs(o)) => format!("{head} ok  {} frames, {} aligned  {secs:.2} s", o.frames, o.aligned),
        Ok(TaskOutput::Filter(o)) => {
            let dropped: Vec<String> = o.dropped.iter().map(|(k, v)| format!("{k} {v}")).collect();
            let why = if dropped.is_empty() {
                String::new()
            } else {
                format!(" (dropped: {})", dropped.join(", "))
            };
            format!("{head} ok  {} of {} frames kept{why}  {secs:.2} s", o.kept, o.frames)
        }
        Ok(TaskOutput::Fit(o)) => {
            let warnings: String = o
                .warnings
                .iter()
                .map(|w| format!("\n{:34}     warning: {w}", ""))
                .collect();
            format!(
                "{head} ok  {} frames; {} residuals: rotation {:.3} -> {:.3} deg, position {:.3} -> {:.3} mm (RMS)  {secs:.2} s{warnings}",
                o.frames, o.residuals, o.orientation_rms.0, o.orientation_rms.1, o.position_rms.0, o.position_rms.1
            )
        }
        Ok(TaskOutput::Apply(o)) => {
            let mut m = o.means.map_or(String::new(), |(b, a)| {
                format!(
                    "; mean distance {:.2} -> {:.2} mm, rotation {:.2} -> {:.2} deg",
                    b[0], a[0], b[1], a[1]
                )
            });
            if let Some(t) = &o.truth {
                m.push_str(&format!(
                    "; against the optical truth: position {:.2} -> {:.2} mm, orientation {:.2} -> {:.2} deg",
                    t.mean_position_mm[0], t.mean_position_mm[1], t.mean_orientation_deg[0], t.mean_orientation_deg[1]
                ));
            }
            format!(
                "{head} ok  {} records corrected, {} refused, {:.1}% outside the calibration box{m}  {secs:.2} s",
                thousands(o.stats.corrected),
                o.stats.refused,
                100.0 * o.stats.outside_fraction()
            )
        }
        Ok(TaskOutput::Summarize(_)) => format!("{head} ok  {secs:.2} s"),
        Ok(TaskOutput::Combine(c)) => format!("{head} ok  {} variant(s)  {secs:.2} s", c.variants),
        Err(e) if e.is_interruption() => format!("{head} interrupted"),
        Err(e @ (run::TaskError::Skipped(_) | run::TaskError::NotSelected(_))) => format!("{head} {e}"),
        Err(e) => format!("{head} FAILED  {e}"),
    };
    // why it ran, when a previous run had left it otherwise
    match &r.why {
        Some(why) if r.result.is_ok() && why != "new" => format!("{line}  [{why}]"),
        _ => line,
    }
}

/// Peak resident memory of this process (Linux: VmHWM in /proc/self/status).
fn peak_memory_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// Whether `--variant` names select `v` (by name, group or sweep).
fn selected(v: &pipeline::config::study::Variant, names: &[String]) -> bool {
    names
        .iter()
        .any(|n| *n == v.name || *n == v.group || v.sweep.as_deref() == Some(n.as_str()))
}

/// `I/N` with `0 ≤ I < N`.
fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (i, n) = s.split_once('/').ok_or("expected I/N, as 0/4")?;
    let (i, n): (usize, usize) = (
        i.trim().parse().map_err(|_| format!("{i:?} is not a shard number"))?,
        n.trim()
            .parse()
            .map_err(|_| format!("{n:?} is not a number of shards"))?,
    );
    if n == 0 || i >= n {
        return Err(format!("shard {i} of {n}: expected 0 ≤ I < N"));
    }
    Ok((i, n))
}

fn cmd_run(
    study: Option<&Path>,
    jobs: Option<usize>,
    out: Option<PathBuf>,
    progress: ProgressMode,
    only: &[String],
    dry_run: bool,
    (force, select): (&run::Force, &run::Selection),
) -> ExitCode {
    let mut loaded = match load(study) {
        Ok(l) => l,
        Err(e) => return print_study_error(&e),
    };
    if !only.is_empty() {
        let all = loaded.study.variants.clone();
        for name in only {
            if !all.iter().any(|v| selected(v, std::slice::from_ref(name))) {
                let names: Vec<&str> = all.iter().map(|v| v.name.as_str()).collect();
                let hint = pipeline::config::problem::closest(name, names.iter().copied())
                    .map_or(String::new(), |h| format!(" (did you mean {h:?}?)"));
                eprintln!(
                    "error: the study has no variant, variant group or sweep {name:?}{hint}; `pipeline check` lists them"
                );
                return ExitCode::from(EXIT_USAGE);
            }
        }
        loaded.study.variants.retain(|v| selected(v, only));
    }
    let s = &loaded.study;
    for w in loaded.warnings.iter().chain(&loaded.file_problems) {
        eprintln!("{}", w.render(&s.file));
    }
    let jobs = jobs.unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let out_dir = out.unwrap_or_else(|| s.output_dir.clone());
    if let Err(e) = std::fs::create_dir_all(&out_dir) {
        eprintln!("error: cannot create the output folder {}: {e}", out_dir.display());
        return ExitCode::from(EXIT_FAILURE);
    }
    if dry_run {
        let plan = run::plan(s);
        let lines = run::dry_run(s, &plan, &out_dir, force);
        let runs = lines.iter().filter(|l| l.1.is_some()).count();
        for (label, why) in &lines {
            match why {
                Some(w) => println!("run    {label:<34} {w}"),
                None => println!("reuse  {label}"),
            }
        }
        println!(
            "\n{runs} task(s) would run, {} would be reused; outputs in {}",
            lines.len() - runs,
            out_dir.display()
        );
        return ExitCode::SUCCESS;
    }
    // shards of one study run at once: each holds its own lock and latest manifest
    let shard_name = select.shard.map(|(i, n)| format!("shard-{i}-of-{n}"));
    let lock_name = shard_name
        .as_ref()
        .map_or("run.lock".to_string(), |s| format!("run.{s}.lock"));
    let _lock = match pipeline::run::manifest::lock_as(&out_dir, &lock_name) {
        Ok(l) => {
            if let Some(owner) = &l.took_over {
                eprintln!("note: took over the lock of a run that is gone ({owner})");
            }
            l
        }
        Err(e) => {
            eprintln!("error: {e}");
            return ExitCode::from(EXIT_FAILURE);
        }
    };
    // the lock is ours: temporaries in the folder are a killed run's, never a live one's
    // (not so with shards, which may be writing next to us)
    if shard_name.is_none() {
        match pipeline::io::atomic::remove_stale_temporaries(&out_dir) {
            Ok(0) => {}
            Ok(n) => eprintln!("note: removed {n} temporary file(s) a killed run left behind"),
            Err(e) => eprintln!("warning: could not sweep temporary files in {}: {e}", out_dir.display()),
        }
    }
    let cancel = Arc::new(AtomicBool::new(false));
    if let Err(e) = signal_hook::flag::register(signal_hook::consts::SIGINT, cancel.clone()) {
        eprintln!("warning: Ctrl-C will not stop the run cleanly: {e}");
    }
    let plan = run::plan(s);
    let total = plan.tasks().count() as u64;
    let bars = match progress {
        ProgressMode::Bars => true,
        ProgressMode::Auto => std::io::stderr().is_terminal(),
        _ => false,
    };
    eprintln!(
        "study {:?} ({}): {} session(s), {} variant(s), {} task(s), {jobs} thread(s)",
        s.name,
        s.file,
        s.sessions.len(),
        s.variants.len(),
        total
    );
    let started = pipeline::run::manifest::now_unix();
    let report = if bars {
        let obs = Bars::new(total);
        let r = run::execute_with(s, &plan, &out_dir, jobs, force, select, &cancel, &obs);
        obs.overall.finish_and_clear();
        r
    } else if progress == ProgressMode::None {
        run::execute_with(s, &plan, &out_dir, jobs, force, select, &cancel, &run::Silent)
    } else {
        run::execute_with(s, &plan, &out_dir, jobs, force, select, &cancel, &Lines)
    };
    let manifest = pipeline::run::manifest::of_run(s, &report, started, jobs);
    let latest = shard_name
        .as_ref()
        .map_or("manifest.json".to_string(), |s| format!("manifest.{s}.json"));
    if let Err(e) = pipeline::run::manifest::write_as(&out_dir, &manifest, &latest) {
        eprintln!("warning: the run manifest could not be written: {e}");
    }
    let many = s.variants.len() > 3;
    for t in &report.tasks {
        let (combined, headline) = match &t.result {
            Ok(TaskOutput::Combine(c)) => (Some(c.markdown.as_str()), None),
            Ok(TaskOutput::Summarize(h)) => (None, Some(h.as_str())),
            // a reused summary prints what it printed when it ran
            Ok(TaskOutput::Reused(note)) if t.task.stage == run::Stage::Summarize => {
                if t.task.variant.is_none() {
                    (Some(note.as_str()), None)
                } else {
                    (None, Some(note.as_str()))
                }
            }
            _ => (None, None),
        };
        if let Some(markdown) = combined
            && many
        {
            println!(
                "\n{}\n(tables: {}/variants.*, study.md, study.tex)",
                markdown.trim_end(),
                pipeline::layout::study_dir(&report.out_dir).display()
            );
        }
        if let Some(headline) = headline
            && !many
        {
            let v = t.task.variant.map(|v| s.variants[v].name.as_str()).unwrap_or("");
            let dir = pipeline::layout::variant_dir(&report.out_dir, v);
            println!(
                "\npair errors, variant {v}, mean ± SD (tables: {}/summary.*):\n{headline}",
                dir.display()
            );
        }
    }
    let ok = report.tasks.iter().filter(|t| t.result.is_ok()).count();
    let skipped = report
        .tasks
        .iter()
        .filter(|t| matches!(t.result, Err(run::TaskError::Skipped(_))))
        .count();
    let failed: Vec<&TaskReport> = report
        .failed()
        .filter(|t| !matches!(t.result, Err(run::TaskError::Skipped(_))))
        .collect();
    println!(
        "\n{ok} task(s) ok ({} reused), {} failed{}{} in {:.2} s; outputs in {}",
        report
            .tasks
            .iter()
            .filter(|t| matches!(t.result, Ok(TaskOutput::Reused(_))))
            .count(),
        failed.len(),
        if skipped > 0 {
            format!(", {skipped} skipped after a failure")
        } else {
            String::new()
        },
        if report.interrupted { ", run interrupted" } else { "" },
        report.elapsed.as_secs_f64(),
        report.out_dir.display()
    );
    if let Some(mib) = peak_memory_mib() {
        println!("peak memory: {mib:.1} MiB");
    }
    for f in &failed {
        if let Err(e) = &f.result {
            println!("  FAILED {}: {e}", f.label);
        }
    }
    if report.interrupted {
        let done: Vec<&str> = report
            .tasks
            .iter()
            .filter(|t| t.result.is_ok())
            .map(|t| t.label.as_str())
            .collect();
        println!(
            "interrupted: finished before the interruption: {}",
            if done.is_empty() {
                "nothing".into()
            } else {
                done.join(", ")
            }
        );
        return ExitCode::from(EXIT_INTERRUPTED);
    }
    if failed.is_empty() && skipped == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::from(EXIT_SESSIONS_FAILED)
    }
}
