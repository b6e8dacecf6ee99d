//! End-to-end figures of one long session (issue 12), printed (not a pass/fail test).
//!
//! The data, written once by `pipeline simulate` into `target/bench-data/e2e/`: a long
//! validation-protocol sweep used as the calibration session (4 h at 120 Hz, output list
//! 0,2,0,0,11,1, centimetres: about 100 MB, 1.75 M records) and two one-minute validation
//! sessions. The study: thesis filters (the 75 cm volume 30 cm above the belt, and 10 mm
//! / 10° on every pair), degree 4, difference rows, no alignment.
//!
//! Printed: the wall time of a first run at `--jobs 1` and `--jobs 2` (`PIPELINE_E2E_RUNS`
//! runs each, default 3: the range), the time of each task, the peak memory (the run's
//! own `VmHWM`), the outputs' size against the log's, the largest files and figure, and
//! the time to draw the long session's frames figure as the summarize task does (the one
//! figure whose input grows with the session: the distance figure has a point per bin);
//! then the time and peak memory of the same study on a ~400 MB log (`PIPELINE_E2E_BIG=0`
//! skips it).
//!
//! `cargo bench --bench end_to_end`.

#[path = "support.rs"]
mod support;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench-data/e2e")
}

/// `pipeline simulate` once per log (kept in `target/bench-data/e2e/`).
fn simulate(id: &str, seconds: f64, seed: u64) -> PathBuf {
    let dir = data_dir();
    let path = dir.join(format!("{id}.log"));
    if path.exists() {
        return path;
    }
    let o = Command::new(env!("CARGO_BIN_EXE_pipeline"))
        .args([
            "simulate",
            "--out",
            dir.to_str().unwrap(),
            "--id",
            id,
            "--protocol",
            "validation",
        ])
        .args(["--seconds", &seconds.to_string(), "--seed", &seed.to_string()])
        .args(["--output-list", "0,2,0,0,11,1", "--units", "cm"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    path
}

/// A log of about `factor` times the calibration log: copies of it, end to end (the
/// cycles go on: the frames of each copy follow the previous one's).
fn bigger(cal: &Path, factor: usize) -> PathBuf {
    let path = data_dir().join(format!("cal_x{factor}.log"));
    if !path.exists() {
        let one = std::fs::read(cal).unwrap();
        let mut all = Vec::with_capacity(one.len() * factor);
        for _ in 0..factor {
            all.extend_from_slice(&one);
        }
        std::fs::write(&path, all).unwrap();
    }
    path
}

fn study(dir: &Path, cal: &Path, vals: &[PathBuf]) -> PathBuf {
    let object = Command::new(env!("CARGO_BIN_EXE_pipeline"))
        .args(["simulate", "--print-object"])
        .output()
        .unwrap();
    let object = String::from_utf8(object.stdout).unwrap();
    let filters = "{max_radius_mm: 750, half_space: {normal: [0, 0, 1], offset_mm: 350}, max_distance_error_mm: 10, max_rotation_error_deg: 10, reduce: max}";
    let mut s = format!(
        "version: 1\nname: e2e\noutput: out\ntracker:\n  format: fastrak_ascii\n  stations: [1, 2, 3, 4]\n  output_list: [0, 2, 0, 0, 11, 1]\n  units: cm\n{object}sessions:\n  - {{id: cal, role: calibration, file: {}}}\n",
        cal.display()
    );
    for (i, v) in vals.iter().enumerate() {
        s.push_str(&format!(
            "  - {{id: val{i}, role: validation, file: {}}}\n",
            v.display()
        ));
    }
    s.push_str(&format!(
        "stages:\n  pairs: {{align: none}}\n  filter:\n    calibration: {filters}\n    validation: {filters}\n  fit: {{degree: 4, method: difference}}\n"
    ));
    let path = dir.join("e2e.yaml");
    std::fs::write(&path, s).unwrap();
    path
}

/// One run into a fresh folder: wall time, peak memory (MiB), the task lines.
fn run(study: &Path, out: &Path, jobs: usize) -> (f64, f64, Vec<String>) {
    let _ = std::fs::remove_dir_all(out);
    let t = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_pipeline"))
        .args(["run", study.to_str().unwrap(), "--out", out.to_str().unwrap()])
        .args(["--jobs", &jobs.to_string(), "--progress", "lines"])
        .output()
        .unwrap();
    let dt = t.elapsed().as_secs_f64();
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{stdout}\n{stderr}");
    let mem = support::peak_memory_mib(&stdout);
    let tasks = stderr
        .lines()
        .filter(|l| l.contains(" ok "))
        .map(str::to_string)
        .collect();
    (dt, mem, tasks)
}

/// A task line's label and seconds (`… 1.23 s` at its end, before any `[why]`).
fn task_time(line: &str) -> Option<(String, f64)> {
    let label = line.split(" ok ").next()?.trim().to_string();
    let head = line.split("  [").next()?;
    let secs = head.trim_end().strip_suffix(" s")?.rsplit(' ').next()?.parse().ok()?;
    Some((label, secs))
}

fn range(v: &[f64]) -> String {
    let lo = v.iter().cloned().fold(f64::INFINITY, f64::min);
    let hi = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    if (hi - lo).abs() < 0.005 {
        format!("{lo:.2}")
    } else {
        format!("{lo:.2}–{hi:.2}")
    }
}

/// Every file under `dir`: (relative path, bytes).
fn files(dir: &Path) -> Vec<(String, u64)> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().to_string_lossy().into_owned();
                out.push((rel, p.metadata().unwrap().len()));
            }
        }
    }
    out.sort();
    out
}

/// Draws the calibration session's frames figure as the summarize task does (its frames'
/// number, points spread over the volume) and prints the time and the sizes.
fn draw_frames_figure(out: &Path, dir: &Path) {
    use pipeline::summarize::figures::{FramePoint, FrameSample, frames_figure};
    let frames_file = pipeline::io::parquet::read::ParquetFile::open(&out.join("sessions/cal/frames.parquet")).unwrap();
    let n: usize = (0..frames_file.row_groups())
        .map(|j| frames_file.row_group_rows(j))
        .sum();
    let mut rng = pipeline::common::random::Rng::new(7);
    let points: Vec<FramePoint> = (0..n)
        .map(|_| FramePoint {
            centroid: [
                rng.range(-700.0, 700.0),
                rng.range(-700.0, 700.0),
                rng.range(-300.0, 700.0),
            ],
            error_mm: rng.range(0.0, 20.0),
        })
        .collect();
    let mut times = Vec::new();
    let mut sizes = (0, 0);
    for _ in 0..3 {
        let t = Instant::now();
        let mut sample = FrameSample::new(n);
        sample.extend(&points);
        let c = frames_figure("frames", "mean distance error before correction (mm)", &sample).unwrap();
        let stem = dir.join("frames-figure");
        pipeline::figures::charts::write(&c, &stem).unwrap();
        times.push(t.elapsed().as_secs_f64());
        let size = |e: &str| stem.with_extension(e).metadata().unwrap().len();
        sizes = (size("svg"), size("png"));
    }
    println!(
        "  frames figure of {n} frames (SVG and PNG, as summarize draws it): {} s, {:.2} MB SVG, {:.2} MB PNG",
        range(&times),
        sizes.0 as f64 / 1e6,
        sizes.1 as f64 / 1e6
    );
}

fn main() {
    let runs: usize = std::env::var("PIPELINE_E2E_RUNS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(3);
    let t = Instant::now();
    let cal = simulate("cal", 4.0 * 3600.0, 1);
    let vals = [simulate("val_a", 60.0, 2), simulate("val_b", 60.0, 3)];
    let log_bytes = cal.metadata().unwrap().len() as f64;
    println!(
        "end to end: a {:.1} MB calibration log (4 h at 120 Hz, list 0,2,0,0,11,1, cm) and two 1 min validation logs, simulated or found in {:.1} s",
        log_bytes / 1e6,
        t.elapsed().as_secs_f64()
    );
    let dir = tempfile::tempdir().unwrap();
    // the study next to its logs, for interleaved A/B runs of two builds
    // (`pipeline/benches/ab.sh OLD NEW PAIRS JOBS target/bench-data/e2e/e2e.yaml`)
    let s = study(cal.parent().expect("the logs' folder"), &cal, &vals);
    let out = dir.path().join("out");
    for jobs in [1, 2] {
        let (mut walls, mut mems) = (Vec::new(), Vec::new());
        let mut per_task: Vec<(String, Vec<f64>)> = Vec::new();
        for _ in 0..runs {
            let (wall, mem, tasks) = run(&s, &out, jobs);
            walls.push(wall);
            mems.push(mem);
            for (label, secs) in tasks.iter().filter_map(|l| task_time(l)) {
                match per_task.iter_mut().find(|(l, _)| *l == label) {
                    Some((_, v)) => v.push(secs),
                    None => per_task.push((label, vec![secs])),
                }
            }
        }
        println!(
            "  --jobs {jobs}: end to end {} s over {runs} runs, peak memory {} MiB",
            range(&walls),
            range(&mems)
        );
        if jobs == 1 {
            for (label, v) in &per_task {
                if label.contains("cal") || !label.contains('/') {
                    println!("    {label:<34} {} s", range(v));
                }
            }
        }
    }
    let all = files(&out);
    let total: u64 = all.iter().map(|f| f.1).sum();
    println!(
        "  outputs: {:.1} MB in {} files = {:.2} × the log",
        total as f64 / 1e6,
        all.len(),
        total as f64 / log_bytes
    );
    let mut biggest: Vec<&(String, u64)> = all.iter().collect();
    biggest.sort_by_key(|f| std::cmp::Reverse(f.1));
    for (p, b) in biggest.iter().take(8) {
        println!("    {:>8.1} MB  {p}", *b as f64 / 1e6);
    }
    let figure = all.iter().filter(|(p, _)| p.contains("figures/")).max_by_key(|f| f.1);
    if let Some((p, b)) = figure {
        println!("  largest figure: {p}, {:.2} MB", *b as f64 / 1e6);
    }
    draw_frames_figure(&out, dir.path());
    if std::env::var("PIPELINE_E2E_BIG").is_ok_and(|v| v == "0") {
        return;
    }
    let big = bigger(&cal, 4);
    let s = study(dir.path(), &big, &vals);
    let (wall, mem, _) = run(&s, &out, 2);
    println!(
        "  a {:.0} MB log (the calibration log four times): end to end {wall:.1} s at --jobs 2, peak memory {mem:.0} MiB",
        big.metadata().unwrap().len() as f64 / 1e6
    );
}
