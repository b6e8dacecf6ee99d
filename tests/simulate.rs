//! The simulator: deterministic, reproduces the committed sample sessions, and its default
//! scene has the magnitudes the issue asks for.

use pipeline::config::raw::{RawFormat, RawLengthUnit};
use pipeline::simulate::report::{ReportKind, error_report};
use pipeline::simulate::session::{self, Defects, Output, Protocol, Scene, SessionSpec};

use crate::util::{pipeline, repo, tree};

#[test]
fn same_seed_same_bytes() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    for d in [&a, &b] {
        let r = pipeline(
            d.path(),
            &[
                "simulate",
                "--out",
                ".",
                "--id",
                "v",
                "--protocol",
                "validation",
                "--seconds",
                "4",
                "--seed",
                "9",
                "--compress",
                "gz",
            ],
        );
        assert_eq!(r.code, 0, "{}", r.all());
    }
    assert_eq!(tree(a.path()), tree(b.path()));
}

/// A sample session's parameters: FASTRAK ASCII, zstd, realistic defects, 120 Hz.
fn spec(id: &str, seed: u64, protocol: Protocol, list: &[u16], units: RawLengthUnit) -> SessionSpec {
    SessionSpec {
        id: id.into(),
        seed,
        protocol,
        output: Output {
            format: RawFormat::FastrakAscii,
            output_list: list.to_vec(),
            units,
            compression: Some("zst"),
        },
        defects: Defects::realistic(),
        rate_hz: 120.0,
        register_s: 0.0,
    }
}

/// The parameters of sample_sessions/generate.sh, with the object's edge (mm).
fn sample_specs() -> Vec<(SessionSpec, f64)> {
    let mut v: Vec<(SessionSpec, f64)> = vec![
        spec(
            "cal",
            1,
            Protocol::Calibration {
                dwell_s: 15.0,
                transition_s: 1.5,
            },
            &[2, 4, 1],
            RawLengthUnit::Inch,
        ),
        spec(
            "val_a",
            2,
            Protocol::Validation { seconds: 60.0 },
            &[2, 4, 1],
            RawLengthUnit::Inch,
        ),
        spec(
            "val_b",
            3,
            Protocol::Validation { seconds: 60.0 },
            &[2, 4, 1],
            RawLengthUnit::Inch,
        ),
        spec(
            "val_cm",
            4,
            Protocol::Validation { seconds: 60.0 },
            &[0, 2, 0, 0, 11, 1],
            RawLengthUnit::Centimetre,
        ),
    ]
    .into_iter()
    .map(|s| (s, 200.0))
    .collect();
    v.push((
        spec(
            "cal150",
            11,
            Protocol::Calibration {
                dwell_s: 15.0,
                transition_s: 1.5,
            },
            &[2, 4, 1],
            RawLengthUnit::Inch,
        ),
        150.0,
    ));
    v.push((
        spec(
            "val150",
            12,
            Protocol::Validation { seconds: 60.0 },
            &[2, 4, 1],
            RawLengthUnit::Inch,
        ),
        150.0,
    ));
    // the sessions with an optical recording start with a 5 s registration dwell
    let dwell = |s: SessionSpec| SessionSpec { register_s: 5.0, ..s };
    v.push((
        dwell(spec(
            "cal_optical",
            31,
            Protocol::Calibration {
                dwell_s: 2.0,
                transition_s: 1.0,
            },
            &[2, 4, 1],
            RawLengthUnit::Inch,
        )),
        200.0,
    ));
    v.push((
        dwell(spec(
            "val_optical",
            32,
            Protocol::Validation { seconds: 60.0 },
            &[2, 4, 1],
            RawLengthUnit::Inch,
        )),
        200.0,
    ));
    v
}

/// A session's receiver error and object mounting error (mm, degrees).
type SensorErrors = (f64, Option<(f64, f64)>);

/// The sessions of sample_sessions/generate.sh with the sensors' own errors or a
/// mis-mounted object (issue 14), and those without them.
fn sensor_error_specs() -> Vec<(SessionSpec, SensorErrors)> {
    let inch = |id: &str, seed, protocol| spec(id, seed, protocol, &[2, 4, 1], RawLengthUnit::Inch);
    let cal = Protocol::Calibration {
        dwell_s: 5.0,
        transition_s: 1.5,
    };
    let val = Protocol::Validation { seconds: 60.0 };
    let mut v = Vec::new();
    for (suffix, coil, mount) in [
        ("", 0.0, None),
        ("_coil", 0.003, None),
        ("_mount", 0.0, Some((1.0, 0.5))),
    ] {
        v.push((inch(&format!("cal5{suffix}"), 41, cal.clone()), (coil, mount)));
        v.push((inch(&format!("val5{suffix}"), 42, val.clone()), (coil, mount)));
    }
    v
}

#[test]
fn committed_sample_sessions_are_what_the_simulator_writes() {
    let script = std::fs::read_to_string(repo().join("sample_sessions/generate.sh")).unwrap();
    let plain = sample_specs().into_iter().map(|(s, edge)| (s, edge, 0.0, None));
    let with_errors = sensor_error_specs()
        .into_iter()
        .map(|(s, (coil, mount))| (s, 200.0, coil, mount));
    for (spec, edge, coil, mount) in plain.chain(with_errors) {
        let mut scene = Scene::default_scene();
        scene.object = session::tetrahedron(edge);
        scene.receiver_error = coil;
        if let Some((mm, deg)) = mount {
            // --object-seed 1, the default
            scene.object = session::mounted_with_errors(&scene.object, mm, deg, 1);
        }
        assert!(
            script.contains(&format!("--id {} ", spec.id)),
            "generate.sh and this test disagree on {}",
            spec.id
        );
        let records = session::simulate_records(&scene, &spec);
        let (log, _) = session::write_log(&records, &spec).unwrap();
        let committed = std::fs::read(repo().join("sample_sessions").join(session::log_name(&spec))).unwrap();
        // compare decompressed: zstd's bytes may differ between library versions
        let committed = zstd::decode_all(&committed[..]).unwrap();
        assert!(
            committed == log,
            "sample_sessions/{} is not what the simulator writes: run sample_sessions/generate.sh",
            session::log_name(&spec)
        );
        for (ext, write) in [
            (
                "csv",
                (|o| pipeline::formats::optical::vicon_csv::write(o).into_bytes()) as fn(&_) -> Vec<u8>,
            ),
            ("c3d", pipeline::formats::optical::c3d::write),
        ] {
            let optical = repo().join(format!("sample_sessions/{}.optical.{ext}.zst", spec.id));
            if optical.exists() {
                let o = pipeline::simulate::optical::simulate(
                    &session::trajectory(&scene, &spec),
                    &pipeline::simulate::optical::OpticalSpec::default_for(spec.seed),
                );
                let committed = zstd::decode_all(&std::fs::read(&optical).unwrap()[..]).unwrap();
                assert!(
                    committed == write(&o),
                    "{} is not what the simulator writes: run sample_sessions/generate.sh",
                    optical.display()
                );
            }
        }
    }
}

fn mean(line: &str, what: &str) -> f64 {
    let i = line.find(what).unwrap() + what.len();
    line[i..].split_whitespace().next().unwrap().parse().unwrap()
}

#[test]
fn default_scene_has_the_thesis_magnitudes() {
    let scene = Scene::default_scene();
    let spec = &sample_specs()[0].0;
    let records = session::simulate_records(&scene, spec);
    let report = error_report(&scene, &records, ReportKind::Measured);
    let inside = report.lines().find(|l| l.contains("inside")).unwrap();
    let (d, r) = (mean(inside, "distance"), mean(inside, "rotation"));
    assert!((5.0..=8.0).contains(&d), "{report}");
    assert!((1.2..=1.9).contains(&r), "{report}");
}

#[test]
fn errors_explode_near_the_slab() {
    // the distorted relative position of a 200 mm pair, at mid-volume and 5 cm above the belt
    let scene = Scene::default_scene();
    let err = |z: f64| {
        let (a, b) = (
            pipeline::common::geometry::Vec3::new(-100.0, 400.0, z),
            pipeline::common::geometry::Vec3::new(100.0, 400.0, z),
        );
        let q = pipeline::common::geometry::Quat::identity();
        let (ma, _) = scene.field.measure(&a, &q, None);
        let (mb, _) = scene.field.measure(&b, &q, None);
        ((mb - ma).norm() - 200.0).abs()
    };
    let (mid, near) = (err(0.0), err(pipeline::simulate::session::SLAB_Z_MM - 50.0));
    assert!(
        near > 5.0 * mid && near > 20.0,
        "mid-volume {mid} mm, 5 cm above the slab {near} mm"
    );
}

/// `--object-error MM,DEG` moves the sensors the log sees; a malformed value is refused.
#[test]
fn object_mounting_errors_change_what_the_sensors_see() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let sim = |id: &str, extra: &[&str]| {
        let mut args = vec![
            "simulate",
            "--out",
            ".",
            "--id",
            id,
            "--protocol",
            "validation",
            "--seconds",
            "2",
        ];
        args.extend(extra);
        pipeline(d, &args)
    };
    assert_eq!(sim("plain", &[]).code, 0);
    let r = sim("mounted", &["--object-error", "1,0.5"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let (a, b) = (
        std::fs::read(d.join("plain.log")).unwrap(),
        std::fs::read(d.join("mounted.log")).unwrap(),
    );
    assert_eq!(a.len(), b.len());
    // station 1 (the object frame) is where it was; the others moved
    let lines = |t: &[u8]| {
        String::from_utf8_lossy(t)
            .lines()
            .map(str::to_string)
            .collect::<Vec<_>>()
    };
    let (la, lb) = (lines(&a), lines(&b));
    let first = |s: &str| {
        la.iter()
            .zip(&lb)
            .filter(|(x, _)| x.starts_with(s))
            .all(|(x, y)| x == y)
    };
    assert!(first("01"), "station 1 moved");
    assert!(!first("02"), "station 2 did not move");
    for bad in ["1", "1,x", "-1,0.5"] {
        let r = sim("bad", &["--object-error", bad]);
        assert_eq!(r.code, 2, "{bad}: {}", r.all());
        assert!(
            r.stderr.contains("MM,DEG") || r.stderr.contains("not a number"),
            "{}",
            r.stderr
        );
    }
}
