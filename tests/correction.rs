//! The correction on the sample sessions and on simulated sessions with known answers:
//! what issue 3 says it must show, and its bad inputs.

use std::path::Path;

use pipeline::common::columns::ColumnData;
use pipeline::io::parquet::read::read_table;

use crate::util::{Run, pipeline, repo};

const VOLUME: &str = "{max_radius_mm: 750, half_space: {normal: [0, 0, 1], offset_mm: 350}}";

/// A study on the sample sessions (or on `sessions`), with this `stages:` block.
fn sample_study(dir: &Path, name: &str, stages: &str, sessions: Option<&str>) -> std::path::PathBuf {
    let s = repo().join("sample_sessions");
    let default_sessions = format!(
        "  - {{id: cal, role: calibration, file: {s}/cal.log.zst}}\n  - {{id: val_a, role: validation, file: {s}/val_a.log.zst}}\n  - {{id: val_b, role: validation, file: {s}/val_b.log.zst}}\n",
        s = s.display()
    );
    let text = format!(
        "version: 1\nname: {name}\noutput: out-{name}\ntracker:\n  format: fastrak_ascii\n  stations: [1, 2, 3, 4]\n  output_list: [2, 4, 1]\n  units: in\n{}sessions:\n{}stages:\n{stages}",
        pipeline::simulate::session::tetrahedron_yaml(200.0),
        sessions.unwrap_or(&default_sessions)
    );
    let p = dir.join(format!("{name}.yaml"));
    std::fs::write(&p, text).unwrap();
    p
}

fn run(dir: &Path, name: &str) -> Run {
    pipeline(dir, &["run", &format!("{name}.yaml"), "--progress", "lines"])
}

/// `(before mean, after mean)` of a summary row.
fn summary(dir: &Path, out: &str, session: &str, scope: &str, metric: &str) -> (f64, f64) {
    let t = read_table(&dir.join(out).join("variants/default/summary.parquet")).unwrap();
    let s = |c: &str| match t.column(c) {
        Some(ColumnData::Str(v)) => v.clone(),
        _ => panic!("{c}"),
    };
    let f = |c: &str| match t.column(c) {
        Some(ColumnData::F64(v)) => v.clone(),
        _ => panic!("{c}"),
    };
    let (ss, sc, g, m, b, a) = (
        s("session"),
        s("scope"),
        s("group"),
        s("metric"),
        f("before_mean"),
        f("after_mean"),
    );
    let i = (0..ss.len())
        .find(|&i| ss[i] == session && sc[i] == scope && g[i] == "overall" && m[i] == metric)
        .expect("row");
    (b[i], a[i])
}

#[test]
fn sample_validation_errors_drop_by_half_and_more() {
    // the default study, as `pipeline run` runs it
    let out = tempfile::tempdir().unwrap();
    let r = pipeline(
        &repo(),
        &["run", "--out", out.path().to_str().unwrap(), "--progress", "none"],
    );
    assert_eq!(r.code, 0, "{}", r.all());
    for s in ["val_a", "val_b", "val_cm"] {
        for scope in ["all", "filtered"] {
            let (b, a) = summary(out.path(), "", s, scope, "distance");
            assert!(a <= 0.5 * b, "{s} {scope}: distance {b} -> {a} mm");
            let (b, a) = summary(out.path(), "", s, scope, "rotation");
            assert!(a <= 0.4 * b, "{s} {scope}: rotation {b} -> {a} deg");
        }
    }
    assert!(
        r.stdout.contains("pair errors, variant default") && r.stdout.contains("val_cm"),
        "{}",
        r.stdout
    );
    let md = std::fs::read_to_string(out.path().join("variants/default/summary.md")).unwrap();
    assert!(md.contains("| val_a | validation | all |"), "{md}");
    let tex = std::fs::read_to_string(out.path().join("variants/default/summary.tex")).unwrap();
    assert!(
        tex.contains("\\toprule")
            && tex.contains("Rotation error ($^\\circ$)")
            && tex.contains("val\\_cm & validation"),
        "{tex}"
    );
    let model: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.path().join("variants/default/model.json")).unwrap())
            .unwrap();
    assert_eq!(model["format"], "pipeline-distortion-model");
    assert_eq!(model["constants"]["method"], "zero_at_centre");
    assert_eq!(model["zones"][0]["position"]["x"].as_array().unwrap().len(), 35);
    assert_eq!(model["provenance"]["calibration_sessions"][0]["id"], "cal");
    pooled_rows_are_those_of_the_validation_pairs_together(out.path());
}

/// The pooled rows, computed by `pipeline::summarize::pooled` as it streams the sessions, are to the
/// bit the statistics of every validation session's pairs held together in memory (here in
/// one pass: fewer pairs than `pooled::CAP`; its unit tests and the scale benchmark take
/// the several-pass path).
fn pooled_rows_are_those_of_the_validation_pairs_together(out: &Path) {
    let mut values: Vec<[f64; 2]> = Vec::new();
    for s in ["val_a", "val_b", "val_cm"] {
        // the errors before (pairs stage), after (apply) and each frame's fate (filter),
        // joined on their row order: frame by frame, pair by pair
        let read = |p: &str| read_table(&out.join(p)).unwrap();
        let before = read(&format!("sessions/{s}/pair-errors-interpolate.parquet"));
        let pairs = read(&format!("variants/default/sessions/{s}/pairs.parquet"));
        let selection = read(&format!("variants/default/sessions/{s}/selection.parquet"));
        let (Some(ColumnData::Str(status)), Some(ColumnData::F64(before)), Some(ColumnData::F64(after))) = (
            selection.column("status"),
            before.column("distance_error_mm"),
            pairs.column("distance_error_after_mm"),
        ) else {
            panic!("pairs columns")
        };
        assert_eq!(before.len(), after.len());
        let np = after.len() / status.len();
        assert_eq!(np * status.len(), after.len());
        for i in 0..after.len() {
            if status[i / np] != "alignment_gap" && !after[i].is_nan() {
                values.push([before[i], after[i]]);
            }
        }
    }
    let t = read_table(&out.join("variants/default/summary.parquet")).unwrap();
    let s = |c: &str| match t.column(c) {
        Some(ColumnData::Str(v)) => v.clone(),
        _ => panic!("{c}"),
    };
    let (ss, sc, g, m) = (s("session"), s("scope"), s("group"), s("metric"));
    let i = (0..ss.len())
        .find(|&i| ss[i] == "pooled" && sc[i] == "all" && g[i] == "overall" && m[i] == "distance")
        .expect("pooled row");
    for (k, when) in ["before", "after"].iter().enumerate() {
        let want = pipeline::summarize::tables::stats(&values.iter().map(|v| v[k]).collect::<Vec<_>>());
        let got = |stat: &str| match t.column(&format!("{when}_{stat}")) {
            Some(ColumnData::F64(v)) => v[i],
            _ => panic!("{stat}"),
        };
        for (stat, w) in [
            ("mean", want.mean),
            ("sd", want.sd),
            ("rms", want.rms),
            ("median", want.median),
            ("p95", want.p95),
            ("max", want.max),
        ] {
            assert_eq!(got(stat).to_bits(), w.to_bits(), "{when} {stat}: {} vs {w}", got(stat));
        }
    }
}

#[test]
fn within_the_model_class_the_noise_is_the_floor() {
    // sessions whose distortion is exactly a polynomial (the sample study's model) with
    // FASTRAK noise, and the same sessions with no distortion: after correction the first
    // come within 10 % of the second
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let base = tempfile::tempdir().unwrap();
    assert_eq!(
        pipeline(
            &repo(),
            &["run", "--out", base.path().to_str().unwrap(), "--progress", "none"]
        )
        .code,
        0
    );
    let model = base.path().join("variants/default/model.json");
    for field in ["model", "none"] {
        for (id, proto, seed) in [("cal", "calibration", "21"), ("val", "validation", "22")] {
            let mut args = vec![
                "simulate",
                "--out",
                field,
                "--id",
                id,
                "--protocol",
                proto,
                "--seed",
                seed,
                "--dwell",
                "4",
                "--seconds",
                "40",
                "--defects",
                "none",
                "--field",
                field,
            ];
            let m = model.to_str().unwrap().to_string();
            if field == "model" {
                args.extend(["--model", &m]);
            }
            let r = pipeline(d, &args);
            assert_eq!(r.code, 0, "{}", r.all());
        }
        let sessions = format!(
            "  - {{id: cal, role: calibration, file: {field}/cal.log}}\n  - {{id: val, role: validation, file: {field}/val.log}}\n"
        );
        sample_study(
            d,
            field,
            &format!("  filter:\n    validation: {VOLUME}\n"),
            Some(&sessions),
        );
        let r = run(d, field);
        assert_eq!(r.code, 0, "{}", r.all());
    }
    for metric in ["distance", "rotation"] {
        let (_, distorted_after) = summary(d, "out-model", "val", "all", metric);
        let (floor, _) = summary(d, "out-none", "val", "all", metric);
        assert!(
            distorted_after <= 1.1 * floor,
            "{metric}: {distorted_after} after correction, {floor} with no distortion"
        );
    }
}

/// The largest and median jump of the correction across the zone boundary, in mm.
fn boundary_jump(model_path: &Path, r: f64) -> (f64, f64) {
    let m = pipeline::model::load::load(model_path).unwrap().compile();
    let z0 = &m.model.zones[0];
    let mut phi = vec![0.0; m.basis.len()];
    let mut rng = pipeline::common::random::Rng::new(5);
    let mut jumps = Vec::new();
    while jumps.len() < 200 {
        let u = rng.unit_vector();
        let p = pipeline::common::geometry::Vec3::new(u[0], u[1].abs(), u[2]) * r;
        // only where both zones have calibration data
        if (0..3).any(|a| p[a] < z0.box_min_mm[a] || p[a] > z0.box_max_mm[a]) || p.z > 350.0 || p.y < 150.0 {
            continue;
        }
        let (a, _) = m.fields(0, &p, &mut phi);
        let (b, _) = m.fields(1, &p, &mut phi);
        jumps.push((a - b).norm());
    }
    jumps.sort_by(f64::total_cmp);
    (jumps[jumps.len() - 1], jumps[jumps.len() / 2])
}

#[test]
fn joint_zones_leave_no_jump_and_drop_reproduces_the_thesis() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (name, straddling) in [("joint", "joint"), ("drop", "drop")] {
        sample_study(
            d,
            name,
            &format!(
                // (dropping the straddling frames leaves validation pairs near the boundary
                // uncorrected: the health check would flag the drop variant, exit 5)
                "  filter:\n    calibration: {VOLUME}\n    validation: {VOLUME}\n  partition:\n    boundaries_mm: [450]\n    straddling: {straddling}\n  summarize:\n    health: {{enabled: false}}\n"
            ),
            None,
        );
        let r = run(d, name);
        assert_eq!(r.code, 0, "{}", r.all());
    }
    let (joint_max, joint_median) = boundary_jump(&d.join("out-joint/variants/default/model.json"), 450.0);
    let (drop_max, drop_median) = boundary_jump(&d.join("out-drop/variants/default/model.json"), 450.0);
    // within noise (the validation error left after correction is ~0.6 mm)
    // joint: within noise (FASTRAK: 0.8 mm RMS; about the error left after correction)
    assert!(
        joint_median < 0.8 && joint_max < 2.5,
        "joint: median {joint_median} mm, max {joint_max} mm"
    );
    // drop: the offset between zones is undetermined, the jump arbitrary
    assert!(
        drop_max > 10.0 * joint_max && drop_median > 3.0 * joint_median,
        "drop: median {drop_median}, max {drop_max} mm; joint: {joint_median}, {joint_max}"
    );
    // drop removes the frames that straddle the boundary
    let report: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.join("out-drop/variants/default/sessions/cal/filter.json")).unwrap(),
    )
    .unwrap();
    assert!(report["dropped"]["straddling"].as_u64().unwrap() > 100, "{report}");
}

#[test]
fn ridge_keeps_a_25_frame_fit_useful_and_few_frames_are_refused_without_it() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sub = |n: usize| {
        format!(
            "{{max_radius_mm: 750, half_space: {{normal: [0, 0, 1], offset_mm: 350}}, subsample: {{frames: {n}, seed: 3}}}}"
        )
    };
    sample_study(
        d,
        "ridge",
        &format!(
            // a 25-frame fit validates at several times its own residual: no health check
            "  filter:\n    calibration: {}\n  fit:\n    ridge: {{position: 1, orientation: 1e-3, degree_weighted: true}}\n  summarize:\n    health: {{enabled: false}}\n",
            sub(25)
        ),
        None,
    );
    let r = run(d, "ridge");
    assert_eq!(r.code, 0, "{}", r.all());
    for s in ["val_a", "val_b"] {
        for metric in ["distance", "rotation"] {
            let (b, a) = summary(d, "out-ridge", s, "all", metric);
            assert!(a < b, "{s} {metric}: {b} -> {a}");
        }
    }
    sample_study(d, "few", &format!("  filter:\n    calibration: {}\n", sub(20)), None);
    let r = run(d, "few");
    assert_eq!(r.code, 4, "{}", r.all());
    assert!(
        r.stdout.contains("FAILED fit default: fit: zone 0 (0 mm+) has 20 calibration frames; a degree-4 fit (35 terms) needs at least 23 without ridge")
            && r.stdout.contains("Record more frames, lower fit.degree, or add fit.ridge"),
        "{}",
        r.stdout
    );
    assert!(
        r.stderr.contains("apply default/val_a") && r.stderr.contains("skipped: fit default failed"),
        "{}",
        r.stderr
    );
    // the sessions themselves were ingested and filtered
    assert!(
        d.join("out-few/variants/default/sessions/val_a/selection.parquet")
            .is_file()
    );
}

#[test]
fn huber_without_filters_is_within_15_percent_of_the_thesis_filtered_fit() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // the thesis' calibration filter: frames whose mean pair error exceeds 10 mm or 10°
    sample_study(
        d,
        "thesis",
        &format!(
            "  filter:\n    calibration: {{max_distance_error_mm: 10, max_rotation_error_deg: 10, reduce: mean}}\n    validation: {VOLUME}\n"
        ),
        None,
    );
    // no calibration filter at all: spikes and the near-slab frames included, Huber loss
    sample_study(
        d,
        "huber",
        &format!("  filter:\n    validation: {VOLUME}\n  fit:\n    robust: huber\n"),
        None,
    );
    for n in ["thesis", "huber"] {
        let r = run(d, n);
        assert_eq!(r.code, 0, "{}", r.all());
    }
    for s in ["val_a", "val_b"] {
        for metric in ["distance", "rotation"] {
            let (_, filtered) = summary(d, "out-thesis", s, "filtered", metric);
            let (_, huber) = summary(d, "out-huber", s, "filtered", metric);
            assert!(
                huber <= 1.15 * filtered,
                "{s} {metric}: Huber {huber}, filtered {filtered}"
            );
        }
    }
}

#[test]
fn relative_metrics_do_not_depend_on_the_constants() {
    let out = tempfile::tempdir().unwrap();
    assert_eq!(
        pipeline(
            &repo(),
            &["run", "--out", out.path().to_str().unwrap(), "--progress", "none"]
        )
        .code,
        0
    );
    let loaded = pipeline::config::load::load(&repo().join("configs/default.yaml")).unwrap();
    let study = loaded.study;
    let object = study.object.clone().unwrap();
    let session = study.sessions.iter().find(|s| s.id == "val_a").unwrap();
    let aligned = pipeline::workspace::Workspace::new(out.path())
        .aligned_all(session, pipeline::pairs::config::AlignMode::Interpolate)
        .unwrap();
    let frames = &aligned.0;
    let model = pipeline::model::load::load(&out.path().join("variants/default/model.json")).unwrap();
    assert!(
        model.constants.detail.contains("relative metrics do not depend"),
        "{}",
        model.constants.detail
    );
    let (corrected, _) = pipeline::apply::correct::correct_frames(&model.compile(), frames);
    // another choice of constants: a global rigid motion of every corrected pose
    let omega = pipeline::common::geometry::quat_from_fastrak_euler_deg(3.0, -2.0, 1.5);
    let b = pipeline::common::geometry::Vec3::new(12.0, -7.0, 30.0);
    let moved = pipeline::apply::correct::with_global_motion(&model, &omega, &b);
    let mut other = frames.clone();
    let mut phi = vec![0.0; model.exponents.len()];
    for k in 0..frames.stations.len() {
        for f in 0..frames.len() {
            let (p, q) = moved(&frames.p[k][f], &frames.q[k][f], &mut phi);
            other.p[k][f] = p;
            other.q[k][f] = q;
        }
    }
    let e1 = pipeline::pairs::errors::pair_table(&object, &corrected).unwrap();
    let e2 = pipeline::pairs::errors::pair_table(&object, &other).unwrap();
    for (a, b) in e1.errors.iter().zip(&e2.errors) {
        assert!((a.distance_mm - b.distance_mm).abs() < 1e-9 && (a.vector_mm - b.vector_mm).abs() < 1e-9);
        assert!((a.rotation_deg - b.rotation_deg).abs() < 1e-9);
    }
    // while the absolute poses do move
    assert!((corrected.p[0][0] - other.p[0][0]).norm() > 10.0);
}

#[test]
fn bad_inputs_of_the_correction() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let s = repo().join("sample_sessions");
    // a validation session and no calibration session nor model
    sample_study(
        d,
        "nomodel",
        "  pairs: {align: interpolate}\n",
        Some(&format!(
            "  - {{id: val_a, role: validation, file: {}/val_a.log.zst}}\n",
            s.display()
        )),
    );
    let r = run(d, "nomodel");
    assert_eq!(r.code, 4, "{}", r.all());
    assert!(r.stdout.contains("no calibration model for validation session val_a: the study has no calibration session and no stages.apply.model"), "{}", r.stdout);
    assert!(d.join("out-nomodel/sessions/val_a/records.parquet").is_file());
    // a model from another version of the format
    let good = d.join("good.json");
    let base = tempfile::tempdir().unwrap();
    assert_eq!(
        pipeline(
            &repo(),
            &["run", "--out", base.path().to_str().unwrap(), "--progress", "none"]
        )
        .code,
        0
    );
    std::fs::copy(base.path().join("variants/default/model.json"), &good).unwrap();
    let text = std::fs::read_to_string(&good)
        .unwrap()
        .replacen("\"version\": 7,", "\"version\": 6,", 1);
    std::fs::write(d.join("v6.json"), text).unwrap();
    let r = pipeline(
        d,
        &[
            "apply",
            "v6.json",
            s.join("val_a.log.zst").to_str().unwrap(),
            "--out",
            "c",
        ],
    );
    assert_eq!(r.code, 1, "{}", r.all());
    assert!(
        r.stderr
            .contains("v6.json: model file version 6 is not supported by this tool (it reads version 7)"),
        "{}",
        r.stderr
    );
    sample_study(
        d,
        "oldmodel",
        "  apply: {model: v6.json}\n",
        Some(&format!(
            "  - {{id: val_a, role: validation, file: {}/val_a.log.zst}}\n  - {{id: m, role: measurement, file: {}/val_b.log.zst}}\n",
            s.display(),
            s.display()
        )),
    );
    let r = run(d, "oldmodel");
    assert_eq!(r.code, 4, "{}", r.all());
    assert!(
        r.stdout.contains("FAILED apply default/val_a") && r.stdout.contains("model file version 6 is not supported"),
        "{}",
        r.stdout
    );
    assert!(
        r.stderr.contains("ingest m") && r.stderr.contains(" ok "),
        "{}",
        r.stderr
    );
    // a session in other units and output list, without allow_other_tracker_settings
    sample_study(
        d,
        "units",
        "  pairs: {align: interpolate}\n",
        Some(&format!(
            "  - {{id: cal, role: calibration, file: {s}/cal.log.zst}}\n  - {{id: val_cm, role: validation, file: {s}/val_cm.log.zst, tracker: {{output_list: [0, 2, 0, 0, 11, 1], units: cm}}}}\n  - {{id: val_a, role: validation, file: {s}/val_a.log.zst}}\n",
            s = s.display()
        )),
    );
    let r = run(d, "units");
    assert_eq!(r.code, 4, "{}", r.all());
    assert!(r.stdout.contains("FAILED apply default/val_cm: the model does not fit this session's tracker settings: the model's calibration sessions were declared with units `in`, this session with `cm`"), "{}", r.stdout);
    assert!(
        d.join("out-units/variants/default/sessions/val_a/corrected.parquet")
            .is_file(),
        "the other sessions are corrected"
    );
    // a zone with no frame
    sample_study(d, "emptyzone", "  partition: {boundaries_mm: [2000]}\n", None);
    let r = run(d, "emptyzone");
    assert_eq!(r.code, 4, "{}", r.all());
    assert!(
        r.stdout
            .contains("zone 1 (2000 mm+) has no calibration frame; move or remove the boundary"),
        "{}",
        r.stdout
    );
}

/// A log read in the wrong unit is named where it shows — the object's distances — not
/// found out at the fit as "no calibration frame is left".
#[test]
fn a_log_read_in_the_wrong_unit_is_named_by_its_session() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let s = repo().join("sample_sessions");
    // the sample sessions are in inches; declared as centimetres
    let text = std::fs::read_to_string(repo().join("configs/default.yaml"))
        .unwrap()
        .replace("output: ../out", "output: out")
        .replace("../sample_sessions", s.to_str().unwrap())
        .replace("  units: in                   # factory default", "  units: cm");
    std::fs::write(d.join("wrong.yaml"), text).unwrap();
    let r = pipeline(d, &["run", "wrong.yaml", "--progress", "lines"]);
    assert_eq!(r.code, 4, "{}", r.all());
    for id in ["cal", "val_a", "val_b"] {
        let line = r
            .stdout
            .lines()
            .find(|l| l.contains(&format!("FAILED pairs {id}:")))
            .unwrap_or_else(|| panic!("no failure of pairs {id}:\n{}", r.stdout));
        assert!(
            line.contains(&format!(
                "session {id}: the object's measured inter-sensor distances are 0."
            )) && line.ends_with(
                "the positions look like inches read as centimetres; set the session's tracker.units to `in`"
            ),
            "{line}"
        );
    }
    // val_cm declares its own (right) unit: it is not accused
    assert!(!r.stdout.contains("FAILED pairs val_cm"), "{}", r.stdout);
    assert!(!r.stdout.contains("no calibration frame is left"), "{}", r.stdout);
}
