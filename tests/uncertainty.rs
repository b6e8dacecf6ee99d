//! The correction's own error (issue 13): the pair bounds are calibrated on the sample
//! sessions and on a scene not used while developing (other seeds, another metal layout),
//! overall and per 100 mm bin; the record uncertainty grows outside the calibration box;
//! `pipeline apply` writes the same columns; a bad `extrapolation_mm` is refused.

use std::path::Path;

use pipeline::simulate::session::{Defects, Protocol, Scene};

use crate::util::{default_study, log_format, pipeline, python, repo, sim_session};

/// `coverage.csv` rows of `session` (the pooled rows: `pooled`): `(group value, metric,
/// pairs, coverage %)`.
fn coverage(out: &Path, variant: &str, session: &str) -> Vec<(String, String, u64, f64)> {
    let text = std::fs::read_to_string(out.join(format!("variants/{variant}/coverage.csv"))).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter(|f| f[col("session")] == session)
        .map(|f| {
            (
                f[col("group_value")].to_string(),
                f[col("metric")].to_string(),
                f[col("pairs")].parse().unwrap(),
                f[col("coverage_pct")].parse().unwrap(),
            )
        })
        .collect()
}

/// The calibration: 90–99 % of the pooled validation pairs within their bounds,
/// and at least 85 % in every 100 mm bin holding 200 pairs or more.
fn assert_calibrated(out: &Path, variant: &str) -> Vec<(String, String, u64, f64)> {
    let rows = coverage(out, variant, "pooled");
    assert!(!rows.is_empty(), "no pooled coverage rows");
    for (bin, metric, pairs, pct) in &rows {
        if bin.is_empty() {
            assert!(
                (90.0..=99.0).contains(pct),
                "{metric} overall: {pct} % of {pairs} pairs"
            );
        } else if *pairs >= 200 {
            assert!(*pct >= 85.0, "{metric} {bin}: {pct} % of {pairs} pairs");
        }
    }
    rows
}

/// The numbers a Python script prints (polars is there: `python()`).
fn numbers(script: &str) -> Vec<f64> {
    let o = python().args(["-c", script]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout)
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect()
}

/// Over the validation sessions (ids starting `val`), the pairs of the frames the volume
/// filters dropped (never in the fit, beyond its volume): how many, and the % of their
/// distance and rotation errors within their bounds (via polars).
fn beyond_volume(out: &Path, variant: &str) -> (f64, f64, f64) {
    let script = format!(
        "import polars as pl, glob\nps = []\nfor d in sorted(glob.glob({:?} + '/val*/')):\n    s = pl.read_parquet(d + 'selection.parquet')\n    ps.append(pl.read_parquet(d + 'pairs.parquet').join(s, on=['session', 'frame']))\np = pl.concat(ps).filter(pl.col('status').is_in(['radius', 'half_space']))\nd = (pl.col('distance_error_after_mm').abs() <= pl.col('distance_error_bound_mm')).mean() * 100\nr = (pl.col('rotation_error_after_deg').abs() <= pl.col('rotation_error_bound_deg')).mean() * 100\nv = p.select(pl.len(), d, r).row(0)\nprint(*v)",
        out.join(format!("variants/{variant}/sessions")).to_str().unwrap()
    );
    let v = numbers(&script);
    (v[0], v[1], v[2])
}

/// The bounds beyond the calibration's volume (not an issue target: the design's claim,
/// ARCHITECTURE.md "Beyond the data"): at least 75 % of the validation pairs there within
/// their bounds when there are 200 or more (measured 80.8–100 %; 71 % / 48 % on the
/// sample sessions before the frames beyond the volume measured the widening).
fn assert_beyond((pairs, distance, rotation): (f64, f64, f64)) {
    if pairs >= 200.0 {
        assert!(
            distance >= 75.0 && rotation >= 75.0,
            "{pairs} pairs: {distance} % / {rotation} %"
        );
    }
}

/// Mean record uncertainty inside and outside the calibration box, and the share
/// extrapolated, of a corrected table (via polars).
fn record_means(corrected: &Path) -> (f64, f64, f64) {
    let script = format!(
        "import polars as pl\nc = pl.read_parquet({:?})\ni = c.filter(~pl.col('outside_box'))['position_uncertainty_mm'].mean()\no = c.filter(pl.col('outside_box'))['position_uncertainty_mm'].mean()\nprint(i, o, c['extrapolated'].mean(), c['orientation_uncertainty_deg'].null_count() + c['position_uncertainty_mm'].is_nan().sum())",
        corrected.to_str().unwrap()
    );
    let v = numbers(&script);
    assert_eq!(v[3], 0.0, "every record has its uncertainty");
    (v[0], v[1], v[2])
}

#[test]
fn the_bounds_hold_on_the_sample_sessions_and_the_uncertainty_grows_outside_the_box() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("out");
    let r = pipeline(&repo(), &["run", "--out", out.to_str().unwrap(), "--progress", "none"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let rows = assert_calibrated(&out, "default");
    eprintln!("sample sessions, pooled validation coverage: {rows:?}");
    let beyond = beyond_volume(&out, "default");
    eprintln!("sample sessions, validation pairs beyond the volume (pairs, distance %, rotation %): {beyond:?}");
    assert_beyond(beyond);
    let (inside, outside, _) = record_means(&out.join("variants/default/sessions/cal/corrected.parquet"));
    eprintln!("calibration session: mean position bound {inside:.3} mm inside the box, {outside:.3} outside");
    // measured 1.38 mm inside, 10.55 outside (7.6 ×; 1.98 × before the frames beyond the
    // calibration's volume measured the widening there): the issue asks for 2 ×
    assert!(outside >= 2.0 * inside, "{inside} inside, {outside} outside");
    // the summaries say it too
    let md = std::fs::read_to_string(out.join("variants/default/summary.md")).unwrap();
    assert!(md.contains("## Coverage of the 95 % pair bounds"), "{md}");
    let tex = std::fs::read_to_string(out.join("variants/default/summary.tex")).unwrap();
    assert!(tex.contains("tab:default-default-coverage"), "{tex}");
    assert!(out.join("variants/default/figures/uncertainty-map.svg").is_file());
    // pipeline apply writes the same columns from the model alone
    let model = out.join("variants/default/model.json");
    let a = pipeline(
        d,
        &[
            "apply",
            model.to_str().unwrap(),
            repo().join("sample_sessions/val_a.log.zst").to_str().unwrap(),
            "--out",
            "applied",
        ],
    );
    assert_eq!(a.code, 0, "{}", a.all());
    assert!(a.stdout.contains("extrapolated"), "{}", a.all());
    let (i, _, e) = record_means(&d.join("applied/sessions/val_a/corrected.parquet"));
    let (i_run, _, e_run) = record_means(&out.join("variants/default/sessions/val_a/corrected.parquet"));
    assert_eq!((i, e), (i_run, e_run), "apply and the run agree");
    let bad = pipeline(
        d,
        &[
            "apply",
            model.to_str().unwrap(),
            repo().join("sample_sessions/val_a.log.zst").to_str().unwrap(),
            "--out",
            "applied2",
            "--extrapolation-mm",
            "0",
        ],
    );
    assert_ne!(bad.code, 0);
    assert!(bad.all().contains("--extrapolation-mm 0"), "{}", bad.all());
}

/// Another metal layout (the cabinet nearer, the desk gone, a steel plate under the
/// volume) and seeds the development never used.
fn unseen_scene() -> Scene {
    let mut scene = Scene::default_scene();
    let metals = &mut scene.field.metals;
    metals[0].centre_mm = [600.0, 1300.0, 200.0];
    metals.remove(2);
    metals.push(pipeline::simulate::field::Metal {
        name: "steel plate".into(),
        centre_mm: [-300.0, 600.0, 900.0],
        size_mm: 350.0,
        response: 0.8,
    });
    scene
}

fn simulate(scene: &Scene, dir: &Path, id: &str, seed: u64, protocol: Protocol) {
    let output = log_format(
        pipeline::config::raw::RawFormat::FastrakAscii,
        &[2, 4, 1],
        pipeline::config::raw::RawLengthUnit::Inch,
    );
    sim_session(scene, dir, id, protocol, seed, output, Defects::realistic());
}

/// Another layout still, written after the first was used to choose the widening beyond
/// the data (its method was not chosen on this one: it was run to measure each candidate,
/// all of which it passed): the cabinet gone, the treadmill motor moved and larger, a steel
/// filing cabinet on the other side, a more reflective slab.
fn second_unseen_scene() -> Scene {
    let mut scene = Scene::default_scene();
    let field = &mut scene.field;
    field.metals.remove(0);
    field.metals[0].centre_mm = [-500.0, 900.0, 800.0];
    field.metals[0].size_mm = 350.0;
    field.metals[0].response = 0.7;
    field.metals.push(pipeline::simulate::field::Metal {
        name: "filing cabinet".into(),
        centre_mm: [900.0, 1200.0, -200.0],
        size_mm: 450.0,
        response: 0.5,
    });
    if let Some(slab) = field.slab.as_mut() {
        slab.reflection = 0.45;
    }
    scene
}

/// Simulates a 48-sub-volume calibration of 3 s dwells and three one-minute validation
/// sweeps of `scene` (seeds from `seed`), runs the default study and checks the coverage.
fn check_scene(scene: &Scene, seed: u64) -> Vec<(String, String, u64, f64)> {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let calibration = Protocol::Calibration {
        dwell_s: 3.0,
        transition_s: 1.0,
    };
    simulate(scene, d, "cal_u", seed, calibration);
    for (i, id) in ["val_u1", "val_u2", "val_u3"].into_iter().enumerate() {
        simulate(
            scene,
            d,
            id,
            seed + 1 + i as u64,
            Protocol::Validation { seconds: 60.0 },
        );
    }
    let sessions = "  - {id: cal_u, role: calibration, file: cal_u.log}\n  - {id: val_u1, role: validation, file: val_u1.log}\n  - {id: val_u2, role: validation, file: val_u2.log}\n  - {id: val_u3, role: validation, file: val_u3.log}\n";
    default_study(d, sessions, |t| t);
    let r = pipeline(d, &["run", "study.yaml", "--progress", "none"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let rows = coverage(&d.join("out"), "default", "pooled");
    eprintln!("scene of seed {seed}, pooled validation coverage: {rows:?}");
    let beyond = beyond_volume(&d.join("out"), "default");
    eprintln!("scene of seed {seed}, validation pairs beyond the volume (pairs, distance %, rotation %): {beyond:?}");
    assert_beyond(beyond);
    assert_calibrated(&d.join("out"), "default")
}

#[test]
fn the_bounds_hold_on_an_unseen_scene() {
    // measured 86.6 % of the rotation errors within their bounds in the 200–300 mm bin
    // (714 pairs; 80.8 % before the widening beyond the data and Student's widening of a
    // pair's variance)
    check_scene(&unseen_scene(), 9001);
}

#[test]
fn the_bounds_hold_on_a_second_unseen_scene() {
    check_scene(&second_unseen_scene(), 9201);
}

#[test]
fn a_bad_extrapolation_distance_is_refused_with_its_yaml_path() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sessions = "  - {id: cal, role: calibration, file: ../sample_sessions/cal.log.zst}\n";
    default_study(d, sessions, |t| {
        t.replace(
            "    allow_other_tracker_settings: true\n",
            "    allow_other_tracker_settings: true\n    extrapolation_mm: -5\n",
        )
    });
    let r = pipeline(d, &["check", "study.yaml"]);
    assert_eq!(r.code, 3, "{}", r.all());
    assert!(r.all().contains("stages.apply.extrapolation_mm"), "{}", r.all());
    assert!(r.all().contains("-5"), "{}", r.all());
}
