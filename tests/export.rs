//! `pipeline export-field` (issue 13, point 5): the correction on a grid, as NRRD. The
//! node values are those `pipeline apply` gives records placed at the nodes; pynrrd reads
//! the files (and SimpleITK, where pip can install it, as a displacement field); bad input
//! is refused with what was expected.

use std::path::Path;

use pipeline::common::geometry::{Quat, Vec3};
use pipeline::formats::output_list::{Encoding, Layout};
use pipeline::io::parquet::read::read_table;
use pipeline::simulate::write::{RawValues, ascii_record};

use crate::util::{pipeline, repo};

/// The default study's model, fitted in `dir`.
fn fitted_model(dir: &Path) -> std::path::PathBuf {
    let out = dir.join("out");
    let r = pipeline(&repo(), &["run", "--out", out.to_str().unwrap(), "--progress", "none"]);
    assert_eq!(r.code, 0, "{}", r.all());
    out.join("variants/default/model.json")
}

/// The samples of a NRRD file of doubles or bytes (our own reading: header to the blank
/// line, then raw little-endian).
fn samples(path: &Path) -> (String, Vec<u8>) {
    let bytes = std::fs::read(path).unwrap();
    let at = bytes.windows(2).position(|w| w == b"\n\n").expect("a header") + 2;
    (String::from_utf8(bytes[..at].to_vec()).unwrap(), bytes[at..].to_vec())
}

fn doubles(raw: &[u8]) -> Vec<f64> {
    raw.chunks(8)
        .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
        .collect()
}

/// A FASTRAK ASCII log (list 2,4,1, inches) with one record at each of `nodes` (mm, whole
/// inches), the four stations in turn, orientation zero.
fn log_at(nodes: &[[f64; 3]], path: &Path) {
    let layout = Layout::new(&[2, 4, 1], Encoding::Ascii).unwrap();
    let mut text = Vec::new();
    let mut all = nodes.to_vec();
    while !all.len().is_multiple_of(4) {
        all.push(*nodes.last().unwrap());
    }
    for (i, p) in all.iter().enumerate() {
        let r = RawValues {
            station: (i % 4) as u8 + 1,
            status: b' ',
            p: Vec3::new(p[0] / 25.4, p[1] / 25.4, p[2] / 25.4),
            dp: Vec3::zeros(),
            q: Quat::identity(),
        };
        text.extend(ascii_record(&layout, &r).expect("fits its fields"));
    }
    std::fs::write(path, text).unwrap();
}

#[test]
fn node_values_are_what_apply_gives_records_at_the_nodes() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let model = fitted_model(d);
    // whole inches (25.4 mm apart), inside the calibration box: 11 × 11 × 11 nodes
    let bx = "--box=0,254,127,381,-254,0";
    for what in ["displacement", "orientation", "uncertainty"] {
        let out = d.join(format!("{what}.nrrd"));
        let r = pipeline(
            d,
            &[
                "export-field",
                model.to_str().unwrap(),
                "--spacing",
                "25.4",
                bx,
                "--what",
                what,
                "--out",
                out.to_str().unwrap(),
            ],
        );
        assert_eq!(r.code, 0, "{}", r.all());
        assert!(r.stdout.contains("1331 nodes (11 × 11 × 11"), "{}", r.stdout);
    }
    let (header, raw) = samples(&d.join("displacement.nrrd"));
    assert!(
        header.contains("sizes: 3 11 11 11\n") && header.contains("space origin: (0,127,-254)\n"),
        "{header}"
    );
    let disp = doubles(&raw);
    let rot = doubles(&samples(&d.join("orientation.nrrd")).1);
    let (uheader, uraw) = samples(&d.join("uncertainty.nrrd"));
    assert!(
        uheader.contains(
            "dimension: 3
"
        ) && uheader.contains(
            "sizes: 11 11 11
"
        ),
        "{uheader}"
    );
    let bound = doubles(&uraw);
    assert_eq!((disp.len(), rot.len(), bound.len()), (3 * 1331, 3 * 1331, 1331));
    // the nodes in the file's order: x fastest, then y, then z
    let mut nodes = Vec::new();
    for k in -10..=0 {
        for j in 5..=15 {
            for i in 0..=10 {
                nodes.push([i as f64 * 25.4, j as f64 * 25.4, k as f64 * 25.4]);
            }
        }
    }
    log_at(&nodes, &d.join("nodes.log"));
    let r = pipeline(d, &["apply", model.to_str().unwrap(), "nodes.log", "--out", "applied"]);
    assert_eq!(r.code, 0, "{}", r.all());
    let t = read_table(&d.join("applied/sessions/nodes/corrected.parquet")).unwrap();
    let c = |n: &str| t.f64s(n).unwrap().to_vec();
    let (x, y, z) = (c("corrected_x_mm"), c("corrected_y_mm"), c("corrected_z_mm"));
    let (qw, qx, qy, qz) = (
        c("corrected_qw"),
        c("corrected_qx"),
        c("corrected_qy"),
        c("corrected_qz"),
    );
    assert!(x.len() >= nodes.len());
    let mut worst: [f64; 2] = [0.0, 0.0];
    let applied_bound = c("position_uncertainty_mm");
    for (n, p) in nodes.iter().enumerate() {
        // the ingest reads inches: the node to 1e-13 mm, not always to the bit
        let gap = (applied_bound[n] - bound[n]).abs();
        assert!(
            gap < 1e-9 * bound[n],
            "the uncertainty at node {n}: {} vs {}",
            applied_bound[n],
            bound[n]
        );
        for a in 0..3 {
            let applied = [x[n], y[n], z[n]][a] - p[a];
            worst[0] = worst[0].max((applied - disp[3 * n + a]).abs());
        }
        let q = Quat::from_quaternion(nalgebra::Quaternion::new(qw[n], qx[n], qy[n], qz[n]));
        let v = q.scaled_axis().map(f64::to_degrees);
        for a in 0..3 {
            worst[1] = worst[1].max((v[a] - rot[3 * n + a]).abs());
        }
    }
    assert!(
        worst[0] < 1e-9 && worst[1] < 1e-6,
        "largest differences {worst:?} (mm, °)"
    );
    let moved = disp.iter().map(|v| v.abs()).fold(0.0, f64::max);
    assert!(moved > 0.5, "the field is not zero there: {moved} mm");

    // other readers: pynrrd always; SimpleITK as a displacement field transform where pip
    // can install it
    let script = format!(
        "import nrrd, numpy as np\nd, h = nrrd.read({:?})\nassert d.shape == (3, 11, 11, 11), d.shape\nassert list(h['space origin']) == [0, 127, -254]\nprint(repr(float(d[0, 10, 0, 0])), repr(float(d[2, 0, 10, 10])))",
        d.join("displacement.nrrd").to_str().unwrap()
    );
    let o = crate::util::python().args(["-c", &script]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let got: Vec<f64> = String::from_utf8_lossy(&o.stdout)
        .split_whitespace()
        .map(|v| v.parse().unwrap())
        .collect();
    // node (10, 0, 0) x component; node (0, 10, 10) z component
    assert_eq!(got, vec![disp[3 * 10], disp[3 * (10 * 11 + 10 * 121) + 2]]);
    simple_itk(&d.join("displacement.nrrd"), &nodes[10], &disp[30..33]);
}

/// SimpleITK reads the file as a displacement field transform that moves node `p` by `v`.
fn simple_itk(file: &Path, p: &[f64; 3], v: &[f64]) {
    let Some(mut py) = crate::util::python_with("SimpleITK", "SimpleITK") else {
        return;
    };
    let script = format!(
        "import SimpleITK as sitk\nim = sitk.ReadImage({:?})\nassert im.GetSize() == (11, 11, 11) and im.GetSpacing() == (25.4, 25.4, 25.4), (im.GetSize(), im.GetSpacing())\nt = sitk.DisplacementFieldTransform(sitk.Cast(im, sitk.sitkVectorFloat64))\nprint(*t.TransformPoint(({}, {}, {})))",
        file.to_str().unwrap(),
        p[0],
        p[1],
        p[2]
    );
    let o = py.args(["-c", &script]).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let moved: Vec<f64> = String::from_utf8_lossy(&o.stdout)
        .split_whitespace()
        .map(|x| x.parse().unwrap())
        .collect();
    for a in 0..3 {
        assert!((moved[a] - (p[a] + v[a])).abs() < 1e-9, "{moved:?} vs {p:?} + {v:?}");
    }
}

#[test]
fn bad_spacings_grids_boxes_and_model_versions_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let model = fitted_model(d);
    let m = model.to_str().unwrap();
    let run = |args: &[&str]| {
        let mut all = vec!["export-field", m];
        all.extend(args);
        all.extend(["--out", "f.nrrd"]);
        pipeline(d, &all)
    };
    for (args, code, want) in [
        (
            &["--spacing", "0"][..],
            2,
            "--spacing must be a positive number of millimetres, found 0",
        ),
        (&["--spacing", "-5"][..], 2, "found -5"),
        (
            &["--spacing", "1"][..],
            2,
            "exceed the limit of 10000000: use a larger --spacing",
        ),
        (
            &["--spacing", "50", "--max-nodes", "10"][..],
            2,
            "exceed the limit of 10",
        ),
        (
            &["--spacing", "50", "--box=2000,3000,0,100,0,100"][..],
            2,
            "lies entirely outside the calibration volume",
        ),
        (
            &["--spacing", "50", "--box=1,2,3"][..],
            2,
            "expected six finite numbers",
        ),
    ] {
        let r = run(args);
        assert_eq!(r.code, code, "{args:?}: {}", r.all());
        assert!(r.stderr.contains(want), "{args:?}: {}", r.stderr);
        assert!(!d.join("f.nrrd").exists(), "{args:?} wrote a file");
    }
    // beyond the data: a warning, and the extrapolated nodes in a second volume
    let r = run(&["--spacing", "100", "--box=-1000,1000,0,800,-800,400"]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(
        r.stderr.contains("reaches beyond the calibration volume"),
        "{}",
        r.stderr
    );
    let (header, mask) = samples(&d.join("f-extrapolated.nrrd"));
    assert!(
        header.contains("type: uchar") && header.contains("sizes: 21 9 13\n"),
        "{header}"
    );
    let marked = mask.iter().filter(|&&b| b == 1).count();
    assert!(marked > 0 && marked < mask.len(), "{marked} of {}", mask.len());
    // every node within reach of the calibration data: no mask, and an earlier one is
    // removed
    let r = run(&[
        "--spacing",
        "100",
        "--box=0,200,200,400,-300,0",
        "--extrapolation-mm",
        "300",
    ]);
    assert_eq!(r.code, 0, "{}", r.all());
    assert!(!d.join("f-extrapolated.nrrd").exists());
    // a model file of another format version
    let text = std::fs::read_to_string(&model)
        .unwrap()
        .replacen("\"version\": 7", "\"version\": 6", 1);
    std::fs::write(d.join("v6.json"), text).unwrap();
    let r = pipeline(d, &["export-field", "v6.json", "--spacing", "50", "--out", "g.nrrd"]);
    assert_eq!(r.code, 1, "{}", r.all());
    assert!(
        r.stderr.contains("model file version 6 is not supported"),
        "{}",
        r.stderr
    );
    assert!(!d.join("g.nrrd").exists());
}
