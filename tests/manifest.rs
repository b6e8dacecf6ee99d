//! The run manifest, `pipeline status` and the run lock (issue 6, first part).

use crate::util::{pipeline, short_session, study};

#[test]
fn every_run_writes_a_manifest_that_status_reads() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    short_session(d, "good", 3);
    std::fs::write(d.join("bad.log"), "not a fastrak log\n").unwrap();
    study(
        d,
        "m",
        "  - {id: good, role: measurement, file: good.log}\n  - {id: bad, role: measurement, file: bad.log}\n",
    );
    let r = pipeline(d, &["run", "m.yaml", "--progress", "none"]);
    assert_eq!(r.code, 4, "{}", r.all());
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/manifest.json")).unwrap()).unwrap();
    assert_eq!(m["study"], "m");
    let tasks = m["tasks"].as_array().unwrap();
    let status = |label: &str| tasks.iter().find(|t| t["label"] == label).map(|t| t["status"].clone());
    assert_eq!(status("ingest good"), Some("ran".into()));
    assert_eq!(status("ingest bad"), Some("failed".into()));
    let bad = tasks.iter().find(|t| t["label"] == "ingest bad").unwrap();
    assert!(bad["error"].as_str().unwrap().contains("bad.log"), "{bad}");
    assert_eq!(std::fs::read_dir(d.join("out/runs")).unwrap().count(), 1);
    assert!(!d.join("out/run.lock").exists(), "the lock is released");
    let s = pipeline(d, &["status", "m.yaml"]);
    assert_eq!(s.code, 4, "{}", s.all());
    assert!(
        s.stdout.contains("1 ran, 0 reused, 1 failed") && s.stdout.contains("FAILED ingest bad:"),
        "{}",
        s.stdout
    );
    // a second run adds a manifest; a held lock refuses a third
    assert_eq!(pipeline(d, &["run", "m.yaml", "--progress", "none"]).code, 4);
    assert_eq!(std::fs::read_dir(d.join("out/runs")).unwrap().count(), 2);
    let held = pipeline::run::lock::lock(&d.join("out"), None).unwrap();
    let r = pipeline(d, &["run", "m.yaml", "--progress", "none"]);
    assert_eq!(r.code, 1, "{}", r.all());
    assert!(
        r.stderr.contains("another run holds") && r.stderr.contains("run.lock"),
        "{}",
        r.stderr
    );
    drop(held);
    let none = pipeline(d, &["status", "--out", "elsewhere"]);
    assert_eq!(none.code, 1);
    assert!(none.stderr.contains("has the study been run"), "{}", none.stderr);
}
