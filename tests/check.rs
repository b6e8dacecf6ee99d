//! `pipeline check`: every problem reported at once, each with file:line:column, the YAML
//! path, what was found and what was expected; exit codes.

use crate::util::{pipeline, repo, short_session, study};

#[test]
fn default_study_is_clean() {
    let r = pipeline(&repo(), &["check"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(
        r.stdout.contains("4 session(s)") && r.stdout.contains("val_cm") && r.stdout.ends_with("ok\n"),
        "{}",
        r.stdout
    );
}

#[test]
fn structural_problems_are_all_reported_with_their_place() {
    let dir = tempfile::tempdir().unwrap();
    let text = "\
version: 1
name: bad
tracker:
  format: fastrak_ascii
  stations: [1, 2]
  units: in
  rate_hz: fast
object:
  stations:
    - {station: 1, position_mm: [0, 0, 0], euler_deg: [0, 0, 0]}
    - {station: 2, position_mm: [200, 0], euler_deg: [0, 0, 0]}
sessions:
  - id: a
    role: calib
    file: a.log
  - id: b
    file: b.log
stages:
  ingest:
    resplit_fused: true
";
    let p = dir.path().join("bad.yaml");
    std::fs::write(&p, text).unwrap();
    let r = pipeline(dir.path(), &["check", "bad.yaml"]);
    assert_eq!(r.code, 3, "{}", r.all());
    let e = &r.stderr;
    for needle in [
        "bad.yaml:7:12: error: tracker.rate_hz: expected a number",
        "found:    \"fast\"",
        "bad.yaml:11:33: error: object.stations[1].position_mm: wrong number of items",
        "expected: 3 items",
        "bad.yaml:14:11: error: sessions[0].role: unknown value",
        "did you mean \"calibration\"?",
        "bad.yaml:16:5: error: sessions[1].role: missing required key \"role\"",
        "bad.yaml:20:5: error: stages.ingest.resplit_fused: unknown key \"resplit_fused\"",
        "did you mean \"resplit_fused_lines\"?",
        "5 problem(s)",
    ] {
        assert!(e.contains(needle), "missing {needle:?} in:\n{e}");
    }
}

#[test]
fn semantic_problems_are_all_reported() {
    let dir = tempfile::tempdir().unwrap();
    short_session(dir.path(), "a", 1);
    let text = "\
version: 1
name: sem
tracker:
  format: fastrak_ascii
  stations: [1, 2, 5]
  output_list: [2, 9, 1]
object:
  stations:
    - {station: 1, position_mm: [0, 0, 0], euler_deg: [0, 0, 0]}
    - {station: 3, position_mm: [200, 0, 0], quaternion_wxyz: [0.5, 0.5, 0.5, 0.2]}
sessions:
  - {id: a, role: calibration, file: a.log}
  - {id: a, role: validation, file: a.log}
  - {id: 'bad id', role: validation, file: a.log}
";
    std::fs::write(dir.path().join("sem.yaml"), text).unwrap();
    let r = pipeline(dir.path(), &["check", "sem.yaml"]);
    assert_eq!(r.code, 3, "{}", r.all());
    let e = &r.stderr;
    for needle in [
        "sem.yaml:5:20: error: tracker.stations[2]: not a FASTRAK station",
        "sem.yaml:4:3: error: tracker.units: units are required for FASTRAK logs",
        "sem.yaml:6:16: error: tracker.output_list: item 9 is not a FASTRAK output item",
        "object.stations[1].station: the object's station is not active",
        "object.stations[1].quaternion_wxyz: not a unit quaternion",
        "sem.yaml:13:10: error: sessions[1].id: session id \"a\" is used twice",
        "sessions[2].id: not a valid session id",
    ] {
        assert!(e.contains(needle), "missing {needle:?} in:\n{e}");
    }
}

#[test]
fn yaml_syntax_error_has_its_position() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("s.yaml"), "version: 1\nname: [unclosed\ntracker: x\n").unwrap();
    let r = pipeline(dir.path(), &["check", "s.yaml"]);
    assert_eq!(r.code, 3, "{}", r.all());
    assert!(
        r.stderr.contains("s.yaml:") && r.stderr.contains("YAML syntax"),
        "{}",
        r.stderr
    );
}

#[test]
fn missing_study_file_and_bad_usage() {
    let dir = tempfile::tempdir().unwrap();
    let r = pipeline(dir.path(), &["check", "nope.yaml"]);
    assert_eq!(r.code, 1, "{}", r.all());
    assert!(
        r.stderr.contains("cannot read the study file nope.yaml"),
        "{}",
        r.stderr
    );
    let r = pipeline(dir.path(), &["run", "--frobnicate"]);
    assert_eq!(r.code, 2, "{}", r.all());
}

#[test]
fn missing_files_fail_check_but_only_their_session_in_run() {
    let dir = tempfile::tempdir().unwrap();
    short_session(dir.path(), "good", 3);
    study(
        dir.path(),
        "s",
        "  - {id: good, role: measurement, file: good.log}\n  - {id: gone, role: measurement, file: gone.log}\n  - {glob: 'raw/*.log', role: measurement}\n",
    );
    let r = pipeline(dir.path(), &["check", "s.yaml"]);
    assert_eq!(r.code, 3, "{}", r.all());
    assert!(
        r.stderr.contains("sessions[1].file: raw file not found"),
        "{}",
        r.stderr
    );
    assert!(
        r.stderr.contains("sessions[2].glob: the glob matches no file"),
        "{}",
        r.stderr
    );
    let r = pipeline(dir.path(), &["run", "s.yaml", "--progress", "lines"]);
    assert_eq!(r.code, 4, "{}", r.all());
    assert!(
        r.stdout.contains("FAILED ingest gone") && r.stdout.contains("gone.log: cannot read the raw file"),
        "{}",
        r.stdout
    );
    assert!(dir.path().join("out/sessions/good/records.parquet").is_file());
    assert!(!dir.path().join("out/sessions/gone").exists());
}

/// One pass: the semantic problems of what the structure allows to check are reported
/// with the structural ones, not on the next try.
#[test]
fn structural_and_semantic_problems_are_reported_in_one_pass() {
    let dir = tempfile::tempdir().unwrap();
    short_session(dir.path(), "a", 1);
    let text = "\
version: 1
name: both
tracker:
  format: fastrak_ascii
  stations: [1, 2, 3, 4]
  units: mm
sessions:
  - {id: a, role: calibration, file: a.log}
stages:
  ingest:
    resplit_fused: true
  fit:
    degree: 9
    nuisance_degree: 0
  summarize:
    bin_mm: wide
";
    std::fs::write(dir.path().join("both.yaml"), text).unwrap();
    let r = pipeline(dir.path(), &["check", "both.yaml"]);
    assert_eq!(r.code, 3, "{}", r.all());
    let e = &r.stderr;
    for needle in [
        // structural
        "both.yaml:11:5: error: stages.ingest.resplit_fused: unknown key",
        "both.yaml:16:13: error: stages.summarize.bin_mm: expected a number",
        // semantic, in the same pass
        "both.yaml:13:13: error: stages.fit.degree: unsupported degree",
        "both.yaml:14:22: error: stages.fit.nuisance_degree: unsupported degree",
        "error: object: calibration and validation sessions need the calibration object",
        "both.yaml:6:10: error: tracker.units: a FASTRAK log records inches or centimetres, nothing else",
        "6 problem(s)",
    ] {
        assert!(e.contains(needle), "missing {needle:?} in:\n{e}");
    }
    // the wrong bin width was left out, not checked again as its default
    assert!(!e.contains("bin_mm: must be positive"), "{e}");
    // fixed, the study is clean
    let fixed = text
        .replace("units: mm", "units: in")
        .replace("    resplit_fused: true\n", "    resplit_fused_lines: true\n")
        .replace("degree: 9", "degree: 4")
        .replace("nuisance_degree: 0", "nuisance_degree: 5")
        .replace("bin_mm: wide", "bin_mm: 100")
        + &pipeline::simulate::session::tetrahedron_yaml(200.0);
    std::fs::write(dir.path().join("both.yaml"), fixed).unwrap();
    let r = pipeline(dir.path(), &["check", "both.yaml"]);
    assert_eq!(r.code, 0, "{}", r.all());
}
