//! `pipeline run [STUDY]`: runs a study — only what is stale, with the reason — and prints
//! what ran, what was reused, what failed and where the outputs are.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use pipeline::config::study::Study;
use pipeline::config::variants::Variant;
use pipeline::health::record::Recorded;
use pipeline::run::execute::{self, Force, Options, Selection};
use pipeline::run::report::{RunReport, TaskError, TaskOutput, TaskReport};
use pipeline::run::stage::Stage;

use super::exit;
use super::progress::{Bars, Lines};

#[derive(clap::Args)]
pub struct RunArgs {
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
    /// Run every task of this stage (ingest, pairs, filter, fit, apply, summarize,
    /// study_tables); repeatable.
    #[arg(long = "force-stage", value_name = "STAGE", value_parser = parse_stage)]
    force_stage: Vec<Stage>,
    /// Run only the tasks of these stages (the others are reused when fresh, else left
    /// for another run); repeatable.
    #[arg(long = "stage", value_name = "STAGE", value_parser = parse_stage)]
    stages: Vec<Stage>,
    /// Run only the I-th of N shards of the per-session tasks (0 ≤ I < N; sessions in
    /// study order, session k in shard k mod N); the fit and the summaries are left
    /// for a run without `--shard`, after all shards. For cluster job arrays.
    #[arg(long, value_name = "I/N", value_parser = parse_shard)]
    shard: Option<(usize, usize)>,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ProgressMode {
    /// Bars on a terminal, lines otherwise.
    Auto,
    Bars,
    Lines,
    None,
}

/// A stage by its name.
fn parse_stage(s: &str) -> Result<Stage, String> {
    Stage::from_name(s).ok_or_else(|| {
        let names: Vec<&str> = Stage::ALL.iter().map(|s| s.name()).collect();
        format!("no stage {s:?}; the stages are {}", names.join(", "))
    })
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

/// Whether `--variant` names select `v` (by name, group or sweep).
fn selected(v: &Variant, names: &[String]) -> bool {
    names
        .iter()
        .any(|n| *n == v.name || *n == v.group || v.sweep.as_deref() == Some(n.as_str()))
}

/// Keeps the variants `--variant` names; an unknown name is an error (exit 2).
fn select_variants(study: &mut Study, only: &[String]) -> Result<(), ExitCode> {
    if only.is_empty() {
        return Ok(());
    }
    for name in only {
        if !study.variants.iter().any(|v| selected(v, std::slice::from_ref(name))) {
            let names: Vec<&str> = study.variants.iter().map(|v| v.name.as_str()).collect();
            let hint = pipeline::config::problem::closest(name, names.iter().copied())
                .map_or(String::new(), |h| format!(" (did you mean {h:?}?)"));
            eprintln!(
                "error: the study has no variant, variant group or sweep {name:?}{hint}; `pipeline check` lists them"
            );
            return Err(ExitCode::from(exit::USAGE));
        }
    }
    study.variants.retain(|v| selected(v, only));
    Ok(())
}

pub fn exec(args: &RunArgs) -> ExitCode {
    let mut loaded = match exit::load(args.study.as_deref()) {
        Ok(l) => l,
        Err(e) => return exit::study_error(&e),
    };
    if let Err(code) = select_variants(&mut loaded.study, &args.variants) {
        return code;
    }
    let s = &loaded.study;
    for w in loaded.warnings.iter().chain(&loaded.file_problems) {
        eprintln!("{}", w.render(&s.file));
    }
    let jobs = args
        .jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    let out_dir = args.out.clone().unwrap_or_else(|| s.output_dir.clone());
    if let Err(e) = pipeline::io::atomic::ensure_dir(&out_dir) {
        eprintln!("error: cannot create the output folder {}: {e}", out_dir.display());
        return ExitCode::from(exit::FAILURE);
    }
    let force = if args.force {
        Force::All
    } else if !args.force_stage.is_empty() {
        Force::Stages(args.force_stage.clone())
    } else {
        Force::Stale
    };
    if args.dry_run {
        return dry_run(s, &out_dir, &force);
    }
    let options = Options {
        jobs,
        force,
        select: Selection {
            stages: args.stages.clone(),
            shard: args.shard,
        },
    };
    let (report, health) = match locked_run(s, &out_dir, &options, args.progress) {
        Ok(r) => r,
        Err(code) => return code,
    };
    print_tables(s, &report);
    finish(&report, &health)
}

/// `--dry-run`: what would run and why.
fn dry_run(s: &Study, out_dir: &Path, force: &Force) -> ExitCode {
    let plan = pipeline::run::plan::plan(s);
    let lines = execute::dry_run(s, &plan, out_dir, force);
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
    ExitCode::SUCCESS
}

/// Takes the lock, sweeps a killed run's temporaries, runs the plan with Ctrl-C handled
/// and writes the manifest; then (not in a shard) the calibration health history and the
/// report page.
fn locked_run(
    s: &Study,
    out_dir: &Path,
    options: &Options,
    progress: ProgressMode,
) -> Result<(RunReport, Recorded), ExitCode> {
    // shards of one study run at once: each holds its own lock and latest manifest
    let shard = options.select.shard;
    let _lock = match pipeline::run::lock::lock(out_dir, shard) {
        Ok(l) => {
            if let Some(owner) = &l.took_over {
                eprintln!("note: took over the lock of a run that is gone ({owner})");
            }
            l
        }
        Err(e) => {
            eprintln!("error: {e}");
            return Err(ExitCode::from(exit::FAILURE));
        }
    };
    // the lock is ours: temporaries in the folder are a killed run's, never a live one's
    // (not so with shards, which may be writing next to us)
    if shard.is_none() {
        match pipeline::io::atomic::remove_stale_temporaries(out_dir) {
            Ok(0) => {}
            Ok(n) => eprintln!("note: removed {n} temporary file(s) a killed run left behind"),
            Err(e) => eprintln!("warning: could not sweep temporary files in {}: {e}", out_dir.display()),
        }
    }
    let cancel = Arc::new(AtomicBool::new(false));
    if let Err(e) = signal_hook::flag::register(signal_hook::consts::SIGINT, cancel.clone()) {
        eprintln!("warning: Ctrl-C will not stop the run cleanly: {e}");
    }
    let plan = pipeline::run::plan::plan(s);
    let total = plan.tasks.len() as u64;
    eprintln!(
        "study {:?} ({}): {} session(s), {} variant(s), {} task(s), {} thread(s)",
        s.name,
        s.file,
        s.sessions.len(),
        s.variants.len(),
        total,
        options.jobs
    );
    let started = pipeline::run::lock::now_unix();
    let bars = match progress {
        ProgressMode::Bars => true,
        ProgressMode::Auto => std::io::stderr().is_terminal(),
        _ => false,
    };
    let report = if bars {
        let obs = Bars::new(total);
        let r = execute::execute(s, &plan, out_dir, options, &cancel, &obs);
        obs.overall.finish_and_clear();
        r
    } else if progress == ProgressMode::None {
        execute::execute(s, &plan, out_dir, options, &cancel, &pipeline::run::report::Silent)
    } else {
        execute::execute(s, &plan, out_dir, options, &cancel, &Lines)
    };
    let manifest = pipeline::run::manifest::of_run(s, &report, started, options.jobs);
    if let Err(e) = pipeline::run::manifest::write(out_dir, &manifest, shard) {
        eprintln!("warning: the run manifest could not be written: {e}");
    }
    if shard.is_some() {
        // the run without --shard that follows the shards checks and reports
        return Ok((report, Recorded::default()));
    }
    let health = match pipeline::health::record::record(s, &report, started) {
        Ok(h) => h,
        Err(e) => {
            eprintln!("warning: the calibration history could not be updated: {e}");
            Recorded::default()
        }
    };
    for w in &health.warnings {
        eprintln!("{w}");
    }
    if let Err(e) = pipeline::page::write(s, &report, &manifest, &health) {
        eprintln!("warning: the report page could not be written: {e}");
    }
    Ok((report, health))
}

/// The study table (more than three variants) or each variant's headline table, also
/// when reused (what they printed when they ran).
fn print_tables(s: &Study, report: &RunReport) {
    let many = s.variants.len() > 3;
    for t in &report.tasks {
        let (combined, headline) = match &t.result {
            Ok(TaskOutput::StudyTables(c)) => (Some(c.markdown.as_str()), None),
            Ok(TaskOutput::Summarize(h)) => (None, Some(h.as_str())),
            Ok(TaskOutput::Reused(note)) if t.task.stage() == Stage::StudyTables => (Some(note.as_str()), None),
            Ok(TaskOutput::Reused(note)) if t.task.stage() == Stage::Summarize => (None, Some(note.as_str())),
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
            let v = t.task.variant().map(|v| s.variants[v].name.as_str()).unwrap_or("");
            let dir = pipeline::layout::variant_dir(&report.out_dir, v);
            println!(
                "\npair errors, variant {v}, mean ± SD (tables: {}/summary.*):\n{headline}",
                dir.display()
            );
        }
    }
}

/// Peak resident memory of this process (Linux: VmHWM in /proc/self/status).
fn peak_memory_mib() -> Option<f64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib / 1024.0)
}

/// The run's last lines, and its exit code: 130 interrupted, 4 a task failed or could not
/// run (its inputs failed, or are out of date and not in this run), 5 a
/// validation session flagged by the health check, else 0.
fn finish(report: &RunReport, health: &Recorded) -> ExitCode {
    let ok = report.tasks.iter().filter(|t| t.result.is_ok()).count();
    let count = |f: fn(&TaskError) -> bool| report.tasks.iter().filter(|t| t.result.as_ref().is_err_and(f)).count();
    let skipped = count(|e| matches!(e, TaskError::Skipped(_)));
    let waiting = count(|e| matches!(e, TaskError::Waiting(_)));
    let failed: Vec<&TaskReport> = report
        .failed()
        .filter(|t| !matches!(t.result, Err(TaskError::Skipped(_) | TaskError::Waiting(_))))
        .collect();
    let reused = report
        .tasks
        .iter()
        .filter(|t| matches!(t.result, Ok(TaskOutput::Reused(_))))
        .count();
    println!(
        "\n{ok} task(s) ok ({reused} reused), {} failed{}{}{} in {:.2} s; outputs in {}",
        failed.len(),
        if skipped > 0 {
            format!(", {skipped} skipped after a failure")
        } else {
            String::new()
        },
        if waiting > 0 {
            format!(", {waiting} not run: an input out of date and not in this run")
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
    let flagged: Vec<_> = health.flagged().collect();
    for r in &flagged {
        println!("  {}", r.warning());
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
        return ExitCode::from(exit::INTERRUPTED);
    }
    if !(failed.is_empty() && skipped == 0 && waiting == 0) {
        ExitCode::from(exit::SESSIONS_FAILED)
    } else if !flagged.is_empty() {
        println!(
            "{} validation session(s) flagged by the calibration health check: recalibrate (exit {})",
            flagged.len(),
            exit::RECALIBRATE
        );
        ExitCode::from(exit::RECALIBRATE)
    } else {
        ExitCode::SUCCESS
    }
}
