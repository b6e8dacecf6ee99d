//! The health shell: after a run, each summarized variant's validation sessions are
//! checked against their baseline and appended to `OUT/history.parquet`.

use std::path::Path;

use crate::config::study::Study;
use crate::health::check::{self, HealthRow, RunInfo};
use crate::health::history;
use crate::io::error::IoError;
use crate::layout;
use crate::run::report::RunReport;
use crate::study_tables::rows::VariantRow;
use crate::workspace::Workspace;

/// What a run added to the history.
#[derive(Clone, Debug, Default)]
pub struct Recorded {
    /// This run's rows (variants in study order, sessions by id).
    pub rows: Vec<HealthRow>,
    /// Every row of the history, this run's last.
    pub history: Vec<HealthRow>,
    /// To print (a corrupt history set aside).
    pub warnings: Vec<String>,
    /// The overall summary rows of the summarized variants, read once here and shown by
    /// the report page.
    pub summaries: Vec<VariantRow>,
}

impl Recorded {
    /// The flagged rows of this run.
    pub fn flagged(&self) -> impl Iterator<Item = &HealthRow> {
        self.rows.iter().filter(|r| r.flagged)
    }
}

/// blake3 of the model file a variant applied: its own fit's, else the given one.
fn model_blake3(study: &Study, out: &Path, variant: usize) -> String {
    let v = &study.variants[variant];
    let own = layout::model(out, &v.name);
    let path = if own.exists() {
        Some(own)
    } else {
        v.stages.apply.model.clone()
    };
    path.and_then(|p| std::fs::read(p).ok())
        .map_or(String::new(), |b| blake3::hash(&b).to_hex().to_string())
}

/// Checks every variant whose summary this run made or reused and appends the rows to
/// the history (written atomically). `started_unix_s` is the run's start, as in its
/// manifest.
pub fn record(study: &Study, report: &RunReport, started_unix_s: f64) -> Result<Recorded, IoError> {
    let out = report.out_dir.as_path();
    let ws = Workspace::new(out);
    let summarized = report.summarized_variants();
    let (mut all, warning) = history::read_or_set_aside(out, started_unix_s as u64);
    let mut rec = Recorded {
        warnings: warning.into_iter().collect(),
        ..Recorded::default()
    };
    if summarized.is_empty() {
        rec.history = all;
        return Ok(rec);
    }
    let date = crate::common::time::utc_iso(started_unix_s);
    let earlier: Vec<HealthRow> = all
        .iter()
        .filter(|r| r.run_started_unix_s < started_unix_s)
        .cloned()
        .collect();
    let variants: Vec<&crate::config::variants::Variant> = summarized.iter().map(|&i| &study.variants[i]).collect();
    rec.summaries = crate::study_tables::task::read_rows(&ws, &variants)?;
    for i in summarized {
        let v = &study.variants[i];
        let rows: Vec<VariantRow> = rec.summaries.iter().filter(|r| r.variant == v.name).cloned().collect();
        let model = model_blake3(study, out, i);
        let run = RunInfo {
            started_unix_s,
            date: &date,
            model_blake3: &model,
        };
        rec.rows
            .extend(check::evaluate(&v.name, &rows, &v.stages.health, &earlier, &run));
    }
    all.extend(rec.rows.iter().cloned());
    history::write(out, &all)?;
    rec.history = all;
    Ok(rec)
}
