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

use crate::apply::correct as apply;
use crate::apply::task::{RecordsOut, correct_chunk};
use crate::common::provenance::Provenance;
use crate::config::paths::stem;
use crate::config::paths::valid_id;
use crate::config::raw::RawRole;
use crate::config::raw::{RawFormat, RawLengthUnit, RawStationList, RawTracker};
use crate::config::study::Session;
use crate::config::tracker::tracker_from_raw;
use crate::ingest::config::Ingest;
use crate::ingest::task::IngestError;
use crate::io::error::IoError;
use crate::io::parquet::error::ParquetError;
use crate::layout;
use crate::model::file::Model;

/// What to correct, and how (the CLI's `pipeline apply` options).
#[derive(Clone, Debug, PartialEq)]
pub struct ApplyRequest {
    /// The model (model.json from a study's fit).
    pub model: PathBuf,
    /// Raw recordings (FASTRAK ASCII or binary; .gz and .zst read transparently).
    pub files: Vec<PathBuf>,
    /// Output folder.
    pub out: PathBuf,
    /// Raw format (default: the model's calibration sessions').
    pub format: Option<RawFormat>,
    /// Output list of every station (default: the model's).
    pub output_list: Option<Vec<u16>>,
    /// Position unit (default: the model's).
    pub units: Option<RawLengthUnit>,
    /// Active stations (default: the model's calibration stations).
    pub stations: Option<Vec<u8>>,
    /// Tracker slot rate, Hz (default: the model's).
    pub rate_hz: Option<f64>,
    /// Also write the corrected poses as CSV.
    pub csv: bool,
    /// Apply the model even if the units or output lists differ from its calibration
    /// sessions'.
    pub allow_other_tracker_settings: bool,
    /// The extrapolation distance, mm.
    pub extrapolation_mm: f64,
}

/// Why one file could not be corrected (the others go on).
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    #[error("{0:?} is not usable as a folder name")]
    Id(String),
    #[error(transparent)]
    Ingest(#[from] IngestError),
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Write(#[from] ParquetError),
    #[error(transparent)]
    Apply(#[from] crate::apply::task::ApplyError),
}

/// Why the command could not run at all.
#[derive(Debug, thiserror::Error)]
pub enum ApplyCommandError {
    #[error("--extrapolation-mm {0}: expected a distance more than 0 and at most 1000 mm")]
    Extrapolation(f64),
    #[error(transparent)]
    Model(#[from] crate::model::file::ModelError),
    #[error("tracker settings: tables need a column mapping: use a study with stages.apply.model instead")]
    Table,
    #[error("tracker settings: {}", .0.iter().map(|p| format!("{}: {}", p.path, p.message)).collect::<Vec<_>>().join("; "))]
    Tracker(Vec<crate::config::problem::Problem>),
    #[error("tracker settings: {0}; pass --allow-other-tracker-settings to apply it anyway")]
    Incompatible(apply::Incompatibility),
}

/// What happened to each file.
#[derive(Debug)]
pub struct ApplyCommandReport {
    pub lines: Vec<String>,
    pub failed: usize,
}

fn raw_tracker(model: &Model, args: &ApplyRequest) -> RawTracker {
    let format = match args.format {
        Some(f) => f,
        None if model.tracker.format == "fastrak_binary" => RawFormat::FastrakBinary,
        None => RawFormat::FastrakAscii,
    };
    let units = match args.units {
        Some(u) => Some(u),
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
pub fn run(args: &ApplyRequest) -> Result<ApplyCommandReport, ApplyCommandError> {
    let model = crate::model::load::load(&args.model)?;
    let raw = raw_tracker(&model, args);
    if raw.format == RawFormat::Table {
        return Err(ApplyCommandError::Table);
    }
    let tracker = tracker_from_raw(&raw).map_err(ApplyCommandError::Tracker)?;
    if !args.allow_other_tracker_settings
        && let Some(why) = apply::incompatibility(&model.tracker, &apply::tracker_info(&tracker))
    {
        return Err(ApplyCommandError::Incompatible(why));
    }
    if !(args.extrapolation_mm.is_finite() && args.extrapolation_mm > 0.0 && args.extrapolation_mm <= 1000.0) {
        return Err(ApplyCommandError::Extrapolation(args.extrapolation_mm));
    }
    let compiled =
        model
            .compile()
            .with_reach(args.extrapolation_mm)
            .map_err(|e| crate::model::file::ModelError::Invalid {
                path: args.model.display().to_string(),
                source: e.into(),
            })?;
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
        let result = correct_file(args, file, &tracker, (&model, &compiled), &params, &cancel);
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

/// Ingests one file and corrects its records; returns the line the command prints.
fn correct_file(
    args: &ApplyRequest,
    file: &std::path::Path,
    tracker: &crate::config::study::Tracker,
    (model, compiled): (&Model, &crate::model::file::CompiledModel),
    params: &Ingest,
    cancel: &std::sync::atomic::AtomicBool,
) -> Result<String, FileError> {
    let id = stem(file);
    if !valid_id(&id) {
        return Err(FileError::Id(id));
    }
    let session = Session {
        id: id.clone(),
        role: RawRole::Measurement,
        path: file.to_path_buf(),
        file: file.display().to_string(),
        tracker: tracker.clone(),
        entry: 0,
        optical: None,
    };
    let ing = crate::ingest::task::run(&session, params, &args.out, cancel, &|_| {})?;
    let meta = Provenance::tool()
        .with("model", args.model.display().to_string())
        .with("model_hash", model.provenance.config_hash.clone());
    let path = layout::session_corrected(&args.out, &id, "parquet");
    let csv = layout::session_corrected(&args.out, &id, "csv");
    let mut out = RecordsOut::create(&path, args.csv.then_some(csv.as_path()), &meta)?;
    let ws = crate::workspace::Workspace::new(&args.out);
    let t = ws.tables(&session)?;
    let encoder = out.parquet.encoder();
    let mut stats = apply::ApplyStats::default();
    crate::chunks::map_ordered(
        t.chunks(),
        |j| correct_chunk(compiled, (&t, j), &encoder, args.csv),
        |_, (enc, csv, s)| {
            stats.add(&s);
            out.append(enc, csv)
        },
    )?;
    out.finish()?;
    Ok(format!(
        "{}: {} records, {} corrected, {} refused, {:.1}% outside the calibration box, {:.1}% extrapolated ({} defective lines) -> {}",
        file.display(),
        ing.records,
        stats.corrected,
        stats.refused,
        100.0 * stats.outside_fraction(),
        100.0 * stats.extrapolated as f64 / stats.records.max(1) as f64,
        ing.defective,
        path.display()
    ))
}
