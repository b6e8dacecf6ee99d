//! Beyond position-only fields (issue 14): the object refined with the field, on a scene
//! and seeds not used while developing. Mounting errors of 1 mm / 0.5° on stations 2–4
//! are recovered to 0.2 mm / 0.1° (relative poses between stations, at the nominal size)
//! and the validation errors come within 10 % of the exact geometry's; on sessions without
//! mounting errors the refinement changes them by 3 % at most. Receivers with their own
//! coil errors are corrected by the sensor terms (with the refinement) to the issue's
//! reductions.

use std::path::Path;

use pipeline::common::geometry::angle_deg;
use pipeline::common::object::Object;
use pipeline::simulate::session::{Defects, Protocol, Scene, mounted_with_errors, tetrahedron};

use crate::util::{default_study, log_format, pipeline, sim_session};

/// A metal layout of its own: the cabinet moved to the other side and lower, a steel
/// trolley near the floor, the treadmill motor kept.
fn physics_scene() -> Scene {
    let mut scene = Scene::default_scene();
    let metals = &mut scene.field.metals;
    metals[0].centre_mm = [-700.0, 1100.0, -100.0];
    metals.push(pipeline::simulate::field::Metal {
        name: "steel trolley".into(),
        centre_mm: [500.0, 400.0, 1000.0],
        size_mm: 300.0,
        response: 0.6,
    });
    scene
}

/// Simulates a 48-sub-volume calibration (5 s dwells) and a one-minute validation sweep
/// of `scene`, runs the default study with `fit` keys added, and returns the pooled
/// validation means after correction (filtered frames: distance mm, rotation °) and the
/// model file.
fn run(scene: &Scene, dir: &Path, seed: u64, fit: &str) -> ((f64, f64), serde_json::Value) {
    let (_, after, model) = run_before_after(scene, dir, seed, fit);
    (after, model)
}

/// [`run`], with the pooled validation means before correction first.
fn run_before_after(scene: &Scene, dir: &Path, seed: u64, fit: &str) -> ((f64, f64), (f64, f64), serde_json::Value) {
    let output = log_format(
        pipeline::config::raw::RawFormat::FastrakAscii,
        &[2, 4, 1],
        pipeline::config::raw::RawLengthUnit::Inch,
    );
    let calibration = Protocol::Calibration {
        dwell_s: 5.0,
        transition_s: 1.0,
    };
    sim_session(
        scene,
        dir,
        "cal",
        calibration,
        seed,
        output.clone(),
        Defects::realistic(),
    );
    let validation = Protocol::Validation { seconds: 60.0 };
    sim_session(scene, dir, "val", validation, seed + 1, output, Defects::realistic());
    let sessions = "  - {id: cal, role: calibration, file: cal.log}\n  - {id: val, role: validation, file: val.log}\n";
    default_study(dir, sessions, |t| {
        // a `degree` in `fit` replaces the default study's
        let t = if fit.contains("degree:") {
            t.replace("    degree: 4\n", "")
        } else {
            t.to_string()
        };
        t.replace("  fit:\n", &format!("  fit:\n{fit}"))
            .replace("    bin_mm: 100\n", "    bin_mm: 100\n    health: {enabled: false}\n")
    });
    let r = pipeline(dir, &["run", "study.yaml", "--progress", "none"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let out = dir.join("out/variants/default");
    let text = std::fs::read_to_string(out.join("summary.csv")).unwrap();
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let (mut before, mut after) = ((f64::NAN, f64::NAN), (f64::NAN, f64::NAN));
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        if f[col("session")] == "pooled" && f[col("scope")] == "filtered" && f[col("group")] == "overall" {
            let (b, a): (f64, f64) = (
                f[col("before_mean")].parse().unwrap(),
                f[col("after_mean")].parse().unwrap(),
            );
            match f[col("metric")] {
                "distance" => (before.0, after.0) = (b, a),
                "rotation" => (before.1, after.1) = (b, a),
                _ => {}
            }
        }
    }
    let model = serde_json::from_str(&std::fs::read_to_string(out.join("model.json")).unwrap()).unwrap();
    (before, after, model)
}

/// Runs `configs/NAME.yaml` with its outputs in `out`.
fn run_config(dir: &Path, name: &str, out: &Path) {
    let config = crate::util::repo().join(format!("configs/{name}.yaml"));
    let r = pipeline(
        dir,
        &[
            "run",
            config.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--progress",
            "none",
        ],
    );
    assert_eq!(r.code, 0, "{}", r.all());
}

/// The refined object of a model file.
fn refined(model: &serde_json::Value) -> Object {
    let nominal = tetrahedron(200.0);
    let r: pipeline::model::object::ObjectRefined =
        serde_json::from_value(model["object_refined"].clone()).expect("object_refined");
    r.object(&nominal).unwrap()
}

/// `truth` brought to the size of `like` (root sum of squares of the offsets from the
/// first station): the size is the gauge the pairs cannot see.
fn at_size_of(truth: &Object, like: &Object) -> Object {
    let size = |o: &Object| {
        o.stations
            .iter()
            .map(|s| (s.t - o.stations[0].t).norm_squared())
            .sum::<f64>()
            .sqrt()
    };
    let k = size(like) / size(truth);
    let mut o = truth.clone();
    let t0 = o.stations[0].t;
    for s in o.stations.iter_mut() {
        s.t = t0 + (s.t - t0) * k;
    }
    o
}

/// The largest difference of the relative poses between stations (`R_iᵀ(t_j − t_i)`, mm;
/// `R_iᵀ R_j`, degrees) of two objects.
fn relative_pose_error(a: &Object, b: &Object) -> (f64, f64) {
    let (mut dp, mut dr) = (0.0f64, 0.0f64);
    for (pa, pb) in a.pairs().iter().zip(b.pairs()) {
        dp = dp.max((pa.t_ij - pb.t_ij).norm());
        dr = dr.max(angle_deg(&(pa.r_ij * pb.r_ij.inverse())));
    }
    (dp, dr)
}

#[test]
fn mounting_errors_are_refined_away_on_an_unseen_scene() {
    let seed = 9401;
    let exact_scene = physics_scene();
    let mut mounted_scene = physics_scene();
    mounted_scene.object = mounted_with_errors(&tetrahedron(200.0), 1.0, 0.5, 77);
    let dirs: Vec<tempfile::TempDir> = (0..4).map(|_| tempfile::tempdir().unwrap()).collect();
    let (exact, _) = run(&exact_scene, dirs[0].path(), seed, "");
    let (exact_refined, _) = run(&exact_scene, dirs[1].path(), seed, "    refine_object: true\n");
    let (mounted, _) = run(&mounted_scene, dirs[2].path(), seed, "");
    let (mounted_refined, model) = run(&mounted_scene, dirs[3].path(), seed, "    refine_object: true\n");
    let object = refined(&model);
    let truth = at_size_of(&mounted_scene.object, &object);
    let (before_mm, before_deg) = relative_pose_error(&tetrahedron(200.0), &truth);
    let (dp, dr) = relative_pose_error(&object, &truth);
    eprintln!(
        "validation after correction (mm, °): exact geometry {exact:?}, exact refined {exact_refined:?}, mounted {mounted:?}, mounted refined {mounted_refined:?}; relative poses off by {before_mm:.3} mm / {before_deg:.3}° nominal, {dp:.3} mm / {dr:.3}° refined"
    );
    assert!(dp <= 0.2 && dr <= 0.1, "refined relative poses off by {dp} mm, {dr}°");
    for (a, e, what) in [
        (mounted_refined.0, exact.0, "distance"),
        (mounted_refined.1, exact.1, "rotation"),
    ] {
        assert!(a <= 1.10 * e, "{what}: {a} refined against {e} with the exact geometry");
    }
    for (a, e, what) in [
        (exact_refined.0, exact.0, "distance"),
        (exact_refined.1, exact.1, "rotation"),
    ] {
        assert!(
            (a - e).abs() <= 0.03 * e,
            "{what} without mounting errors: {a} refined, {e} not"
        );
    }
}

/// Both options together on the unseen scene with receivers of 1 % and 0.3 % coil errors
/// (the same receivers in both sessions, a receiver seed of its own): the validation
/// reductions reach 50 % and 65 % in distance and rotation. Without either effect the
/// options change the errors by 3 % at most, with the default degree-4 field (the
/// stations and terms estimated with the degree-6 nuisance field, then held) and with a
/// degree-6 one.
#[test]
fn coil_errors_are_corrected_by_the_sensor_terms_on_an_unseen_scene() {
    let seed = 9417;
    let both = "    refine_object: true\n    sensor_terms: true\n";
    let reduction = |b: (f64, f64), a: (f64, f64)| (1.0 - a.0 / b.0, 1.0 - a.1 / b.1);
    for (error, target) in [(0.01, 0.50), (0.003, 0.65)] {
        let mut scene = physics_scene();
        scene.receiver_error = error;
        scene.receiver_seed = 6113;
        let dirs: Vec<tempfile::TempDir> = (0..2).map(|_| tempfile::tempdir().unwrap()).collect();
        let (b0, a0, _) = run_before_after(&scene, dirs[0].path(), seed, "");
        let (b1, a1, model) = run_before_after(&scene, dirs[1].path(), seed, both);
        let (plain, with) = (reduction(b0, a0), reduction(b1, a1));
        eprintln!(
            "coil errors {error}: validation before {b1:?}, after {a0:?} plain (reductions {plain:?}), {a1:?} with both options (reductions {with:?})"
        );
        assert!(
            with.0 >= target && with.1 >= target,
            "coil errors {error}: reductions {with:?}, target {target}"
        );
        assert_eq!(model["sensor_terms"]["stations"].as_array().unwrap().len(), 4);
    }
    // without either effect: estimated with the study's degree-4 field, the stations and
    // terms took up some of its misfit (+3.7 % / +2.6 %; `nuisance_degree: 4` gives that
    // one joint fit again); estimated with a field that follows the scene they do not
    let scene = physics_scene();
    for degree in ["", "    degree: 6\n"] {
        let dirs: Vec<tempfile::TempDir> = (0..2).map(|_| tempfile::tempdir().unwrap()).collect();
        let (plain, _) = run(&scene, dirs[0].path(), seed, degree);
        let (with, _) = run(&scene, dirs[1].path(), seed, &format!("{degree}{both}"));
        let change = (with.0 / plain.0 - 1.0, with.1 / plain.1 - 1.0);
        eprintln!(
            "neither effect{degree:?}: validation after {plain:?} plain, {with:?} with both options (changes {change:?})"
        );
        assert!(change.0.abs() <= 0.03 && change.1.abs() <= 0.03, "{change:?}");
    }
}

/// The sample sessions of `configs/errors-mounting.yaml` (simulated with `--object-error
/// 1,0.5` and the default `--object-seed 1`): its `refine` variant recovers the stations,
/// and each station's error is within a few of its stated standard errors.
#[test]
fn the_sample_mounting_errors_are_refined_within_their_standard_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    run_config(dir.path(), "errors-mounting", &out);
    let model: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("variants/refine/model.json")).unwrap()).unwrap();
    let object = refined(&model);
    let truth = at_size_of(&mounted_with_errors(&tetrahedron(200.0), 1.0, 0.5, 1), &object);
    let (dp, dr) = relative_pose_error(&object, &truth);
    let stations = model["object_refined"]["stations"].as_array().unwrap();
    let mut worst_ratio = 0.0f64;
    for (s, (a, b)) in object.stations.iter().zip(&truth.stations).enumerate().skip(1) {
        let se: Vec<f64> = stations[s]["position_se_mm"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let d = a.t - b.t;
        for c in 0..3 {
            worst_ratio = worst_ratio.max(d[c].abs() / se[c]);
        }
    }
    eprintln!(
        "sample sessions: relative poses off by {dp:.3} mm / {dr:.3}°; the largest position error is {worst_ratio:.1} of its standard error"
    );
    assert!(dp <= 0.2 && dr <= 0.1, "{dp} mm, {dr}°");
    assert!(worst_ratio < 5.0, "{worst_ratio} standard errors");
    // the morning-after page says how far each station moved, and how well that is known
    let page = std::fs::read_to_string(out.join("study/report.html")).unwrap();
    let row = page.find("object refined").expect("the page's object refinement row");
    assert!(
        page[row..].contains("station 2: ") && page[row..].contains(" mm, "),
        "{}",
        &page[row..row + 300]
    );
}

/// The sample sessions of `configs/errors-coil.yaml` (0.3 % coil errors, receiver seed
/// 2009): its `both` variant estimates each station's coil error near the simulator's
/// (the symmetric part without its trace, which the orientation cannot see), and
/// `pipeline apply` corrects every record of a station with its terms as the run does.
#[test]
fn the_sample_coil_errors_are_estimated_and_applied_by_station() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("out");
    run_config(d, "errors-coil", &out);
    let model_path = out.join("variants/both/model.json");
    let model: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&model_path).unwrap()).unwrap();
    let mut scene = Scene::default_scene();
    scene.receiver_error = 0.003;
    let receivers = scene.receivers();
    let stations = model["sensor_terms"]["stations"].as_array().unwrap();
    let (mut worst, mut scale) = (0.0f64, 0.0f64);
    for (s, st) in stations.iter().enumerate() {
        assert_eq!(st["station"].as_u64().unwrap() as usize, s + 1);
        let n = receivers[s].as_ref().unwrap().n;
        let e = (n + n.transpose()) / 2.0;
        let mean = e.trace() / 3.0;
        let truth = [
            e[(0, 0)] - mean,
            e[(1, 1)] - mean,
            e[(2, 2)] - mean,
            e[(0, 1)],
            e[(0, 2)],
            e[(1, 2)],
        ];
        let got: Vec<f64> = st["orientation"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        for kk in 0..6 {
            worst = worst.max((got[kk] - truth[kk]).abs());
            scale = scale.max(truth[kk].abs());
        }
    }
    eprintln!(
        "sample coil errors: the traceless part estimated within {worst:.2e} (largest true component {scale:.2e})"
    );
    assert!(worst < 0.25 * scale, "{worst} against {scale}");
    // pipeline apply, from the model file alone, as the run
    let val = crate::util::repo().join("sample_sessions/val5_coil.log.zst");
    let a = pipeline(
        d,
        &[
            "apply",
            model_path.to_str().unwrap(),
            val.to_str().unwrap(),
            "--out",
            "applied",
        ],
    );
    assert_eq!(a.code, 0, "{}", a.all());
    let read = |p: &Path| pipeline::io::parquet::read::read_table(p).unwrap();
    let applied = read(&d.join("applied/sessions/val5_coil/corrected.parquet"));
    let run = read(&out.join("variants/both/sessions/val/corrected.parquet"));
    let plain = read(&out.join("variants/plain/sessions/val/corrected.parquet"));
    for c in ["corrected_x_mm", "corrected_qx"] {
        assert_eq!(applied.f64s(c).unwrap(), run.f64s(c).unwrap(), "{c}");
        assert_ne!(plain.f64s(c).unwrap(), run.f64s(c).unwrap(), "{c}");
    }
}

#[test]
fn the_direct_fit_refuses_to_refine_the_object_with_the_yaml_path() {
    let dir = tempfile::tempdir().unwrap();
    let sessions = "  - {id: cal, role: calibration, file: ../sample_sessions/cal.log.zst}\n";
    default_study(dir.path(), sessions, |t| {
        t.replace("  fit:\n", "  fit:\n    refine_object: true\n    method: direct\n")
            .replace("    method: difference\n", "")
    });
    let r = pipeline(dir.path(), &["check", "study.yaml"]);
    assert_eq!(r.code, 3, "{}", r.all());
    assert!(r.all().contains("stages.fit.refine_object"), "{}", r.all());
    default_study(dir.path(), sessions, |t| {
        t.replace("  fit:\n", "  fit:\n    sensor_terms: true\n    method: direct\n")
            .replace("    method: difference\n", "")
    });
    let r = pipeline(dir.path(), &["check", "study.yaml"]);
    assert_eq!(r.code, 3, "{}", r.all());
    assert!(r.all().contains("stages.fit.sensor_terms"), "{}", r.all());
    // cross-validation scores fits without the truth: every candidate of a direct fit
    // would fail at the fit, so the check says it first
    default_study(dir.path(), sessions, |t| {
        t.replace(
            "  fit:\n",
            "  fit:\n    select: {degrees: [3, 4]}\n    method: direct\n",
        )
        .replace("    method: difference\n", "")
    });
    let r = pipeline(dir.path(), &["check", "study.yaml"]);
    assert_eq!(r.code, 3, "{}", r.all());
    assert!(
        r.all().contains("stages.fit.select") && r.all().contains("the direct fit cannot be selected"),
        "{}",
        r.all()
    );
}
