//! `pipeline apply MODEL FILES...`: the daily use in a gait lab — correct recordings with a
//! model fitted earlier, outside any study.
//!
//! Each file is ingested (into `OUT/sessions/ID/`, `ID` the file name without extensions)
//! and every record corrected (`OUT/sessions/ID/corrected.parquet`, and `.csv` with
//! `--csv`). The tracker settings default to those of the model's calibration sessions
//! (format, units, output lists; stations those of the lists); flags override them, and a
//! model is applied to recordings with other units or output lists only with
//! `--allow-other-tracker-settings`. One file failing does not stop the others.

use std::path::PathBuf;

use clap::Args;

use crate::apply::correct as apply;
use crate::config::Session;
use crate::config::raw::RawRole;
use crate::config::raw::{RawFormat, RawLengthUnit, RawStationList, RawTracker};
use crate::config::study::{Ingest, stem, tracker_from_raw, valid_id};
use crate::formats::records::RecordBuf;
use crate::layout;
use crate::model::file::Model;
use crate::simulate::cli::{FormatArg, UnitArg};

/// Correct recordings with a model file.
#[derive(Clone, Debug, Args)]
pub struct ApplyArgs {
    /// The model (model.json from a study's fit).
    pub model: PathBuf,
    /// Raw recordings (FASTRAK ASCII or binary; .gz and .zst read transparently).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Output folder.
    #[arg(long, default_value = "corrected")]
    pub out: PathBuf,
    /// Raw format (default: the model's calibration sessions').
    #[arg(long, value_enum)]
    pub format: Option<FormatArg>,
    /// Output list of every station (default: the model's).
    #[arg(long, value_delimiter = ',')]
    pub output_list: Option<Vec<u16>>,
    /// Position unit (default: the model's).
    #[arg(long, value_enum)]
    pub units: Option<UnitArg>,
    /// Active stations (default: the model's calibration stations).
    #[arg(long, value_delimiter = ',')]
    pub stations: Option<Vec<u8>>,
    /// Tracker slot rate, Hz (default: the model's).
    #[arg(long)]
    pub rate_hz: Option<f64>,
    /// Also write the corrected poses as CSV.
    #[arg(long)]
    pub csv: bool,
    /// Apply the model even if the units or output lists differ from its calibration sessions'.
    #[arg(long)]
    pub allow_other_tracker_settings: bool,
}

/// Why the command could not run at all.
#[derive(Debug, thiserror::Error)]
pub enum ApplyCommandError {
    #[error(transparent)]
    Model(#[from] crate::model::file::ModelError),
    #[error("tracker settings: {0}")]
    Tracker(String),
}

/// What happened to each file.
#[derive(Debug)]
pub struct ApplyCommandReport {
    pub lines: Vec<String>,
    pub failed: usize,
}

fn raw_tracker(model: &Model, args: &ApplyArgs) -> RawTracker {
    let format = match args.format {
        Some(FormatArg::FastrakAscii) => RawFormat::FastrakAscii,
        Some(FormatArg::FastrakBinary) => RawFormat::FastrakBinary,
        Some(FormatArg::Table) => RawFormat::Table,
        None if model.tracker.format == "fastrak_binary" => RawFormat::FastrakBinary,
        None => RawFormat::FastrakAscii,
    };
    let units = match args.units {
        Some(UnitArg::In) => Some(RawLengthUnit::Inch),
        Some(UnitArg::Cm) => Some(RawLengthUnit::Centimetre),
        None => match model.tracker.units.as_deref() {
            Some("cm") => Some(RawLengthUnit::Centimetre),
            Some("in") => Some(RawLengthUnit::Inch),
            _ => None,
        },
    };
    let model_stations: Vec<u8> = model
        .tracker
        .output_lists
        .keys()
        .filter_map(|k| k.parse().ok())
        .collect();
    let stations = args.stations.clone().unwrap_or(model_stations);
    let (output_list, station_output_lists) = match &args.output_list {
        Some(l) => (l.clone(), Vec::new()),
        None => {
            let lists: Vec<RawStationList> = stations
                .iter()
                .filter_map(|s| {
                    model.tracker.output_lists.get(&s.to_string()).map(|l| RawStationList {
                        station: *s,
                        output_list: l.clone(),
                    })
                })
                .collect();
            (lists.first().map_or(vec![2, 4, 1], |l| l.output_list.clone()), lists)
        }
    };
    RawTracker {
        format,
        stations,
        output_list,
        station_output_lists,
        units,
        rate_hz: args.rate_hz.unwrap_or(if model.tracker.rate_hz > 0.0 {
            model.tracker.rate_hz
        } else {
            120.0
        }),
        table: None,
    }
}

/// Runs the command.
pub fn run(args: &ApplyArgs) -> Result<ApplyCommandReport, ApplyCommandError> {
    let model = Model::load(&args.model)?;
    let raw = raw_tracker(&model, args);
    if raw.format == RawFormat::Table {
        return Err(ApplyCommandError::Tracker(
            "tables need a column mapping: use a study with stages.apply.model instead".into(),
        ));
    }
    let tracker = tracker_from_raw(&raw).map_err(|ps| {
        ApplyCommandError::Tracker(
            ps.iter()
                .map(|p| format!("{}: {}", p.path, p.message))
                .collect::<Vec<_>>()
                .join("; "),
        )
    })?;
    if !args.allow_other_tracker_settings
        && let Some(why) = apply::incompatibility(&model.tracker, &apply::tracker_info(&tracker))
    {
        return Err(ApplyCommandError::Tracker(format!(
            "{why}; pass --allow-other-tracker-settings to apply it anyway"
        )));
    }
    let compiled = model.compile();
    let params = Ingest {
        resplit_fused_lines: true,
        max_defective_fraction: 0.5,
    };
    let cancel = std::sync::atomic::AtomicBool::new(false);
    let mut report = ApplyCommandReport {
        lines: Vec::new(),
        failed: 0,
    };
    for file in &args.files {
        let id = stem(file);
        if !valid_id(&id) {
            report.failed += 1;
            report.lines.push(format!(
                "{}: FAILED: {id:?} is not usable as a folder name",
                file.display()
            ));
            continue;
        }
        let session = Session {
            id: id.clone(),
            role: RawRole::Measurement,
            path: file.clone(),
            file: file.display().to_string(),
            tracker: tracker.clone(),
            entry: 0,
            optical: None,
        };
        let result = (|| -> Result<String, String> {
            let ing =
                crate::ingest::task::run(&session, &params, &args.out, &cancel, &|_| {}).map_err(|e| e.to_string())?;
            let rt = crate::io::parquet::read_table(&layout::records(&args.out, &id)).map_err(|e| e.to_string())?;
            let recs = RecordBuf::from_table(&rt.table).ok_or("not a records table")?;
            let (table, stats) = apply::correct_records(&compiled, &id, &recs);
            let dir = layout::session_dir(&args.out, &id);
            if args.csv {
                crate::io::csv::write_csv(&dir.join("corrected.csv"), &apply::spec(), &table)
                    .map_err(|e| e.to_string())?;
            }
            let kv = vec![
                (
                    "pipeline.tool_version".to_string(),
                    env!("CARGO_PKG_VERSION").to_string(),
                ),
                ("pipeline.model".to_string(), args.model.display().to_string()),
                ("pipeline.model_hash".to_string(), model.provenance.config_hash.clone()),
            ];
            crate::io::parquet::write_table(&dir.join("corrected.parquet"), &apply::spec(), table, &kv)
                .map_err(|e| e.to_string())?;
            Ok(format!(
                "{}: {} records, {} corrected, {} refused, {:.1}% outside the calibration box ({} defective lines) -> {}",
                file.display(),
                ing.records,
                stats.corrected,
                stats.refused,
                100.0 * stats.outside_fraction(),
                ing.defective,
                dir.join("corrected.parquet").display()
            ))
        })();
        match result {
            Ok(line) => report.lines.push(line),
            Err(e) => {
                report.failed += 1;
                report.lines.push(format!("{}: FAILED: {e}", file.display()));
            }
        }
    }
    Ok(report)
}
