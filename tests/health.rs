//! Calibration health (issue 15): `history.parquet` gains a row per variant and
//! validation session on every run; a validation session recorded after the metal moved
//! is flagged, the run and `pipeline status` exit 5; a corrupt history is set aside; a
//! kill while the history is written loses no earlier row.

use std::path::Path;

use pipeline::simulate::session::{Defects, Protocol, Scene};

use crate::util::{default_study, log_format, pipeline, sim_session};

/// A 20 s validation sweep recorded after someone moved the steel cabinet next to the
/// tracked volume (from 1.7 m to 0.8 m of the transmitter): another metal layout.
fn moved_metal_session(dir: &Path, id: &str) {
    let mut scene = Scene::default_scene();
    let cabinet = &mut scene.field.metals[0];
    assert_eq!(cabinet.name, "steel cabinet");
    cabinet.centre_mm = [450.0, 650.0, -150.0];
    let output = log_format(
        pipeline::config::raw::RawFormat::FastrakAscii,
        &[2, 4, 1],
        pipeline::config::raw::RawLengthUnit::Inch,
    );
    let protocol = Protocol::Validation { seconds: 20.0 };
    sim_session(&scene, dir, id, protocol, 77, output, Defects::realistic());
}

const SESSIONS: &str = "  - {id: cal, role: calibration, file: ../sample_sessions/cal.log.zst}\n  - {id: val_a, role: validation, file: ../sample_sessions/val_a.log.zst}\n  - {id: val_moved, role: validation, file: val_moved.log}\n";

/// `history.parquet` as `(session, flagged, ratio)` rows, via pyarrow.
fn history(out: &Path) -> Vec<(String, bool, f64)> {
    let script = format!(
        "import pyarrow.parquet as pq\nt = pq.read_table({:?}).to_pylist()\nfor r in t: print(r['session'], r['flagged'], r['ratio'])",
        out.join("history.parquet").to_str().unwrap()
    );
    let o = crate::util::python().args(["-c", &script]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split(' ').collect();
            (f[0].to_string(), f[1] == "True", f[2].parse().unwrap())
        })
        .collect()
}

#[test]
fn a_session_after_the_metal_moved_is_flagged_and_the_history_keeps_every_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    moved_metal_session(d, "val_moved");
    default_study(d, SESSIONS, |t| t);
    let r = pipeline(d, &["run", "study.yaml", "--progress", "none"]);
    assert_eq!(r.code, 5, "{}", r.all());
    assert!(
        r.stdout.contains("session val_moved") && r.stdout.contains("recalibrate"),
        "{}",
        r.stdout
    );
    assert!(!r.stdout.contains("session val_a:"), "val_a is fine: {}", r.stdout);
    let rows = history(&d.join("out"));
    assert_eq!(rows.len(), 2, "{rows:?}");
    let (good, moved) = (&rows[0], &rows[1]);
    assert_eq!((good.0.as_str(), good.1), ("val_a", false), "{rows:?}");
    assert!(good.2 < 1.5, "val_a is near the calibration's own error: {rows:?}");
    assert_eq!((moved.0.as_str(), moved.1), ("val_moved", true), "{rows:?}");
    assert!(moved.2 > 2.0, "{rows:?}");
    eprintln!(
        "val_moved: {:.2} × the calibration baseline; val_a: {:.2} ×",
        moved.2, good.2
    );

    // status shows the history and exits 5 while the latest run has a flag
    let s = pipeline(d, &["status", "study.yaml"]);
    assert_eq!(s.code, 5, "{}", s.all());
    assert!(
        s.stdout.contains("calibration health") && s.stdout.contains("RECALIBRATE"),
        "{}",
        s.stdout
    );

    // a second run (everything reused) appends its rows: the history keeps the first
    let r = pipeline(d, &["run", "study.yaml", "--progress", "none"]);
    assert_eq!(r.code, 5, "{}", r.all());
    assert_eq!(history(&d.join("out")).len(), 4);

    // with the check off the same run exits 0, and status follows the latest run
    default_study(d, SESSIONS, |t| {
        t.replace("  summarize:\n", "  summarize:\n    health: {enabled: false}\n")
    });
    let r = pipeline(d, &["run", "study.yaml", "--progress", "none"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert_eq!(history(&d.join("out")).len(), 6);
    assert_eq!(pipeline(d, &["status", "study.yaml"]).code, 0);
}

#[test]
fn a_corrupt_history_is_set_aside_and_a_killed_write_loses_no_row() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    default_study(
        d,
        &SESSIONS.replace(", file: val_moved.log", ", file: val_a_again.log"),
        |t| t,
    );
    std::fs::copy(
        crate::util::repo().join("sample_sessions/val_a.log.zst"),
        d.join("val_a_again.log.zst"),
    )
    .unwrap();
    let text = std::fs::read_to_string(d.join("study.yaml"))
        .unwrap()
        .replace("val_a_again.log", "val_a_again.log.zst");
    std::fs::write(d.join("study.yaml"), text).unwrap();
    let r = pipeline(d, &["run", "study.yaml", "--progress", "none"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert_eq!(history(&d.join("out")).len(), 2);

    // a reused run killed at each of its commits (the manifests, the history, the page):
    // the history holds the first run's rows, or those and the second's
    for k in 1..=4 {
        let killed = std::process::Command::new(env!("CARGO_BIN_EXE_pipeline"))
            .args(["run", "study.yaml", "--progress", "none"])
            .env("PIPELINE_FAULT", format!("commit@{k}:abort"))
            .current_dir(d)
            .output()
            .unwrap();
        assert_eq!(killed.status.code(), None, "commit {k}: the run was not killed");
        let n = history(&d.join("out")).len();
        assert!(n >= 2 && n.is_multiple_of(2), "commit {k}: {n} rows");
    }

    // a history that is not Parquet: set aside with a warning, a new one started
    std::fs::write(d.join("out/history.parquet"), b"not parquet").unwrap();
    let r = pipeline(d, &["run", "study.yaml", "--progress", "none"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(
        r.stderr.contains("the calibration history could not be read") && r.stderr.contains("set aside"),
        "{}",
        r.stderr
    );
    let aside: Vec<_> = std::fs::read_dir(d.join("out"))
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().starts_with("history.corrupt-"))
        .collect();
    assert_eq!(aside.len(), 1);
    assert_eq!(std::fs::read(aside[0].path()).unwrap(), b"not parquet");
    assert_eq!(history(&d.join("out")).len(), 2, "a new history with this run's rows");
}

#[test]
fn a_bad_health_block_is_refused_with_its_yaml_path() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    default_study(d, SESSIONS, |t| {
        t.replace(
            "  summarize:\n",
            "  summarize:\n    health: {max_ratio: 0.5, baseline: nightly}\n",
        )
    });
    let r = pipeline(d, &["check", "study.yaml"]);
    assert_eq!(r.code, 3, "{}", r.all());
    for want in [
        "stages.summarize.health.max_ratio: must be a number of at least 1",
        "stages.summarize.health.baseline: unknown value",
        "expected: one of: calibration, history",
    ] {
        assert!(r.stderr.contains(want), "{want}: {}", r.stderr);
    }
    assert!(r.stderr.contains("study.yaml:"), "file:line: {}", r.stderr);
}
