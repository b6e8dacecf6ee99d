//! `pipeline inspect FILE`: describes a raw log, one of our Parquet files or an optical
//! recording (`pipeline::inspect`).

use std::path::PathBuf;
use std::process::ExitCode;

use pipeline::config::raw::RawLengthUnit;
use pipeline::inspect::{InspectFormat, InspectRequest};

use super::exit;

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Format {
    Auto,
    FastrakAscii,
    FastrakBinary,
    Parquet,
    /// A Vicon Nexus CSV export or a C3D file.
    Optical,
}

/// A FASTRAK position unit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Unit {
    In,
    Cm,
}

impl From<Unit> for RawLengthUnit {
    fn from(u: Unit) -> RawLengthUnit {
        match u {
            Unit::In => RawLengthUnit::Inch,
            Unit::Cm => RawLengthUnit::Centimetre,
        }
    }
}

/// Describe a raw log or a Parquet file of the pipeline.
#[derive(clap::Args)]
pub struct InspectArgs {
    /// The file (raw log, possibly .gz/.zst, or .parquet).
    file: PathBuf,
    /// Format; `auto` looks at the file.
    #[arg(long, value_enum, default_value_t = Format::Auto)]
    format: Format,
    /// FASTRAK output list (default: guessed from the record lengths).
    #[arg(long, value_delimiter = ',')]
    output_list: Option<Vec<u16>>,
    /// Position unit of the log (default: inches, FASTRAK's default).
    #[arg(long, value_enum)]
    units: Option<Unit>,
    /// Active stations (default: those seen in the headers).
    #[arg(long, value_delimiter = ',')]
    stations: Option<Vec<u8>>,
}

pub fn exec(args: &InspectArgs) -> ExitCode {
    let request = InspectRequest {
        file: args.file.clone(),
        format: match args.format {
            Format::Auto => InspectFormat::Auto,
            Format::FastrakAscii => InspectFormat::FastrakAscii,
            Format::FastrakBinary => InspectFormat::FastrakBinary,
            Format::Parquet => InspectFormat::Parquet,
            Format::Optical => InspectFormat::Optical,
        },
        output_list: args.output_list.clone(),
        units: args.units.map(RawLengthUnit::from),
        stations: args.stations.clone(),
    };
    exit::report(pipeline::inspect::run(&request).map(|text| print!("{text}")))
}
