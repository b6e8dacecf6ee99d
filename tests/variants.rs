//! Variants, sweeps and repeats (issue 4): shared work done once, the study tables, one
//! variant's failure isolated, `--variant`.

use pipeline::common::columns::ColumnData;
use pipeline::io::parquet::read::read_table;

use crate::util::{pipeline, repo};

fn study(dir: &std::path::Path, extra: &str) {
    let s = repo().join("sample_sessions");
    let text = format!(
        "version: 1\nname: sweep\noutput: out\ntracker:\n  format: fastrak_ascii\n  stations: [1, 2, 3, 4]\n  output_list: [2, 4, 1]\n  units: in\n{}sessions:\n  - {{id: cal, role: calibration, file: {s}/cal.log.zst}}\n  - {{id: val_a, role: validation, file: {s}/val_a.log.zst}}\nstages:\n  filter:\n    calibration: {{max_radius_mm: 750, half_space: {{normal: [0, 0, 1], offset_mm: 350}}}}\n  fit: {{degree: 3}}\n{extra}",
        pipeline::simulate::session::tetrahedron_yaml(200.0),
        s = s.display()
    );
    std::fs::write(dir.join("sweep.yaml"), text).unwrap();
}

fn strs(t: &pipeline::common::columns::NamedTable, c: &str) -> Vec<String> {
    match t.column(c) {
        Some(ColumnData::Str(v)) => v.clone(),
        _ => panic!("{c}"),
    }
}

fn f64s(t: &pipeline::common::columns::NamedTable, c: &str) -> Vec<f64> {
    match t.column(c) {
        Some(ColumnData::F64(v)) => v.clone(),
        _ => panic!("{c}"),
    }
}

const SWEEP: &str = "variants:\n  - name: all\n  - name: tiny\n    set: {filter.calibration.subsample: {frames: 5}}\nsweeps:\n  - name: frames\n    over: [{param: filter.calibration.subsample.frames, values: [60, 300]}]\n    repeat: 2\n";

#[test]
fn a_sweep_shares_ingest_and_pairs_and_tabulates_every_variant() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    study(d, SWEEP);
    let check = pipeline(d, &["check", "sweep.yaml"]);
    assert_eq!(check.code, 0, "{}", check.all());
    for name in ["all", "tiny", "frames_frames=60_r1", "frames_frames=300_r2"] {
        assert!(check.stdout.contains(name), "{}", check.stdout);
    }
    let r = pipeline(d, &["run", "sweep.yaml", "--progress", "lines"]);
    // `tiny` cannot be fitted (5 frames for a degree-3 fit): it fails alone
    assert_eq!(r.code, 4, "{}", r.all());
    assert!(r.stdout.contains("FAILED fit tiny"), "{}", r.stdout);
    // ingest and pair metrics once per session, whatever the number of variants
    let count = |prefix: &str| r.stderr.lines().filter(|l| l.starts_with(prefix)).count();
    assert_eq!(count("ingest "), 2, "{}", r.stderr);
    assert_eq!(count("pairs "), 2, "{}", r.stderr);
    assert_eq!(count("fit "), 6, "{}", r.stderr);
    let t = read_table(&d.join("out/study/variants.parquet")).unwrap();
    let variants = strs(&t, "variant");
    let mut names: Vec<&String> = variants.iter().collect();
    names.dedup();
    assert_eq!(
        names,
        [
            "all",
            "frames_frames=60_r1",
            "frames_frames=60_r2",
            "frames_frames=300_r1",
            "frames_frames=300_r2"
        ]
    );
    let (session, scope, metric, after) = (
        strs(&t, "session"),
        strs(&t, "scope"),
        strs(&t, "metric"),
        f64s(&t, "after_mean"),
    );
    let pooled = |v: &str| {
        (0..variants.len())
            .find(|&i| variants[i] == v && session[i] == "pooled" && scope[i] == "filtered" && metric[i] == "distance")
            .map(|i| after[i])
            .unwrap()
    };
    // the repeats drew different frames; more frames fit better than fewer
    assert_ne!(pooled("frames_frames=60_r1"), pooled("frames_frames=60_r2"));
    assert!(pooled("frames_frames=300_r1") < pooled("frames_frames=60_r1") + 0.5);
    let rep = read_table(&d.join("out/study/repeats.parquet")).unwrap();
    let groups = strs(&rep, "group");
    let i = (0..groups.len())
        .find(|&i| {
            groups[i] == "frames_frames=60"
                && strs(&rep, "session")[i] == "pooled"
                && strs(&rep, "scope")[i] == "filtered"
                && strs(&rep, "metric")[i] == "distance"
        })
        .unwrap();
    let (m, sd) = (f64s(&rep, "after_mean_mean")[i], f64s(&rep, "after_mean_sd")[i]);
    let (a, b) = (pooled("frames_frames=60_r1"), pooled("frames_frames=60_r2"));
    assert!((m - (a + b) / 2.0).abs() < 1e-12);
    assert!((sd - (a - b).abs() / 2f64.sqrt()).abs() < 1e-12);
    let md = std::fs::read_to_string(d.join("out/study/study.md")).unwrap();
    assert!(md.contains("| frames_frames=300 | 2 | 300 |"), "{md}");
    let svg = std::fs::read_to_string(d.join("out/study/figures/sweep-frames.svg")).unwrap();
    assert!(
        svg.contains("filter.calibration.subsample.frames") && svg.contains("mean distance error (mm)"),
        "{svg}"
    );
    let png = std::fs::read(d.join("out/study/figures/sweep-frames.png")).unwrap();
    assert_eq!(&png[..4], b"\x89PNG");
    for f in [
        "error-vs-distance.svg",
        "error-vs-distance.png",
        "frames-cal.svg",
        "frames-cal.png",
    ] {
        assert!(d.join("out/variants/all/figures").join(f).is_file(), "{f}");
    }
    let tex = std::fs::read_to_string(d.join("out/study/study.tex")).unwrap();
    assert!(
        // a repeated variant once, as its mean ± SD across repeats
        tex.contains("frames\\_frames=60 & ") && !tex.contains("frames\\_frames=60\\_r1") && tex.contains("\\toprule"),
        "{tex}"
    );
}

#[test]
fn one_variant_runs_alone_and_unknown_names_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    study(d, SWEEP);
    let r = pipeline(
        d,
        &[
            "run",
            "sweep.yaml",
            "--variant",
            "frames_frames=60",
            "--progress",
            "lines",
        ],
    );
    assert_eq!(r.code, 0, "{}", r.all());
    let fits: Vec<&str> = r.stderr.lines().filter(|l| l.starts_with("fit ")).collect();
    assert_eq!(fits.len(), 2, "{}", r.stderr);
    assert!(fits.iter().all(|l| l.contains("frames_frames=60_r")), "{fits:?}");
    let r = pipeline(d, &["run", "sweep.yaml", "--variant", "frames_frames=61"]);
    assert_eq!(r.code, 2, "{}", r.all());
    assert!(r.stderr.contains("did you mean \"frames_frames=60"), "{}", r.stderr);
}

#[test]
fn cross_validation_chooses_the_degree_and_records_it_in_the_model() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    study(d, "");
    let text = std::fs::read_to_string(d.join("sweep.yaml")).unwrap().replace(
        "  fit: {degree: 3}\n",
        "  fit:\n    degree: 3\n    select: {degrees: [2, 4], ridge: [none, {position: 0.01, orientation: 1.0e-5, degree_weighted: true}], folds: 3}\n",
    );
    std::fs::write(d.join("sweep.yaml"), text).unwrap();
    let r = pipeline(d, &["run", "sweep.yaml", "--progress", "lines"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let model: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/variants/default/model.json")).unwrap()).unwrap();
    assert_eq!(model["degree"], 4, "degree 4 beats degree 2 on held-out frames");
    let sel = &model["fit"]["selection"];
    assert_eq!(sel["chosen_degree"], 4);
    let c = sel["candidates"].as_array().unwrap();
    // degree × ridge, in the order given
    let grid: Vec<(u64, bool)> = c
        .iter()
        .map(|x| (x["degree"].as_u64().unwrap(), x.get("ridge").is_some()))
        .collect();
    assert_eq!(grid, [(2, false), (2, true), (4, false), (4, true)]);
    let score = |i: usize| c[i]["score"].as_f64().unwrap();
    assert!(score(2) < score(0) && score(0) < 1.0, "{sel}");
    // the chosen candidate is the first of the lowest score, and the model is fitted with it
    let best = (0..c.len()).fold(0, |b, i| if score(i) < score(b) { i } else { b });
    assert_eq!(sel["chosen_degree"], c[best]["degree"], "{sel}");
    assert_eq!(
        model["fit"].get("ridge").is_some(),
        c[best].get("ridge").is_some(),
        "{sel}"
    );
}
