//! Sessions with an optical recording (issue 5, ingest): the object's pose per optical
//! frame, drops counted, bad setups refused.

use pipeline::columns::ColumnData;
use pipeline::io::parquet::read_table;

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
        pipeline::simulate::tetrahedron_yaml(200.0),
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
            .contains("optical: 14,300 frames at 100 Hz, 5 markers, dropped 0"),
        "{}",
        r.stderr
    );
    let t = read_table(&d.join("out/sessions/cal/optical-poses.parquet")).unwrap();
    assert_eq!(t.table.rows(), 14_300);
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
        r.stderr.contains("dropped 0 (too few markers) + 14,300 (residual)"),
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
