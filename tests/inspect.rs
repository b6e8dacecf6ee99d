//! `pipeline inspect` on raw logs and on our Parquet files.

use crate::util::{pipeline, repo, short_session};

#[test]
fn raw_log_with_a_guessed_output_list() {
    let dir = tempfile::tempdir().unwrap();
    let line = b"01   -24.74  14.23  16.78   0.5225-0.7601-0.2656 0.2805\r\n";
    let mut log = line.repeat(30);
    log.extend_from_slice(b"01   -24.29   57\r\n21 reply\r\n");
    log.extend_from_slice(&line[..30]);
    std::fs::write(dir.path().join("x.raw"), &log).unwrap();
    let r = pipeline(dir.path(), &["inspect", "x.raw", "--units", "cm"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let o = &r.stdout;
    for needle in [
        "output list: [0, 2, 0, 0, 11, 1] (guessed from the most common record length, 55 bytes",
        "stations [1], units cm",
        "records: 30",
        "station 1: 30 records, nominal 120.00 Hz; x [-247.4, -247.4]",
        "wrong_length               1  [31]",
        "reply_record               1  [32]",
        "truncated_last_line        1  [33]",
    ] {
        assert!(o.contains(needle), "missing {needle:?} in:\n{o}");
    }
}

#[test]
fn sample_log_and_parquet_outputs() {
    let r = pipeline(&repo(), &["inspect", "sample_sessions/val_a.log.zst"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(
        r.stdout.contains("compression zstd") && r.stdout.contains("stations [1, 2, 3, 4]"),
        "{}",
        r.stdout
    );
    assert!(r.stdout.contains("nominal 30.00 Hz"), "{}", r.stdout);
    let dir = tempfile::tempdir().unwrap();
    short_session(dir.path(), "s", 4);
    crate::util::study(dir.path(), "i", "  - {id: s, role: measurement, file: s.log}\n");
    assert_eq!(pipeline(dir.path(), &["run", "i.yaml", "--progress", "none"]).code, 0);
    let r = pipeline(dir.path(), &["inspect", "out/sessions/s/records.parquet"]);
    assert_eq!(r.code, 0, "{}", r.all());
    for needle in [
        "table: records (contract version 2)",
        "x_mm [mm]: f64",
        "pipeline.source.blake3:",
        "station 4:",
        "observed rate 30.00 Hz",
    ] {
        assert!(r.stdout.contains(needle), "missing {needle:?} in:\n{}", r.stdout);
    }
    let r = pipeline(dir.path(), &["inspect", "out/sessions/s/diagnostics.parquet"]);
    assert!(r.stdout.contains("by reason: {"), "{}", r.stdout);
}

#[test]
fn optical_recordings_are_described() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("trial.csv");
    std::fs::write(
        &p,
        "Trajectories,,,,,,,,\n100,,,,,,,,\n,,obj:m1,,,obj:m2,,,\nFrame,Sub Frame,X,Y,Z,X,Y,Z\n,,mm,mm,mm,mm,mm,mm\n1,0,1,2,3,4,5,6\n2,0,,,,4.5,5,6\n",
    )
    .unwrap();
    let r = crate::util::pipeline(dir.path(), &["inspect", "trial.csv"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(r.stdout.contains("2 markers, 2 frames at 100 Hz"), "{}", r.stdout);
    assert!(
        r.stdout.lines().any(|l| l.starts_with("obj:m1") && l.contains(" 1 ")),
        "{}",
        r.stdout
    );
    std::fs::write(&p, "Trajectories\nfast\n").unwrap();
    let r = crate::util::pipeline(dir.path(), &["inspect", "trial.csv"]);
    assert_ne!(r.code, 0);
    assert!(
        r.stderr
            .contains("trial.csv: line 2: expected the section's rate in Hz"),
        "{}",
        r.stderr
    );
}
