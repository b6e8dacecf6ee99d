//! The real captures of `../shared/real_data/` (when present), through the study files
//! shipped in `configs/`: the counts FORMATS.md and the issue give.

use pipeline::common::columns::ColumnData;
use pipeline::io::parquet::read::read_table;

use crate::util::{pipeline, real_data, repo};

fn count(meta: &std::collections::BTreeMap<String, String>) -> serde_json::Value {
    serde_json::from_str(&meta["pipeline.parse_counts"]).unwrap()
}

/// Runs a study shipped in `configs/` into a fresh folder, which it returns; fails the test
/// unless the run succeeds.
fn run_shipped(study: &str) -> tempfile::TempDir {
    let out = tempfile::tempdir().unwrap();
    let r = pipeline(
        &repo(),
        &[
            "run",
            study,
            "--out",
            out.path().to_str().unwrap(),
            "--progress",
            "none",
        ],
    );
    assert_eq!(r.code, 0, "{study}: {}", r.all());
    out
}

#[test]
fn boardlab_captures_give_the_expected_counts() {
    if real_data().is_none() {
        return;
    }
    let out = run_shipped("configs/real-boardlab.yaml");
    let s = out.path().join("sessions");
    let recs = read_table(&s.join("boardlab-11afdca/records.parquet")).unwrap();
    assert_eq!(recs.table.rows(), 18_467);
    let diags = read_table(&s.join("boardlab-11afdca/diagnostics.parquet")).unwrap();
    assert_eq!(
        diags.column("reason"),
        Some(&ColumnData::Str(vec!["truncated_last_line".into()]))
    );
    assert_eq!(diags.column("line"), Some(&ColumnData::U64(vec![18_468])));

    let recs = read_table(&s.join("boardlab-5f74ecc/records.parquet")).unwrap();
    assert_eq!(recs.table.rows(), 11_789);
    assert_eq!(count(&recs.metadata)["defective_lines"], 7);
    let diags = read_table(&s.join("boardlab-5f74ecc/diagnostics.parquet")).unwrap();
    assert_eq!(
        diags.column("line"),
        Some(&ColumnData::U64(vec![3980, 4853, 8928, 11227, 11232, 11238, 11254]))
    );
    let reasons = match diags.column("reason") {
        Some(ColumnData::Str(v)) => v.clone(),
        _ => unreachable!(),
    };
    assert_eq!(
        reasons,
        [
            "wrong_length",
            "fused_records",
            "fused_records",
            "fused_records",
            "wrong_length",
            "fused_records",
            "wrong_length"
        ]
    );

    let recs = read_table(&s.join("boardlab-7165964/records.parquet")).unwrap();
    assert_eq!(recs.table.rows(), 156);
    assert_eq!(recs.column("station"), Some(&ColumnData::U8(vec![2; 156])));
    // the boardLab list is in centimetres: the first record of 11afdca is (-24.74, 14.23, 16.78) cm
    let recs = read_table(&s.join("boardlab-11afdca/records.parquet")).unwrap();
    match recs.column("x_mm") {
        Some(ColumnData::F64(v)) => assert_eq!(v[0], -247.4),
        other => panic!("{other:?}"),
    }
}

#[test]
fn ros_exports_ingest_with_the_shipped_mapping() {
    if real_data().is_none() {
        return;
    }
    let out = run_shipped("configs/real-ros-fastrak.yaml");
    for (id, rows) in [("ros-first", 3_904), ("ros-fourth", 5_468)] {
        let t = read_table(&out.path().join("sessions").join(id).join("records.parquet")).unwrap();
        assert_eq!(t.table.rows(), rows, "{id}");
        let time = match t.column("time_s") {
            Some(ColumnData::F64(v)) => v.clone(),
            _ => unreachable!(),
        };
        assert_eq!(time[0], 0.0);
        assert!(time.windows(2).all(|w| w[1] > w[0]), "{id}: host times increase");
        // ~50 Hz ROS messages
        let rate = (time.len() - 1) as f64 / time[time.len() - 1];
        assert!((40.0..60.0).contains(&rate), "{id}: {rate} Hz");
        assert!(
            t.metadata["pipeline.time_origin"].starts_with("1423"),
            "{}",
            t.metadata["pipeline.time_origin"]
        );
    }
    // first row of f_Polh_tf.txt: translation x = 6.69707345963 in, rotation w = 0.00712542897246
    let t = read_table(&out.path().join("sessions/ros-first/records.parquet")).unwrap();
    match (t.column("x_mm"), t.column("qw"), t.column("qy")) {
        (Some(ColumnData::F64(x)), Some(ColumnData::F64(w)), Some(ColumnData::F64(y))) => {
            assert!((x[0] - 6.69707345963 * 25.4).abs() < 1e-9);
            assert!((w[0] - 0.00712542897246).abs() < 1e-6 && (y[0] - 0.999644203868).abs() < 1e-6);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn vicon_csv_and_c3d_samples_read() {
    let Some(real) = real_data() else { return };
    use pipeline::formats::optical;
    // pyomeca's Nexus export: 51 markers, 580 frames, gaps kept as missing
    let csv = std::fs::read(real.join("pyomeca/tests/data/markers.csv")).unwrap();
    let o = optical::read(&csv).unwrap();
    assert_eq!((o.markers.len(), o.n_frames()), (51, 580));
    assert_eq!(o.rate_hz, 100.0);
    assert_eq!(o.markers[0], "boite:gauche_ext");
    let gaps: usize = (0..o.markers.len()).map(|m| o.missing(m)).sum();
    assert!(gaps > 0, "the export has gaps");
    assert!(o.positions.iter().flatten().all(|p| p.iter().all(|v| v.abs() < 1e4)));
    // c3d.org sample 02: the same trial as int16 and as float, Intel encoding
    let dir = real.join("c3dio/tests/c3d_org_samples");
    let int = optical::read(&std::fs::read(dir.join("sample_02/pc_int.c3d")).unwrap()).unwrap();
    let real32 = optical::read(&std::fs::read(dir.join("sample_02/pc_real.c3d")).unwrap()).unwrap();
    assert_eq!(int.markers, real32.markers);
    assert_eq!(int.n_frames(), real32.n_frames());
    assert!(int.n_frames() > 0 && !int.markers.is_empty());
    let mut compared = 0;
    for (a, b) in int.positions.iter().zip(&real32.positions) {
        assert_eq!(a.is_some(), b.is_some(), "the same points are invalid in both");
        if let (Some(a), Some(b)) = (a, b) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 0.5, "{a:?} vs {b:?}");
            }
            compared += 1;
        }
    }
    assert!(compared > 100, "{compared}");
    // a Vicon Nexus C3D (float)
    let v = optical::read(
        &std::fs::read(dir.join("sample_00/Vicon Motion Systems/pyCGM2 lower limb CGM24 Walking01.c3d")).unwrap(),
    )
    .unwrap();
    assert!(
        v.n_frames() > 100 && v.markers.iter().any(|m| m.contains("ASI")),
        "{:?}",
        &v.markers[..5]
    );
    assert!(v.rate_hz > 0.0);
}
