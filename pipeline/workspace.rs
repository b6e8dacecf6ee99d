//! The output folder a run works in, and the session inputs the stages read from it.
//!
//! Tasks communicate only through files (paths in [`crate::layout`]): a task shell reads
//! what the stages before it wrote through these loaders, which decode with the stages'
//! own decoders. The tables every variant reads again (a session's aligned frames, pair
//! errors and records) go through the run's [`ReadCache`], decoded once per run while
//! the file is unchanged.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::common::frameset::FrameSet;
use crate::common::object::Object;
use crate::config::study::Session;
use crate::filter::rules::Fate;
use crate::formats::records::RecordBuf;
use crate::io::cache::ReadCache;
use crate::io::error::IoError;
use crate::io::json::read_json;
use crate::io::parquet::{read::read_columns, read::read_table};
use crate::layout;
use crate::pairs::config::AlignMode;
use crate::pairs::errors::PairErrorTable;
use crate::truth::registration::IngestTruth;
use crate::truth::track::Track;

/// An output folder and the run's read cache.
pub struct Workspace {
    pub out: PathBuf,
    cache: ReadCache,
}

/// A session's aligned frames and, per frame, whether it could be aligned.
pub type Aligned = (FrameSet, Vec<bool>);

impl Workspace {
    pub fn new(out: &Path) -> Workspace {
        Workspace {
            out: out.to_path_buf(),
            cache: ReadCache::new(),
        }
    }

    /// The output folder.
    pub fn out(&self) -> &Path {
        &self.out
    }

    /// A session's frames as ingested (`frames.parquet`).
    pub fn frames(&self, session: &Session) -> Result<FrameSet, IoError> {
        let path = layout::frames(&self.out, &session.id);
        let t = read_table(&path)?;
        FrameSet::from_table(&t, &session.tracker.stations).map_err(|e| IoError::decode(&path, e))
    }

    /// A session's records (`records.parquet`).
    pub fn records(&self, session: &Session) -> Result<RecordBuf, IoError> {
        let path = layout::records(&self.out, &session.id);
        let t = read_table(&path)?;
        RecordBuf::from_table(&t.table).map_err(|e| IoError::decode(&path, e))
    }

    /// [`Workspace::records`], cached (apply reads them once per variant).
    pub fn records_cached(&self, session: &Session) -> Result<Arc<RecordBuf>, IoError> {
        let path = layout::records(&self.out, &session.id);
        self.cache.get_or_load(&path, || self.records(session))
    }

    /// A session's aligned frames (`aligned-MODE.parquet`), cached.
    pub fn aligned(&self, session: &Session, mode: AlignMode) -> Result<Arc<Aligned>, IoError> {
        let path = layout::aligned(&self.out, &session.id, mode);
        self.cache.get_or_load(&path, || {
            let t = read_table(&path)?;
            crate::pairs::tables::aligned_from(&t, &session.tracker.stations).map_err(|e| IoError::decode(&path, e))
        })
    }

    /// A session's pair errors before correction (`pair-errors-MODE.parquet`), for the
    /// aligned `frames` they were computed from, cached.
    pub fn pair_errors(
        &self,
        session: &Session,
        mode: AlignMode,
        object: &Object,
        frames: &FrameSet,
    ) -> Result<Arc<PairErrorTable>, IoError> {
        let path = layout::pair_errors(&self.out, &session.id, mode);
        self.cache.get_or_load(&path, || {
            let t = read_columns(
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
            crate::pairs::tables::pair_errors_from(&t, object, frames).map_err(|e| IoError::decode(&path, e))
        })
    }

    /// Each frame's fate in a variant's filters (`selection.parquet`).
    pub fn selection(&self, variant: &str, session: &Session) -> Result<Vec<Fate>, IoError> {
        let path = layout::selection(&self.out, variant, &session.id);
        let t = read_table(&path)?;
        crate::filter::selection::from_table(&t).map_err(|e| IoError::decode(&path, e))
    }

    /// Whether the ingest estimated a clock and a registration for the session (its
    /// `truth.json` exists).
    pub fn has_truth(&self, session: &Session) -> bool {
        session.optical.is_some() && layout::truth(&self.out, &session.id).exists()
    }

    /// The ingest's clock and registration of a session (`truth.json`).
    pub fn ingest_truth(&self, session: &Session) -> Result<IngestTruth, IoError> {
        read_json(&layout::truth(&self.out, &session.id))
    }

    /// A session's optical track (`optical-poses.parquet`).
    pub fn track(&self, session: &Session) -> Result<Track, IoError> {
        let path = layout::optical_poses(&self.out, &session.id);
        let t = read_columns(&path, &["time_s", "x_mm", "y_mm", "z_mm", "qw", "qx", "qy", "qz"])?;
        let decode = |e| IoError::decode(&path, e);
        let f = |name: &str| t.f64s(name).map_err(decode);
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
            return Err(IoError::decode(&path, crate::common::columns::DecodeError::TooShort));
        }
        Ok(Track {
            time_s: time_s.to_vec(),
            poses,
            rate_hz: 1.0 / step,
        })
    }

    /// A session's clock and registration and its sensors' true poses (lab frame) at each
    /// of `frames`' times, `[frame][sensor]` in the object's station order.
    pub fn sensor_truth(&self, session: &Session, object: &Object, frames: &FrameSet) -> Result<SensorTruth, IoError> {
        let ingest = self.ingest_truth(session)?;
        let track = self.track(session)?;
        let poses = crate::truth::track::sensor_truth(object, &track, &frames.time_s, ingest.offset_s);
        Ok(SensorTruth { ingest, poses })
    }
}

/// A session's truth at its frames: what the ingest found (clock, registration) and each
/// sensor's true pose per frame (`None` for frames without one).
pub struct SensorTruth {
    pub ingest: IngestTruth,
    pub poses: Vec<Option<Vec<(crate::common::geometry::Vec3, crate::common::geometry::Quat)>>>,
}
