//! The report page's shell: reads what the run wrote (models, filter reports, diagnostics,
//! figures; the summaries the health record has read), builds [`PageData`] and writes
//! `study/report.html` atomically.

use std::collections::BTreeMap;
use std::path::Path;

use crate::common::columns::ColumnData;
use crate::config::study::Study;
use crate::health::record::Recorded;
use crate::io::error::IoError;
use crate::io::parquet::read::read_columns;
use crate::layout;
use crate::page::sections::{self, FilterCounts, PageData, SessionStatus, VariantInfo};
use crate::run::manifest::Manifest;
use crate::run::report::{RunReport, TaskReport};

/// Variants shown in full (tables, models, figures); the others are in the headline.
pub const MAX_VARIANTS: usize = 8;

/// A task's error as the page lists it, if it failed or was skipped.
fn error_of(t: &TaskReport) -> Option<String> {
    match &t.result {
        Err(e) if !e.is_interruption() && !e.is_not_selected() => Some(format!("{}: {e}", t.label)),
        _ => None,
    }
}

/// Ingest diagnostics of a session, counted by reason (none when it has no file).
fn diagnostics(out: &Path, id: &str) -> Result<BTreeMap<String, u64>, IoError> {
    let path = layout::diagnostics(out, id);
    let mut counts = BTreeMap::new();
    if !path.exists() {
        return Ok(counts);
    }
    let t = read_columns(&path, &["reason"])?;
    match t.column("reason") {
        Some(ColumnData::Str(v)) => v.iter().for_each(|r| *counts.entry(r.clone()).or_insert(0) += 1),
        Some(ColumnData::Labels(k, v)) => k
            .iter()
            .for_each(|&i| *counts.entry(v[i as usize].clone()).or_insert(0) += 1),
        _ => {}
    }
    Ok(counts)
}

/// The SVG figures of a folder, by file name: `(caption, svg)`.
fn svgs(dir: &Path, what: &str) -> Vec<(String, String)> {
    let Ok(entries) = std::fs::read_dir(layout::figures_dir(dir)) else {
        return Vec::new();
    };
    let mut paths: Vec<_> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "svg"))
        .collect();
    paths.sort();
    paths
        .into_iter()
        .filter_map(|p| {
            let svg = std::fs::read_to_string(&p).ok()?;
            let stem = p.file_stem()?.to_string_lossy().into_owned();
            Some((format!("{what}: {stem}"), svg))
        })
        .collect()
}

/// What the page shows of variant `i`: model, filter reports.
fn variant_info(study: &Study, out: &Path, i: usize) -> VariantInfo {
    let v = &study.variants[i];
    let model = std::fs::read_to_string(layout::model(out, &v.name))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let filters = study
        .sessions
        .iter()
        .filter_map(|s| {
            let text = std::fs::read_to_string(layout::filter_report(out, &v.name, &s.id)).ok()?;
            let f: FilterCounts = serde_json::from_str(&text).ok()?;
            Some((s.id.clone(), f))
        })
        .collect();
    VariantInfo {
        name: v.name.clone(),
        model,
        filters,
    }
}

/// Writes `OUT/study/report.html` for the run `report` of `study`.
pub fn write(study: &Study, report: &RunReport, manifest: &Manifest, health: &Recorded) -> Result<(), IoError> {
    let out = report.out_dir.as_path();
    let sessions = study
        .sessions
        .iter()
        .enumerate()
        .map(|(i, s)| SessionStatus {
            id: s.id.clone(),
            role: format!("{:?}", s.role).to_lowercase(),
            errors: report
                .tasks
                .iter()
                .filter(|t| t.task.session() == Some(i))
                .filter_map(error_of)
                .collect(),
        })
        .collect();
    let other_errors = report
        .tasks
        .iter()
        .filter(|t| t.task.session().is_none())
        .filter_map(error_of)
        .collect();
    let summarized = report.summarized_variants();
    let shown = &summarized[..summarized.len().min(MAX_VARIANTS)];
    let mut figures = Vec::new();
    for &i in shown {
        let name = &study.variants[i].name;
        figures.extend(svgs(&layout::variant_dir(out, name), &format!("variant {name}")));
    }
    figures.extend(svgs(&layout::study_dir(out), "study"));
    let mut diags = Vec::new();
    for s in &study.sessions {
        diags.push((s.id.clone(), diagnostics(out, &s.id)?));
    }
    let inputs = manifest
        .tasks
        .iter()
        .flat_map(|t| t.sources.iter().map(|s| (s.path.clone(), s.blake3.clone())))
        .collect();
    let data = PageData {
        study: &study.name,
        description: study.description.as_deref(),
        manifest,
        sessions,
        other_errors,
        rows: &health.summaries,
        variants: shown.iter().map(|&i| variant_info(study, out, i)).collect(),
        more_variants: summarized.len() - shown.len(),
        diagnostics: diags,
        figures,
        health: &health.rows,
        history: &health.history,
        inputs,
    };
    crate::io::json::write_text(&layout::report_page(out), &sections::page(&data))
}
