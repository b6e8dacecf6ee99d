//! Incremental runs (issue 6): stamps by content hash, reasons for what runs, reuse of
//! what does not, `--dry-run`, `--force`, `--force-stage`.

use crate::util::{pipeline, repo, tree};

/// The default study with `sessions` (the default's session list replaced) in `dir`,
/// writing to `dir/out`.
fn study(dir: &std::path::Path, sessions: &str, edit: impl Fn(String) -> String) -> std::path::PathBuf {
    crate::util::default_study(dir, sessions, edit)
}

const CAL_VAL_A: &str = "  - {id: cal, role: calibration, file: ../sample_sessions/cal.log.zst}\n  - {id: val_a, role: validation, file: ../sample_sessions/val_a.log.zst}\n";

/// `(label, reason)` of every task `--dry-run` would run.
fn would_run(d: &std::path::Path) -> Vec<(String, String)> {
    let r = pipeline(d, &["run", "study.yaml", "--dry-run"]);
    assert_eq!(r.code, 0, "{}", r.all());
    r.stdout
        .lines()
        .filter_map(|l| l.strip_prefix("run    "))
        .map(|l| {
            let (label, why) = l.split_at(34.min(l.len()));
            (label.trim().to_string(), why.trim().to_string())
        })
        .collect()
}

#[test]
fn a_rerun_with_nothing_changed_reuses_every_task_and_changes_no_byte() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    study(d, CAL_VAL_A, |t| t);
    let r = pipeline(d, &["run", "study.yaml", "--progress", "lines"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let before = tree(&d.join("out"));
    assert!(would_run(d).is_empty());
    let r = pipeline(d, &["run", "study.yaml", "--progress", "lines"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(r.stdout.contains("11 task(s) ok (11 reused), 0 failed"), "{}", r.stdout);
    // the headline table is printed again, from the stamp
    assert!(r.stdout.contains("pair errors, variant default"), "{}", r.stdout);
    assert_eq!(before, tree(&d.join("out")));
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/manifest.json")).unwrap()).unwrap();
    let tasks = m["tasks"].as_array().unwrap();
    assert!(tasks.iter().all(|t| t["status"] == "reused"), "{m}");
    // each entry says what the task was made from and what it wrote
    let ingest = tasks.iter().find(|t| t["label"] == "ingest cal").unwrap();
    assert!(ingest["sources"][0]["blake3"].as_str().unwrap().len() == 64, "{ingest}");
    assert!(
        ingest["outputs"]
            .as_array()
            .unwrap()
            .iter()
            .any(|o| o["path"] == "sessions/cal/records.parquet"),
        "{ingest}"
    );
}

#[test]
fn the_same_study_opened_by_another_path_from_another_folder_reuses_every_task() {
    // the default study names its sessions by absolute paths: opened as `study.yaml` in
    // its folder, then by its absolute path from elsewhere, it shows its files the same
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let path = study(d, CAL_VAL_A, |t| t);
    let r = pipeline(d, &["run", "study.yaml", "--progress", "none"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let elsewhere = tempfile::tempdir().unwrap();
    let r = pipeline(elsewhere.path(), &["run", path.to_str().unwrap(), "--dry-run"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(!r.stdout.lines().any(|l| l.starts_with("run ")), "{}", r.stdout);
    assert_eq!(
        r.stdout.lines().filter(|l| l.starts_with("reuse ")).count(),
        11,
        "{}",
        r.stdout
    );
}

#[test]
fn a_stage_whose_inputs_are_out_of_date_and_left_out_says_so_and_fails_nothing() {
    // `--stage fit` after a filter parameter changed: the filters are stale and not in
    // this run, so the fit cannot run; nothing failed, and the run says which input
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    study(d, CAL_VAL_A, |t| t);
    assert_eq!(pipeline(d, &["run", "study.yaml", "--progress", "none"]).code, 0);
    study(d, CAL_VAL_A, |t| t.replace("max_radius_mm: 750", "max_radius_mm: 700"));
    let r = pipeline(d, &["run", "study.yaml", "--stage", "fit", "--progress", "lines"]);
    assert_eq!(r.code, 4, "{}", r.all());
    let fit = r.stderr.lines().find(|l| l.starts_with("fit default")).unwrap();
    assert!(
        fit.contains("not run: filter default/cal is out of date and not in this run"),
        "{fit}"
    );
    assert!(
        !r.all().contains("FAILED") && !r.stdout.contains("skipped after a failure"),
        "{}",
        r.all()
    );
    assert!(
        r.stdout
            .contains("0 failed, 1 not run: an input out of date and not in this run"),
        "{}",
        r.stdout
    );
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/manifest.json")).unwrap()).unwrap();
    let entry = m["tasks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["label"] == "fit default")
        .unwrap();
    assert_eq!(entry["status"], "skipped", "{entry}");
}

#[test]
fn a_changed_parameter_reruns_what_it_feeds_and_says_why() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    study(d, CAL_VAL_A, |t| t);
    assert_eq!(pipeline(d, &["run", "study.yaml"]).code, 0);
    study(d, CAL_VAL_A, |t| t.replace("max_radius_mm: 750", "max_radius_mm: 700"));
    let runs = would_run(d);
    let labels: Vec<&str> = runs.iter().map(|r| r.0.as_str()).collect();
    // the variant's tasks, not the sessions' ingest or pairs
    assert_eq!(
        labels,
        [
            "filter default/cal",
            "filter default/val_a",
            "fit default",
            "apply default/cal",
            "apply default/val_a",
            "summarize default",
            "study_tables"
        ],
        "{runs:?}"
    );
    assert!(
        runs[0].1.starts_with("stages.filter.") && runs[0].1.ends_with(".max_radius_mm changed"),
        "{runs:?}"
    );
    let r = pipeline(d, &["run", "study.yaml", "--progress", "lines"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(
        r.stderr.contains("ingest cal                         reused"),
        "{}",
        r.stderr
    );
    assert!(r.stderr.contains("max_radius_mm changed]"), "{}", r.stderr);
    assert!(would_run(d).is_empty());
}

#[test]
fn adding_a_validation_session_reruns_only_its_tasks_and_the_summaries() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    study(d, CAL_VAL_A, |t| t);
    assert_eq!(pipeline(d, &["run", "study.yaml"]).code, 0);
    let more = format!("{CAL_VAL_A}  - {{id: val_b, role: validation, file: ../sample_sessions/val_b.log.zst}}\n");
    study(d, &more, |t| t);
    let runs = would_run(d);
    let labels: Vec<&str> = runs.iter().map(|r| r.0.as_str()).collect();
    assert_eq!(
        labels,
        [
            "ingest val_b",
            "pairs val_b",
            "filter default/val_b",
            "apply default/val_b",
            "summarize default",
            "study_tables"
        ],
        "{runs:?}"
    );
    assert_eq!(runs[0].1, "new");
    let r = pipeline(d, &["run", "study.yaml", "--progress", "lines"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(
        r.stderr.contains("fit default                        reused"),
        "{}",
        r.stderr
    );
}

#[test]
fn adding_a_calibration_session_refits_and_reapplies_only_what_the_model_feeds() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // two variants: each has its model, fed by every calibration session
    let sweep = |t: String| {
        t.replace(
            "\nstages:",
            "\nvariants:\n  - name: degree-3\n    set: {fit.degree: 3}\n  - name: degree-4\nstages:",
        )
    };
    study(d, CAL_VAL_A, sweep);
    let r = pipeline(d, &["run", "study.yaml"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let more =
        format!("{CAL_VAL_A}  - {{id: cal2, role: calibration, file: ../sample_sessions/cal_optical.log.zst}}\n");
    study(d, &more, sweep);
    let runs = would_run(d);
    let mut labels: Vec<&str> = runs.iter().map(|r| r.0.as_str()).collect();
    labels.sort();
    let mut want = vec!["ingest cal2", "pairs cal2", "study_tables"];
    for v in ["degree-3", "degree-4"] {
        for task in [
            format!("filter {v}/cal2"),
            format!("fit {v}"),
            format!("apply {v}/cal"),
            format!("apply {v}/cal2"),
            format!("apply {v}/val_a"),
            format!("summarize {v}"),
        ] {
            want.push(Box::leak(task.into_boxed_str()));
        }
    }
    want.sort();
    // not the other sessions' ingest, pairs or filters
    assert_eq!(labels, want, "{runs:?}");
    let why = |label: &str| runs.iter().find(|r| r.0 == label).unwrap().1.clone();
    assert_eq!(why("ingest cal2"), "new");
    assert_eq!(why("fit degree-4"), "filter degree-4/cal2 changed");
    let r = pipeline(d, &["run", "study.yaml"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(would_run(d).is_empty());
}

#[test]
fn inputs_are_compared_by_content_not_by_time() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let samples = repo().join("sample_sessions");
    std::fs::copy(samples.join("val_a.log.zst"), d.join("val.log.zst")).unwrap();
    let sessions = format!(
        "  - {{id: cal, role: calibration, file: ../sample_sessions/cal.log.zst}}\n  - {{id: val, role: validation, file: {}}}\n",
        d.join("val.log.zst").display()
    );
    study(d, &sessions, |t| t);
    assert_eq!(pipeline(d, &["run", "study.yaml"]).code, 0);
    // the same bytes written again (a new modification time): nothing to do
    std::fs::write(
        d.join("val.log.zst"),
        std::fs::read(samples.join("val_a.log.zst")).unwrap(),
    )
    .unwrap();
    assert!(would_run(d).is_empty(), "{:?}", would_run(d));
    // other bytes: the session's tasks and the summaries
    std::fs::copy(samples.join("val_b.log.zst"), d.join("val.log.zst")).unwrap();
    let runs = would_run(d);
    assert_eq!(
        runs[0],
        (
            "ingest val".to_string(),
            format!("input changed: {}", d.join("val.log.zst").display())
        ),
        "{runs:?}"
    );
    assert!(!runs.iter().any(|r| r.0 == "fit default"), "{runs:?}");
}

#[test]
fn force_and_force_stage_rerun_and_give_the_same_bytes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    study(d, CAL_VAL_A, |t| t);
    assert_eq!(pipeline(d, &["run", "study.yaml"]).code, 0);
    let before = tree(&d.join("out"));
    let r = pipeline(d, &["run", "study.yaml", "--force-stage", "fit", "--progress", "lines"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(r.stderr.contains("[forced]"), "{}", r.stderr);
    // the refit has the same key: what it feeds is still fresh
    assert!(r.stdout.contains("11 task(s) ok (10 reused)"), "{}", r.stdout);
    let r = pipeline(d, &["run", "study.yaml", "--force"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(r.stdout.contains("11 task(s) ok (0 reused)"), "{}", r.stdout);
    assert_eq!(before, tree(&d.join("out")));
}

#[test]
fn a_task_whose_output_was_removed_runs_again() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    study(d, CAL_VAL_A, |t| t);
    assert_eq!(pipeline(d, &["run", "study.yaml"]).code, 0);
    std::fs::remove_file(d.join("out/variants/default/model.json")).unwrap();
    let runs = would_run(d);
    assert_eq!(
        runs,
        [(
            "fit default".to_string(),
            "output missing: variants/default/model.json".to_string()
        )]
    );
    assert_eq!(pipeline(d, &["run", "study.yaml"]).code, 0);
    assert!(d.join("out/variants/default/model.json").exists());
}

/// Crash safety: a run killed in the middle of its K-th atomic write (its temporary
/// written and synced, not renamed: `PIPELINE_FAULT=commit@K:abort`, the process aborted
/// as by SIGKILL) and run again ends with exactly the outputs of a run never interrupted,
/// and no temporary file — for every K from the first write to the last.
#[test]
fn a_run_killed_at_any_moment_finishes_byte_identical_when_run_again() {
    use crate::util::{log_format, short_session, sim_session};
    use pipeline::config::raw::{RawFormat, RawLengthUnit};
    use pipeline::simulate::session::{Defects, Protocol};
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // a small study (a 30 s calibration sweep, a 5 s validation), so that a run per
    // commit stays quick
    let output = log_format(RawFormat::FastrakAscii, &[2, 4, 1], RawLengthUnit::Inch);
    let cal = Protocol::Validation { seconds: 30.0 };
    sim_session(
        &pipeline::simulate::session::Scene::default_scene(),
        d,
        "cal",
        cal,
        3,
        output,
        Defects::realistic(),
    );
    short_session(d, "val", 4);
    let sessions = "  - {id: cal, role: calibration, file: cal.log}\n  - {id: val, role: validation, file: val.log}\n";
    let file = crate::util::study(d, "study", sessions);
    assert!(file.ends_with("study.yaml"));
    let r = pipeline(d, &["run", "study.yaml", "--out", "clean", "--jobs", "1"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let clean = tree(&d.join("clean"));
    // every file of a run is committed once: outputs, stamps, the two manifest copies
    let commits = crate::util::all_files(&d.join("clean")).len();
    assert!(commits > 20, "{commits} files");
    for k in 1..=commits {
        let out = format!("killed{k}");
        let killed = std::process::Command::new(env!("CARGO_BIN_EXE_pipeline"))
            .args(["run", "study.yaml", "--out", &out, "--progress", "none", "--jobs", "1"])
            .env("PIPELINE_FAULT", format!("commit@{k}:abort"))
            .current_dir(d)
            .output()
            .unwrap();
        assert_eq!(killed.status.code(), None, "commit {k}: the run was not killed");
        // it died with k - 1 files committed, temporaries written (the ingest writes its
        // three tables at once) and its lock held
        let left = crate::util::all_files(&d.join(&out));
        let temporaries = left.keys().filter(|p| p.contains(".tmp-")).count();
        let listing = left.keys().collect::<Vec<_>>();
        assert!(temporaries >= 1, "commit {k}: {listing:?}");
        assert!(left.contains_key("run.lock"), "commit {k}");
        assert_eq!(left.len() - temporaries - 1, k - 1, "commit {k}: {listing:?}");
        let r = pipeline(d, &["run", "study.yaml", "--out", &out, "--progress", "lines"]);
        assert_eq!(r.code, 0, "after a kill at commit {k}: {}", r.all());
        assert!(r.stderr.contains("took over the lock"), "commit {k}: {}", r.stderr);
        let swept = format!("removed {temporaries} temporary file(s)");
        assert!(r.stderr.contains(&swept), "commit {k}: {}", r.stderr);
        assert_eq!(tree(&d.join(&out)), clean, "after a kill at commit {k}");
        crate::util::assert_no_temporaries(&d.join(&out));
    }
}

/// The cluster's order of work, on one machine: the per-session tasks in shards running at
/// once, the fit once, the applies in shards, the summaries once. The outputs are those
/// of a plain run.
#[test]
fn shards_then_the_fit_then_shards_then_the_summaries_equal_a_plain_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let four = format!(
        "{CAL_VAL_A}  - {{id: val_b, role: validation, file: ../sample_sessions/val_b.log.zst}}\n  - {{id: val_cm, role: validation, file: ../sample_sessions/val_cm.log.zst, tracker: {{output_list: [0, 2, 0, 0, 11, 1], units: cm}}}}\n"
    );
    study(d, &four, |t| t);
    let r = pipeline(d, &["run", "study.yaml", "--out", "plain"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let shards = |stages: &[&str]| {
        let children: Vec<_> = (0..3)
            .map(|i| {
                let mut args = vec!["run".to_string(), "study.yaml".into(), "--out".into(), "sharded".into()];
                args.extend(["--shard".into(), format!("{i}/3")]);
                for s in stages {
                    args.extend(["--stage".into(), s.to_string()]);
                }
                std::process::Command::new(env!("CARGO_BIN_EXE_pipeline"))
                    .args(&args)
                    .current_dir(d)
                    .output()
            })
            .collect();
        for c in children {
            let c = c.unwrap();
            assert!(c.status.success(), "{}", String::from_utf8_lossy(&c.stderr));
        }
    };
    shards(&["ingest", "pairs", "filter"]);
    let r = pipeline(d, &["run", "study.yaml", "--out", "sharded", "--stage", "fit"]);
    assert_eq!(r.code, 0, "{}", r.all());
    shards(&["apply"]);
    let r = pipeline(
        d,
        &[
            "run",
            "study.yaml",
            "--out",
            "sharded",
            "--stage",
            "summarize",
            "--stage",
            "study_tables",
        ],
    );
    assert_eq!(r.code, 0, "{}", r.all());
    // every task was done once: the last run reused all but the two summaries
    assert!(r.stdout.contains("19 task(s) ok (17 reused)"), "{}", r.stdout);
    let mut sharded = tree(&d.join("sharded"));
    sharded.retain(|k, _| !k.starts_with("manifest."));
    assert_eq!(sharded, tree(&d.join("plain")));
    // a stage whose inputs are not there yet is left, and says why
    let r = pipeline(
        d,
        &[
            "run",
            "study.yaml",
            "--out",
            "other",
            "--stage",
            "apply",
            "--progress",
            "lines",
        ],
    );
    assert_eq!(r.code, 4, "{}", r.all());
    assert!(
        r.stderr
            .contains("fit default                        not in this run (new)"),
        "{}",
        r.stderr
    );
}

/// `pipeline slurm`'s script, submitted to a stand-in for `sbatch` that runs each job at
/// once (so `afterok` holds) and an array's tasks side by side: the outputs are those of a
/// plain run. (Slurm itself is not installed here: see ARCHITECTURE.md.)
#[test]
fn the_slurm_script_run_by_a_stand_in_sbatch_gives_the_plain_outputs() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let four = format!("{CAL_VAL_A}  - {{id: val_b, role: validation, file: ../sample_sessions/val_b.log.zst}}\n");
    let file = study(d, &four, |t| t);
    // the jobs name the study by its absolute path, and provenance records the name
    let r = pipeline(d, &["run", file.to_str().unwrap(), "--out", "plain"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let r = pipeline(
        d,
        &[
            "slurm",
            "study.yaml",
            "--out",
            "cluster",
            "--max-array",
            "2",
            "--script",
            "submit.sh",
            "--sbatch-arg=--time=0:10:00",
        ],
    );
    assert_eq!(r.code, 0, "{}", r.all());
    let bin = d.join("bin");
    std::fs::create_dir_all(&bin).unwrap();
    let fake = r#"#!/usr/bin/env bash
set -u
wrap=""; array=""
for a in "$@"; do case "$a" in --wrap=*) wrap="${a#--wrap=}";; --array=*) array="${a#--array=}";; esac; done
echo "$*" >> "$SBATCH_LOG"
if [ -n "$array" ]; then
  pids=()
  for i in $(seq "${array%-*}" "${array#*-}"); do
    SLURM_ARRAY_TASK_ID=$i SLURM_CPUS_PER_TASK=1 sh -c "$wrap" >> "$SBATCH_LOG.out" 2>&1 & pids+=($!)
  done
  for p in "${pids[@]}"; do wait "$p" || exit 1; done
else
  SLURM_CPUS_PER_TASK=1 sh -c "$wrap" >> "$SBATCH_LOG.out" 2>&1 || exit 1
fi
n=$(wc -l < "$SBATCH_LOG"); echo "100$n"
"#;
    std::fs::write(bin.join("sbatch"), fake).unwrap();
    use std::os::unix::fs::PermissionsExt;
    std::fs::set_permissions(bin.join("sbatch"), std::fs::Permissions::from_mode(0o755)).unwrap();
    let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default());
    let o = std::process::Command::new("bash")
        .arg("submit.sh")
        .current_dir(d)
        .env("PATH", path)
        .env("SBATCH_LOG", d.join("sbatch.log"))
        .output()
        .unwrap();
    let log = std::fs::read_to_string(d.join("sbatch.log")).unwrap_or_default();
    let out = std::fs::read_to_string(d.join("sbatch.log.out")).unwrap_or_default();
    assert!(
        o.status.success(),
        "{}\n{log}\n{out}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(String::from_utf8_lossy(&o.stdout).contains("submitted: prep 1001, fit 1002, apply 1003, summary 1004"));
    // two arrays of two shards (three sessions, arrays capped at 2), each job after the last
    assert_eq!(log.matches("--array=0-1").count(), 2, "{log}");
    for dep in ["afterok:1001", "afterok:1002", "afterok:1003"] {
        assert!(log.contains(dep), "{log}");
    }
    assert!(
        log.contains("--time=0:10:00") && log.contains("--cpus-per-task=2"),
        "{log}"
    );
    let mut cluster = tree(&d.join("cluster"));
    cluster.retain(|k, _| !k.starts_with("manifest."));
    let plain = tree(&d.join("plain"));
    let differ: Vec<&String> = cluster
        .keys()
        .chain(plain.keys())
        .filter(|k| cluster.get(*k) != plain.get(*k))
        .collect();
    assert!(differ.is_empty(), "{differ:?}\n{out}");
}
