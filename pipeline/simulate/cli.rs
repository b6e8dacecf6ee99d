//! The `pipeline simulate` command's arguments and driver.

use std::path::PathBuf;

use clap::{Args, ValueEnum};

use super::{Defects, Noise, Output, Protocol, SLAB_Z_MM, Scene, SessionSpec, SimRecord};
use crate::common::metrics::pair_errors;
use crate::config::raw::{RawFormat, RawLengthUnit};

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ProtocolArg {
    /// The thesis protocol: 48 sub-volumes × 15 s with wrist rotations.
    Calibration,
    /// A free sweep through the volume.
    Validation,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FormatArg {
    FastrakAscii,
    FastrakBinary,
    Table,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum UnitArg {
    In,
    Cm,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum CompressArg {
    None,
    Gz,
    Zst,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FieldArg {
    /// Metal objects and a treadmill slab (the default scene).
    Physical,
    /// No distortion at all.
    None,
    /// Exactly the polynomial model of `--model FILE` (known coefficients).
    Model,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum OnOff {
    Realistic,
    None,
}

/// Writes a simulated session: its raw log and its ground truth (ID.truth.parquet).
/// Everything it writes is SIMULATED: a synthetic field, not a tracker's recording.
#[derive(Clone, Debug, Args)]
pub struct SimulateArgs {
    /// Output folder.
    #[arg(long, required_unless_present = "print_object")]
    pub out: Option<PathBuf>,
    /// Session id (the log is named ID.log, ID.log.zst, …).
    #[arg(long, default_value = "sim")]
    pub id: String,
    /// What the operator does.
    #[arg(long, value_enum, default_value_t = ProtocolArg::Calibration)]
    pub protocol: ProtocolArg,
    /// Duration of a validation sweep, s.
    #[arg(long, default_value_t = 60.0)]
    pub seconds: f64,
    /// Calibration: seconds in each of the 48 sub-volumes.
    #[arg(long, default_value_t = 15.0)]
    pub dwell: f64,
    /// Calibration: seconds between sub-volumes.
    #[arg(long, default_value_t = 1.5)]
    pub transition: f64,
    /// Random seed (motion, noise and defects derive from it).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Raw format.
    #[arg(long, value_enum, default_value_t = FormatArg::FastrakAscii)]
    pub format: FormatArg,
    /// FASTRAK output list, e.g. 2,4,1.
    #[arg(long, value_delimiter = ',', default_value = "2,4,1")]
    pub output_list: Vec<u16>,
    /// Position unit of the log.
    #[arg(long, value_enum, default_value_t = UnitArg::In)]
    pub units: UnitArg,
    /// Compression of the log.
    #[arg(long, value_enum, default_value_t = CompressArg::None)]
    pub compress: CompressArg,
    /// Distortion field.
    #[arg(long, value_enum, default_value_t = FieldArg::Physical)]
    pub field: FieldArg,
    /// Tracker noise and spikes (0.8 mm, 0.15° RMS).
    #[arg(long, value_enum, default_value_t = OnOff::Realistic)]
    pub noise: OnOff,
    /// Stream defects (dropped records, lost bytes, fused lines, truncated end).
    #[arg(long, value_enum, default_value_t = OnOff::Realistic)]
    pub defects: OnOff,
    /// Edge of the tetrahedral object, mm.
    #[arg(long, default_value_t = 200.0)]
    pub edge_mm: f64,
    /// The model file for `--field model`.
    #[arg(long, required_if_eq("field", "model"))]
    pub model: Option<PathBuf>,
    /// A JSON file describing the distortion field (metals, slab, hemisphere) instead of
    /// the default scene's; `--field none` still wins.
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// RMS coil gain/orthogonality error of each receiver (0: ideal receivers).
    #[arg(long, default_value_t = 0.0)]
    pub receiver_error: f64,
    /// Print the pair error statistics of the session (inside 75 cm and 30 cm above the
    /// slab, and everywhere).
    #[arg(long)]
    pub report: bool,
    /// Print the study's `object:` block for this object and exit.
    #[arg(long)]
    pub print_object: bool,
    /// Also write the session's optical recording (markers on the object, 100 Hz, 0.1 mm
    /// noise, a lab frame and a clock offset: see `simulate::optical`) as a Vicon Nexus CSV
    /// (`ID.optical.csv`) or a C3D file (`ID.optical.c3d`).
    #[arg(long, value_enum)]
    pub optical: Option<OpticalFormat>,
    /// Seconds the object is first held near the transmitter (0.19 m, where distortion is
    /// smallest) before the protocol: a registration dwell for the optical truth.
    #[arg(long, default_value_t = 0.0)]
    pub register_dwell: f64,
}

/// The optical recording's file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum OpticalFormat {
    Csv,
    C3d,
}

/// Why a simulation failed.
#[derive(Debug, thiserror::Error)]
#[error("simulate: {0}")]
pub struct SimulateError(pub String);

impl SimulateArgs {
    pub fn scene(&self) -> Result<Scene, SimulateError> {
        let mut s = Scene::default_scene();
        s.object = super::tetrahedron(self.edge_mm);
        if let Some(path) = &self.scene {
            let text = std::fs::read_to_string(path).map_err(|e| SimulateError(format!("{}: {e}", path.display())))?;
            s.field = serde_json::from_str(&text).map_err(|e| SimulateError(format!("{}: {e}", path.display())))?;
        }
        if self.field == FieldArg::None {
            s.field = super::field::Field::none();
        }
        if self.field == FieldArg::Model {
            let path = self.model.as_ref().expect("clap requires --model");
            let m = crate::model::file::Model::load(path).map_err(|e| SimulateError(e.to_string()))?;
            s.polynomial = Some(Box::new(m.compile()));
        }
        if self.noise == OnOff::None {
            s.noise = Noise::none();
        }
        s.receiver_error = self.receiver_error;
        Ok(s)
    }

    pub fn spec(&self) -> SessionSpec {
        SessionSpec {
            id: self.id.clone(),
            seed: self.seed,
            register_s: self.register_dwell,
            protocol: match self.protocol {
                ProtocolArg::Calibration => Protocol::Calibration {
                    dwell_s: self.dwell,
                    transition_s: self.transition,
                },
                ProtocolArg::Validation => Protocol::Validation { seconds: self.seconds },
            },
            output: Output {
                format: match self.format {
                    FormatArg::FastrakAscii => RawFormat::FastrakAscii,
                    FormatArg::FastrakBinary => RawFormat::FastrakBinary,
                    FormatArg::Table => RawFormat::Table,
                },
                output_list: self.output_list.clone(),
                units: match self.units {
                    UnitArg::In => RawLengthUnit::Inch,
                    UnitArg::Cm => RawLengthUnit::Centimetre,
                },
                compression: match self.compress {
                    CompressArg::None => None,
                    CompressArg::Gz => Some("gz"),
                    CompressArg::Zst => Some("zst"),
                },
            },
            defects: if self.defects == OnOff::None {
                Defects::none()
            } else {
                Defects::realistic()
            },
            rate_hz: 120.0,
        }
    }
}

/// What `--report` measures.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReportKind {
    /// True poses against the object's geometry: the stations' 8.3 ms sampling skew alone.
    Skew,
    /// Distorted poses (before noise) against the true poses at the same instants: the
    /// distortion alone.
    Distortion,
    /// What the tracker reports (skew, distortion, noise, spikes) against the geometry.
    Measured,
}

/// Pair error statistics over a session's frames, for `--report`.
pub fn error_report(scene: &Scene, records: &[SimRecord], kind: ReportKind) -> String {
    let pairs = scene.object.pairs();
    let n = scene.object.stations.len();
    let mut inside = [Vec::new(), Vec::new()];
    let mut all = [Vec::new(), Vec::new()];
    for frame in records.chunks_exact(n) {
        let ok = frame
            .iter()
            .all(|r| r.p_true.norm() <= 750.0 && r.p_true.z <= SLAB_Z_MM - 300.0);
        for pr in &pairs {
            let (a, b) = (&frame[pr.i], &frame[pr.j]);
            let e = match kind {
                ReportKind::Skew => pair_errors(pr, &a.p_true, &a.q_true, &b.p_true, &b.q_true),
                ReportKind::Measured => pair_errors(pr, &a.p_meas, &a.q_meas, &b.p_meas, &b.q_meas),
                ReportKind::Distortion => {
                    let d = b.p_true - a.p_true;
                    let truth = crate::common::object::Pair {
                        i: pr.i,
                        j: pr.j,
                        t_ij: a.q_true.inverse() * d,
                        r_ij: a.q_true.inverse() * b.q_true,
                        l_ij: d.norm(),
                    };
                    pair_errors(&truth, &a.p_ideal, &a.q_ideal, &b.p_ideal, &b.q_ideal)
                }
            };
            all[0].push(e.distance_mm);
            all[1].push(e.rotation_deg);
            if ok {
                inside[0].push(e.distance_mm);
                inside[1].push(e.rotation_deg);
            }
        }
    }
    let ms = |v: &[f64]| {
        let m = v.iter().sum::<f64>() / v.len().max(1) as f64;
        let sd = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len().max(2) - 1) as f64).sqrt();
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let p95 = s.get(s.len() * 95 / 100).copied().unwrap_or(0.0);
        let max = s.last().copied().unwrap_or(0.0);
        format!("{m:.2} ± {sd:.2} (P95 {p95:.2}, max {max:.1})")
    };
    let title = match kind {
        ReportKind::Skew => "station time skew alone (true poses)",
        ReportKind::Distortion => "distortion alone (before noise, same instants)",
        ReportKind::Measured => "as measured (skew, distortion, noise, spikes)",
    };
    format!(
        "pair errors, {title}:\n  inside 75 cm and 30 cm above the slab ({} pairs): distance {} mm, rotation {} °\n  everywhere ({} pairs): distance {} mm, rotation {} °\n",
        inside[0].len(),
        ms(&inside[0]),
        ms(&inside[1]),
        all[0].len(),
        ms(&all[0]),
        ms(&all[1]),
    )
}

/// Runs the command.
pub fn run(args: &SimulateArgs) -> Result<(), SimulateError> {
    if args.print_object {
        print!("{}", super::tetrahedron_yaml(args.edge_mm));
        return Ok(());
    }
    let dir = args.out.clone().expect("clap requires --out");
    let scene = args.scene()?;
    let spec = args.spec();
    let paths = super::write_session(&scene, &spec, &dir).map_err(SimulateError)?;
    for p in &paths {
        println!("wrote {}", p.display());
    }
    if let Some(format) = args.optical {
        let traj = super::trajectory(&scene, &spec);
        let o = super::optical::simulate(&traj, &super::optical::OpticalSpec::default_for(spec.seed));
        let (name, bytes) = match format {
            OpticalFormat::Csv => (
                format!("{}.optical.csv", spec.id),
                crate::formats::optical::vicon_csv::write(&o).into_bytes(),
            ),
            OpticalFormat::C3d => (
                format!("{}.optical.c3d", spec.id),
                crate::formats::optical::c3d::write(&o),
            ),
        };
        let ext = spec.output.compression.map_or(String::new(), |c| format!(".{c}"));
        let bytes = super::compress(&bytes, spec.output.compression)
            .map_err(|e| SimulateError(format!("compressing the optical recording: {e}")))?;
        let path = dir.join(format!("{name}{ext}"));
        crate::io::atomic::write_atomic(&path, &bytes)
            .map_err(|e| SimulateError(format!("{}: {e}", path.display())))?;
        println!(
            "wrote {} ({} markers, {} frames)",
            path.display(),
            o.markers.len(),
            o.n_frames()
        );
    }
    if args.report {
        let records = super::simulate_records(&scene, &spec);
        for kind in [ReportKind::Skew, ReportKind::Distortion, ReportKind::Measured] {
            print!("{}", error_report(&scene, &records, kind));
        }
    }
    Ok(())
}
