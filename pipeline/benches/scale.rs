//! Scale figures (issue 6), printed (not a pass/fail test): a study of one calibration
//! session (`sample_sessions/cal`) and `N` simulated ten-minute validation sessions, run
//! with 2 threads: the first run's time and peak memory, a rerun with nothing changed, a
//! rerun after adding one validation session, and one after adding a calibration session
//! (`sample_sessions/cal_optical`'s log), with the tasks each ran.
//!
//! `cargo bench --bench scale` (N = 50; `PIPELINE_SCALE_SESSIONS=500` for more). The
//! sessions are simulated once into target/bench-data/scale (zstd logs, about 0.7 MB each).
//! The study and its outputs go to a temporary folder (`TMPDIR`: about 0.8 GB for N = 50,
//! 7.3 GB for 500; short of room, the tasks fail with "No space left on device" and the
//! bench stops), or with `PIPELINE_SCALE_DIR=DIR` to `DIR` (emptied first), kept for
//! timing a stage on them afterwards: `pipeline run
//! DIR/scale.yaml --stage summarize --force-stage summarize` (run in `DIR`) times the
//! summaries of the N + 1 sessions of the last study written.

#[path = "support.rs"]
mod support;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use pipeline::config::raw::{RawFormat, RawLengthUnit};
use pipeline::simulate::session::{self, Defects, Output, Protocol, Scene, SessionSpec};

fn data_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("target/bench-data/scale")
}

/// Session `i`'s log (simulated if missing): a 10 min free sweep.
fn session_log(i: usize) -> PathBuf {
    let spec = SessionSpec {
        id: format!("v{i:04}"),
        seed: 10_000 + i as u64,
        protocol: Protocol::Validation { seconds: 600.0 },
        output: Output {
            format: RawFormat::FastrakAscii,
            output_list: vec![2, 4, 1],
            units: RawLengthUnit::Inch,
            compression: Some("zst"),
        },
        defects: Defects::realistic(),
        rate_hz: 120.0,
        register_s: 0.0,
    };
    let path = data_dir().join(session::log_name(&spec));
    if !path.exists() {
        let records = session::simulate_records(&Scene::default_scene(), &spec);
        let (log, _) = session::write_log(&records, &spec).unwrap();
        std::fs::create_dir_all(data_dir()).unwrap();
        let tmp = path.with_extension("tmp");
        std::fs::write(&tmp, zstd::encode_all(&log[..], 3).unwrap()).unwrap();
        std::fs::rename(&tmp, &path).unwrap();
    }
    path
}

fn study(dir: &Path, n: usize, second_calibration: bool) -> PathBuf {
    let repo = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(repo.join("configs/default.yaml")).unwrap();
    let (a, b) = (text.find("\nsessions:").unwrap(), text.find("\nstages:").unwrap());
    let mut sessions = format!(
        "\nsessions:\n  - {{id: cal, role: calibration, file: {}}}\n",
        repo.join("sample_sessions/cal.log.zst").display()
    );
    if second_calibration {
        sessions.push_str(&format!(
            "  - {{id: cal2, role: calibration, file: {}}}\n",
            repo.join("sample_sessions/cal_optical.log.zst").display()
        ));
    }
    for i in 0..n {
        sessions.push_str(&format!(
            "  - {{id: v{i:04}, role: validation, file: {}}}\n",
            session_log(i).display()
        ));
    }
    let text = format!("{}{sessions}{}", &text[..a], &text[b..]).replace("output: ../out", "output: out");
    let path = dir.join("scale.yaml");
    std::fs::write(&path, text).unwrap();
    path
}

/// Runs the study; returns the wall time (s), the peak memory (MiB) and the last line.
fn run(dir: &Path, study: &Path) -> (f64, f64, String) {
    let t = Instant::now();
    let o = Command::new(env!("CARGO_BIN_EXE_pipeline"))
        .args(["run", study.to_str().unwrap(), "--jobs", "2", "--progress", "none"])
        .current_dir(dir)
        .output()
        .unwrap();
    let dt = t.elapsed().as_secs_f64();
    let stdout = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(o.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    let mem = support::peak_memory_mib(&stdout);
    let summary = stdout
        .lines()
        .find(|l| l.contains("task(s) ok"))
        .unwrap_or("")
        .to_string();
    (dt, mem, summary)
}

fn main() {
    let n: usize = std::env::var("PIPELINE_SCALE_SESSIONS")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(50);
    let t = Instant::now();
    for i in 0..=n {
        session_log(i);
    }
    println!(
        "scale: {n} validation sessions of 10 min (+1 to add), simulated or found in {:.1} s",
        t.elapsed().as_secs_f64()
    );
    let kept = std::env::var_os("PIPELINE_SCALE_DIR").map(PathBuf::from);
    let temporary = tempfile::tempdir().unwrap();
    let dir: &Path = match &kept {
        Some(d) => {
            if d.exists() {
                std::fs::remove_dir_all(d).unwrap();
            }
            std::fs::create_dir_all(d).unwrap();
            d
        }
        None => temporary.path(),
    };
    let s = study(dir, n, false);
    let (t1, m1, l1) = run(dir, &s);
    println!("  first run: {t1:.1} s, peak memory {m1:.0} MiB  ({l1})");
    let (t2, m2, l2) = run(dir, &s);
    println!("  no-change rerun: {t2:.2} s, peak memory {m2:.0} MiB  ({l2})");
    let s = study(dir, n + 1, false);
    let (t3, m3, l3) = run(dir, &s);
    println!("  one validation session added: {t3:.2} s, peak memory {m3:.0} MiB  ({l3})");
    let s = study(dir, n + 1, true);
    let (t4, m4, l4) = run(dir, &s);
    println!("  one calibration session added: {t4:.2} s, peak memory {m4:.0} MiB  ({l4})");
}
