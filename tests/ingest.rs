//! `pipeline run` with the ingest stage: the default study, determinism across thread
//! counts, every bad-input case, compressed inputs, the three formats, and agreement with
//! the simulator's ground truth.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use pipeline::common::columns::ColumnData;
use pipeline::common::geometry::{angle_deg, quat_wxyz};
use pipeline::config::raw::{RawFormat, RawLengthUnit};
use pipeline::io::parquet::read::read_table;
use pipeline::simulate::session::{Defects, Protocol, Scene};

use crate::util::{
    all_files, assert_no_temporaries, log_format, pipeline, repo, short_session, sim_session, study, tree,
};

fn f64s(t: &pipeline::common::columns::NamedTable, c: &str) -> Vec<f64> {
    match t.column(c) {
        Some(ColumnData::F64(v)) => v.clone(),
        other => panic!("{c}: {other:?}"),
    }
}

fn u64s(t: &pipeline::common::columns::NamedTable, c: &str) -> Vec<u64> {
    match t.column(c) {
        Some(ColumnData::U64(v)) => v.clone(),
        other => panic!("{c}: {other:?}"),
    }
}

#[test]
fn default_study_runs_on_the_sample_sessions() {
    let out = tempfile::tempdir().unwrap();
    let r = pipeline(
        &repo(),
        &["run", "--out", out.path().to_str().unwrap(), "--progress", "lines"],
    );
    assert_eq!(r.code, 0, "{}", r.all());
    for s in ["cal", "val_a", "val_b", "val_cm"] {
        for f in [
            "records.parquet",
            "frames.parquet",
            "diagnostics.parquet",
            "aligned-interpolate.parquet",
            "pair-errors-interpolate.parquet",
        ] {
            assert!(out.path().join("sessions").join(s).join(f).is_file(), "{s}/{f}");
        }
        for f in [
            "selection.parquet",
            "filter.json",
            "corrected.parquet",
            "pairs.parquet",
            "apply.json",
        ] {
            assert!(
                out.path().join("variants/default/sessions").join(s).join(f).is_file(),
                "{s}/{f}"
            );
        }
        assert!(r.stderr.contains(&format!("ingest {s}")), "{}", r.stderr);
    }
    for f in [
        "model.json",
        "summary.parquet",
        "summary.csv",
        "summary.md",
        "summary.tex",
    ] {
        assert!(out.path().join("variants/default").join(f).is_file(), "{f}");
    }
    for f in ["variants.parquet", "variants.csv", "study.md", "study.tex"] {
        assert!(out.path().join("study").join(f).is_file(), "{f}");
    }
    // 4 ingest, 4 pairs, 4 filter, 1 fit, 4 apply, 1 summarize, 1 study tables
    assert!(r.stdout.contains("19 task(s) ok (0 reused), 0 failed"), "{}", r.stdout);
    let frames = read_table(&out.path().join("sessions/cal/frames.parquet")).unwrap();
    assert!(frames.table.rows() > 23_000, "{}", frames.table.rows());
}

#[test]
fn one_or_two_threads_give_the_same_bytes() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let ra = pipeline(
        &repo(),
        &[
            "run",
            "--jobs",
            "1",
            "--out",
            a.path().to_str().unwrap(),
            "--progress",
            "none",
        ],
    );
    let rb = pipeline(
        &repo(),
        &[
            "run",
            "--jobs",
            "2",
            "--out",
            b.path().to_str().unwrap(),
            "--progress",
            "none",
        ],
    );
    assert_eq!((ra.code, rb.code), (0, 0), "{}\n{}", ra.all(), rb.all());
    let (ta, tb) = (tree(a.path()), tree(b.path()));
    assert!(
        ta.len() > 40
            && ta.keys().any(|k| k.ends_with("model.json"))
            && ta.keys().any(|k| k.ends_with("figures/frames-cal.png"))
            && ta.keys().any(|k| k.ends_with("study/study.tex")),
        "{:?}",
        ta.keys()
    );
    assert_eq!(ta.keys().collect::<Vec<_>>(), tb.keys().collect::<Vec<_>>());
    for (k, v) in &ta {
        assert!(v == &tb[k], "{k} differs between --jobs 1 and --jobs 2");
    }
    // the stamps too: each task's outputs are recorded on its own thread, whatever the
    // threads that drew them (the summaries' figures, drawn in parallel, were missing from
    // their stamp at --jobs 2)
    let stamps = |d: &Path| all_files(&d.join("stamps"));
    let (sa, sb) = (stamps(a.path()), stamps(b.path()));
    assert_eq!(sa.keys().collect::<Vec<_>>(), sb.keys().collect::<Vec<_>>());
    for (k, v) in &sa {
        assert!(v == &sb[k], "stamps/{k} differs between --jobs 1 and --jobs 2");
    }
    let summarize = String::from_utf8(sb["summarize.default.json"].clone()).unwrap();
    for figure in tb.keys().filter(|k| k.starts_with("variants/default/figures/")) {
        assert!(
            summarize.contains(&format!("\"{figure}\"")),
            "{figure} is not in the summaries' stamp"
        );
    }
}

/// A log in which every line has 55 bytes (the boardLab list) while the study says 2,4,1.
fn wrong_list_log(dir: &Path) {
    let line = b"01   -24.74  14.23  16.78   0.5225-0.7601-0.2656 0.2805\r\n";
    std::fs::write(dir.join("wronglist.log"), line.repeat(200)).unwrap();
}

#[test]
fn bad_inputs_fail_alone_with_clear_errors_and_leave_nothing_behind() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    short_session(d, "good", 1);
    std::fs::write(d.join("empty.log"), b"").unwrap();
    wrong_list_log(d);
    // a binary log in an ASCII session
    sim_session(
        &Scene::default_scene(),
        d,
        "binary",
        Protocol::Validation { seconds: 2.0 },
        2,
        log_format(RawFormat::FastrakBinary, &[2, 11, 0], RawLengthUnit::Inch),
        Defects::none(),
    );
    // station 4 never appears: keep stations 1-3 of a real session
    let good = std::fs::read_to_string(d.join("good.log")).unwrap();
    let no4: String = good
        .lines()
        .filter(|l| !l.starts_with("04"))
        .map(|l| format!("{l}\n"))
        .collect();
    std::fs::write(d.join("nostation4.log"), no4).unwrap();
    study(
        d,
        "bad",
        "  - {id: good, role: measurement, file: good.log}
  - {id: missing, role: measurement, file: missing.log}
  - {id: empty, role: measurement, file: empty.log}
  - {id: wronglist, role: measurement, file: wronglist.log}
  - {id: binary, role: measurement, file: binary.bin}
  - {id: nostation4, role: measurement, file: nostation4.log}
",
    );
    let r = pipeline(d, &["run", "bad.yaml", "--progress", "lines"]);
    assert_eq!(r.code, 4, "{}", r.all());
    let out = &r.stdout;
    let expect = [
        ("missing", "missing.log: cannot read the raw file"),
        ("empty", "empty.log: the file is empty"),
        (
            "wronglist",
            "no line has the length the output list implies (station 1: 45 bytes for list [2,4,1]",
        ),
        (
            "wronglist",
            "lengths seen: 55 bytes ×200. Check tracker.output_list (and tracker.units); a 55-byte record matches output list [0, 2, 0, 0, 11, 1]",
        ),
        (
            "binary",
            "binary.bin: no record could be read (the file holds binary data, not ASCII records: is it a FASTRAK binary log (tracker.format: fastrak_binary)?)",
        ),
        (
            "nostation4",
            "nostation4.log: station 4 has no record in the log (records per station: 1: ",
        ),
    ];
    for (id, msg) in expect {
        assert!(
            out.contains(&format!("FAILED ingest {id}: ")),
            "{id} not reported failed:\n{out}"
        );
        assert!(out.contains(msg), "missing {msg:?} in:\n{out}");
    }
    assert!(out.contains("1 task(s) ok (0 reused), 5 failed"), "{out}");
    let files = tree(&d.join("out"));
    let sessions: std::collections::BTreeSet<&str> = files.keys().map(|k| k.split('/').nth(1).unwrap()).collect();
    assert_eq!(
        sessions.into_iter().collect::<Vec<_>>(),
        vec!["good"],
        "only the good session has outputs"
    );
    assert_no_temporaries(&d.join("out"));
}

#[test]
fn compressed_inputs_read_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let log = short_session(d, "plain", 7);
    let bytes = std::fs::read(&log).unwrap();
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    gz.write_all(&bytes).unwrap();
    std::fs::write(d.join("gz.log.gz"), gz.finish().unwrap()).unwrap();
    std::fs::write(d.join("zst.log.zst"), zstd::encode_all(&bytes[..], 3).unwrap()).unwrap();
    study(
        d,
        "c",
        "  - {id: plain, role: measurement, file: plain.log}\n  - {id: gz, role: measurement, file: gz.log.gz}\n  - {id: zst, role: measurement, file: zst.log.zst}\n",
    );
    let r = pipeline(d, &["run", "c.yaml", "--progress", "none"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let read = |id: &str| read_table(&d.join("out/sessions").join(id).join("records.parquet")).unwrap();
    let (p, g, z) = (read("plain"), read("gz"), read("zst"));
    for c in ["x_mm", "y_mm", "z_mm", "qw", "qx", "time_s"] {
        assert_eq!(f64s(&p, c), f64s(&g, c), "{c}");
        assert_eq!(f64s(&p, c), f64s(&z, c), "{c}");
    }
    assert_eq!(g.metadata["pipeline.source.compression"], "gzip");
    assert_eq!(z.metadata["pipeline.source.compression"], "zstd");
    assert_eq!(p.metadata["pipeline.source.bytes"], bytes.len().to_string());
    assert_eq!(
        p.metadata["pipeline.source.blake3"],
        blake3::hash(&bytes).to_hex().to_string()
    );
}

/// Simulates one session in two formats/lists and ingests both.
fn two_ways(
    list_a: (&[u16], RawFormat),
    list_b: (&[u16], RawFormat),
    units: RawLengthUnit,
) -> (tempfile::TempDir, [pipeline::common::columns::NamedTable; 2]) {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let proto = Protocol::Validation { seconds: 6.0 };
    let a = sim_session(
        &Scene::default_scene(),
        d,
        "a",
        proto.clone(),
        11,
        log_format(list_a.1, list_a.0, units),
        Defects::none(),
    );
    let b = sim_session(
        &Scene::default_scene(),
        d,
        "b",
        proto,
        11,
        log_format(list_b.1, list_b.0, units),
        Defects::none(),
    );
    let fmt = |f: RawFormat| f.name();
    let lst = |l: &[u16]| l.iter().map(|c| c.to_string()).collect::<Vec<_>>().join(", ");
    let u = units.name();
    study(
        d,
        "w",
        &format!(
            "  - {{id: a, role: measurement, file: {}, tracker: {{format: {}, output_list: [{}], units: {u}}}}}\n  - {{id: b, role: measurement, file: {}, tracker: {{format: {}, output_list: [{}], units: {u}}}}}\n",
            a.file_name().unwrap().to_string_lossy(),
            fmt(list_a.1),
            lst(list_a.0),
            b.file_name().unwrap().to_string_lossy(),
            fmt(list_b.1),
            lst(list_b.0),
        ),
    );
    let r = pipeline(d, &["run", "w.yaml", "--progress", "none"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let read = |id: &str| read_table(&d.join("out/sessions").join(id).join("records.parquet")).unwrap();
    let t = [read("a"), read("b")];
    (dir, t)
}

fn max_angle(a: &pipeline::common::columns::NamedTable, b: &pipeline::common::columns::NamedTable) -> f64 {
    let q = |t: &pipeline::common::columns::NamedTable| [f64s(t, "qw"), f64s(t, "qx"), f64s(t, "qy"), f64s(t, "qz")];
    let (qa, qb) = (q(a), q(b));
    (0..qa[0].len())
        .map(|i| {
            let x = quat_wxyz(qa[0][i], qa[1][i], qa[2][i], qa[3][i]).unwrap();
            let y = quat_wxyz(qb[0][i], qb[1][i], qb[2][i], qb[3][i]).unwrap();
            angle_deg(&(x.inverse() * y))
        })
        .fold(0.0, f64::max)
}

#[test]
fn euler_angles_convert_to_the_quaternion_of_the_same_pose() {
    // the same simulated poses written as Euler angles (2,4,1) and as quaternions (2,11,1)
    let (_d, [e, q]) = two_ways(
        (&[2, 4, 1], RawFormat::FastrakAscii),
        (&[2, 11, 1], RawFormat::FastrakAscii),
        RawLengthUnit::Inch,
    );
    assert_eq!(e.table.rows(), q.table.rows());
    // 0.01° Euler resolution and 4-decimal quaternions: agreement within 0.03°
    let worst = max_angle(&e, &q);
    assert!(worst < 0.03, "largest disagreement {worst}°");
    assert_eq!(f64s(&e, "x_mm"), f64s(&q, "x_mm"));
}

#[test]
fn binary_records_match_ascii_ones() {
    // VRPN's binary list 2,11,0 against ASCII 2,11,1, in centimetres
    let (_d, [b, a]) = two_ways(
        (&[2, 11, 0], RawFormat::FastrakBinary),
        (&[2, 11, 1], RawFormat::FastrakAscii),
        RawLengthUnit::Centimetre,
    );
    assert_eq!(b.table.rows(), a.table.rows());
    let (xb, xa) = (f64s(&b, "x_mm"), f64s(&a, "x_mm"));
    let worst = xb.iter().zip(&xa).map(|(p, q)| (p - q).abs()).fold(0.0, f64::max);
    assert!(worst <= 0.05 + 1e-9, "{worst} mm (ASCII resolution 0.01 cm)");
    assert!(max_angle(&b, &a) < 0.02);
    assert_eq!(u64s(&b, "line"), vec![0; xb.len()], "binary records have no line");
}

#[test]
fn records_agree_with_the_ground_truth() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    sim_session(
        &Scene::default_scene(),
        d,
        "s",
        Protocol::Validation { seconds: 30.0 },
        5,
        log_format(RawFormat::FastrakAscii, &[2, 4, 1], RawLengthUnit::Inch),
        Defects {
            drop_rate: 0.003,
            lost_bytes_rate: 0.003,
            fuse_rate: 0.002,
            truncate_last: true,
        },
    );
    study(d, "t", "  - {id: s, role: measurement, file: s.log}\n");
    let r = pipeline(d, &["run", "t.yaml", "--progress", "none"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let truth = read_table(&d.join("s.truth.parquet")).unwrap();
    let fates = match truth.column("fate") {
        Some(ColumnData::Str(v)) => v.clone(),
        _ => unreachable!(),
    };
    let mut count: BTreeMap<&str, usize> = BTreeMap::new();
    for f in &fates {
        *count.entry(f.as_str()).or_default() += 1;
    }
    let recs = read_table(&d.join("out/sessions/s/records.parquet")).unwrap();
    let diags = read_table(&d.join("out/sessions/s/diagnostics.parquet")).unwrap();
    let reasons = match diags.column("reason") {
        Some(ColumnData::Str(v)) => v.clone(),
        _ => unreachable!(),
    };
    let n = |r: &str| reasons.iter().filter(|x| *x == r).count();
    // every written record is read; fused records are re-split (both halves valid)
    assert_eq!(
        recs.table.rows(),
        count["written"] + count.get("fused").copied().unwrap_or(0)
    );
    assert_eq!(n("wrong_length"), count["lost_bytes"]);
    assert_eq!(n("fused_resplit"), count.get("fused").copied().unwrap_or(0));
    assert_eq!(n("truncated_last_line"), 1);
    assert!(count["dropped"] > 0 && count["lost_bytes"] > 0);
    // each record joins its simulated record by (cycle, station): the logged position is
    // the distorted one plus 0.8 mm RMS noise (and rare spikes), to 0.01 in
    let tc = u64s(&truth, "cycle");
    let ts = match truth.column("station") {
        Some(ColumnData::U8(v)) => v.clone(),
        _ => unreachable!(),
    };
    let ideal: BTreeMap<(u64, u8), [f64; 3]> = (0..tc.len())
        .map(|i| {
            (
                (tc[i], ts[i]),
                [
                    f64s(&truth, "ideal_x_mm")[i],
                    f64s(&truth, "ideal_y_mm")[i],
                    f64s(&truth, "ideal_z_mm")[i],
                ],
            )
        })
        .collect();
    let (rc, rs) = (
        u64s(&recs, "cycle"),
        match recs.column("station") {
            Some(ColumnData::U8(v)) => v.clone(),
            _ => unreachable!(),
        },
    );
    let (x, y, z) = (f64s(&recs, "x_mm"), f64s(&recs, "y_mm"), f64s(&recs, "z_mm"));
    let mut dist: Vec<f64> = (0..rc.len())
        .map(|i| {
            let p = ideal[&(rc[i], rs[i])];
            ((x[i] - p[0]).powi(2) + (y[i] - p[1]).powi(2) + (z[i] - p[2]).powi(2)).sqrt()
        })
        .collect();
    dist.sort_by(f64::total_cmp);
    let median = dist[dist.len() / 2];
    let p99 = dist[dist.len() * 99 / 100];
    assert!(median < 1.0 && p99 < 3.0, "median {median} mm, P99 {p99} mm");
}

#[test]
fn every_output_item_gives_the_same_poses() {
    // direction cosines, extended precision, relative movement and the stylus switch,
    // against the quaternion list, on the same simulated poses
    for list in [
        &[2u16, 5, 6, 7, 1][..],
        &[2, 5, 7, 1],
        &[52, 61, 1],
        &[52, 54, 1],
        &[2, 3, 4, 16, 1],
        &[2, 55, 56, 57, 1],
    ] {
        let (_d, [a, q]) = two_ways(
            (list, RawFormat::FastrakAscii),
            (&[2, 11, 1], RawFormat::FastrakAscii),
            RawLengthUnit::Inch,
        );
        assert_eq!(a.table.rows(), q.table.rows(), "{list:?}");
        let worst = max_angle(&a, &q);
        assert!(worst < 0.03, "{list:?}: {worst}°");
        let (xa, xq) = (f64s(&a, "x_mm"), f64s(&q, "x_mm"));
        let dx = xa.iter().zip(&xq).map(|(p, r)| (p - r).abs()).fold(0.0, f64::max);
        assert!(dx <= 0.127 + 1e-9, "{list:?}: {dx} mm (half of 0.01 in)");
    }
}

/// Ctrl-C during an ingest: a real SIGINT, raised by the process itself when it has read
/// the second chunk of the log (`PIPELINE_FAULT`, deterministic: no sleep, no race with
/// the handler's installation).
#[test]
fn ctrl_c_stops_cleanly_and_leaves_no_partial_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let one = std::fs::read(short_session(d, "s", 1)).unwrap();
    // a log of a few 1 MiB chunks
    let mut big = Vec::with_capacity(4 << 20);
    while big.len() < 3 << 20 {
        big.extend_from_slice(&one);
    }
    std::fs::write(d.join("big.log"), &big).unwrap();
    study(d, "c", "  - {id: big, role: measurement, file: big.log}\n");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pipeline"))
        .args(["run", "c.yaml", "--jobs", "1", "--progress", "lines"])
        .env("PIPELINE_FAULT", "chunk@2:sigint")
        .current_dir(d)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(130), "{stdout}\n{stderr}");
    assert!(
        stdout.contains("interrupted: finished before the interruption: nothing"),
        "{stdout}"
    );
    assert!(
        stderr.contains("ingest big") && stderr.contains("interrupted"),
        "{stderr}"
    );
    assert!(!d.join("out/sessions/big/records.parquet").exists());
    assert_no_temporaries(&d.join("out"));
    // the manifest says so, and the next run ingests the session
    let manifest = std::fs::read_to_string(d.join("out/manifest.json")).unwrap();
    assert!(manifest.contains("\"interrupted\": true"), "{manifest}");
    let r = crate::util::pipeline(d, &["run", "c.yaml", "--progress", "none"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(d.join("out/sessions/big/records.parquet").exists());
}
