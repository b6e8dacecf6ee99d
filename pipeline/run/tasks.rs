//! The IO shells of the stages after ingest: each task reads its inputs from the output
//! folder, calls the stage's pure core and writes its outputs atomically (paths in
//! [`crate::layout`]). Tasks communicate only through these files, which is what lets a
//! run reuse them, shard them, or be killed and resumed.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use crate::common::columns::ColumnData;
use crate::common::frameset::FrameSet;
use crate::common::object::Object;
use crate::config::raw::RawRole;
use crate::config::study::Variant;
use crate::config::{Session, Study};
use crate::filter::partition;
use crate::filter::rules::{self as filter, Fate, FilterInput, FilterReport};
use crate::fit::solve::{self as fit, FitData, FitError};
use crate::formats::records::RecordBuf;
use crate::io::atomic::write_atomic;
use crate::io::parquet::{ParquetError, read_metadata, read_table, write_table};
use crate::model::file::{Constants, FitReport, Model, ModelError, Provenance, RidgeReport, SourceSession};
use crate::pairs::align::{self, AlignMode};
use crate::pairs::tables::{self as pairs, PairErrorTable, PairRows};
use crate::summarize::tables::{self as summarize, PairObs, SummaryRow};
use crate::{apply::correct as apply, layout};

/// Why a task failed.
#[derive(Debug, thiserror::Error)]
pub enum StageError {
    #[error(transparent)]
    Parquet(#[from] ParquetError),
    #[error("{path}: {message}")]
    File { path: PathBuf, message: String },
    #[error("fit: {0}")]
    Fit(#[from] FitError),
    #[error(transparent)]
    Model(#[from] ModelError),
    #[error("{0}")]
    NoModel(String),
    #[error(
        "the model does not fit this session's tracker settings: {0}; set stages.apply.allow_other_tracker_settings to apply it anyway"
    )]
    Incompatible(String),
    #[error("{0}")]
    Input(String),
}

fn file_err(path: &Path, message: impl Into<String>) -> StageError {
    StageError::File {
        path: path.to_path_buf(),
        message: message.into(),
    }
}

fn object(study: &Study) -> Result<&Object, StageError> {
    study
        .object
        .as_ref()
        .ok_or_else(|| StageError::Input("the study has no calibration object".into()))
}

fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<(), StageError> {
    let mut text = serde_json::to_string_pretty(value).expect("serialisable");
    text.push('\n');
    write_atomic(path, text.as_bytes()).map_err(|e| file_err(path, e.to_string()))
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T, StageError> {
    let text = std::fs::read_to_string(path).map_err(|e| file_err(path, e.to_string()))?;
    serde_json::from_str(&text).map_err(|e| file_err(path, e.to_string()))
}

fn kv(study: &Study, session: &Session, stage: &str, config: &serde_json::Value) -> Vec<(String, String)> {
    let text = serde_json::to_string(config).expect("serialisable");
    vec![
        ("pipeline.tool_version".into(), env!("CARGO_PKG_VERSION").into()),
        ("pipeline.study".into(), study.name.clone()),
        ("pipeline.session".into(), session.id.clone()),
        ("pipeline.stage".into(), stage.into()),
        (
            "pipeline.config_hash".into(),
            blake3::hash(text.as_bytes()).to_hex().to_string(),
        ),
        ("pipeline.config".into(), text),
    ]
}

/// Reads a session's aligned frames (for the object's stations' frame set).
pub fn load_aligned(out: &Path, session: &Session, mode: AlignMode) -> Result<Arc<(FrameSet, Vec<bool>)>, StageError> {
    let path = layout::aligned(out, &session.id, mode);
    ALIGNED.get_or_load(&path, || {
        let t = read_table(&path)?;
        pairs::aligned_from(&t, &session.tracker.stations).map_err(|m| file_err(&path, m))
    })
}

/// A read-through cache of decoded session-level inputs, which every variant reads again
/// (a sweep of 33 variants reads the calibration session's aligned frames 66 times). An
/// entry is used only while its file has the same length and modification time; a few
/// entries are kept, the oldest dropped first. It changes no output: it saves decoding.
struct Cache<T> {
    entries: Mutex<Vec<CacheEntry<T>>>,
}

/// A file, its (length, modification time) when it was read, and what it decoded to.
type CacheEntry<T> = (PathBuf, (u64, std::time::SystemTime), Arc<T>);

const CACHE_ENTRIES: usize = 8;

impl<T> Cache<T> {
    const fn new() -> Cache<T> {
        Cache {
            entries: Mutex::new(Vec::new()),
        }
    }

    fn get_or_load(&self, path: &Path, load: impl FnOnce() -> Result<T, StageError>) -> Result<Arc<T>, StageError> {
        let id = std::fs::metadata(path)
            .and_then(|m| Ok((m.len(), m.modified()?)))
            .map_err(|e| file_err(path, e.to_string()))?;
        if let Some((_, _, v)) = self
            .entries
            .lock()
            .expect("cache lock")
            .iter()
            .find(|(p, i, _)| p == path && *i == id)
        {
            return Ok(v.clone());
        }
        // decoded outside the lock: two tasks may decode the same file once each
        let v = Arc::new(load()?);
        let mut e = self.entries.lock().expect("cache lock");
        e.retain(|(p, _, _)| p != path);
        if e.len() >= CACHE_ENTRIES {
            e.remove(0);
        }
        e.push((path.to_path_buf(), id, v.clone()));
        Ok(v)
    }
}

static ALIGNED: Cache<(FrameSet, Vec<bool>)> = Cache::new();
static PAIR_ERRORS: Cache<PairErrorTable> = Cache::new();
static RECORDS: Cache<RecordBuf> = Cache::new();

fn load_pair_errors(
    out: &Path,
    session: &Session,
    mode: AlignMode,
    object: &Object,
    frames: &FrameSet,
) -> Result<Arc<PairErrorTable>, StageError> {
    let path = layout::pair_errors(out, &session.id, mode);
    PAIR_ERRORS.get_or_load(&path, || {
        let t = crate::io::parquet::read_columns(
            &path,
            &[
                "mid_x_mm",
                "mid_y_mm",
                "mid_z_mm",
                "distance_error_mm",
                "vector_error_mm",
                "rotation_error_deg",
            ],
        )?;
        pairs::pair_errors_from(&t, object, frames).map_err(|m| file_err(&path, m))
    })
}

fn load_selection(out: &Path, variant: &str, session: &Session) -> Result<Vec<Fate>, StageError> {
    let path = layout::selection(out, variant, &session.id);
    let t = read_table(&path)?;
    filter::selection_from(&t).map_err(|m| file_err(&path, m))
}

/// What the pairs task produced.
#[derive(Clone, Debug, PartialEq)]
pub struct PairsOutcome {
    pub frames: usize,
    pub aligned: usize,
}

/// Aligns a session's frames and computes their pair errors.
pub fn pairs_task(study: &Study, session: &Session, mode: AlignMode, out: &Path) -> Result<PairsOutcome, StageError> {
    let object = object(study)?;
    let frames_path = layout::frames(out, &session.id);
    let ft = read_table(&frames_path)?;
    let frames = FrameSet::from_table(&ft, &session.tracker.stations).map_err(|m| file_err(&frames_path, m))?;
    let (aligned, ok) = match mode {
        AlignMode::None => (frames.clone(), vec![true; frames.len()]),
        AlignMode::Interpolate => {
            let rp = layout::records(out, &session.id);
            let rt = read_table(&rp)?;
            let recs = RecordBuf::from_table(&rt.table).ok_or_else(|| file_err(&rp, "not a records table"))?;
            align::align(&frames, &recs)
        }
    };
    let errors = pairs::pair_table(object, &aligned).map_err(StageError::Input)?;
    let config = serde_json::json!({"stage": "pairs", "stage_version": pairs::STAGE_VERSION, "align": mode.name(), "object": study.raw.object});
    let meta = kv(study, session, "pairs", &config);
    write_table(
        &layout::aligned(out, &session.id, mode),
        &pairs::aligned_spec(&session.tracker.stations),
        pairs::aligned_table(&session.id, &aligned, &ok),
        &meta,
    )?;
    write_table(
        &layout::pair_errors(out, &session.id, mode),
        &pairs::pair_errors_spec(),
        pairs::pair_errors_table(&session.id, &aligned, &errors),
        &meta,
    )?;
    Ok(PairsOutcome {
        frames: aligned.len(),
        aligned: ok.iter().filter(|b| **b).count(),
    })
}

/// The filters a role uses in a variant.
fn role_filter(variant: &Variant, role: RawRole) -> &filter::FilterParams {
    if role == RawRole::Calibration {
        &variant.stages.filter_calibration
    } else {
        &variant.stages.filter_validation
    }
}

/// Applies a variant's filters and partition to a session.
pub fn filter_task(
    study: &Study,
    variant: &Variant,
    session: &Session,
    out: &Path,
) -> Result<FilterReport, StageError> {
    let object = object(study)?;
    let mode = variant.stages.align;
    let aligned = load_aligned(out, session, mode)?;
    let (frames, ok) = (&aligned.0, &aligned.1);
    let errors = load_pair_errors(out, session, mode, object, frames)?;
    let zones = &variant.stages.fit.zones;
    let labels = partition::labels(frames, zones);
    let params = role_filter(variant, session.role);
    let input = FilterInput {
        frames,
        aligned: ok,
        errors: &errors,
        zones,
        labels: &labels,
        straddling: variant.stages.fit.straddling,
        stream: &session.id,
    };
    let fates = filter::filter(&input, params);
    let report = FilterReport::of(&fates);
    let role_key = if session.role == RawRole::Calibration {
        "calibration"
    } else {
        "validation"
    };
    let config = serde_json::json!({
        "stage": "filter",
        "variant": variant.name,
        "align": mode.name(),
        "filter": if session.role == RawRole::Calibration { &variant.raw.filter.calibration } else { &variant.raw.filter.validation },
        "role": role_key,
        "partition": variant.raw.partition,
    });
    let meta = kv(study, session, "filter", &config);
    write_table(
        &layout::selection(out, &variant.name, &session.id),
        &filter::selection_spec(),
        filter::selection_table(&session.id, frames, &fates),
        &meta,
    )?;
    write_json(&layout::filter_report(out, &variant.name, &session.id), &report)?;
    Ok(report)
}

/// What the fit task produced.
#[derive(Clone, Debug, PartialEq)]
pub struct FitOutcome {
    /// What the residuals below are of: `pair` (object-only fits) or `truth` (direct).
    pub residuals: &'static str,
    pub frames: usize,
    pub orientation_rms: (f64, f64),
    pub position_rms: (f64, f64),
    pub warnings: Vec<String>,
}

/// Fits a variant's model from its calibration sessions (those whose filter task succeeded).
pub fn fit_task(
    study: &Study,
    variant: &Variant,
    sessions: &[&Session],
    missing: &[String],
    out: &Path,
) -> Result<FitOutcome, StageError> {
    let object = object(study)?;
    let k = object.stations.len();
    let mut data = FitData {
        k,
        p: Vec::new(),
        q: Vec::new(),
    };
    let mut provenance = Vec::new();
    let direct = variant.stages.fit.method == fit::Method::Direct;
    // the direct fit's truth per sensor, transmitter frame (registered by the ingest's
    // transform: the fit's constants absorb what that registration misses)
    let (mut truth_p, mut truth_q) = (Vec::new(), Vec::new());
    for s in sessions {
        let aligned = load_aligned(out, s, variant.stages.align)?;
        let frames = &aligned.0;
        let fates = load_selection(out, &variant.name, s)?;
        let map = pairs::station_map(object, frames).map_err(StageError::Input)?;
        let mut kept: Vec<usize> = (0..frames.len()).filter(|&f| fates[f].is_none()).collect();
        if direct {
            let path = layout::truth(out, &s.id);
            if s.optical.is_none() || !path.exists() {
                return Err(StageError::Input(format!(
                    "fit.method: direct needs an optical truth for every calibration session; {} has {}",
                    s.id,
                    if s.optical.is_none() {
                        "no `optical` recording"
                    } else {
                        "an optical recording whose clock or registration could not be estimated (see its ingest)"
                    }
                )));
            }
            let (ingest, truth) = session_truth(out, s, object, frames)?;
            let reg = crate::truth::absolute::Registration::from_ingest(&ingest);
            kept.retain(|&f| truth[f].is_some());
            for &f in &kept {
                for (p, q) in truth[f].as_ref().expect("kept") {
                    let (p, q) = reg.map(p, q);
                    truth_p.push(p);
                    truth_q.push(q);
                }
            }
        }
        for &f in &kept {
            for &i in &map {
                data.p.push(frames.p[i][f]);
                data.q.push(frames.q[i][f]);
            }
        }
        let md = read_metadata(&layout::records(out, &s.id))?.kv;
        provenance.push(SourceSession {
            id: s.id.clone(),
            file: s.file.clone(),
            blake3: md.get("pipeline.source.blake3").cloned().unwrap_or_default(),
            bytes: md
                .get("pipeline.source.bytes")
                .and_then(|b| b.parse().ok())
                .unwrap_or(0),
            frames_used: kept.len(),
        });
    }
    let (chosen, selection) = match &variant.stages.select {
        Some(sp) => {
            let (p, r) = crate::fit::select::select(object, &data, &variant.stages.fit, sp)?;
            (p, Some(r))
        }
        None => (variant.stages.fit.clone(), None),
    };
    let params = &chosen;
    let fitted = if direct {
        fit::fit_direct(object, &data, &truth_p, &truth_q, params)?
    } else {
        fit::fit(object, &data, params)?
    };
    let mut warnings = fitted.warnings.clone();
    for m in missing {
        warnings.push(format!(
            "calibration session {m} failed before the fit and was not used"
        ));
    }
    let config = serde_json::json!({
        "stage": "fit",
        "variant": variant.name,
        "pairs": variant.raw.pairs,
        "filter": variant.raw.filter.calibration,
        "partition": variant.raw.partition,
        "fit": variant.raw.fit,
        "blend_mm": variant.raw.apply.blend_mm,
        "object": study.raw.object,
        "sessions": provenance.iter().map(|p| (&p.id, &p.blake3)).collect::<Vec<_>>(),
    });
    let zero_note = match params.basis {
        crate::model::basis::BasisKind::Monomial => "the constant term is dropped",
        crate::model::basis::BasisKind::Legendre => {
            "the constant coefficient is set to -sum_t c_t phi_t(0), as even Legendre products are not zero there"
        }
    };
    let constants = if direct {
        Constants {
            method: "direct".into(),
            detail: "Fitted with the other coefficients against the optical truth, registered onto the transmitter frame from measured poses near the transmitter (the ingest's truth.json): a misregistration is absorbed by the constants and linear terms.".into(),
            frame: None,
        }
    } else {
        Constants {
            method: "zero_at_centre".into(),
            detail: format!(
                "Pair data cannot see a global rigid motion of the corrected data (METHOD.md 5.4). Both fields are zero at the normalisation centre of {} ({zero_note}){}; relative metrics do not depend on this choice.",
                if params.straddling == partition::Straddling::Drop || params.zones.count() == 1 {
                    "each zone"
                } else {
                    "zone 0; the other zones' constants are fitted from the straddling pairs"
                },
                ", fixed before the position stage"
            ),
            frame: None,
        }
    };
    let model = Model {
        blend_mm: variant.stages.apply.blend_mm,
        constants,
        fit: FitReport {
            method: params.method.name().into(),
            solver: format!("{:?}", params.solver).to_lowercase(),
            ridge: params.ridge.map(|r| RidgeReport {
                position: r.position,
                orientation: r.orientation,
                degree_weighted: r.degree_weighted,
            }),
            huber_k: params.huber_k,
            frames: fitted.frames,
            pairs: fitted.pairs,
            orientation: fitted.orientation.clone(),
            position: fitted.position.clone(),
            warnings: warnings.clone(),
            selection,
        },
        tracker: sessions
            .first()
            .map(|s| apply::tracker_info(&s.tracker))
            .unwrap_or_default(),
        provenance: Provenance {
            study: study.name.clone(),
            config_hash: blake3::hash(config.to_string().as_bytes()).to_hex().to_string(),
            variant: variant.name.clone(),
            tool_version: env!("CARGO_PKG_VERSION").into(),
            calibration_sessions: provenance,
        },
        ..Model::bare(params, fitted.zones.clone())
    };
    let mut model = model;
    if let (false, Some(rp)) = (direct, &variant.stages.reference_pose) {
        model.constants = constants_from_reference(study, out, &model, rp)?;
    } else if !direct && all_have_truth(out, sessions) {
        let g = constants_from_truth(out, variant, sessions, object, &model)?;
        let (r, t) = (g.rotation(), crate::common::geometry::Vec3::from(g.translation_mm));
        model.constants = Constants {
            method: "truth".into(),
            detail: format!(
                "Fixed from the optical truth of the calibration sessions: the fit's constants (fields zero at the normalisation centre) were followed by the rigid motion that takes the corrected poses of the {} calibration sensor positions onto their truth, registered from measured poses near the transmitter ({} left out by the trimming; residual {:.2} mm RMS); it rotates by {:.3} deg.",
                g.used + g.trimmed,
                g.trimmed,
                g.residual_mm,
                crate::common::geometry::angle_deg(&r)
            ),
            frame: Some(crate::model::file::RigidMotion::new(&r, &t)),
        };
    }
    write_json(&layout::model(out, &variant.name), &model)?;
    Ok(FitOutcome {
        residuals: if direct { "truth" } else { "pair" },
        frames: fitted.frames,
        orientation_rms: (fitted.orientation.rms_before, fitted.orientation.rms_after),
        position_rms: (fitted.position.rms_before, fitted.position.rms_after),
        warnings,
    })
}

/// The model a variant applies: its own fit, or the study's `stages.apply.model`.
pub fn model_for(variant: &Variant, out: &Path) -> Result<Model, StageError> {
    let path = match &variant.stages.apply.model {
        Some(p) => p.clone(),
        None => layout::model(out, &variant.name),
    };
    let mut m = Model::load(&path)?;
    m.blend_mm = variant.stages.apply.blend_mm;
    Ok(m)
}

/// What the apply task produced.
#[derive(Clone, Debug, PartialEq)]
pub struct ApplyOutcome {
    pub stats: apply::ApplyStats,
    /// Mean distance and rotation errors before and after, over the frames (calibration and
    /// validation sessions).
    pub means: Option<([f64; 2], [f64; 2])>,
    /// The absolute errors' report, for sessions with an optical truth.
    pub truth: Option<crate::truth::absolute::TruthReport>,
}

/// Corrects a session with its variant's model.
pub fn apply_task(study: &Study, variant: &Variant, session: &Session, out: &Path) -> Result<ApplyOutcome, StageError> {
    if variant.stages.apply.model.is_none() && !study.sessions.iter().any(|s| s.role == RawRole::Calibration) {
        return Err(StageError::NoModel(format!(
            "no calibration model for {} session {}: the study has no calibration session and no stages.apply.model",
            session.role.name(),
            session.id
        )));
    }
    let model = model_for(variant, out)?;
    if !variant.stages.apply.allow_other_tracker_settings
        && let Some(why) = apply::incompatibility(&model.tracker, &apply::tracker_info(&session.tracker))
    {
        return Err(StageError::Incompatible(why));
    }
    let compiled = model.compile();
    let rp = layout::records(out, &session.id);
    let recs = RECORDS.get_or_load(&rp, || {
        let rt = read_table(&rp)?;
        RecordBuf::from_table(&rt.table).ok_or_else(|| file_err(&rp, "not a records table"))
    })?;
    let (table, stats) = apply::correct_records(&compiled, &session.id, &recs);
    let config = serde_json::json!({"stage": "apply", "variant": variant.name, "model": model.provenance.config_hash, "apply": variant.raw.apply});
    let meta = kv(study, session, "apply", &config);
    let write_records = variant.stages.apply.records || session.role == RawRole::Measurement;
    if write_records && variant.stages.apply.csv {
        crate::io::csv::write_csv(
            &layout::corrected_csv(out, &variant.name, &session.id),
            &apply::spec(),
            &table,
        )
        .map_err(|e| file_err(&layout::corrected_csv(out, &variant.name, &session.id), e.to_string()))?;
    }
    if write_records {
        write_table(
            &layout::corrected(out, &variant.name, &session.id),
            &apply::spec(),
            table,
            &meta,
        )?;
    }
    let (mut means, mut truth) = (None, None);
    if session.role != RawRole::Measurement {
        let object = object(study)?;
        let mode = variant.stages.align;
        let aligned = load_aligned(out, session, mode)?;
        let frames = &aligned.0;
        let before = load_pair_errors(out, session, mode, object, frames)?;
        let fates = load_selection(out, &variant.name, session)?;
        let (corrected, ok) = apply::correct_frames(&compiled, frames);
        let mut after = pairs::pair_table(object, &corrected).map_err(StageError::Input)?;
        let np = after.pairs.len();
        for (f, good) in ok.iter().enumerate() {
            if !good {
                for e in &mut after.errors[f * np..(f + 1) * np] {
                    *e = crate::common::metrics::PairErrors {
                        distance_mm: f64::NAN,
                        vector_mm: f64::NAN,
                        rotation_deg: f64::NAN,
                    };
                }
            }
        }
        let status: Vec<&'static str> = fates.iter().map(|f| filter::fate_name(*f)).collect();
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
            &layout::pairs(out, &variant.name, &session.id),
            &pairs::spec(),
            pairs::to_table(&rows),
            &meta,
        )?;
        let mean = |t: &PairErrorTable, g: fn(&crate::common::metrics::PairErrors) -> f64| {
            let v: Vec<f64> = t.errors.iter().map(g).filter(|x| !x.is_nan()).collect();
            v.iter().sum::<f64>() / v.len().max(1) as f64
        };
        means = Some((
            [mean(&before, |e| e.distance_mm), mean(&before, |e| e.rotation_deg)],
            [mean(&after, |e| e.distance_mm), mean(&after, |e| e.rotation_deg)],
        ));
        if session.optical.is_some() && layout::truth(out, &session.id).exists() {
            let kept: Vec<bool> = fates.iter().map(|f| f.is_none()).collect();
            let report = absolute_errors(variant, session, object, frames, (&corrected, &ok), &kept, &meta, out)?;
            truth = Some(report);
        }
    }
    write_json(&layout::apply_report(out, &variant.name, &session.id), &stats)?;
    Ok(ApplyOutcome { stats, means, truth })
}

/// A session's clock and registration (the ingest's `truth.json`) and its sensors' true
/// poses in the lab frame at each of `frames`' times.
type SessionTruth = (
    Truth,
    Vec<Option<Vec<(crate::common::geometry::Vec3, crate::common::geometry::Quat)>>>,
);

fn session_truth(
    out: &Path,
    session: &Session,
    object: &Object,
    frames: &FrameSet,
) -> Result<SessionTruth, StageError> {
    let ingest: Truth = read_json(&layout::truth(out, &session.id))?;
    let track = load_track(out, session)?;
    let truth = crate::truth::absolute::sensor_truth(object, &track, &frames.time_s, ingest.offset_s);
    Ok((ingest, truth))
}

/// Whether every one of `sessions` has an optical truth (a recording whose clock and
/// registration the ingest could estimate).
fn all_have_truth(out: &Path, sessions: &[&Session]) -> bool {
    !sessions.is_empty()
        && sessions
            .iter()
            .all(|s| s.optical.is_some() && layout::truth(out, &s.id).exists())
}

/// The global rigid motion that takes a model's corrected calibration poses onto their
/// registered truth (constants from the truth, METHOD.md 5.4): positions of every sensor of
/// the fitted frames, trimmed.
fn constants_from_truth(
    out: &Path,
    variant: &Variant,
    sessions: &[&Session],
    object: &Object,
    model: &Model,
) -> Result<crate::truth::absolute::Registration, StageError> {
    let compiled = model.compile();
    let (mut from, mut to) = (Vec::new(), Vec::new());
    for s in sessions {
        let aligned = load_aligned(out, s, variant.stages.align)?;
        let frames = &aligned.0;
        let fates = load_selection(out, &variant.name, s)?;
        let map = pairs::station_map(object, frames).map_err(StageError::Input)?;
        let (ingest, truth) = session_truth(out, s, object, frames)?;
        let reg = crate::truth::absolute::Registration::from_ingest(&ingest);
        let (corrected, ok) = apply::correct_frames(&compiled, frames);
        for f in (0..frames.len()).filter(|&f| fates[f].is_none() && ok[f]) {
            let Some(t) = &truth[f] else { continue };
            for (st, &i) in map.iter().enumerate() {
                from.push(corrected.p[i][f]);
                to.push(reg.map(&t[st].0, &t[st].1).0);
            }
        }
    }
    crate::truth::absolute::register(&from, &to).ok_or_else(|| {
        StageError::Input(format!(
            "{} corrected calibration sensor positions have an optical truth: too few to fix the constants from it",
            from.len()
        ))
    })
}

/// Constants from a station's known pose over a time window (`fit.reference_pose`): the
/// rigid motion taking the station's mean corrected pose in the window onto the known one.
fn constants_from_reference(
    study: &Study,
    out: &Path,
    model: &Model,
    rp: &crate::config::raw::RawReferencePose,
) -> Result<Constants, StageError> {
    use crate::common::geometry::{Vec3, canonical};
    let session = study.sessions.iter().find(|s| s.id == rp.session).ok_or_else(|| {
        StageError::Input(format!(
            "stages.fit.reference_pose.session: the study has no session `{}`",
            rp.session
        ))
    })?;
    let path = layout::frames(out, &session.id);
    let ft = read_table(&path)?;
    let frames = FrameSet::from_table(&ft, &session.tracker.stations).map_err(|m| file_err(&path, m))?;
    let k = frames.stations.iter().position(|&s| s == rp.station).ok_or_else(|| {
        StageError::Input(format!(
            "stages.fit.reference_pose.station: session {} has no station {} (it has {:?})",
            session.id, rp.station, frames.stations
        ))
    })?;
    let compiled = model.compile();
    let mut phi = vec![0.0; compiled.basis.len()];
    let (mut ps, mut qs) = (Vec::new(), Vec::new());
    for f in 0..frames.len() {
        let t = frames.record_time[k][f];
        if t < rp.from_s || t > rp.to_s {
            continue;
        }
        let c = compiled.correct(&frames.p[k][f], &frames.q[k][f], &mut phi);
        if c.ok {
            ps.push(c.p);
            qs.push(c.q);
        }
    }
    if ps.is_empty() {
        let (a, b) = (
            frames.record_time[k].first().copied().unwrap_or(f64::NAN),
            frames.record_time[k].last().copied().unwrap_or(f64::NAN),
        );
        return Err(StageError::Input(format!(
            "stages.fit.reference_pose: no corrected record of station {} in [{}, {}] s of session {} (its records span {a:.2} to {b:.2} s)",
            rp.station, rp.from_s, rp.to_s, session.id
        )));
    }
    let n = ps.len() as f64;
    let mean_p = ps.iter().sum::<Vec3>() / n;
    let spread = (ps.iter().map(|p| (p - mean_p).norm_squared()).sum::<f64>() / n).sqrt();
    // the chordal mean of the orientations (signs aligned with the first)
    let mut acc = nalgebra::Vector4::zeros();
    for q in &qs {
        let c = if q.coords.dot(&qs[0].coords) < 0.0 {
            -q.coords
        } else {
            q.coords
        };
        acc += c;
    }
    let mean_q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(acc));
    let known_q =
        crate::common::geometry::quat_from_fastrak_euler_deg(rp.euler_deg[0], rp.euler_deg[1], rp.euler_deg[2]);
    let r = canonical(known_q * mean_q.inverse());
    let t = Vec3::from(rp.position_mm) - r * mean_p;
    Ok(Constants {
        method: "reference_pose".into(),
        detail: format!(
            "Fixed from the known pose of station {} of session {} over {}–{} s ({} records, positions within {spread:.2} mm RMS of their mean): after the polynomials (fields zero at the normalisation centre), the rigid motion taking that station's mean corrected pose onto the known one (rotation {:.3} deg).",
            rp.station,
            session.id,
            rp.from_s,
            rp.to_s,
            ps.len(),
            crate::common::geometry::angle_deg(&r)
        ),
        frame: Some(crate::model::file::RigidMotion::new(&r, &t)),
    })
}

/// A session's optical poses as a [`crate::truth::absolute::Track`] (`optical-poses.parquet`).
fn load_track(out: &Path, session: &Session) -> Result<crate::truth::absolute::Track, StageError> {
    let path = layout::optical_poses(out, &session.id);
    let t = crate::io::parquet::read_columns(&path, &["time_s", "x_mm", "y_mm", "z_mm", "qw", "qx", "qy", "qz"])?;
    let f = |name: &str| match t.column(name) {
        Some(ColumnData::F64(v)) => Ok(v.clone()),
        _ => Err(file_err(&path, format!("column {name} is missing"))),
    };
    let (time_s, x, y, z) = (f("time_s")?, f("x_mm")?, f("y_mm")?, f("z_mm")?);
    let (qw, qx, qy, qz) = (f("qw")?, f("qx")?, f("qy")?, f("qz")?);
    let poses = (0..time_s.len())
        .map(|i| {
            let q = crate::common::geometry::quat_wxyz(qw[i], qx[i], qy[i], qz[i])?;
            (!x[i].is_nan()).then(|| (crate::common::geometry::Vec3::new(x[i], y[i], z[i]), q))
        })
        .collect();
    // the recording's period: the smallest step between frames (gaps only lengthen some)
    let step = time_s
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .fold(f64::INFINITY, f64::min);
    if !step.is_finite() {
        return Err(file_err(&path, "fewer than two optical frames"));
    }
    Ok(crate::truth::absolute::Track {
        time_s,
        poses,
        rate_hz: 1.0 / step,
    })
}

/// The absolute errors of a session against its optical truth, before and after
/// correction (`absolute.parquet`, `truth.json` of the variant's session): see
/// [`crate::truth::absolute as truth`] for the registrations.
#[allow(clippy::too_many_arguments)]
fn absolute_errors(
    variant: &Variant,
    session: &Session,
    object: &Object,
    frames: &FrameSet,
    (corrected, ok): (&FrameSet, &[bool]),
    kept: &[bool],
    meta: &[(String, String)],
    out: &Path,
) -> Result<crate::truth::absolute::TruthReport, StageError> {
    use crate::common::geometry::{Quat, angle_deg};
    use crate::truth::absolute::{TruthReport, absolute_errors, register};
    let map = pairs::station_map(object, frames).map_err(StageError::Input)?;
    let (ingest, truth) = session_truth(out, session, object, frames)?;
    let reg_before = crate::truth::absolute::Registration::from_ingest(&ingest);
    let (mut lab, mut trk) = (Vec::new(), Vec::new());
    for (f, t) in truth.iter().enumerate() {
        if let (Some(t), true) = (t, ok[f]) {
            for (s, &i) in map.iter().enumerate() {
                lab.push(t[s].0);
                trk.push(corrected.p[i][f]);
            }
        }
    }
    let reg_after = register(&lab, &trk).ok_or_else(|| {
        StageError::Input(format!(
            "session {}: {} corrected frames have an optical truth: too few to register it",
            session.id,
            lab.len() / map.len().max(1)
        ))
    })?;
    let errors = absolute_errors(
        &truth,
        &|f, s| (frames.p[map[s]][f], frames.q[map[s]][f]),
        &|f, s| ok[f].then(|| (corrected.p[map[s]][f], corrected.q[map[s]][f])),
        &reg_before,
        &reg_after,
    );
    let stations: Vec<u8> = map.iter().map(|&i| frames.stations[i]).collect();
    write_table(
        &layout::absolute(out, &variant.name, &session.id),
        &crate::truth::absolute::spec(),
        crate::truth::absolute::to_table(&session.id, &errors, &frames.frame, &stations, kept),
        meta,
    )?;
    let mean = |g: &dyn Fn(&crate::truth::absolute::AbsoluteError) -> f64| {
        let v: Vec<f64> = errors.iter().map(g).filter(|x| !x.is_nan()).collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let centroid = lab.iter().sum::<crate::common::geometry::Vec3>() / lab.len() as f64;
    let report = TruthReport {
        offset_s: ingest.offset_s,
        offset_uncertainty_s: ingest.offset_uncertainty_s,
        refinement_deg: angle_deg(&(reg_after.rotation() * reg_before.rotation().inverse())),
        refinement_mm: (reg_after.map(&centroid, &Quat::identity()).0 - reg_before.map(&centroid, &Quat::identity()).0)
            .norm(),
        registration: reg_before,
        refined: reg_after,
        frames: frames.len(),
        frames_with_truth: truth.iter().filter(|t| t.is_some()).count(),
        mean_position_mm: [mean(&|e| e.position_mm[0]), mean(&|e| e.position_mm[1])],
        mean_orientation_deg: [mean(&|e| e.orientation_deg[0]), mean(&|e| e.orientation_deg[1])],
    };
    write_json(&layout::truth_report(out, &variant.name, &session.id), &report)?;
    Ok(report)
}

/// A session's absolute errors (`absolute.parquet`) as observations for the summaries:
/// position and orientation, by the sensor's distance from the transmitter.
fn absolute_obs(path: &Path) -> Result<Vec<PairObs>, StageError> {
    let t = crate::io::parquet::read_columns(
        path,
        &[
            "r_mm",
            "position_error_mm",
            "orientation_error_deg",
            "position_error_after_mm",
            "orientation_error_after_deg",
            "kept",
        ],
    )?;
    let f = |name: &str| match t.column(name) {
        Some(ColumnData::F64(v)) => Ok(v.clone()),
        _ => Err(file_err(path, format!("column {name} is missing"))),
    };
    let kept = match t.column("kept") {
        Some(ColumnData::Bool(v)) => v.clone(),
        _ => return Err(file_err(path, "column kept is missing")),
    };
    let (r, pb, ob, pa, oa) = (
        f("r_mm")?,
        f("position_error_mm")?,
        f("orientation_error_deg")?,
        f("position_error_after_mm")?,
        f("orientation_error_after_deg")?,
    );
    Ok((0..r.len())
        .filter(|&i| !pa[i].is_nan())
        .map(|i| PairObs {
            mid_r_mm: r[i],
            zone: None,
            before: [pb[i], ob[i], f64::NAN],
            after: [pa[i], oa[i], f64::NAN],
            kept: kept[i],
        })
        .collect())
}

/// What the summaries read of one session of a variant.
struct SessionObs {
    pairs: Vec<PairObs>,
    /// The absolute errors, with an optical truth.
    absolute: Option<Vec<PairObs>>,
    /// The frames, coloured by error (calibration sessions' figures).
    frames: Option<Vec<crate::summarize::figures::FramePoint>>,
}

/// Reads a session's pairs (and absolute errors) for the summaries.
fn session_obs(out: &Path, variant: &Variant, s: &Session, frames: bool) -> Result<SessionObs, StageError> {
    let path = layout::pairs(out, &variant.name, &s.id);
    let mut columns = vec![
        "mid_r_mm",
        "zone",
        "status",
        "distance_error_mm",
        "vector_error_mm",
        "rotation_error_deg",
        "distance_error_after_mm",
        "vector_error_after_mm",
        "rotation_error_after_deg",
    ];
    if frames {
        columns.extend(["frame", "mid_x_mm", "mid_y_mm", "mid_z_mm"]);
    }
    let t = crate::io::parquet::read_columns(&path, &columns)?;
    let f = |name: &str| match t.column(name) {
        Some(ColumnData::F64(v)) => Ok(v),
        _ => Err(file_err(&path, format!("column {name} is missing"))),
    };
    let st = |name: &str| match t.column(name) {
        Some(ColumnData::Str(v)) => Ok(v),
        _ => Err(file_err(&path, format!("column {name} is missing"))),
    };
    let (r, zone, status) = (f("mid_r_mm")?, st("zone")?, st("status")?);
    let before = [f("distance_error_mm")?, f("vector_error_mm")?, f("rotation_error_deg")?];
    let after = [
        f("distance_error_after_mm")?,
        f("vector_error_after_mm")?,
        f("rotation_error_after_deg")?,
    ];
    let pairs = (0..r.len())
        .filter(|&i| status[i] != "alignment_gap" && !after[0][i].is_nan())
        .map(|i| PairObs {
            mid_r_mm: r[i],
            zone: zone[i].parse().ok(),
            before: [before[0][i], before[1][i], before[2][i]],
            after: [after[0][i], after[1][i], after[2][i]],
            kept: status[i] == "kept",
        })
        .collect();
    let frames = if frames {
        let frame = match t.column("frame") {
            Some(ColumnData::U64(v)) => v,
            _ => return Err(file_err(&path, "column frame is missing")),
        };
        let (x, y, z) = (f("mid_x_mm")?, f("mid_y_mm")?, f("mid_z_mm")?);
        Some(crate::summarize::figures::frame_points(frame, [x, y, z], before[0]))
    } else {
        None
    };
    let absolute = layout::absolute(out, &variant.name, &s.id);
    let absolute = if absolute.exists() {
        Some(absolute_obs(&absolute)?)
    } else {
        None
    };
    Ok(SessionObs {
        pairs,
        absolute,
        frames,
    })
}

/// Reads `sessions` a few at a time (as many as there are threads, in parallel, with
/// `prepare` of each) and hands each to `each` in order: memory bounded whatever the number
/// of sessions.
fn for_each_session_obs<T: Send>(
    out: &Path,
    variant: &Variant,
    sessions: &[&Session],
    frames: impl Fn(&Session) -> bool + Sync,
    prepare: impl Fn(&Session, &SessionObs) -> T + Sync,
    mut each: impl FnMut(&Session, SessionObs, T) -> Result<(), StageError>,
) -> Result<(), StageError> {
    use rayon::prelude::*;
    for chunk in sessions.chunks(rayon::current_num_threads().max(1)) {
        let read: Vec<Result<(SessionObs, T), StageError>> = chunk
            .par_iter()
            .map(|s| {
                let o = session_obs(out, variant, s, frames(s))?;
                let t = prepare(s, &o);
                Ok((o, t))
            })
            .collect();
        for (s, r) in chunk.iter().zip(read) {
            let (o, t) = r?;
            each(s, o, t)?;
        }
    }
    Ok(())
}

/// The summary of a variant: its tables, and the headline text.
///
/// Each session's rows come from its observations in memory; the pooled rows (every
/// validation session together, the study tables' headline figures) from
/// [`crate::summarize::pooled::Pooled`], reading the validation sessions again for as many passes as
/// its exact quantiles need, so the memory does not grow with the number of sessions.
pub fn summarize_task(
    study: &Study,
    variant: &Variant,
    sessions: &[&Session],
    out: &Path,
) -> Result<String, StageError> {
    let zones = &variant.stages.fit.zones;
    let labels: Vec<String> = (0..zones.count()).map(|z| zones.label(z)).collect();
    let bin_mm = variant.stages.bin_mm;
    let pair_metrics = summarize::METRICS.map(|(n, _)| n);
    let mut pooled =
        crate::summarize::pooled::Pooled::new(bin_mm, &labels, &pair_metrics, crate::summarize::pooled::CAP);
    let mut pooled_absolute =
        crate::summarize::pooled::Pooled::new(bin_mm, &[], &summarize::ABSOLUTE_METRICS, crate::summarize::pooled::CAP);
    let mut rows: Vec<SummaryRow> = Vec::new();
    let mut calibration_frames: Vec<(String, Vec<crate::summarize::figures::FramePoint>)> = Vec::new();
    let figures = |s: &Session| s.role == RawRole::Calibration && variant.stages.figures;
    // each session's rows, computed as its tables are read
    let session_rows = |s: &Session, o: &SessionObs| {
        let mut rows = summarize::session_rows(&s.id, s.role.name(), &o.pairs, bin_mm, &labels);
        if let Some(absolute) = &o.absolute {
            rows.extend(summarize::grouped_rows(
                &s.id,
                s.role.name(),
                absolute,
                bin_mm,
                &[],
                &summarize::ABSOLUTE_METRICS,
            ));
        }
        rows
    };
    for_each_session_obs(out, variant, sessions, figures, session_rows, |s, o, session_rows| {
        rows.extend(session_rows);
        if s.role == RawRole::Validation {
            pooled.feed(&o.pairs);
            if let Some(absolute) = &o.absolute {
                pooled_absolute.feed(absolute);
            }
        }
        if let Some(frames) = o.frames {
            calibration_frames.push((s.id.clone(), frames));
        }
        Ok(())
    })?;
    let validation: Vec<&Session> = sessions
        .iter()
        .copied()
        .filter(|s| s.role == RawRole::Validation)
        .collect();
    while !(pooled.end_pass() & pooled_absolute.end_pass()) {
        for_each_session_obs(
            out,
            variant,
            &validation,
            |_| false,
            |_, _| (),
            |_, o, ()| {
                pooled.feed(&o.pairs);
                if let Some(absolute) = &o.absolute {
                    pooled_absolute.feed(absolute);
                }
                Ok(())
            },
        )?;
    }
    let role = RawRole::Validation.name();
    rows.extend(pooled.rows(summarize::POOLED, role));
    rows.extend(pooled_absolute.rows(summarize::POOLED, role));
    let table = summarize::to_table(&variant.name, &rows);
    let spec = summarize::spec();
    let csv = crate::io::csv::to_csv(&spec, &table);
    write_atomic(&layout::summary(out, &variant.name, "csv"), csv.as_bytes())
        .map_err(|e| file_err(&layout::summary(out, &variant.name, "csv"), e.to_string()))?;
    let config = serde_json::json!({"stage": "summarize", "variant": variant.name, "summarize": variant.raw.summarize});
    let text = serde_json::to_string(&config).expect("serialisable");
    let meta = vec![
        (
            "pipeline.tool_version".to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
        ("pipeline.study".to_string(), study.name.clone()),
        (
            "pipeline.config_hash".to_string(),
            blake3::hash(text.as_bytes()).to_hex().to_string(),
        ),
    ];
    write_table(&layout::summary(out, &variant.name, "parquet"), &spec, table, &meta)?;
    let title = format!("{} — variant {}", study.name, variant.name);
    let md = summarize::markdown(&title, &rows);
    write_atomic(&layout::summary(out, &variant.name, "md"), md.as_bytes())
        .map_err(|e| file_err(&layout::summary(out, &variant.name, "md"), e.to_string()))?;
    let mut tex = String::new();
    for (scope, what) in [("all", "all frames"), ("filtered", "frames kept by the filters")] {
        tex.push_str(&summarize::latex(
            &format!(
                "Pair errors before and after correction, {what} ({}, variant {})",
                study.name, variant.name
            ),
            &format!("tab:{}-{}-{scope}", study.name, variant.name),
            &rows,
            scope,
        ));
        tex.push('\n');
    }
    write_atomic(&layout::summary(out, &variant.name, "tex"), tex.as_bytes())
        .map_err(|e| file_err(&layout::summary(out, &variant.name, "tex"), e.to_string()))?;
    if variant.stages.figures {
        let dir = layout::figures_dir(&layout::variant_dir(out, &variant.name));
        let draw = |c: crate::figures::canvas::Canvas, stem: &str| {
            let p = dir.join(stem);
            crate::figures::write(&c, &p).map_err(|e| file_err(&p.with_extension("svg"), e.to_string()))
        };
        if let Some(c) = crate::summarize::figures::distance_figure(
            &format!(
                "{}, variant {}: pair errors by distance from the transmitter",
                study.name, variant.name
            ),
            &rows,
        ) {
            draw(c, "error-vs-distance")?;
        }
        for (id, frames) in &calibration_frames {
            if let Some(c) = crate::summarize::figures::frames_figure(
                &format!("{}, calibration session {id}: frames coloured by error", study.name),
                "mean distance error before correction (mm)",
                frames,
            ) {
                draw(c, &format!("frames-{id}"))?;
            }
        }
        // annex VI's map on the absolute error, for calibration sessions with a truth
        for s in sessions.iter().filter(|s| s.role == RawRole::Calibration) {
            let path = layout::absolute(out, &variant.name, &s.id);
            if !path.exists() {
                continue;
            }
            let t = crate::io::parquet::read_columns(&path, &["frame", "x_mm", "y_mm", "z_mm", "position_error_mm"])?;
            let f = |name: &str| match t.column(name) {
                Some(ColumnData::F64(v)) => Ok(v.clone()),
                _ => Err(file_err(&path, format!("column {name} is missing"))),
            };
            let frame = match t.column("frame") {
                Some(ColumnData::U64(v)) => v.clone(),
                _ => return Err(file_err(&path, "column frame is missing")),
            };
            let (x, y, z, e) = (f("x_mm")?, f("y_mm")?, f("z_mm")?, f("position_error_mm")?);
            if let Some(c) = crate::summarize::figures::frames_figure(
                &format!(
                    "{}, calibration session {}: frames coloured by absolute error",
                    study.name, s.id
                ),
                "mean absolute position error before correction (mm)",
                &crate::summarize::figures::frame_points(&frame, [&x, &y, &z], &e),
            ) {
                draw(c, &format!("absolute-frames-{}", s.id))?;
            }
        }
    }
    Ok(summarize::headline(&rows))
}

/// Frames used per calibration session, from the filter reports (for run summaries).
pub fn filter_reports(out: &Path, variant: &str, sessions: &[&Session]) -> BTreeMap<String, FilterReport> {
    sessions
        .iter()
        .filter_map(|s| {
            read_json(&layout::filter_report(out, variant, &s.id))
                .ok()
                .map(|r| (s.id.clone(), r))
        })
        .collect()
}

/// What the optical part of an ingest found.
#[derive(Clone, Debug, PartialEq)]
pub struct OpticalOutcome {
    pub frames: usize,
    pub markers: usize,
    pub rate_hz: f64,
    pub too_few_markers: usize,
    pub residual: usize,
    /// The clock and the registration (`truth.json`), when the study has an object.
    pub truth: Option<Truth>,
    /// Why there is no clock or registration (too few optical poses, no overlap, …): the
    /// session's tracker data is kept, the truth is not.
    pub truth_problem: Option<String>,
}

/// The clock offset and the registration of the lab frame onto the transmitter frame.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Truth {
    /// optical time = tracker time + offset, s.
    pub offset_s: f64,
    pub offset_uncertainty_s: f64,
    /// The speed profiles' correlation at the offset (0 when the offset is configured).
    pub offset_correlation: f64,
    /// `x_transmitter = r x_lab + t`.
    pub rotation_wxyz: [f64; 4],
    pub translation_mm: [f64; 3],
    /// RMS distance between the registered optical sensor positions and the tracker's
    /// (those kept by the trimming), mm.
    pub registration_residual_mm: f64,
    /// Sensor positions used (within `registration_within_mm`, kept by the trimming).
    pub registration_sensors: usize,
    pub registration_within_mm: f64,
    pub note: String,
}

/// A session's optical recording → the object's pose per optical frame
/// (`sessions/ID/optical-poses.parquet`); `None` for sessions without one.
pub fn optical_task(study: &Study, session: &Session, out: &Path) -> Result<Option<OpticalOutcome>, StageError> {
    let Some((path, shown)) = &session.optical else {
        return Ok(None);
    };
    let setup = study
        .optical
        .as_ref()
        .ok_or_else(|| StageError::Input("the study has no `optical` block".into()))?;
    let mut bytes = Vec::new();
    let mut src = crate::formats::source::Source::open(path).map_err(|e| file_err(path, e.to_string()))?;
    std::io::Read::read_to_end(&mut src, &mut bytes).map_err(|e| file_err(path, e.to_string()))?;
    // the blake3 of the bytes on disk, hashed while they were read
    let digest = src.finish().map_err(|e| file_err(path, e.to_string()))?;
    let optical = crate::formats::optical::read(&bytes).map_err(|e| file_err(path, e.to_string()))?;
    let poses = crate::truth::rigid::object_poses(&optical, &setup.markers, setup.max_residual_mm)
        .map_err(|m| file_err(path, m))?;
    let config = serde_json::json!({"stage": "ingest-optical", "optical": study.raw.optical, "file": shown});
    let text = serde_json::to_string(&config).expect("serialisable");
    let meta = vec![
        (
            "pipeline.tool_version".to_string(),
            env!("CARGO_PKG_VERSION").to_string(),
        ),
        ("pipeline.session".to_string(), session.id.clone()),
        ("pipeline.source.path".to_string(), shown.clone()),
        ("pipeline.source.blake3".to_string(), digest.blake3),
        (
            "pipeline.config_hash".to_string(),
            blake3::hash(text.as_bytes()).to_hex().to_string(),
        ),
        ("pipeline.config".to_string(), text),
    ];
    write_table(
        &layout::optical_poses(out, &session.id),
        &crate::truth::rigid::poses_spec(),
        crate::truth::rigid::poses_table(&session.id, &optical, &poses.poses, &poses.reasons),
        &meta,
    )?;
    let (mut truth, mut truth_problem) = (None, None);
    if let Some(object) = &study.object {
        match clock_and_registration(study, session, object, setup, &optical, &poses, out) {
            Ok(t) => {
                write_json(&layout::truth(out, &session.id), &t)?;
                truth = Some(t);
            }
            Err(StageError::Input(m)) => truth_problem = Some(m),
            Err(e) => return Err(e),
        }
    }
    Ok(Some(OpticalOutcome {
        frames: optical.n_frames(),
        markers: optical.markers.len(),
        rate_hz: optical.rate_hz,
        too_few_markers: poses.too_few_markers,
        residual: poses.residual,
        truth,
        truth_problem,
    }))
}

/// The clock offset (from the object's speed in both recordings) and the rigid transform
/// from the lab frame to the transmitter frame (from the object's origin in the frames
/// within `register_within_mm` of the transmitter, measured poses: distortion there is
/// smallest, not zero — the refinement with corrected poses is issue 5's next step).
fn clock_and_registration(
    _study: &Study,
    session: &Session,
    object: &Object,
    setup: &crate::config::study::OpticalSetup,
    optical: &crate::formats::optical::Optical,
    poses: &crate::truth::rigid::ObjectPoses,
    out: &Path,
) -> Result<Truth, StageError> {
    use crate::common::geometry::Vec3;
    let frames_path = layout::frames(out, &session.id);
    let ft = read_table(&frames_path)?;
    let frames = FrameSet::from_table(&ft, &session.tracker.stations).map_err(|m| file_err(&frames_path, m))?;
    let map = pairs::station_map(object, &frames).map_err(StageError::Input)?;
    // the object's origin as each sensor sees it, averaged
    let origin = |f: usize| -> Vec3 {
        let mut c = Vec3::zeros();
        for (st, &i) in object.stations.iter().zip(&map) {
            let w = frames.q[i][f] * st.r.inverse();
            c += frames.p[i][f] - w * st.t;
        }
        c / map.len() as f64
    };
    let tt: Vec<f64> = frames.time_s.clone();
    let tc: Vec<[f64; 3]> = (0..frames.len()).map(|f| origin(f).into()).collect();
    let valid: Vec<usize> = (0..poses.poses.len()).filter(|&k| poses.poses[k].is_some()).collect();
    let ot: Vec<f64> = valid
        .iter()
        .map(|&k| optical.frames[k] as f64 / optical.rate_hz)
        .collect();
    let oc: Vec<[f64; 3]> = valid.iter().map(|&k| poses.poses[k].expect("valid").t.into()).collect();
    if ot.len() < 10 {
        return Err(StageError::Input(format!(
            "session {}: only {} optical frames have an object pose; the clock cannot be estimated",
            session.id,
            ot.len()
        )));
    }
    let off = match setup.offset_s {
        Some(offset_s) => crate::truth::clock::Offset {
            offset_s,
            uncertainty_s: 0.0,
            correlation: 0.0,
        },
        None => crate::truth::clock::estimate(
            &tt,
            &crate::truth::clock::speeds(&tt, &tc),
            &ot,
            &crate::truth::clock::speeds(&ot, &oc),
            setup.max_lag_s,
            4,
        )
        .map_err(|m| StageError::Input(format!("session {}: {m}", session.id)))?,
    };
    // every sensor within register_within_mm of the transmitter, at its own record time
    let track = crate::truth::absolute::Track {
        time_s: (0..poses.poses.len())
            .map(|k| optical.frames[k] as f64 / optical.rate_hz)
            .collect(),
        poses: poses.poses.iter().map(|p| p.as_ref().map(|p| (p.t, p.r))).collect(),
        rate_hz: optical.rate_hz,
    };
    let (mut lab, mut trk) = (Vec::new(), Vec::new());
    for f in 0..frames.len() {
        for (st, &i) in object.stations.iter().zip(&map) {
            let p = frames.p[i][f];
            if p.norm() > setup.register_within_mm {
                continue;
            }
            if let Some((c, r)) = track.at(frames.record_time[i][f] + off.offset_s) {
                lab.push(c + r * st.t);
                trk.push(p);
            }
        }
    }
    let reg = crate::truth::absolute::register(&lab, &trk).ok_or_else(|| {
        StageError::Input(format!(
            "session {}: {} sensor positions within {} mm of the transmitter with an optical pose: too few to register the lab frame (raise optical.register_within_mm, or record a registration dwell near the transmitter)",
            session.id,
            lab.len(),
            setup.register_within_mm
        ))
    })?;
    Ok(Truth {
        offset_s: off.offset_s,
        offset_uncertainty_s: off.uncertainty_s,
        offset_correlation: off.correlation,
        rotation_wxyz: reg.rotation_wxyz,
        translation_mm: reg.translation_mm,
        registration_residual_mm: reg.residual_mm,
        registration_sensors: reg.used,
        registration_within_mm: setup.register_within_mm,
        note: format!(
            "registration from the measured (uncorrected) positions of the {} sensor records within {} mm of the transmitter ({} left out by the trimming), where distortion is smallest",
            reg.used + reg.trimmed,
            setup.register_within_mm,
            reg.trimmed
        ),
    })
}
