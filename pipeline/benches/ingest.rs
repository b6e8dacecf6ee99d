//! End-to-end ingest figures on this machine, printed (not a pass/fail test):
//!
//! * one 100 MB FASTRAK ASCII log (factory list, inches, realistic defects), ingested by
//!   `pipeline run --jobs 1` including the three Parquet writes: MB/s and peak memory
//!   (issue 2: ≥ 60 MB/s per core, peak memory < 4 × the log's size);
//! * two such logs with `--jobs 1` then `--jobs 2`: the speed-up (issue 2: ≥ 1.7).
//!
//! `cargo bench --bench ingest` (the logs are simulated once into target/bench-data).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use pipeline::config::raw::{RawFormat, RawLengthUnit};
use pipeline::simulate::session::{self, Defects, Output, Protocol, Scene, SessionSpec};

const TARGET_BYTES: usize = 100_000_000;

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench-data")
}

/// A ~100 MB log: a simulated 10 min sweep, repeated (each copy a fresh cycle sequence).
fn make_log(path: &Path, seed: u64) {
    if path.metadata().is_ok_and(|m| m.len() as usize >= TARGET_BYTES) {
        return;
    }
    let spec = SessionSpec {
        id: "big".into(),
        seed,
        protocol: Protocol::Validation { seconds: 600.0 },
        output: Output {
            format: RawFormat::FastrakAscii,
            output_list: vec![2, 4, 1],
            units: RawLengthUnit::Inch,
            compression: None,
        },
        defects: Defects {
            truncate_last: false,
            ..Defects::realistic()
        },
        rate_hz: 120.0,
        register_s: 0.0,
    };
    let records = session::simulate_records(&Scene::default_scene(), &spec);
    let (one, _) = session::write_log(&records, &spec).unwrap();
    let mut out = Vec::with_capacity(TARGET_BYTES + one.len());
    while out.len() < TARGET_BYTES {
        out.extend_from_slice(&one);
    }
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(path, out).unwrap();
}

fn study(dir: &Path, name: &str, files: &[&str]) -> PathBuf {
    let mut s = format!(
        "version: 1\nname: {name}\noutput: out-{name}\ntracker:\n  format: fastrak_ascii\n  stations: [1, 2, 3, 4]\n  output_list: [2, 4, 1]\n  units: in\nsessions:\n"
    );
    for (i, f) in files.iter().enumerate() {
        s.push_str(&format!("  - {{id: s{i}, role: measurement, file: {f}}}\n"));
    }
    let p = dir.join(format!("{name}.yaml"));
    std::fs::write(&p, s).unwrap();
    p
}

/// Runs the study `reps` times; returns the best wall time (s) and the peak memory (MiB).
fn run(study: &Path, jobs: usize, reps: usize) -> (f64, f64) {
    let mut best = f64::INFINITY;
    let mut mem = 0.0f64;
    for _ in 0..reps {
        let t = Instant::now();
        let o = Command::new(env!("CARGO_BIN_EXE_pipeline"))
            .args([
                "run",
                study.to_str().unwrap(),
                "--jobs",
                &jobs.to_string(),
                "--progress",
                "none",
                // every repetition does the work (the stamps would reuse it)
                "--force",
            ])
            .output()
            .unwrap();
        let dt = t.elapsed().as_secs_f64();
        let stdout = String::from_utf8_lossy(&o.stdout);
        assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
        best = best.min(dt);
        if let Some(l) = stdout.lines().find(|l| l.starts_with("peak memory:")) {
            mem = mem.max(l.split_whitespace().nth(2).unwrap().parse().unwrap());
        }
    }
    (best, mem)
}

fn main() {
    let dir = data_dir();
    let (a, b) = (dir.join("big-a.log"), dir.join("big-b.log"));
    make_log(&a, 1);
    make_log(&b, 2);
    let size = a.metadata().unwrap().len() as f64;
    let one = study(&dir, "one", &["big-a.log"]);
    let two = study(&dir, "two", &["big-a.log", "big-b.log"]);
    let (t1, m1) = run(&one, 1, 3);
    println!(
        "ingest, 1 log of {:.1} MB, --jobs 1: {:.2} s = {:.1} MB/s per core; peak memory {:.0} MiB = {:.2} × the log",
        size / 1e6,
        t1,
        size / 1e6 / t1,
        m1,
        m1 * 1048576.0 / size
    );
    let (s1, _) = run(&two, 1, 3);
    let (s2, m2) = run(&two, 2, 3);
    println!(
        "ingest, 2 logs: --jobs 1 {:.2} s, --jobs 2 {:.2} s: speed-up {:.2} (peak memory {:.0} MiB)",
        s1,
        s2,
        s1 / s2,
        m2
    );
}
