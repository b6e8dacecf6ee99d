//! `pipeline export-field MODEL --spacing MM [--what displacement|uncertainty|orientation]
//! [--box …] [--max-nodes N] [--extrapolation-mm D] --out FILE.nrrd`: a model's correction on a regular grid, as NRRD.

use std::path::PathBuf;
use std::process::ExitCode;

use pipeline::export::command::{ExportRequest, MAX_NODES, export};
use pipeline::export::field::What;
use pipeline::export::grid::Box3;

use super::exit;

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum WhatArg {
    /// `corrected(p) − p` of a record measured at each node, mm (a 3-vector a node: loads
    /// in 3D Slicer as a grid transform).
    Displacement,
    /// The 95 % bound of the correction's own position error at each node, mm (a scalar).
    Uncertainty,
    /// The rotation the correction applies at each node, as a rotation vector in degrees.
    Orientation,
}

#[derive(clap::Args)]
pub struct ExportFieldArgs {
    /// The model file (`model.json` of a study's fit).
    model: PathBuf,
    /// Distance between nodes, mm; the nodes are at its multiples in the transmitter frame.
    #[arg(long, allow_negative_numbers = true)]
    spacing: f64,
    /// Which field.
    #[arg(long, value_enum, default_value_t = WhatArg::Displacement)]
    what: WhatArg,
    /// The box to cover, `XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX` (mm, transmitter frame; default:
    /// the calibration box). Beyond the calibration volume: a warning, and the
    /// extrapolated nodes marked in FILE-extrapolated.nrrd; entirely outside it: refused.
    #[arg(long = "box", value_name = "XMIN,XMAX,YMIN,YMAX,ZMIN,ZMAX", value_parser = Box3::parse, allow_hyphen_values = true)]
    bounds: Option<Box3>,
    /// Refuse grids of more nodes.
    #[arg(long, default_value_t = MAX_NODES)]
    max_nodes: u64,
    /// A node is extrapolated (FILE-extrapolated.nrrd) when no calibration sensor position
    /// is within this distance, mm (as `stages.apply.extrapolation_mm`).
    #[arg(long, default_value_t = pipeline::apply::config::DEFAULT_EXTRAPOLATION_MM)]
    extrapolation_mm: f64,
    /// The NRRD file to write.
    #[arg(long)]
    out: PathBuf,
}

pub fn exec(args: &ExportFieldArgs) -> ExitCode {
    let req = ExportRequest {
        model: args.model.clone(),
        spacing_mm: args.spacing,
        what: match args.what {
            WhatArg::Displacement => What::Displacement,
            WhatArg::Orientation => What::Orientation,
            WhatArg::Uncertainty => What::Uncertainty,
        },
        bounds: args.bounds,
        max_nodes: args.max_nodes,
        extrapolation_mm: args.extrapolation_mm,
        out: args.out.clone(),
    };
    match export(&req) {
        Ok(done) => {
            for w in &done.warnings {
                eprintln!("{w}");
            }
            let [nx, ny, nz] = done.grid.sizes;
            println!(
                "{} nodes ({nx} × {ny} × {nz}, {} mm apart, from {:?} mm); {} extrapolated, {} refused by the model",
                done.grid.nodes(),
                done.grid.spacing_mm,
                done.grid.origin(),
                done.extrapolated,
                done.refused
            );
            for f in &done.files {
                println!("wrote {}", f.display());
            }
            ExitCode::SUCCESS
        }
        Err(e) => {
            exit::print_error(&e);
            match e {
                pipeline::export::command::ExportError::Grid(_)
                | pipeline::export::command::ExportError::OutsideVolume { .. }
                | pipeline::export::command::ExportError::Extrapolation(_)
                | pipeline::export::command::ExportError::NoUncertainty => ExitCode::from(exit::USAGE),
                _ => ExitCode::from(exit::FAILURE),
            }
        }
    }
}
