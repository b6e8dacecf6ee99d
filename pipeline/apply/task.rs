//! The apply task: a session corrected with its variant's model → `corrected.parquet`
//! (and `.csv`), `pairs.parquet` (the pair errors after correction, each pair's zone) and
//! `apply.json`; with an optical truth also `absolute.parquet` and the variant's
//! `truth.json` ([`crate::apply::truth`]). Paths in [`crate::layout`].
//!
//! A chunk at a time, the chunks in parallel ([`crate::chunks`]): each chunk's records
//! are corrected, and its aligned frames (which, like the fit's, are corrected on their
//! own poses); what is summed over the session (the counts, the mean errors printed) is
//! summed in order. A session with a truth is also gathered whole for its absolute
//! errors (the optical sessions: short).

use crate::apply::correct::{self, ApplyStats, CorrectedRecords};
use crate::common::frameset::FrameSet;
use crate::common::metrics::PairErrors;
use crate::common::object::MissingStation;
use crate::config::raw::RawRole;
use crate::config::study::NoObject;
use crate::config::variants::Variant;
use crate::config::{study::Session, study::Study};
use crate::filter::partition;
use crate::io::csv::CsvWriter;
use crate::io::error::IoError;
use crate::io::json::write_json;
use crate::io::parquet::error::ParquetError;
use crate::io::parquet::write::{EncodedRowGroup, RowGroupEncoder, TableWriter};
use crate::layout;
use crate::model::file::{CompiledModel, Model, ModelError};
use crate::pairs::errors::{PairErrorTable, pair_table};
use crate::pairs::tables;
use crate::truth::absolute::TruthReport;
use crate::workspace::{SessionTables, Workspace};

/// Version of the apply stage's output.
pub const STAGE_VERSION: u32 = 6;

/// What the apply task produced.
#[derive(Clone, Debug, PartialEq)]
pub struct ApplyOutcome {
    pub stats: ApplyStats,
    /// Mean distance and rotation errors before and after, over the frames (calibration and
    /// validation sessions).
    pub means: Option<([f64; 2], [f64; 2])>,
    /// The absolute errors' report, for sessions with an optical truth.
    pub truth: Option<Box<TruthReport>>,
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

/// Where the model a variant applies is.
fn model_path(variant: &Variant, ws: &Workspace) -> std::path::PathBuf {
    match &variant.stages.apply.model {
        Some(p) => p.clone(),
        None => layout::model(ws.out(), &variant.name),
    }
}

/// The model a variant applies: its own fit, or the study's `stages.apply.model`.
pub fn model_for(variant: &Variant, ws: &Workspace) -> Result<Model, ModelError> {
    let path = model_path(variant, ws);
    let mut m = crate::model::load::load(&path)?;
    m.blend_mm = variant.stages.apply.blend_mm;
    Ok(m)
}

/// Where a session's corrected records go: `corrected.parquet` and, when asked, the
/// CSV export (shared with `pipeline apply`).
pub struct RecordsOut {
    pub parquet: TableWriter,
    pub csv: Option<(CsvWriter, std::path::PathBuf)>,
}

impl RecordsOut {
    /// Starts the files.
    pub fn create(
        parquet: &std::path::Path,
        csv: Option<&std::path::Path>,
        meta: &crate::common::provenance::Provenance,
    ) -> Result<RecordsOut, ApplyError> {
        let csv = match csv {
            Some(p) => Some((
                CsvWriter::create(p, &correct::csv_spec()).map_err(|e| IoError::file(p, e))?,
                p.to_path_buf(),
            )),
            None => None,
        };
        Ok(RecordsOut {
            parquet: TableWriter::create(parquet, &correct::spec(), meta)?,
            csv,
        })
    }

    /// Appends a chunk's corrected records (encoded by `encoded`).
    pub fn append(
        &mut self,
        encoded: EncodedRowGroup,
        csv: Option<crate::common::columns::Table>,
    ) -> Result<(), ApplyError> {
        self.parquet.append(encoded)?;
        if let (Some((w, p)), Some(t)) = (self.csv.as_mut(), csv) {
            w.write(&t).map_err(|e| IoError::file(p, e))?;
        }
        Ok(())
    }

    /// Commits the files.
    pub fn finish(self) -> Result<(), ApplyError> {
        if let Some((w, p)) = self.csv {
            w.finish().map_err(|e| IoError::file(&p, e))?;
        }
        self.parquet.finish()?;
        Ok(())
    }
}

/// A chunk's records corrected and encoded.
pub fn correct_chunk(
    compiled: &CompiledModel,
    (t, j): (&SessionTables, usize),
    encoder: &RowGroupEncoder,
    csv: bool,
) -> Result<(EncodedRowGroup, Option<crate::common::columns::Table>, ApplyStats), ApplyError> {
    let recs = t.records(j)?;
    let CorrectedRecords { table, csv, stats } =
        correct::correct_records(compiled, &t.session.id, t.first_record(j), &recs, csv);
    Ok((encoder.encode(table)?, csv, stats))
}

/// A chunk's frames corrected: their pair rows (encoded), the errors before and after
/// for the means, and for sessions with a truth the frames themselves.
struct FramesOut {
    pairs: EncodedRowGroup,
    /// The distance and rotation errors after correction of every pair, in order.
    means: [Vec<f64>; 2],
    /// With a truth: the aligned frames, corrected frames, per frame ok.
    whole: Option<(FrameSet, FrameSet, Vec<bool>)>,
    /// The bounds of the chunk's records that are the frames' sensors (their index in
    /// the chunk), computed with the pair bounds ([`correct::pair_bounds`]).
    record_bounds: correct::RecordBounds,
}

/// The model the variant applies to `session`, if there is one and it fits the session's
/// tracker settings.
fn checked_model(study: &Study, variant: &Variant, session: &Session, ws: &Workspace) -> Result<Model, ApplyError> {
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
    Ok(model)
}

/// Corrects a session with its variant's model.
pub fn run(study: &Study, variant: &Variant, session: &Session, ws: &Workspace) -> Result<ApplyOutcome, ApplyError> {
    let model = checked_model(study, variant, session, ws)?;
    let compiled = model
        .compile()
        .with_reach(variant.stages.apply.extrapolation_mm)
        .map_err(|e| ModelError::Invalid {
            path: model_path(variant, ws).display().to_string(),
            source: e.into(),
        })?;
    let config = serde_json::json!({"stage": "apply", "variant": variant.name, "model": model.provenance.config_hash, "apply": variant.raw.apply});
    let meta = study.provenance(session, "apply", &config);
    let out = ws.out();
    let t = ws.tables(session)?;
    let write_records = variant.stages.apply.records || session.role == RawRole::Measurement;
    let csv_path = layout::corrected_csv(out, &variant.name, &session.id);
    let mut records = if write_records {
        Some(RecordsOut::create(
            &layout::corrected(out, &variant.name, &session.id),
            variant.stages.apply.csv.then_some(csv_path.as_path()),
            &meta,
        )?)
    } else {
        None
    };
    let frames = session.role != RawRole::Measurement;
    // a session the model was fitted on gets no pair bounds: they are prediction bounds,
    // and on the fit's own frames they would be in-sample (their noise term is these very
    // errors' quantile); NaN, as where a pose cannot be corrected
    let bounds = !(session.role == RawRole::Calibration && variant.stages.apply.model.is_none());
    // the pair errors after correction: against the refined object when the model has one
    let geometry = match frames {
        true => Some(
            crate::model::object::geometry(model.object_refined.as_ref(), study.object()?).map_err(|e| {
                ModelError::Invalid {
                    path: model_path(variant, ws).display().to_string(),
                    source: e.into(),
                }
            })?,
        ),
        false => None,
    };
    let object = geometry.as_ref();
    let mut pairs_w = match frames {
        true => Some(TableWriter::create(
            &layout::pairs(out, &variant.name, &session.id),
            &tables::spec(),
            &meta,
        )?),
        false => None,
    };
    let record_enc = records.as_ref().map(|r| r.parquet.encoder());
    let pairs_enc = pairs_w.as_ref().map(TableWriter::encoder);
    let truth = frames && ws.has_truth(session);
    let mut stats = ApplyStats::default();
    let zero: f64 = std::iter::empty::<f64>().sum();
    let mut sums = [(zero, 0usize); 2];
    let mut whole = (
        FrameSet::empty(&session.tracker.stations),
        FrameSet::empty(&session.tracker.stations),
        Vec::new(),
    );
    crate::chunks::map_ordered(
        t.chunks(),
        |j| -> Result<_, ApplyError> {
            let r = t.records(j)?;
            let first = t.first_record(j);
            let csv = variant.stages.apply.csv && record_enc.is_some();
            let unbounded = correct::correct_records_unbounded(&compiled, &session.id, first, &r);
            let mut fr = match (object, &pairs_enc) {
                (Some(object), Some(enc)) => {
                    let known = correct::KnownRecords::new(first, &r, &unbounded.table);
                    Some(correct_frames(
                        variant,
                        (&t, j),
                        object,
                        (&compiled, &known),
                        enc,
                        FramesWanted { whole: truth, bounds },
                    )?)
                }
                _ => None,
            };
            let known = fr
                .as_mut()
                .map(|f| std::mem::take(&mut f.record_bounds))
                .unwrap_or_default();
            let CorrectedRecords { table, csv, stats } = unbounded.bound(&compiled, &r, &known, csv);
            let recs = match &record_enc {
                Some(enc) => (Some(enc.encode(table)?), csv, stats),
                None => (None, None, stats),
            };
            Ok((recs, fr))
        },
        |_, ((enc, csv, s), fr)| {
            stats.add(&s);
            if let (Some(r), Some(enc)) = (records.as_mut(), enc) {
                r.append(enc, csv)?;
            }
            if let (Some(f), Some(w)) = (fr, pairs_w.as_mut()) {
                w.append(f.pairs)?;
                for ((sum, n), v) in sums.iter_mut().zip(f.means) {
                    for x in v.into_iter().filter(|x| !x.is_nan()) {
                        *sum += x;
                        *n += 1;
                    }
                }
                if let Some((a, c, ok)) = f.whole {
                    whole.0.extend(a);
                    whole.1.extend(c);
                    whole.2.extend(ok);
                }
            }
            Ok(())
        },
    )?;
    if let Some(r) = records {
        r.finish()?;
    }
    let (mut means, mut truth_report) = (None, None);
    if let Some(w) = pairs_w {
        w.finish()?;
        let m = sums.map(|(s, n)| s / n.max(1) as f64);
        means = Some((before_means(ws, variant, session)?, m));
        if truth {
            let input = crate::apply::truth::Corrected {
                frames: &whole.0,
                corrected: &whole.1,
                ok: &whole.2,
            };
            let object = object.expect("frames");
            truth_report = Some(crate::apply::truth::absolute_errors(
                variant, session, object, &input, &meta, ws,
            )?);
        }
    }
    write_json(&layout::apply_report(out, &variant.name, &session.id), &stats)?;
    Ok(ApplyOutcome {
        stats,
        means,
        truth: truth_report.map(Box::new),
    })
}

/// The session's mean distance and rotation errors before correction, from the sums the
/// pairs task kept in `pair-errors-MODE.parquet`'s metadata.
fn before_means(ws: &Workspace, variant: &Variant, session: &Session) -> Result<[f64; 2], ApplyError> {
    use crate::pairs::task::ErrorSums;
    let path = layout::pair_errors(ws.out(), &session.id, variant.stages.align);
    let footer = crate::io::parquet::read::read_metadata(&path)?;
    let sums: ErrorSums = footer
        .kv
        .get(ErrorSums::KEY)
        .and_then(|v| serde_json::from_str(v).ok())
        .ok_or_else(|| {
            IoError::decode(
                &path,
                crate::common::columns::DecodeError::NotTable("pair errors with their sums (pipeline.error_sums)"),
            )
        })?;
    Ok(sums.means())
}

/// What a session's frames are corrected for, besides their pair errors.
struct FramesWanted {
    /// The whole session's frames kept (for the optical truth).
    whole: bool,
    /// The pairs' prediction bounds (NaN without).
    bounds: bool,
}

/// A chunk's aligned frames corrected, with their pair errors after correction.
fn correct_frames(
    variant: &Variant,
    (t, j): (&SessionTables, usize),
    object: &crate::common::object::Object,
    (compiled, known): (&CompiledModel, &correct::KnownRecords),
    encoder: &RowGroupEncoder,
    FramesWanted { whole, bounds }: FramesWanted,
) -> Result<FramesOut, ApplyError> {
    let mode = variant.stages.align;
    let aligned = t.aligned(mode, j)?;
    let frames = &aligned.0;
    let (corrected, ok) = correct::correct_frames_knowing(compiled, frames, Some(known));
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
    let labels = partition::labels(frames, &variant.stages.fit.zones);
    let (bounds, record_bounds) = match bounds {
        true => correct::pair_bounds(compiled, frames, &after, Some(known)),
        false => (vec![[f64::NAN; 2]; after.errors.len()], Vec::new()),
    };
    let pairs = encoder.encode(tables::to_table(&t.session.id, frames, &after, &labels, &bounds))?;
    let col = |e: &PairErrorTable, g: fn(&PairErrors) -> f64| e.errors.iter().map(g).collect::<Vec<f64>>();
    let means = [col(&after, |e| e.distance_mm), col(&after, |e| e.rotation_deg)];
    Ok(FramesOut {
        pairs,
        means,
        whole: whole.then(|| (frames.clone(), corrected, ok)),
        record_bounds,
    })
}
