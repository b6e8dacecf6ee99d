//! A simulated session: the scene (field, noise, object), the operator's motion, each
//! record's true, distorted and measured pose, stream defects, and the files written (the
//! raw log, its ground truth, optionally an optical recording).

use std::io::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Matrix3, UnitQuaternion};

use crate::common::columns::{ColumnData, ColumnType as T, Table, TableSpec, col};
use crate::common::geometry::{Quat, Vec3, quat_from_fastrak_euler_deg};
use crate::common::object::{Object, StationPose};
use crate::common::random::Rng;
use crate::config::raw::{RawFormat, RawLengthUnit};
use crate::formats::output_list::{Encoding, Layout};
use crate::simulate::field::{Field, Metal, Receiver, Slab};
use crate::simulate::motion::{Trajectory, Volume};

/// FASTRAK-like measurement noise and spikes.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Noise {
    /// RMS of the position noise vector, mm (FASTRAK: 0.8 mm).
    pub position_rms_mm: f64,
    /// RMS of the rotation noise angle, degrees (FASTRAK: 0.15°).
    pub rotation_rms_deg: f64,
    /// Probability that a record is a spike.
    pub spike_rate: f64,
    /// Spike magnitudes: position (mm) and rotation (degrees), uniform in these ranges.
    pub spike_mm: (f64, f64),
    pub spike_deg: (f64, f64),
}

impl Noise {
    pub fn fastrak() -> Noise {
        Noise {
            position_rms_mm: 0.8,
            rotation_rms_deg: 0.15,
            spike_rate: 3e-4,
            spike_mm: (20.0, 80.0),
            spike_deg: (5.0, 20.0),
        }
    }
    pub fn none() -> Noise {
        Noise {
            position_rms_mm: 0.0,
            rotation_rms_deg: 0.0,
            spike_rate: 0.0,
            spike_mm: (0.0, 0.0),
            spike_deg: (0.0, 0.0),
        }
    }
}

/// Defects of the captured stream.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Defects {
    /// Probability that a record is lost entirely.
    pub drop_rate: f64,
    /// Probability that bytes are lost inside a record (ASCII).
    pub lost_bytes_rate: f64,
    /// Probability that a record's CR LF is lost, fusing it with the next (ASCII).
    pub fuse_rate: f64,
    /// Cut the last record short, without its line ending.
    pub truncate_last: bool,
}

impl Defects {
    pub fn realistic() -> Defects {
        Defects {
            drop_rate: 2e-4,
            lost_bytes_rate: 1e-4,
            fuse_rate: 5e-5,
            truncate_last: true,
        }
    }
    pub fn none() -> Defects {
        Defects {
            drop_rate: 0.0,
            lost_bytes_rate: 0.0,
            fuse_rate: 0.0,
            truncate_last: false,
        }
    }
}

/// A simulated lab.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub field: Field,
    pub object: Object,
    pub volume: Volume,
    pub noise: Noise,
    /// RMS of each receiver's coil gain and orthogonality errors (0 = ideal receivers).
    pub receiver_error: f64,
    /// Seed of the receivers' imperfections (a property of the hardware, not the session).
    pub receiver_seed: u64,
    /// When set, the distortion is exactly this model (METHOD.md's model class) instead of
    /// `field`: for tests with known coefficients.
    pub polynomial: Option<Box<crate::model::file::CompiledModel>>,
}

/// What a tracker whose distortion is exactly `model` reports for the true pose `(p, q)`:
/// the measured position solves `p_m + f_p(p_m) = p` (by fixed point, the field's gradient
/// being small), and `q_m = q_e(f_q(p_m))⁻¹ ⊗ q`.
pub fn measure_with_model(model: &crate::model::file::CompiledModel, p: &Vec3, q: &Quat) -> (Vec3, Quat) {
    let mut phi = vec![0.0; model.basis.len()];
    let mut pm = *p;
    for _ in 0..100 {
        let (fp, _, _) = model.fields_at(&pm, &mut phi);
        let next = p - fp;
        let done = (next - pm).norm() < 1e-12;
        pm = next;
        if done {
            break;
        }
    }
    let (_, v, _) = model.fields_at(&pm, &mut phi);
    let w = (1.0 - v.norm_squared()).max(0.0).sqrt();
    let qe = UnitQuaternion::new_normalize(nalgebra::Quaternion::new(w, v.x, v.y, v.z));
    (pm, crate::common::geometry::canonical(qe.inverse() * q))
}

/// The default scene's distortion: metal a metre or more from the volume, a treadmill slab
/// 65 cm below the transmitter, and the uniform background of the building. Its strengths
/// were chosen (with `simulate --report`) so that the 200 mm tetrahedron, inside 75 cm
/// and 30 cm above the slab, shows pair errors of 6.3 ± 6.2 mm and 1.62 ± 1.48° as
/// measured during the default calibration sweep (thesis table 4.1: 5.7 ± 3.1 mm and
/// 1.54 ± 0.82°, after its 10 mm / 10° outlier filter, hence its narrower spread).
/// The operator's sweeps stay inside the 75 cm hemisphere and come down to 15 cm above the
/// slab, below the 30 cm the thesis excluded; closer still, errors explode.
pub fn default_field() -> Field {
    let b = 0.55;
    Field {
        metals: vec![
            Metal {
                name: "steel cabinet".into(),
                centre_mm: [-800.0, 1500.0, -300.0],
                size_mm: 500.0,
                response: 0.6,
            },
            Metal {
                name: "treadmill motor".into(),
                centre_mm: [700.0, 700.0, 950.0],
                size_mm: 300.0,
                response: 0.6,
            },
            Metal {
                name: "aluminium desk".into(),
                centre_mm: [-1400.0, 400.0, 300.0],
                size_mm: 400.0,
                response: -0.3,
            },
        ],
        slab: Some(Slab {
            z_mm: SLAB_Z_MM,
            reflection: 0.35,
        }),
        background: [[b, 0.3 * b, 0.0], [0.3 * b, -0.5 * b, 0.2 * b], [0.0, 0.2 * b, 0.8 * b]],
        hemisphere: [0.0, 1.0, 0.0],
    }
}

/// Height of the default slab below the transmitter, mm (the transmitter stands 1 m above
/// the floor on a wooden stool; the belt is 35 cm high).
pub const SLAB_Z_MM: f64 = 650.0;

/// The calibration object: a regular tetrahedron with `edge_mm` edges, origin at its
/// centroid, each sensor mounted in a different orientation.
pub fn tetrahedron(edge_mm: f64) -> Object {
    let h = edge_mm / (2.0 * 2f64.sqrt());
    let verts = [[h, h, h], [h, -h, -h], [-h, h, -h], [-h, -h, h]];
    let eulers = [
        [0.0, 0.0, 0.0],
        [90.0, 0.0, 0.0],
        [0.0, 0.0, 90.0],
        [-120.0, 35.0, 45.0],
    ];
    Object {
        name: Some(format!("tetrahedron-{edge_mm}")),
        stations: (0..4)
            .map(|k| StationPose {
                station: k as u8 + 1,
                t: Vec3::from(verts[k]),
                r: quat_from_fastrak_euler_deg(eulers[k][0], eulers[k][1], eulers[k][2]),
            })
            .collect(),
    }
}

/// The object as built rather than as drawn: every station but the first (whose pose
/// fixes the object frame) moved by exactly `mm` in a random direction and turned by
/// exactly `deg` about a random axis, seeded by `seed` (issue 14: mounting errors the
/// study's nominal `object:` block does not know).
pub fn mounted_with_errors(nominal: &Object, mm: f64, deg: f64, seed: u64) -> Object {
    let mut rng = Rng::derived(seed, "object mounting errors");
    let mut o = nominal.clone();
    for st in o.stations.iter_mut().skip(1) {
        let d = Vec3::from(rng.unit_vector());
        let axis = Vec3::from(rng.unit_vector());
        st.t += d * mm;
        st.r = UnitQuaternion::from_scaled_axis(axis * deg.to_radians()) * st.r;
    }
    o
}

/// Euler angles of the tetrahedron's sensors, for printing the study's `object:` block.
pub const TETRAHEDRON_EULER_DEG: [[f64; 3]; 4] = [
    [0.0, 0.0, 0.0],
    [90.0, 0.0, 0.0],
    [0.0, 0.0, 90.0],
    [-120.0, 35.0, 45.0],
];

/// The study file's `object:` block for [`tetrahedron`].
pub fn tetrahedron_yaml(edge_mm: f64) -> String {
    let o = tetrahedron(edge_mm);
    let mut s = format!("object:\n  name: tetrahedron-{edge_mm}\n  stations:\n");
    for (k, st) in o.stations.iter().enumerate() {
        let e = TETRAHEDRON_EULER_DEG[k];
        s.push_str(&format!(
            "    - station: {}\n      position_mm: [{:.6}, {:.6}, {:.6}]\n      euler_deg: [{}, {}, {}]\n",
            st.station, st.t.x, st.t.y, st.t.z, e[0], e[1], e[2]
        ));
    }
    s
}

impl Scene {
    /// The default scene, with the 200 mm tetrahedron.
    pub fn default_scene() -> Scene {
        Scene {
            field: default_field(),
            object: tetrahedron(200.0),
            volume: Volume {
                r_min: 250.0,
                r_max: 650.0,
                z_max: SLAB_Z_MM - 270.0,
                y_min: 200.0,
            },
            noise: Noise::fastrak(),
            receiver_error: 0.0,
            receiver_seed: 2009,
            polynomial: None,
        }
    }

    /// Each station's receiver (its coil errors `N`, none for ideal receivers), in the
    /// object's station order.
    pub fn receivers(&self) -> Vec<Option<Receiver>> {
        if self.receiver_error == 0.0 {
            return vec![None; self.object.stations.len()];
        }
        let mut rng = Rng::new(self.receiver_seed);
        self.object
            .stations
            .iter()
            .map(|_| {
                let mut n = Matrix3::zeros();
                for v in n.iter_mut() {
                    *v = rng.normal() * self.receiver_error;
                }
                Some(Receiver { n })
            })
            .collect()
    }
}

/// What the operator does.
#[derive(Clone, Debug, PartialEq)]
pub enum Protocol {
    /// The thesis' 48 sub-volumes, `dwell_s` each, `transition_s` between them.
    Calibration { dwell_s: f64, transition_s: f64 },
    /// A free sweep of `seconds`.
    Validation { seconds: f64 },
}

/// How the raw log is written.
#[derive(Clone, Debug, PartialEq)]
pub struct Output {
    pub format: RawFormat,
    pub output_list: Vec<u16>,
    pub units: RawLengthUnit,
    /// `None`, `"gz"` or `"zst"`.
    pub compression: Option<&'static str>,
}

/// One session to simulate.
#[derive(Clone, Debug, PartialEq)]
pub struct SessionSpec {
    pub id: String,
    pub seed: u64,
    pub protocol: Protocol,
    pub output: Output,
    pub defects: Defects,
    pub rate_hz: f64,
    /// Seconds of a registration dwell near the transmitter before the protocol (0: none):
    /// see [`crate::simulate::motion::with_registration_dwell`].
    pub register_s: f64,
}

/// One simulated record.
#[derive(Clone, Debug, PartialEq)]
pub struct SimRecord {
    pub cycle: u64,
    pub station: u8,
    pub time_s: f64,
    pub p_true: Vec3,
    pub q_true: Quat,
    /// What the tracker computes before noise (the distortion alone).
    pub p_ideal: Vec3,
    pub q_ideal: Quat,
    /// With noise and spikes.
    pub p_meas: Vec3,
    pub q_meas: Quat,
    pub spike: bool,
}

/// What became of a record in the log.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Fate {
    Written,
    Dropped,
    LostBytes,
    /// Its line ending was lost (it is the first half of a fused line).
    Fused,
    Truncated,
}

impl Fate {
    fn name(self) -> &'static str {
        match self {
            Fate::Written => "written",
            Fate::Dropped => "dropped",
            Fate::LostBytes => "lost_bytes",
            Fate::Fused => "fused",
            Fate::Truncated => "truncated",
        }
    }
}

/// The object's trajectory for a protocol.
pub fn trajectory(scene: &Scene, spec: &SessionSpec) -> Trajectory {
    let mut rng = Rng::derived(spec.seed, "motion");
    let traj = match spec.protocol {
        Protocol::Calibration { dwell_s, transition_s } => {
            crate::simulate::motion::calibration(&mut rng, &scene.volume, dwell_s, transition_s)
        }
        Protocol::Validation { seconds } => crate::simulate::motion::validation(&mut rng, &scene.volume, seconds),
    };
    if spec.register_s > 0.0 {
        crate::simulate::motion::with_registration_dwell(
            &mut Rng::derived(spec.seed, "register"),
            traj,
            spec.register_s,
        )
    } else {
        traj
    }
}

/// Simulates every record of a session (before it is written to a log).
pub fn simulate_records(scene: &Scene, spec: &SessionSpec) -> Vec<SimRecord> {
    let traj = trajectory(scene, spec);
    let mut rng = Rng::derived(spec.seed, "noise");
    let receivers = scene.receivers();
    let n = scene.object.stations.len() as u64;
    let cycles = (traj.duration() * spec.rate_hz / n as f64).floor() as u64;
    let sigma_p = scene.noise.position_rms_mm / 3f64.sqrt();
    let sigma_r = scene.noise.rotation_rms_deg.to_radians() / 3f64.sqrt();
    let mut out = Vec::with_capacity((cycles * n) as usize);
    for c in 0..cycles {
        for (k, st) in scene.object.stations.iter().enumerate() {
            let time_s = (c * n + k as u64) as f64 / spec.rate_hz;
            let pose = traj.pose(time_s);
            let p_true = pose.c + pose.q * st.t;
            let q_true = pose.q * st.r;
            let (p_ideal, q_ideal) = match &scene.polynomial {
                Some(m) => measure_with_model(m, &p_true, &q_true),
                None => scene.field.measure(&p_true, &q_true, receivers[k].as_ref()),
            };
            let mut p_meas = p_ideal + Vec3::new(rng.normal(), rng.normal(), rng.normal()) * sigma_p;
            let rot_noise = Vec3::new(rng.normal(), rng.normal(), rng.normal()) * sigma_r;
            let mut q_meas = UnitQuaternion::from_scaled_axis(rot_noise) * q_ideal;
            let spike = rng.uniform() < scene.noise.spike_rate;
            if spike {
                let (a, b) = scene.noise.spike_mm;
                p_meas += Vec3::from(rng.unit_vector()) * rng.range(a, b);
                let (a, b) = scene.noise.spike_deg;
                q_meas = UnitQuaternion::from_scaled_axis(Vec3::from(rng.unit_vector()) * rng.range(a, b).to_radians())
                    * q_meas;
            }
            out.push(SimRecord {
                cycle: c,
                station: st.station,
                time_s,
                p_true,
                q_true,
                p_ideal,
                q_ideal,
                p_meas,
                q_meas: crate::common::geometry::canonical(q_meas),
                spike,
            });
        }
    }
    out
}

/// Why a simulated session could not be written.
#[derive(Debug, thiserror::Error)]
pub enum SimulateError {
    #[error("output list: {0}")]
    List(#[from] crate::formats::output_list::ListError),
    #[error("record {record}: a value does not fit its ASCII field ({p_mm:?} mm)")]
    Field { record: usize, p_mm: [f64; 3] },
    #[error("compressing: {0}")]
    Compress(std::io::Error),
    #[error("{path}: {source}")]
    Write { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Parquet(#[from] crate::io::parquet::error::ParquetError),
}

/// Writes the records as a raw log; returns the bytes (uncompressed) and each record's fate.
pub fn write_log(records: &[SimRecord], spec: &SessionSpec) -> Result<(Vec<u8>, Vec<Fate>), SimulateError> {
    let mut rng = Rng::derived(spec.seed, "defects");
    let mm = spec.output.units.mm();
    let d = &spec.defects;
    let mut log = Vec::new();
    let mut fates = vec![Fate::Written; records.len()];
    let mut last: std::collections::HashMap<u8, Vec3> = Default::default();
    if spec.output.format == RawFormat::Table {
        log.extend_from_slice(crate::simulate::write::TABLE_HEADER.as_bytes());
    }
    let ascii_layout = match spec.output.format {
        RawFormat::FastrakAscii => Some(Layout::new(&spec.output.output_list, Encoding::Ascii)?),
        RawFormat::FastrakBinary => {
            Layout::new(&spec.output.output_list, Encoding::Binary)?;
            None
        }
        RawFormat::Table => None,
    };
    for (i, r) in records.iter().enumerate() {
        if rng.uniform() < d.drop_rate {
            fates[i] = Fate::Dropped;
            continue;
        }
        let p = r.p_meas / mm;
        let dp = p - last.get(&r.station).copied().unwrap_or(p);
        last.insert(r.station, p);
        let raw = crate::simulate::write::RawValues {
            station: r.station,
            status: b' ',
            p,
            dp,
            q: r.q_meas,
        };
        match spec.output.format {
            RawFormat::FastrakAscii => {
                let layout = ascii_layout.as_ref().expect("ascii");
                let mut line = crate::simulate::write::ascii_record(layout, &raw).ok_or(SimulateError::Field {
                    record: i,
                    p_mm: r.p_meas.into(),
                })?;
                if rng.uniform() < d.lost_bytes_rate {
                    let body = line.len() - 2;
                    let start = 3 + rng.below((body - 4) as u64) as usize;
                    let n = 1 + rng.below(20.min((body - start) as u64)) as usize;
                    line.drain(start..start + n);
                    fates[i] = Fate::LostBytes;
                } else if i + 1 < records.len() && rng.uniform() < d.fuse_rate {
                    line.truncate(line.len() - 2);
                    fates[i] = Fate::Fused;
                }
                log.extend_from_slice(&line);
            }
            RawFormat::FastrakBinary => {
                log.extend(crate::simulate::write::binary_record(&spec.output.output_list, &raw))
            }
            RawFormat::Table => log.extend(crate::simulate::write::table_row(&raw, r.cycle, r.time_s)),
        }
    }
    if d.truncate_last
        && spec.output.format == RawFormat::FastrakAscii
        && let Some(i) = fates.iter().rposition(|f| *f == Fate::Written)
    {
        // the last written record is the end of the log: cut it in the middle
        let len = ascii_layout.as_ref().expect("ascii").len;
        log.truncate(log.len() - len / 2);
        fates[i] = Fate::Truncated;
    }
    Ok((log, fates))
}

/// The contract of `ID.truth.parquet`.
pub fn truth_spec() -> TableSpec {
    let mut columns = vec![
        col("session", T::Utf8, None, "Simulated session id."),
        col(
            "cycle",
            T::U64,
            None,
            "Tracker cycle (matches records.cycle when no whole cycle is lost).",
        ),
        col("station", T::U8, None, "Station number."),
        col("time_s", T::F64, Some("s"), "Sampling time of the record."),
    ];
    for (prefix, what) in [("", "true"), ("ideal_", "distorted, before noise")] {
        columns.extend(crate::common::columns::pose_columns(prefix, |c| match c {
            crate::common::columns::PoseComponent::Position(a) => format!("position {a}, {what}."),
            crate::common::columns::PoseComponent::Orientation(a) => format!("quaternion {a}, {what}."),
        }));
    }
    columns.push(col("spike", T::Bool, None, "The record carries a simulated spike."));
    columns.push(col(
        "fate",
        T::Utf8,
        None,
        "written, dropped, lost_bytes, fused or truncated.",
    ));
    TableSpec {
        name: "truth",
        version: 1,
        description: "Ground truth of a simulated session: every simulated record.",
        columns,
        per_station_pattern: None,
    }
}

/// The truth rows as a [`Table`].
pub fn truth_table(id: &str, records: &[SimRecord], fates: &[Fate]) -> Table {
    let f = |g: &dyn Fn(&SimRecord) -> f64| ColumnData::F64(records.iter().map(g).collect());
    let mut columns = vec![
        ColumnData::ConstStr(id.to_string(), records.len()),
        ColumnData::U64(records.iter().map(|r| r.cycle).collect()),
        ColumnData::U8(records.iter().map(|r| r.station).collect()),
        f(&|r| r.time_s),
    ];
    for ideal in [false, true] {
        let p = move |r: &SimRecord| if ideal { r.p_ideal } else { r.p_true };
        let q = move |r: &SimRecord| if ideal { r.q_ideal } else { r.q_true };
        columns.extend([f(&|r| p(r).x), f(&|r| p(r).y), f(&|r| p(r).z)]);
        columns.extend([f(&|r| q(r).w), f(&|r| q(r).i), f(&|r| q(r).j), f(&|r| q(r).k)]);
    }
    columns.push(ColumnData::Bool(records.iter().map(|r| r.spike).collect()));
    columns.push(ColumnData::Str(fates.iter().map(|f| f.name().to_string()).collect()));
    Table { columns }
}

/// The file name of a session's log.
pub fn log_name(spec: &SessionSpec) -> String {
    let ext = match spec.output.format {
        RawFormat::FastrakAscii => "log",
        RawFormat::FastrakBinary => "bin",
        RawFormat::Table => "csv",
    };
    match spec.output.compression {
        Some(c) => format!("{}.{ext}.{c}", spec.id),
        None => format!("{}.{ext}", spec.id),
    }
}

/// Compresses a log as the spec says.
pub fn compress(log: &[u8], compression: Option<&str>) -> std::io::Result<Vec<u8>> {
    match compression {
        None => Ok(log.to_vec()),
        Some("gz") => {
            let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::best());
            e.write_all(log)?;
            e.finish()
        }
        Some("zst") => zstd::encode_all(log, 19),
        Some(other) => Err(std::io::Error::other(format!("unknown compression {other}"))),
    }
}

/// Simulates a session and writes `DIR/<log>` and `DIR/ID.truth.parquet`.
pub fn write_session(scene: &Scene, spec: &SessionSpec, dir: &Path) -> Result<Vec<PathBuf>, SimulateError> {
    let records = simulate_records(scene, spec);
    let (log, fates) = write_log(&records, spec)?;
    let bytes = compress(&log, spec.output.compression).map_err(SimulateError::Compress)?;
    let log_path = dir.join(log_name(spec));
    write(&log_path, &bytes)?;
    let truth_path = dir.join(format!("{}.truth.parquet", spec.id));
    let kv = crate::common::provenance::Provenance::default()
        .with(
            "simulated",
            "true: this session comes from `pipeline simulate`, not from a tracker",
        )
        .with("tool_version", crate::common::provenance::TOOL_VERSION)
        .with("simulation", describe(scene, spec));
    crate::io::parquet::write::write_table(&truth_path, &truth_spec(), truth_table(&spec.id, &records, &fates), &kv)?;
    Ok(vec![log_path, truth_path])
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), SimulateError> {
    crate::io::atomic::write_atomic(path, bytes).map_err(|source| SimulateError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// The file format of a simulated optical recording.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum OpticalFile {
    /// Vicon Nexus CSV (`ID.optical.csv`).
    Csv,
    /// C3D (`ID.optical.c3d`).
    C3d,
}

/// What [`write_optical`] wrote.
#[derive(Clone, Debug, PartialEq)]
pub struct OpticalWritten {
    pub path: PathBuf,
    pub markers: usize,
    pub frames: usize,
}

/// Simulates the session's optical recording (markers on the object, 100 Hz, 0.1 mm
/// noise, a lab frame and a clock offset: see [`optical`]) and writes it to `dir`,
/// compressed like the log.
pub fn write_optical(
    scene: &Scene,
    spec: &SessionSpec,
    format: OpticalFile,
    dir: &Path,
) -> Result<OpticalWritten, SimulateError> {
    let traj = trajectory(scene, spec);
    let o = crate::simulate::optical::simulate(&traj, &crate::simulate::optical::OpticalSpec::default_for(spec.seed));
    let (name, bytes) = match format {
        OpticalFile::Csv => (
            format!("{}.optical.csv", spec.id),
            crate::formats::optical::vicon_csv::write(&o).into_bytes(),
        ),
        OpticalFile::C3d => (
            format!("{}.optical.c3d", spec.id),
            crate::formats::optical::c3d::write(&o),
        ),
    };
    let ext = spec.output.compression.map_or(String::new(), |c| format!(".{c}"));
    let bytes = compress(&bytes, spec.output.compression).map_err(SimulateError::Compress)?;
    let path = dir.join(format!("{name}{ext}"));
    write(&path, &bytes)?;
    Ok(OpticalWritten {
        path,
        markers: o.markers.len(),
        frames: o.n_frames(),
    })
}

/// A JSON description of the scene and the session (kept in the truth file).
pub fn describe(scene: &Scene, spec: &SessionSpec) -> String {
    serde_json::json!({
        "session": spec.id,
        "seed": spec.seed,
        "protocol": format!("{:?}", spec.protocol),
        "format": spec.output.format.name(),
        "output_list": spec.output.output_list,
        "units": spec.output.units.name(),
        "rate_hz": spec.rate_hz,
        "field": if scene.polynomial.is_some() { serde_json::json!("a polynomial model (--field model)") } else { serde_json::to_value(&scene.field).expect("serialisable") },
        "volume": scene.volume,
        "noise": scene.noise,
        "defects": spec.defects,
        "receiver_error": scene.receiver_error,
        "receiver_seed": scene.receiver_seed,
        "object": scene.object.name,
        "object_stations": scene.object.stations.iter().map(|st| serde_json::json!({
            "station": st.station,
            "position_mm": [st.t.x, st.t.y, st.t.z],
            "quaternion_wxyz": crate::common::geometry::wxyz(&st.r),
        })).collect::<Vec<_>>(),
    })
    .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mounting_errors_move_every_station_but_the_first_by_exactly_the_amounts() {
        let nominal = tetrahedron(200.0);
        let built = mounted_with_errors(&nominal, 1.0, 0.5, 7);
        assert_eq!(built.stations[0], nominal.stations[0]);
        for (b, n) in built.stations.iter().zip(&nominal.stations).skip(1) {
            assert!(((b.t - n.t).norm() - 1.0).abs() < 1e-12);
            assert!((b.r.angle_to(&n.r).to_degrees() - 0.5).abs() < 1e-9);
        }
        assert_eq!(built, mounted_with_errors(&nominal, 1.0, 0.5, 7), "seeded");
        assert_ne!(built, mounted_with_errors(&nominal, 1.0, 0.5, 8));
    }
}
