//! The test harness: run the real `pipeline` binary in temporary folders, build small
//! simulated sessions and studies, compare output trees, and reach Python readers.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::sync::OnceLock;

use pipeline::config::raw::{RawFormat, RawLengthUnit};
use pipeline::simulate::session::{self, Defects, Output as SimOutput, Protocol, Scene, SessionSpec};

/// The repository root.
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// `../shared/real_data` when it exists. Without it a test that needs it says so on
/// stderr and skips those checks; with `PIPELINE_REQUIRE_REAL_DATA=1` (CI sets it, where
/// the data is there) its absence fails the test instead.
pub fn real_data() -> Option<PathBuf> {
    let p = repo().join("../shared/real_data");
    if p.is_dir() {
        return Some(p);
    }
    let required = std::env::var("PIPELINE_REQUIRE_REAL_DATA").is_ok_and(|v| v == "1");
    assert!(
        !required,
        "{} is absent and PIPELINE_REQUIRE_REAL_DATA=1: the real-capture checks cannot run",
        p.display()
    );
    eprintln!(
        "NOTE: {} is absent: the real-capture checks of this test did not run (PIPELINE_REQUIRE_REAL_DATA=1 makes this a failure)",
        p.display()
    );
    None
}

/// A finished run of the binary.
pub struct Run {
    pub code: i32,
    pub stdout: String,
    pub stderr: String,
}

impl Run {
    pub fn all(&self) -> String {
        format!("{}\n{}", self.stdout, self.stderr)
    }
}

impl From<Output> for Run {
    fn from(o: Output) -> Run {
        Run {
            code: o.status.code().unwrap_or(-1),
            stdout: String::from_utf8_lossy(&o.stdout).into_owned(),
            stderr: String::from_utf8_lossy(&o.stderr).into_owned(),
        }
    }
}

/// Runs `pipeline ARGS` in `cwd`.
pub fn pipeline(cwd: &Path, args: &[&str]) -> Run {
    Command::new(env!("CARGO_BIN_EXE_pipeline"))
        .args(args)
        .current_dir(cwd)
        .output()
        .expect("run pipeline")
        .into()
}

/// How a simulated log is written (uncompressed).
pub fn log_format(format: RawFormat, list: &[u16], units: RawLengthUnit) -> SimOutput {
    SimOutput {
        format,
        output_list: list.to_vec(),
        units,
        compression: None,
    }
}

/// A simulated session of `scene` written to `dir`; returns the log's path.
pub fn sim_session(
    scene: &Scene,
    dir: &Path,
    id: &str,
    protocol: Protocol,
    seed: u64,
    output: SimOutput,
    defects: Defects,
) -> PathBuf {
    let spec = SessionSpec {
        id: id.into(),
        seed,
        protocol,
        output,
        defects,
        rate_hz: 120.0,
        register_s: 0.0,
    };
    let paths = session::write_session(scene, &spec, dir).expect("simulate");
    paths[0].clone()
}

/// A 5 s validation sweep in the factory list, inches.
pub fn short_session(dir: &Path, id: &str, seed: u64) -> PathBuf {
    let output = log_format(RawFormat::FastrakAscii, &[2, 4, 1], RawLengthUnit::Inch);
    sim_session(
        &Scene::default_scene(),
        dir,
        id,
        Protocol::Validation { seconds: 5.0 },
        seed,
        output,
        Defects::realistic(),
    )
}

/// A study file in `dir` with the default tetrahedron and `sessions` (YAML list items,
/// already indented by two spaces) and the factory tracker settings; the calibration
/// health check off (these small synthetic calibrations validate at several times their
/// own residual: it would flag them, exit 5).
pub fn study(dir: &Path, name: &str, sessions: &str) -> PathBuf {
    let text = format!(
        "version: 1\nname: {name}\noutput: out\ntracker:\n  format: fastrak_ascii\n  stations: [1, 2, 3, 4]\n  output_list: [2, 4, 1]\n  units: in\n{}sessions:\n{sessions}stages:\n  summarize:\n    health: {{enabled: false}}\n",
        session::tetrahedron_yaml(200.0)
    );
    let p = dir.join(format!("{name}.yaml"));
    std::fs::write(&p, text).unwrap();
    p
}

/// The outputs under `dir` (path → bytes), without the records of the runs, which hold
/// times and the host: the manifests (`manifest.json`, `runs/`), the stamps, the health
/// history (`history.parquet`: each run's start) and the report page (its run date;
/// `tests/report.rs` checks it is otherwise the same).
pub fn tree(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut t = all_files(dir);
    t.retain(|k, _| {
        k != "manifest.json"
            && !k.starts_with("runs/")
            && !k.starts_with("stamps/")
            && !k.starts_with("history.")
            && k != "study/report.html"
    });
    t
}

/// `configs/default.yaml` with `sessions` (YAML list items, `../sample_sessions/` paths
/// resolved to the repository's), its output `out`, edited by `edit`, as `dir/study.yaml`.
pub fn default_study(dir: &std::path::Path, sessions: &str, edit: impl Fn(String) -> String) -> std::path::PathBuf {
    let text = std::fs::read_to_string(repo().join("configs/default.yaml")).unwrap();
    let start = text.find("\nsessions:").unwrap();
    let end = text.find("\nstages:").unwrap();
    let text = format!("{}\nsessions:\n{sessions}{}", &text[..start], &text[end..])
        .replace("output: ../out", "output: out")
        .replace("../sample_sessions", repo().join("sample_sessions").to_str().unwrap());
    let path = dir.join("study.yaml");
    std::fs::write(&path, edit(text)).unwrap();
    path
}

/// Every file under `dir` (path → bytes).
pub fn all_files(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    let mut out = BTreeMap::new();
    fn walk(base: &Path, d: &Path, out: &mut BTreeMap<String, Vec<u8>>) {
        for e in std::fs::read_dir(d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(base, &p, out);
            } else {
                out.insert(
                    p.strip_prefix(base).unwrap().to_string_lossy().into_owned(),
                    std::fs::read(&p).unwrap(),
                );
            }
        }
    }
    if dir.is_dir() {
        walk(dir, dir, &mut out);
    }
    out
}

/// No temporary file anywhere under `dir`.
pub fn assert_no_temporaries(dir: &Path) {
    let left: Vec<String> = all_files(dir).into_keys().filter(|k| k.contains(".tmp-")).collect();
    assert!(left.is_empty(), "temporaries left behind: {left:?}");
}

/// A `python3` command that can import pyarrow, polars, numpy and nrrd (pynrrd):
/// installed once into `target/pydeps` with pip when the interpreter lacks them.
pub fn python() -> Command {
    static DEPS: OnceLock<Option<PathBuf>> = OnceLock::new();
    let deps = DEPS.get_or_init(|| {
        let probe = Command::new("python3")
            .args(["-c", "import pyarrow, polars, numpy, nrrd"])
            .output();
        if probe.is_ok_and(|o| o.status.success()) {
            return None;
        }
        let target = repo().join("target/pydeps");
        let probe = Command::new("python3")
            .args(["-c", "import pyarrow, polars, numpy, nrrd"])
            .env("PYTHONPATH", &target)
            .output();
        if probe.is_ok_and(|o| o.status.success()) {
            return Some(target);
        }
        assert!(
            pip_into(&target, &["pyarrow", "polars", "numpy", "pynrrd"]),
            "could not install pyarrow, polars, numpy and pynrrd with pip"
        );
        Some(target)
    });
    let mut c = Command::new("python3");
    if let Some(d) = deps {
        c.env("PYTHONPATH", d);
    }
    c
}

/// Installs `packages` into `target` with pip; whether it could.
fn pip_into(target: &Path, packages: &[&str]) -> bool {
    Command::new("python3")
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--disable-pip-version-check",
            "--target",
        ])
        .arg(target)
        .args(packages)
        .status()
        .is_ok_and(|s| s.success())
}

/// A `python3` command that can import `module` (pip package `package`), installed once
/// into `target/pydeps-PACKAGE`; `None`, said on stderr, where pip cannot install it (a
/// large optional reader, as SimpleITK: its checks are then skipped, visibly).
pub fn python_with(module: &str, package: &str) -> Option<Command> {
    let target = repo().join(format!("target/pydeps-{package}"));
    let import = format!("import {module}");
    let ok = |c: &mut Command| c.args(["-c", &import]).output().is_ok_and(|o| o.status.success());
    let present = |t: &Path| ok(Command::new("python3").env("PYTHONPATH", t));
    let installed = present(&target) || (pip_into(&target, &[package]) && present(&target));
    if !installed {
        eprintln!("NOTE: SKIPPED the {package} checks: pip could not install {package}");
        return None;
    }
    let mut c = Command::new("python3");
    c.env("PYTHONPATH", &target);
    Some(c)
}
