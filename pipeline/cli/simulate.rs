//! `pipeline simulate --out DIR [...]`: writes a simulated session (its raw log and ground
//! truth, optionally its optical recording) with `pipeline::simulate`. Everything it
//! writes is SIMULATED: a synthetic field, not a tracker's recording.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, ValueEnum};

use pipeline::config::raw::{RawFormat, RawLengthUnit};
use pipeline::simulate::report::{ReportKind, error_report};
use pipeline::simulate::{
    session::Defects, session::Noise, session::OpticalFile, session::Output, session::Protocol, session::Scene,
    session::SessionSpec,
};

use super::exit;

#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum ProtocolArg {
    /// The thesis protocol: 48 sub-volumes × 15 s with wrist rotations.
    Calibration,
    /// A free sweep through the volume.
    Validation,
}

/// A raw log's format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Format {
    FastrakAscii,
    FastrakBinary,
    Table,
}

impl From<Format> for RawFormat {
    fn from(f: Format) -> RawFormat {
        match f {
            Format::FastrakAscii => RawFormat::FastrakAscii,
            Format::FastrakBinary => RawFormat::FastrakBinary,
            Format::Table => RawFormat::Table,
        }
    }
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
    #[arg(long, value_enum, default_value_t = Format::FastrakAscii)]
    pub format: Format,
    /// FASTRAK output list, e.g. 2,4,1.
    #[arg(long, value_delimiter = ',', default_value = "2,4,1")]
    pub output_list: Vec<u16>,
    /// Position unit of the log.
    #[arg(long, value_enum, default_value_t = super::inspect::Unit::In)]
    pub units: super::inspect::Unit,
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
    /// RMS coil gain/orthogonality error of each receiver (0: ideal receivers): each
    /// sensor's measured coupling is `(I + N) S`, `N` a 3×3 matrix of that RMS drawn from
    /// `--sensor-seed`.
    #[arg(long, default_value_t = 0.0)]
    pub receiver_error: f64,
    /// Seed of the sensors' own errors: sessions recorded with the same sensors share it.
    #[arg(long, default_value_t = 2009)]
    pub sensor_seed: u64,
    /// Mounting errors of the object, `MM,DEG`: stations 2–4 (every station but the first,
    /// which fixes the object frame) sit `MM` away and `DEG` turned from where the nominal
    /// object (`--print-object`, the study's `object:` block) says, in directions drawn
    /// from `--object-seed`. The truth file records the true station poses.
    #[arg(long, value_name = "MM,DEG", value_parser = parse_object_error, allow_hyphen_values = true)]
    pub object_error: Option<(f64, f64)>,
    /// Seed of the mounting errors' directions.
    #[arg(long, default_value_t = 1)]
    pub object_seed: u64,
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

/// `MM,DEG`: two non-negative numbers.
fn parse_object_error(s: &str) -> Result<(f64, f64), String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|_| format!("{x:?} is not a number")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [mm, deg] if mm >= 0.0 && deg >= 0.0 && mm.is_finite() && deg.is_finite() => Ok((mm, deg)),
        _ => Err(format!(
            "expected MM,DEG (two non-negative numbers, as 1,0.5), found {s:?}"
        )),
    }
}

/// The optical recording's file format.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum OpticalFormat {
    Csv,
    C3d,
}

/// Why the scene cannot be set up.
#[derive(Debug, thiserror::Error)]
enum SceneError {
    #[error("simulate: {0}")]
    Scene(#[from] pipeline::io::error::IoError),
    #[error("simulate: {0}")]
    Model(#[from] pipeline::model::file::ModelError),
}

impl SimulateArgs {
    fn scene(&self) -> Result<Scene, SceneError> {
        let mut s = Scene::default_scene();
        s.object = pipeline::simulate::session::tetrahedron(self.edge_mm);
        if let Some((mm, deg)) = self.object_error {
            s.object = pipeline::simulate::session::mounted_with_errors(&s.object, mm, deg, self.object_seed);
        }
        if let Some(path) = &self.scene {
            s.field = pipeline::io::json::read_json(path)?;
        }
        if self.field == FieldArg::None {
            s.field = pipeline::simulate::field::Field::none();
        }
        if self.field == FieldArg::Model {
            let path = self.model.as_ref().expect("clap requires --model");
            s.polynomial = Some(Box::new(pipeline::model::load::load(path)?.compile()));
        }
        if self.noise == OnOff::None {
            s.noise = Noise::none();
        }
        s.receiver_error = self.receiver_error;
        s.receiver_seed = self.sensor_seed;
        Ok(s)
    }

    fn spec(&self) -> SessionSpec {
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
                format: self.format.into(),
                output_list: self.output_list.clone(),
                units: RawLengthUnit::from(self.units),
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

/// Runs the command.
pub fn exec(args: &SimulateArgs) -> ExitCode {
    if args.print_object {
        print!("{}", pipeline::simulate::session::tetrahedron_yaml(args.edge_mm));
        return ExitCode::SUCCESS;
    }
    let dir = args.out.clone().expect("clap requires --out");
    let scene = match args.scene() {
        Ok(s) => s,
        Err(e) => return exit::report(Err(e)),
    };
    let spec = args.spec();
    let paths = match pipeline::simulate::session::write_session(&scene, &spec, &dir) {
        Ok(p) => p,
        Err(e) => return exit::report(Err(e)),
    };
    for p in &paths {
        println!("wrote {}", p.display());
    }
    if let Some(format) = args.optical {
        let format = match format {
            OpticalFormat::Csv => OpticalFile::Csv,
            OpticalFormat::C3d => OpticalFile::C3d,
        };
        match pipeline::simulate::session::write_optical(&scene, &spec, format, &dir) {
            Ok(w) => println!(
                "wrote {} ({} markers, {} frames)",
                w.path.display(),
                w.markers,
                w.frames
            ),
            Err(e) => return exit::report(Err(e)),
        }
    }
    if args.report {
        let records = pipeline::simulate::session::simulate_records(&scene, &spec);
        for kind in [ReportKind::Skew, ReportKind::Distortion, ReportKind::Measured] {
            print!("{}", error_report(&scene, &records, kind));
        }
    }
    ExitCode::SUCCESS
}
