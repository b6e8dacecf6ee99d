//! The apply task: a session corrected with its variant's model → `corrected.parquet`
//! (and `.csv`), `pairs.parquet` (the pair errors before and after correction, and each
//! frame's fate) and `apply.json`; with an optical truth also `absolute.parquet` and the
//! variant's `truth.json` ([`crate::apply::truth`]). Paths in [`crate::layout`].

use crate::apply::correct::{self, ApplyStats};
use crate::common::metrics::PairErrors;
use crate::common::object::MissingStation;
use crate::config::raw::RawRole;
use crate::config::study::NoObject;
use crate::config::variants::Variant;
use crate::config::{study::Session, study::Study};
use crate::filter::partition;
use crate::filter::rules::fate_name;
use crate::io::error::IoError;
use crate::io::json::write_json;
use crate::io::parquet::{error::ParquetError, write::write_table};
use crate::layout;
use crate::model::file::{CompiledModel, Model, ModelError};
use crate::pairs::errors::{PairErrorTable, pair_table};
use crate::pairs::tables::{self, PairRows};
use crate::truth::absolute::TruthReport;
use crate::workspace::Workspace;

/// Version of the apply stage's output.
pub const STAGE_VERSION: u32 = 1;

/// What the apply task produced.
#[derive(Clone, Debug, PartialEq)]
pub struct ApplyOutcome {
    pub stats: ApplyStats,
    /// Mean distance and rotation errors before and after, over the frames (calibration and
    /// validation sessions).
    pub means: Option<([f64; 2], [f64; 2])>,
    /// The absolute errors' report, for sessions with an optical truth.
    pub truth: Option<TruthReport>,
}

/// Why a session could not be corrected.
#[derive(Debug, thiserror::Error)]
pub enum ApplyError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Write(#[from] ParquetError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error(transparent)]
    NoObject(#[from] NoObject),
    #[error(transparent)]
    Stations(#[from] MissingStation),
    #[error(
        "no calibration model for {role} session {session}: the study has no calibration session and no stages.apply.model"
    )]
    NoModel { role: &'static str, session: String },
    #[error(
        "the model does not fit this session's tracker settings: {0}; set stages.apply.allow_other_tracker_settings to apply it anyway"
    )]
    Incompatible(crate::apply::correct::Incompatibility),
    #[error(transparent)]
    Truth(#[from] crate::apply::truth::TruthError),
}

/// The model a variant applies: its own fit, or the study's `stages.apply.model`.
pub fn model_for(variant: &Variant, ws: &Workspace) -> Result<Model, ModelError> {
    let path = match &variant.stages.apply.model {
        Some(p) => p.clone(),
        None => layout::model(ws.out(), &variant.name),
    };
    let mut m = crate::model::load::load(&path)?;
    m.blend_mm = variant.stages.apply.blend_mm;
    Ok(m)
}

/// Corrects a session with its variant's model.
pub fn run(study: &Study, variant: &Variant, session: &Session, ws: &Workspace) -> Result<ApplyOutcome, ApplyError> {
    if variant.stages.apply.model.is_none() && !study.sessions.iter().any(|s| s.role == RawRole::Calibration) {
        return Err(ApplyError::NoModel {
            role: session.role.name(),
            session: session.id.clone(),
        });
    }
    let model = model_for(variant, ws)?;
    if !variant.stages.apply.allow_other_tracker_settings
        && let Some(why) = correct::incompatibility(&model.tracker, &correct::tracker_info(&session.tracker))
    {
        return Err(ApplyError::Incompatible(why));
    }
    let compiled = model.compile();
    let recs = ws.records_cached(session)?;
    let (table, stats) = correct::correct_records(&compiled, &session.id, &recs);
    let config = serde_json::json!({"stage": "apply", "variant": variant.name, "model": model.provenance.config_hash, "apply": variant.raw.apply});
    let meta = study.provenance(session, "apply", &config);
    let out = ws.out();
    let write_records = variant.stages.apply.records || session.role == RawRole::Measurement;
    if write_records && variant.stages.apply.csv {
        let path = layout::corrected_csv(out, &variant.name, &session.id);
        crate::io::csv::write_csv(&path, &correct::spec(), &table).map_err(|e| IoError::file(&path, e))?;
    }
    if write_records {
        write_table(
            &layout::corrected(out, &variant.name, &session.id),
            &correct::spec(),
            table,
            &meta,
        )?;
    }
    let (mut means, mut truth) = (None, None);
    if session.role != RawRole::Measurement {
        let (m, t) = correct_pairs(study, variant, session, ws, &compiled, &meta)?;
        (means, truth) = (Some(m), t);
    }
    write_json(&layout::apply_report(out, &variant.name, &session.id), &stats)?;
    Ok(ApplyOutcome { stats, means, truth })
}

/// What correcting a session's frames gave: the mean distance and rotation errors before
/// and after, and the absolute errors' report with a truth.
type FrameErrors = (([f64; 2], [f64; 2]), Option<TruthReport>);

/// A calibration or validation session's frames corrected: `pairs.parquet`, and the
/// absolute errors when the session has a truth.
fn correct_pairs(
    study: &Study,
    variant: &Variant,
    session: &Session,
    ws: &Workspace,
    compiled: &CompiledModel,
    meta: &crate::common::provenance::Provenance,
) -> Result<FrameErrors, ApplyError> {
    let object = study.object()?;
    let mode = variant.stages.align;
    let aligned = ws.aligned(session, mode)?;
    let frames = &aligned.0;
    let before = ws.pair_errors(session, mode, object, frames)?;
    let fates = ws.selection(&variant.name, session)?;
    let (corrected, ok) = correct::correct_frames(compiled, frames);
    let mut after = pair_table(object, &corrected)?;
    let np = after.pairs.len();
    for (f, good) in ok.iter().enumerate() {
        if !good {
            for e in &mut after.errors[f * np..(f + 1) * np] {
                *e = PairErrors {
                    distance_mm: f64::NAN,
                    vector_mm: f64::NAN,
                    rotation_deg: f64::NAN,
                };
            }
        }
    }
    let status: Vec<&'static str> = fates.iter().map(|f| fate_name(*f)).collect();
    let labels = partition::labels(frames, &variant.stages.fit.zones);
    let rows = PairRows {
        session: &session.id,
        frames,
        before: &before,
        after: Some(&after),
        status: &status,
        zones: &labels,
    };
    write_table(
        &layout::pairs(ws.out(), &variant.name, &session.id),
        &tables::spec(),
        tables::to_table(&rows),
        meta,
    )?;
    let mean = |t: &PairErrorTable, g: fn(&PairErrors) -> f64| {
        let v: Vec<f64> = t.errors.iter().map(g).filter(|x| !x.is_nan()).collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let means = (
        [mean(&before, |e| e.distance_mm), mean(&before, |e| e.rotation_deg)],
        [mean(&after, |e| e.distance_mm), mean(&after, |e| e.rotation_deg)],
    );
    let truth = if ws.has_truth(session) {
        let kept: Vec<bool> = fates.iter().map(|f| f.is_none()).collect();
        let input = crate::apply::truth::Corrected {
            frames,
            corrected: &corrected,
            ok: &ok,
            kept: &kept,
        };
        Some(crate::apply::truth::absolute_errors(
            variant, session, object, &input, meta, ws,
        )?)
    } else {
        None
    };
    Ok((means, truth))
}
