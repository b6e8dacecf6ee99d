//! `pipeline apply MODEL FILES…`: corrects recordings with a model fitted earlier,
//! outside any study (`pipeline::apply::command`).

use std::path::PathBuf;
use std::process::ExitCode;

use pipeline::apply::command::ApplyRequest;
use pipeline::config::raw::RawLengthUnit;

use super::exit;
use super::inspect::Unit;
use super::simulate::Format;

/// Correct recordings with a model file.
#[derive(clap::Args)]
pub struct ApplyArgs {
    /// The model (model.json from a study's fit).
    model: PathBuf,
    /// Raw recordings (FASTRAK ASCII or binary; .gz and .zst read transparently).
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "corrected")]
    out: PathBuf,
    /// Raw format (default: the model's calibration sessions').
    #[arg(long, value_enum)]
    format: Option<Format>,
    /// Output list of every station (default: the model's).
    #[arg(long, value_delimiter = ',')]
    output_list: Option<Vec<u16>>,
    /// Position unit (default: the model's).
    #[arg(long, value_enum)]
    units: Option<Unit>,
    /// Active stations (default: the model's calibration stations).
    #[arg(long, value_delimiter = ',')]
    stations: Option<Vec<u8>>,
    /// Tracker slot rate, Hz (default: the model's).
    #[arg(long)]
    rate_hz: Option<f64>,
    /// Also write the corrected poses as CSV.
    #[arg(long)]
    csv: bool,
    /// Apply the model even if the units or output lists differ from its calibration sessions'.
    #[arg(long)]
    allow_other_tracker_settings: bool,
    /// A record is `extrapolated` when no calibration sensor position is within this
    /// distance, mm (as `stages.apply.extrapolation_mm`).
    #[arg(long, default_value_t = pipeline::apply::config::DEFAULT_EXTRAPOLATION_MM)]
    extrapolation_mm: f64,
}

pub fn exec(args: &ApplyArgs) -> ExitCode {
    let request = ApplyRequest {
        model: args.model.clone(),
        files: args.files.clone(),
        out: args.out.clone(),
        format: args.format.map(Into::into),
        output_list: args.output_list.clone(),
        units: args.units.map(RawLengthUnit::from),
        stations: args.stations.clone(),
        rate_hz: args.rate_hz,
        csv: args.csv,
        allow_other_tracker_settings: args.allow_other_tracker_settings,
        extrapolation_mm: args.extrapolation_mm,
    };
    match pipeline::apply::command::run(&request) {
        Ok(r) => {
            for l in &r.lines {
                println!("{l}");
            }
            if r.failed > 0 {
                eprintln!("{} of {} file(s) failed", r.failed, args.files.len());
                ExitCode::from(exit::SESSIONS_FAILED)
            } else {
                ExitCode::SUCCESS
            }
        }
        Err(e) => {
            exit::print_error(&e);
            ExitCode::from(exit::FAILURE)
        }
    }
}
