//! Where every output lives under the output folder. One place, so that stages, the
//! incremental runner and the tests agree.
//!
//! ```text
//! OUT/sessions/ID/records.parquet, frames.parquet, diagnostics.parquet   ingest
//! OUT/sessions/ID/optical-poses.parquet, truth.json                      ingest (sessions with an optical recording)
//! OUT/sessions/ID/aligned-MODE.parquet, pair-errors-MODE.parquet          pairs (MODE: interpolate | none)
//! OUT/variants/V/sessions/ID/selection.parquet, filter.json               filter (with partition)
//! OUT/variants/V/model.json                                               fit
//! OUT/variants/V/sessions/ID/corrected.parquet [.csv], pairs.parquet, apply.json   apply
//! OUT/variants/V/summary.parquet, .csv, .md, .tex                         summarize
//! OUT/variants/V/figures/error-vs-distance.svg, .png, frames-ID.svg, .png   summarize
//! OUT/study/figures/sweep-NAME.svg, .png                                  summarize (the study)
//! OUT/study/variants.parquet, .csv, repeats.parquet, .csv, study.md, .tex  summarize (the study)
//! ```

use std::path::{Path, PathBuf};

use crate::pairs::config::AlignMode;

pub fn session_dir(out: &Path, id: &str) -> PathBuf {
    out.join("sessions").join(id)
}
pub fn records(out: &Path, id: &str) -> PathBuf {
    session_dir(out, id).join("records.parquet")
}
pub fn frames(out: &Path, id: &str) -> PathBuf {
    session_dir(out, id).join("frames.parquet")
}
pub fn diagnostics(out: &Path, id: &str) -> PathBuf {
    session_dir(out, id).join("diagnostics.parquet")
}
pub fn aligned(out: &Path, id: &str, mode: AlignMode) -> PathBuf {
    session_dir(out, id).join(format!("aligned-{}.parquet", mode.name()))
}
pub fn pair_errors(out: &Path, id: &str, mode: AlignMode) -> PathBuf {
    session_dir(out, id).join(format!("pair-errors-{}.parquet", mode.name()))
}
/// `pipeline apply`'s corrected records of a file (`parquet` or `csv`), outside any study.
pub fn session_corrected(out: &Path, id: &str, ext: &str) -> PathBuf {
    session_dir(out, id).join(format!("corrected.{ext}"))
}
pub fn variant_dir(out: &Path, variant: &str) -> PathBuf {
    out.join("variants").join(variant)
}
pub fn variant_session_dir(out: &Path, variant: &str, id: &str) -> PathBuf {
    variant_dir(out, variant).join("sessions").join(id)
}
pub fn selection(out: &Path, variant: &str, id: &str) -> PathBuf {
    variant_session_dir(out, variant, id).join("selection.parquet")
}
pub fn filter_report(out: &Path, variant: &str, id: &str) -> PathBuf {
    variant_session_dir(out, variant, id).join("filter.json")
}
pub fn model(out: &Path, variant: &str) -> PathBuf {
    variant_dir(out, variant).join("model.json")
}
pub fn corrected(out: &Path, variant: &str, id: &str) -> PathBuf {
    variant_session_dir(out, variant, id).join("corrected.parquet")
}
pub fn corrected_csv(out: &Path, variant: &str, id: &str) -> PathBuf {
    variant_session_dir(out, variant, id).join("corrected.csv")
}
pub fn pairs(out: &Path, variant: &str, id: &str) -> PathBuf {
    variant_session_dir(out, variant, id).join("pairs.parquet")
}
pub fn apply_report(out: &Path, variant: &str, id: &str) -> PathBuf {
    variant_session_dir(out, variant, id).join("apply.json")
}
pub fn summary(out: &Path, variant: &str, ext: &str) -> PathBuf {
    variant_dir(out, variant).join(format!("summary.{ext}"))
}
/// A variant's coverage of the pair bounds, `coverage.EXT`.
pub fn coverage(out: &Path, variant: &str, ext: &str) -> PathBuf {
    variant_dir(out, variant).join(format!("coverage.{ext}"))
}
pub fn study_dir(out: &Path) -> PathBuf {
    out.join("study")
}
/// The figures of a variant or of the study (`dir` is the variant's or the study's folder).
pub fn figures_dir(dir: &Path) -> PathBuf {
    dir.join("figures")
}
pub fn optical_poses(out: &Path, id: &str) -> PathBuf {
    session_dir(out, id).join("optical-poses.parquet")
}
pub fn truth(out: &Path, id: &str) -> PathBuf {
    session_dir(out, id).join("truth.json")
}
/// A variant's absolute errors of a session against its optical truth.
pub fn absolute(out: &Path, variant: &str, id: &str) -> PathBuf {
    variant_session_dir(out, variant, id).join("absolute.parquet")
}
/// What the truth said of a session for a variant (registrations, means).
pub fn truth_report(out: &Path, variant: &str, id: &str) -> PathBuf {
    variant_session_dir(out, variant, id).join("truth.json")
}
/// A variant's summary of the absolute errors (`parquet`, `csv`, `md`, `tex`).
pub fn absolute_summary(out: &Path, variant: &str, ext: &str) -> PathBuf {
    variant_dir(out, variant).join(format!("absolute.{ext}"))
}
/// The run lock (`run.lock`, or a shard's `run.shard-I-of-N.lock`).
pub fn lock(out: &Path, shard: Option<(usize, usize)>) -> PathBuf {
    match shard {
        None => out.join("run.lock"),
        Some((i, n)) => out.join(format!("run.shard-{i}-of-{n}.lock")),
    }
}
/// The latest run's manifest (`manifest.json`, or a shard's `manifest.shard-I-of-N.json`).
pub fn manifest(out: &Path, shard: Option<(usize, usize)>) -> PathBuf {
    match shard {
        None => out.join("manifest.json"),
        Some((i, n)) => out.join(format!("manifest.shard-{i}-of-{n}.json")),
    }
}
/// A run's record under `runs/`: its start (ms since the epoch) and pid.
pub fn run_record(out: &Path, started_unix_s: f64, pid: u32) -> PathBuf {
    out.join("runs")
        .join(format!("{:.0}-{pid}.json", started_unix_s * 1000.0))
}
/// A task's stamp (its label with characters other than letters, digits, `-` and `_`
/// replaced by `.`).
pub fn stamp(out: &Path, task: &str) -> PathBuf {
    let name: String = task
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '.'
            }
        })
        .collect();
    out.join("stamps").join(format!("{name}.json"))
}
/// The study tables' folder files: `variants`, `repeats` (`parquet`, `csv`) and `study`
/// (`md`, `tex`).
pub fn study_table(out: &Path, name: &str, ext: &str) -> PathBuf {
    study_dir(out).join(format!("{name}.{ext}"))
}
/// The calibration health history of every run (`history.parquet`).
pub fn history(out: &Path) -> PathBuf {
    out.join("history.parquet")
}
/// Where a corrupt history is set aside (`history.corrupt-UNIX.parquet`).
pub fn history_set_aside(out: &Path, unix_s: u64) -> PathBuf {
    out.join(format!("history.corrupt-{unix_s}.parquet"))
}
/// The study's report page (`study/report.html`).
pub fn report_page(out: &Path) -> PathBuf {
    study_dir(out).join("report.html")
}
/// A figure's stem (`.svg` and `.png` are added) in a variant's or the study's folder.
pub fn figure(dir: &Path, stem: &str) -> PathBuf {
    figures_dir(dir).join(stem)
}
