//! Sessions with an optical recording (issue 5, ingest): the object's pose per optical
//! frame, drops counted, bad setups refused.

use pipeline::common::columns::ColumnData;
use pipeline::io::parquet::read::read_table;

use crate::util::{pipeline, repo};

const MARKERS: [(&str, [f64; 3]); 5] = [
    ("obj:m1", [90.0, 0.0, 110.0]),
    ("obj:m2", [-60.0, 80.0, 105.0]),
    ("obj:m3", [-40.0, -95.0, 112.0]),
    ("obj:m4", [20.0, 30.0, 160.0]),
    ("obj:m5", [110.0, 70.0, 95.0]),
];

fn study(dir: &std::path::Path, markers: &[(&str, [f64; 3])], optical_block: bool) {
    let s = repo().join("sample_sessions");
    let m: String = markers
        .iter()
        .map(|(l, p)| format!("    - {{label: {l}, position_mm: [{}, {}, {}]}}\n", p[0], p[1], p[2]))
        .collect();
    let block = if optical_block {
        format!("optical:\n  markers:\n{m}")
    } else {
        String::new()
    };
    let text = format!(
        "version: 1\nname: opt\noutput: out\ntracker: {{format: fastrak_ascii, stations: [1, 2, 3, 4], output_list: [2, 4, 1], units: in}}\n{}{block}sessions:\n  - {{id: cal, role: calibration, file: {s}/cal_optical.log.zst, optical: {s}/cal_optical.optical.csv.zst}}\n",
        pipeline::simulate::session::tetrahedron_yaml(200.0),
        s = s.display()
    );
    std::fs::write(dir.join("opt.yaml"), text).unwrap();
}

#[test]
fn the_object_pose_is_fitted_in_every_optical_frame() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    study(d, &MARKERS, true);
    let r = pipeline(d, &["run", "opt.yaml", "--progress", "lines"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(
        r.stderr
            .contains("optical: 15,050 frames at 100 Hz, 5 markers, dropped 0"),
        "{}",
        r.stderr
    );
    let t = read_table(&d.join("out/sessions/cal/optical-poses.parquet")).unwrap();
    assert_eq!(t.table.rows(), 15_050);
    let Some(ColumnData::Str(status)) = t.column("status") else {
        panic!()
    };
    assert!(status.iter().all(|s| s == "ok"));
    let Some(ColumnData::F64(res)) = t.column("residual_mm") else {
        panic!()
    };
    // 0.1 mm noise per coordinate on 5 markers
    let mean = res.iter().sum::<f64>() / res.len() as f64;
    assert!(mean > 0.05 && mean < 0.2, "{mean}");
}

#[test]
fn a_swapped_marker_is_caught_and_bad_setups_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut swapped = MARKERS;
    swapped[0].0 = "obj:m2";
    swapped[1].0 = "obj:m1";
    study(d, &swapped, true);
    let r = pipeline(d, &["run", "opt.yaml", "--progress", "lines"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(
        r.stderr.contains("dropped 0 (too few markers) + 15,050 (residual)"),
        "{}",
        r.stderr
    );
    // an optical recording without the study's markers
    study(d, &MARKERS, false);
    let r = pipeline(d, &["check", "opt.yaml"]);
    assert_eq!(r.code, 3, "{}", r.all());
    assert!(
        r.stderr.contains("sessions[0].optical") && r.stderr.contains("no `optical` block"),
        "{}",
        r.stderr
    );
    // collinear markers
    study(
        d,
        &[
            ("obj:m1", [0.0, 0.0, 0.0]),
            ("obj:m2", [1.0, 0.0, 0.0]),
            ("obj:m3", [2.0, 0.0, 0.0]),
        ],
        true,
    );
    let r = pipeline(d, &["check", "opt.yaml"]);
    assert!(r.stderr.contains("do not fix the object's pose"), "{}", r.stderr);
    // a label the recording does not have: the session fails alone, leaving nothing
    study(
        d,
        &[
            ("obj:m1", [0.0, 0.0, 0.0]),
            ("obj:m2", [1.0, 0.0, 0.0]),
            ("obj:nose", [0.0, 1.0, 0.0]),
        ],
        true,
    );
    let _ = std::fs::remove_dir_all(d.join("out"));
    let r = pipeline(d, &["run", "opt.yaml", "--progress", "lines"]);
    assert_eq!(r.code, 4, "{}", r.all());
    assert!(
        r.stdout.contains("\"obj:nose\" is not in the recording"),
        "{}",
        r.stdout
    );
    assert!(!d.join("out/sessions/cal/records.parquet").exists());
}

#[test]
fn the_clock_offset_is_recovered_and_the_lab_frame_registered() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    study(d, &MARKERS, true);
    let r = pipeline(d, &["run", "opt.yaml", "--progress", "lines"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/sessions/cal/truth.json")).unwrap()).unwrap();
    // the simulator's clock offset (OpticalSpec::default_for): 0.3712 s
    let spec = pipeline::simulate::optical::OpticalSpec::default_for(31);
    let offset = t["offset_s"].as_f64().unwrap();
    assert!((offset - spec.offset_s).abs() < 2e-3, "{t}");
    assert!(t["offset_uncertainty_s"].as_f64().unwrap() < 2e-3, "{t}");
    // the registration is the inverse of the simulated lab transform, up to what the
    // distortion near the transmitter leaves (raw poses: a few mm and about a degree)
    let w: Vec<f64> = t["rotation_wxyz"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let r = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w[0], w[1], w[2], w[3]));
    let tr: Vec<f64> = t["translation_mm"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    let (r_true, t_true) = (spec.lab_r.inverse(), -(spec.lab_r.inverse() * spec.lab_t));
    let angle = r.angle_to(&r_true).to_degrees();
    let shift = (nalgebra::Vector3::new(tr[0], tr[1], tr[2]) - t_true).norm();
    eprintln!("clock offset {offset:.5} s; registration off by {angle:.3} deg and {shift:.2} mm (raw tracker poses)");
    assert!(angle < 2.0 && shift < 40.0, "{angle} deg, {shift} mm: {t}");
}

/// The two sample sessions with an optical recording, through `configs/optical-truth.yaml`:
/// the clock, the registration, the constants from the truth, and the object-only fit's
/// absolute errors against the direct fit's.
#[test]
fn absolute_errors_against_the_truth_object_only_and_direct() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let study = repo().join("configs/optical-truth.yaml");
    let r = pipeline(d, &["run", study.to_str().unwrap(), "--out", "out"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let json =
        |p: &str| -> serde_json::Value { serde_json::from_str(&std::fs::read_to_string(d.join(p)).unwrap()).unwrap() };
    let num = |v: &serde_json::Value| v.as_f64().unwrap();
    let arr = |v: &serde_json::Value| -> Vec<f64> { v.as_array().unwrap().iter().map(num).collect() };
    for (session, seed) in [("cal_optical", 31), ("val_optical", 32)] {
        let spec = pipeline::simulate::optical::OpticalSpec::default_for(seed);
        let t = json(&format!("out/sessions/{session}/truth.json"));
        // the clock, within 2 ms
        assert!((num(&t["offset_s"]) - spec.offset_s).abs() < 2e-3, "{session}: {t}");
        // the registration from the registration dwell, within 0.1° and, at the middle of
        // the calibration volume, 0.5 mm of the simulated lab frame (x_lab = R x + t)
        let w = arr(&t["rotation_wxyz"]);
        let rot = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w[0], w[1], w[2], w[3]));
        let tr = arr(&t["translation_mm"]);
        let tr = nalgebra::Vector3::new(tr[0], tr[1], tr[2]);
        let (r_true, t_true) = (spec.lab_r.inverse(), -(spec.lab_r.inverse() * spec.lab_t));
        let angle = rot.angle_to(&r_true).to_degrees();
        let middle = nalgebra::Vector3::new(0.0, 400.0, 100.0);
        let x_lab = spec.lab_r * middle + spec.lab_t;
        let shift = ((rot * x_lab + tr) - (r_true * x_lab + t_true)).norm();
        eprintln!(
            "{session}: clock {:.5} s, registration {angle:.3} deg, {shift:.2} mm",
            num(&t["offset_s"])
        );
        assert!(angle < 0.1 && shift < 0.5, "{session}: {angle} deg, {shift} mm");
        // with the constants fixed from the truth, the registration onto the corrected
        // poses hardly moves
        let v = json(&format!("out/variants/object_only/sessions/{session}/truth.json"));
        assert!(num(&v["refinement_deg"]) < 0.1 && num(&v["refinement_mm"]) < 0.5, "{v}");
    }
    let model = json("out/variants/object_only/model.json");
    assert_eq!(model["constants"]["method"], "truth", "{}", model["constants"]);
    assert!(model["constants"]["frame"]["rotation_wxyz"].is_array());
    assert_eq!(json("out/variants/direct/model.json")["constants"]["method"], "direct");
    // the absolute errors, pooled validation sensors: corrected far below measured, and
    // the object-only fit within 20% of the direct fit (issue 5)
    let rows = pipeline::io::parquet::read::read_table(&d.join("out/study/variants.parquet")).unwrap();
    let s = |n: &str| match rows.column(n) {
        Some(ColumnData::Str(v)) => v.clone(),
        Some(ColumnData::ConstStr(v, k)) => vec![v.clone(); *k],
        _ => panic!("{n}"),
    };
    let f = |n: &str| match rows.column(n) {
        Some(ColumnData::F64(v)) => v.clone(),
        _ => panic!("{n}"),
    };
    let (variant, session, scope, metric) = (s("variant"), s("session"), s("scope"), s("metric"));
    let (before, after) = (f("before_mean"), f("after_mean"));
    let get = |v: &str, sc: &str, m: &str| {
        let i = (0..variant.len())
            .find(|&i| variant[i] == v && session[i] == "pooled" && scope[i] == sc && metric[i] == m)
            .unwrap_or_else(|| panic!("{v} {sc} {m}"));
        (before[i], after[i])
    };
    for scope in ["all", "filtered"] {
        for m in ["absolute_position", "absolute_orientation"] {
            let (b, object) = get("object_only", scope, m);
            let (_, direct) = get("direct", scope, m);
            eprintln!(
                "{scope} {m}: before {b:.3}, object-only {object:.3}, direct {direct:.3} ({:+.1}%)",
                100.0 * (object / direct - 1.0)
            );
            assert!(object < 0.25 * b, "{scope} {m}: {object} after, {b} before");
            assert!(
                object < 1.2 * direct,
                "{scope} {m}: object-only {object}, direct {direct}"
            );
        }
    }
    let md = std::fs::read_to_string(d.join("out/study/study.md")).unwrap();
    assert!(
        md.contains("## Absolute errors against the optical truth") && md.contains("| direct | direct |"),
        "{md}"
    );
    assert!(
        std::fs::read_to_string(d.join("out/variants/direct/summary.tex"))
            .unwrap()
            .contains("absolute errors against the optical truth")
    );
}

/// `sample_sessions/cal_optical`'s simulation parameters (`generate.sh`), with `seed`.
fn cal_optical_spec(seed: u64) -> pipeline::simulate::session::SessionSpec {
    use pipeline::simulate::session::{Defects, Output, Protocol, SessionSpec};
    SessionSpec {
        id: "cal_optical".into(),
        seed,
        protocol: Protocol::Calibration {
            dwell_s: 2.0,
            transition_s: 1.0,
        },
        output: Output {
            format: pipeline::config::raw::RawFormat::FastrakAscii,
            output_list: vec![2, 4, 1],
            units: pipeline::config::raw::RawLengthUnit::Inch,
            compression: Some("zst"),
        },
        defects: Defects::realistic(),
        rate_hz: 120.0,
        register_s: 5.0,
    }
}

/// Writes `session`'s optical recording as the simulator would, with `change` applied to
/// its spec, as a Vicon CSV in `dir`.
fn optical_variant(
    dir: &std::path::Path,
    seed: u64,
    change: impl Fn(&mut pipeline::simulate::optical::OpticalSpec),
) -> std::path::PathBuf {
    optical_edited(dir, seed, change, |_| {})
}

/// As [`optical_variant`], with `edit` applied to the recording before it is written.
fn optical_edited(
    dir: &std::path::Path,
    seed: u64,
    change: impl Fn(&mut pipeline::simulate::optical::OpticalSpec),
    edit: impl Fn(&mut pipeline::formats::optical::Optical),
) -> std::path::PathBuf {
    use pipeline::simulate::{optical, session::Scene, session::trajectory};
    let spec = cal_optical_spec(seed);
    let mut o = optical::OpticalSpec::default_for(seed);
    change(&mut o);
    let mut rec = optical::simulate(&trajectory(&Scene::default_scene(), &spec), &o);
    edit(&mut rec);
    let path = dir.join("cal.optical.csv");
    std::fs::write(&path, pipeline::formats::optical::vicon_csv::write(&rec)).unwrap();
    path
}

/// The study of `configs/optical-truth.yaml` with the calibration session's optical
/// recording replaced by `optical`.
fn truth_study_with(dir: &std::path::Path, optical: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(repo().join("configs/optical-truth.yaml")).unwrap();
    let samples = repo().join("sample_sessions");
    let text = text
        .replace(
            "../sample_sessions/cal_optical.optical.csv.zst",
            optical.to_str().unwrap(),
        )
        .replace("../sample_sessions", samples.to_str().unwrap())
        .replace("output: ../out/optical-truth", "output: out");
    let path = dir.join("truth.yaml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn a_drifting_optical_clock_shows_in_the_offset_uncertainty() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let optical = optical_variant(d, 31, |o| o.drift = 1e-3);
    let study = truth_study_with(d, &optical);
    let r = pipeline(d, &["run", study.to_str().unwrap(), "--variant", "object_only"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/sessions/cal_optical/truth.json")).unwrap()).unwrap();
    // 1 ms/s over a 150 s recording: no single offset fits, and the segments say so
    let u = t["offset_uncertainty_s"].as_f64().unwrap();
    assert!(u > 0.01, "uncertainty {u} s: {t}");
    assert!(
        r.all().contains("clock offset") && r.all().contains("drift"),
        "{}",
        r.all()
    );
}

#[test]
fn an_optical_recording_that_does_not_overlap_is_reported_and_the_direct_fit_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // the optical clock 1000 s away from the tracker's
    let optical = optical_variant(d, 31, |o| o.offset_s = 1000.0);
    let study = truth_study_with(d, &optical);
    let r = pipeline(d, &["run", study.to_str().unwrap()]);
    assert_eq!(r.code, 4, "{}", r.all());
    let all = r.all();
    // the session keeps its tracker data; the truth is refused with the reason
    assert!(
        all.contains("no clock or registration: session cal_optical: the recordings do not overlap in time"),
        "{all}"
    );
    assert!(d.join("out/sessions/cal_optical/records.parquet").exists());
    assert!(!d.join("out/sessions/cal_optical/truth.json").exists());
    // the object-only variant still fits and corrects (its constants zero at the centre),
    // the direct fit says what it needs
    assert!(d.join("out/variants/object_only/model.json").exists(), "{all}");
    assert!(all.contains("fit.method: direct needs an optical truth for every calibration session; cal_optical has an optical recording whose clock or registration could not be estimated"), "{all}");
}

/// Constants from a known pose of a station over a time window (`fit.reference_pose`):
/// station 1's true pose, averaged over a third of a second of the calibration session's
/// registration dwell, fixes the same global rigid motion as the optical truth does.
#[test]
fn constants_from_a_reference_pose_agree_with_the_truth() {
    use pipeline::simulate::session::{Scene, simulate_records};
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let spec = cal_optical_spec(31);
    let (from, to) = (2.0, 2.34);
    let recs: Vec<_> = simulate_records(&Scene::default_scene(), &spec)
        .into_iter()
        .filter(|r| r.station == 1 && r.time_s >= from && r.time_s <= to)
        .collect();
    assert!(recs.len() >= 8, "{} records", recs.len());
    let p = recs.iter().map(|r| r.p_true).sum::<nalgebra::Vector3<f64>>() / recs.len() as f64;
    let mut acc = nalgebra::Vector4::zeros();
    for r in &recs {
        acc += if r.q_true.coords.dot(&recs[0].q_true.coords) < 0.0 {
            -r.q_true.coords
        } else {
            r.q_true.coords
        };
    }
    let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(acc));
    let e = pipeline::common::geometry::fastrak_euler_deg(&q);
    let text = std::fs::read_to_string(repo().join("configs/optical-truth.yaml"))
        .unwrap()
        .replace("../sample_sessions", repo().join("sample_sessions").to_str().unwrap())
        .replace("output: ../out/optical-truth", "output: out")
        + &format!(
            "  - name: reference\n    set:\n      fit.reference_pose: {{session: cal_optical, station: 1, from_s: {from}, to_s: {to}, position_mm: [{}, {}, {}], euler_deg: [{}, {}, {}]}}\n",
            p.x, p.y, p.z, e[0], e[1], e[2]
        );
    std::fs::write(d.join("truth.yaml"), &text).unwrap();
    let r = pipeline(
        d,
        &[
            "run",
            "truth.yaml",
            "--variant",
            "object_only",
            "--variant",
            "reference",
        ],
    );
    assert_eq!(r.code, 0, "{}", r.all());
    let json =
        |p: &str| -> serde_json::Value { serde_json::from_str(&std::fs::read_to_string(d.join(p)).unwrap()).unwrap() };
    let frame = |v: &str| {
        let m = json(&format!("out/variants/{v}/model.json"));
        let w: Vec<f64> = m["constants"]["frame"]["rotation_wxyz"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        (
            m["constants"]["method"].as_str().unwrap().to_string(),
            nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w[0], w[1], w[2], w[3])),
        )
    };
    let ((m_ref, r_ref), (m_truth, r_truth)) = (frame("reference"), frame("object_only"));
    assert_eq!((m_ref.as_str(), m_truth.as_str()), ("reference_pose", "truth"));
    let angle = r_ref.angle_to(&r_truth).to_degrees();
    eprintln!(
        "reference-pose constants vs truth constants: {angle:.3} deg apart ({} records)",
        recs.len()
    );
    assert!(angle < 0.15, "{angle} deg");
    // and the truth, registered onto the reference variant's corrected poses, hardly moves
    let t = json("out/variants/reference/sessions/val_optical/truth.json");
    assert!(t["refinement_deg"].as_f64().unwrap() < 0.15, "{t}");
}

/// Gaps in the optical recording: frames missing altogether, and frames with too few
/// markers. Tracker frames inside them get no truth (never interpolated across), the
/// others keep theirs.
#[test]
fn gaps_in_the_optical_recording_leave_those_frames_without_truth() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let optical = optical_edited(
        d,
        31,
        |_| {},
        |o| {
            let m = o.markers.len();
            // optical frames 3000–3099 (1 s) lose three of their five markers
            for f in 3000..3100 {
                for k in 0..3 {
                    o.positions[f * m + k] = None;
                }
            }
            // and 6000–6199 (2 s) are not in the file at all
            let keep: Vec<usize> = (0..o.frames.len()).filter(|f| !(6000..6200).contains(f)).collect();
            o.frames = keep.iter().map(|&f| o.frames[f]).collect();
            o.positions = keep
                .iter()
                .flat_map(|&f| o.positions[f * m..(f + 1) * m].to_vec())
                .collect();
        },
    );
    let study = truth_study_with(d, &optical);
    let r = pipeline(d, &["run", study.to_str().unwrap(), "--variant", "object_only"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(
        r.all().contains("dropped 100 (too few markers) + 0 (residual)"),
        "{}",
        r.all()
    );
    let t: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.join("out/variants/object_only/sessions/cal_optical/truth.json")).unwrap(),
    )
    .unwrap();
    let (all, with) = (t["frames"].as_u64().unwrap(), t["frames_with_truth"].as_u64().unwrap());
    let missing = all - with;
    eprintln!("{missing} of {all} frames without truth");
    // 3 s of 30 Hz frames, give or take the frames at the gaps' edges
    assert!(
        (86..=96).contains(&missing),
        "{missing} frames without truth of {all}: {t}"
    );
}

#[test]
fn the_direct_fit_without_a_truth_is_refused_when_the_study_is_checked() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let text = std::fs::read_to_string(repo().join("configs/optical-truth.yaml"))
        .unwrap()
        .replace("    optical: ../sample_sessions/cal_optical.optical.csv.zst\n", "")
        .replace("../sample_sessions", repo().join("sample_sessions").to_str().unwrap());
    std::fs::write(d.join("truth.yaml"), &text).unwrap();
    let r = pipeline(d, &["check", "truth.yaml"]);
    assert_eq!(r.code, 3, "{}", r.all());
    assert!(
        r.all().contains("sessions[0]")
            && r.all().contains("variant direct fits with `fit.method: direct`, which needs an optical truth for every calibration session; session cal_optical has no `optical` recording"),
        "{}",
        r.all()
    );
}

/// Issue 14 point 6: sessions without a registration dwell (seeds not used elsewhere). The
/// ingest registers the lab frame from the measured poses nearest the transmitter (250 mm
/// away, where the raw errors are millimetres) and the clock from the speed profiles; after
/// apply both are refined jointly against the corrected poses of every frame
/// (`truth::joint`): the one-minute validation session's offset within 2 ms of the
/// simulator's, within three of its stated standard errors. The absolute errors after
/// correction of the object-only fit against the direct fit, at the same degree: within
/// 10 % at degrees 5 and 6 (asserted); degree 4, the study's, is printed (its rotation
/// misses: the simulated field has structure beyond degree 4, which difference rows fit
/// in gradients rather than in values).
#[test]
fn without_a_registration_dwell_the_clock_and_the_registration_are_refined_on_the_corrected_poses() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    for (id, protocol, seed, extra) in [
        ("cal", "calibration", "7301", &["--dwell", "2", "--transition", "1"][..]),
        ("val", "validation", "7302", &["--seconds", "60"][..]),
    ] {
        let mut args = vec![
            "simulate",
            "--out",
            ".",
            "--id",
            id,
            "--protocol",
            protocol,
            "--seed",
            seed,
        ];
        args.extend(extra);
        args.extend(["--output-list", "2,4,1", "--units", "in", "--optical", "csv"]);
        let r = pipeline(d, &args);
        assert_eq!(r.code, 0, "{}", r.all());
    }
    let text = std::fs::read_to_string(repo().join("configs/optical-truth.yaml")).unwrap();
    let text = text
        .replace("../sample_sessions/cal_optical.optical.csv.zst", "cal.optical.csv")
        .replace("../sample_sessions/cal_optical.log.zst", "cal.log")
        .replace("../sample_sessions/val_optical.optical.c3d.zst", "val.optical.csv")
        .replace("../sample_sessions/val_optical.log.zst", "val.log")
        .replace("output: ../out/optical-truth", "output: out")
        // no dwell: the nearest sensors of the sweeps are 250-350 mm away
        .replace("register_within_mm: 200 ", "register_within_mm: 350 ")
        .replace(
            "    set: {fit.method: direct}\n",
            "    set: {fit.method: direct}\n  - name: object_only_5\n    set: {fit.degree: 5}\n  - name: direct_5\n    set: {fit.method: direct, fit.degree: 5}\n  - name: object_only_6\n    set: {fit.degree: 6}\n  - name: direct_6\n    set: {fit.method: direct, fit.degree: 6}\n  - name: object_only_select\n    set: {fit.select: {degrees: [4, 5, 6]}}\n",
        );
    assert!(text.contains("name: direct_6"), "the variants were added");
    std::fs::write(d.join("truth.yaml"), &text).unwrap();
    let r = pipeline(d, &["run", "truth.yaml", "--progress", "none"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let report = |variant: &str, session: &str| -> serde_json::Value {
        let path = d.join(format!("out/variants/{variant}/sessions/{session}_optical/truth.json"));
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
    };
    let truth_offset = pipeline::simulate::optical::OpticalSpec::default_for(7302).offset_s;
    let t = report("object_only", "val");
    let num = |v: &serde_json::Value| v.as_f64().unwrap();
    let (ingest, refined, u) = (
        num(&t["offset_s"]) - truth_offset,
        num(&t["refined_offset_s"]) - truth_offset,
        num(&t["refined_offset_uncertainty_s"]),
    );
    eprintln!(
        "no dwell, one-minute session: clock offset off by {:.2} ms at ingest (stated {:.2} ms), {:.2} ms refined (stated {:.2} ms)",
        ingest * 1e3,
        num(&t["offset_uncertainty_s"]) * 1e3,
        refined * 1e3,
        u * 1e3,
    );
    assert!(refined.abs() < 2e-3, "refined offset off by {refined} s");
    assert!(refined.abs() <= 3.0 * u.max(1e-4), "{refined} s off, stated {u} s");
    for degree in [4, 5, 6] {
        let suffix = if degree == 4 {
            String::new()
        } else {
            format!("_{degree}")
        };
        let (o, d) = (
            report(&format!("object_only{suffix}"), "val"),
            report(&format!("direct{suffix}"), "val"),
        );
        let ratio = |key: &str| num(&o[key][1]) / num(&d[key][1]) - 1.0;
        let (rp, rq) = (ratio("mean_position_mm"), ratio("mean_orientation_deg"));
        eprintln!(
            "no dwell, degree {degree}: absolute errors after correction {:.3} mm / {:.3}° object-only, {:.3} mm / {:.3}° direct ({:+.1} % / {:+.1} %)",
            num(&o["mean_position_mm"][1]),
            num(&o["mean_orientation_deg"][1]),
            num(&d["mean_position_mm"][1]),
            num(&d["mean_orientation_deg"][1]),
            100.0 * rp,
            100.0 * rq
        );
        if degree > 4 {
            assert!(
                rp <= 0.10 && rq <= 0.10,
                "degree {degree}: object-only {rp:+.3} / {rq:+.3} of direct"
            );
        }
    }
    // the object-only fit whose degree cross-validation chooses on the calibration's own
    // pairs (it never sees the truth), against the direct fit of that degree
    let model: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("out/variants/object_only_select/model.json")).unwrap())
            .unwrap();
    let chosen = model["fit"]["selection"]["chosen_degree"].as_u64().unwrap();
    assert!((5..=6).contains(&chosen), "cross-validation chose degree {chosen}");
    let (o, dd) = (
        report("object_only_select", "val"),
        report(&format!("direct_{chosen}"), "val"),
    );
    let ratio = |key: &str| num(&o[key][1]) / num(&dd[key][1]) - 1.0;
    let (rp, rq) = (ratio("mean_position_mm"), ratio("mean_orientation_deg"));
    eprintln!(
        "no dwell, the degree fit.select chooses ({chosen}): object-only {:+.1} % / {:+.1} % of the direct fit's absolute errors",
        100.0 * rp,
        100.0 * rq
    );
    assert!(
        rp <= 0.10 && rq <= 0.10,
        "selected: object-only {rp:+.3} / {rq:+.3} of direct"
    );
    // an ingest as far off as the issue's: the clock 5.8 ms off (configured) and the
    // registration from every frame within 800 mm with that clock; the refinement
    // arrives at the same offset and the same absolute errors
    let off = text
        .replace("register_within_mm: 350 ", "register_within_mm: 800 ")
        .replace(
            "  max_lag_s: 2\n",
            &format!("  max_lag_s: 2\n  offset_s: {}\n", truth_offset + 5.8e-3),
        )
        .replace("output: out\n", "output: out-off\n");
    assert!(
        off.contains("offset_s:") && off.contains("out-off"),
        "the start was put off"
    );
    std::fs::write(d.join("truth-off.yaml"), off).unwrap();
    let r = pipeline(d, &["run", "truth-off.yaml", "--progress", "none"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let path = d.join("out-off/variants/object_only/sessions/val_optical/truth.json");
    let o: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    eprintln!(
        "no dwell, the ingest 5.8 ms and a registration within 800 mm off: refined by {:.3}° / {:.2} mm and {:.2} ms; offset {:.3} ms off (stated {:.3} ms); absolute errors {:.3} mm / {:.3}° (from the good start {:.3} / {:.3})",
        num(&o["refinement_deg"]),
        num(&o["refinement_mm"]),
        (num(&o["offset_s"]) - num(&o["refined_offset_s"])) * 1e3,
        (num(&o["refined_offset_s"]) - truth_offset) * 1e3,
        num(&o["refined_offset_uncertainty_s"]) * 1e3,
        num(&o["mean_position_mm"][1]),
        num(&o["mean_orientation_deg"][1]),
        num(&t["mean_position_mm"][1]),
        num(&t["mean_orientation_deg"][1]),
    );
    // the direct fit, trained on the calibration's truth, refines the calibration's clock
    // and registration too (`fit::direct`): the same errors from either start
    let path = d.join("out-off/variants/direct/sessions/val_optical/truth.json");
    let dd: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    eprintln!(
        "no dwell, that off start, the direct fit: {:.3} mm / {:.3}° (from the good start {:.3} / {:.3})",
        num(&dd["mean_position_mm"][1]),
        num(&dd["mean_orientation_deg"][1]),
        num(&report("direct", "val")["mean_position_mm"][1]),
        num(&report("direct", "val")["mean_orientation_deg"][1]),
    );
    for key in ["mean_position_mm", "mean_orientation_deg"] {
        let (a, b) = (num(&dd[key][1]), num(&report("direct", "val")[key][1]));
        assert!(
            (a - b).abs() <= 1e-4 * b,
            "direct {key}: {a} from the off start, {b} from the good one"
        );
    }
    assert!(num(&o["refinement_deg"]) > 0.1, "the start was off: {o}");
    assert!((num(&o["refined_offset_s"]) - truth_offset).abs() < 2e-3, "{o}");
    for key in ["mean_position_mm", "mean_orientation_deg"] {
        let (a, b) = (num(&o[key][1]), num(&t[key][1]));
        assert!(
            (a - b).abs() <= 1e-6 * b,
            "{key}: {a} from the off start, {b} from the good one"
        );
    }
}
