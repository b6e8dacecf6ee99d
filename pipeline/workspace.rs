//! The output folder a run works in, and the session inputs the stages read from it.
//!
//! Tasks communicate only through files (paths in [`crate::layout`]): a task shell reads
//! what the stages before it wrote through these loaders, which decode with the stages'
//! own decoders. A session's tables are read a chunk (row group) at a time through
//! [`SessionTables`]: its records, its frames gathered from them, its aligned frames, its
//! pair errors, a variant's selection. What every variant reads again goes through the
//! run's [`ReadCache`] (a few tens of MB, whatever the sessions' length).
//!
//! The quaternions keep the arithmetic of the first file formats, where each stage
//! normalised the unit quaternions it read back: a session's frames are normalised once
//! more than its records, and its aligned frames once more than its frames
//! ([`renormalised`]). Normalising a unit quaternion changes at most its last bits; doing
//! it where it was done keeps every model and statistic the same to the bit.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::common::frameset::{FrameIndex, FrameSet};
use crate::common::geometry::{Quat, Vec3, quat_wxyz};
use crate::common::object::Object;
use crate::config::study::Session;
use crate::filter::rules::Fate;
use crate::formats::records::{self, RecordBuf};
use crate::io::cache::ReadCache;
use crate::io::error::IoError;
use crate::io::json::read_json;
use crate::io::parquet::read::{ParquetFile, read_columns};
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

/// A chunk's frames with their positions only ([`SessionTables::positions`]).
pub struct Positions(pub FrameSet);

/// A chunk of a session's aligned frames and, per frame, whether it could be aligned.
pub type Aligned = (FrameSet, Vec<bool>);

/// `q / |q|` again: what reading a stored unit quaternion back gave in the first file
/// formats (the same rotation; at most the last bits differ).
pub fn renormalised(mut fs: FrameSet) -> FrameSet {
    for qk in &mut fs.q {
        for q in qk.iter_mut() {
            *q = quat_wxyz(q.w, q.i, q.j, q.k).unwrap_or_else(Quat::identity);
        }
    }
    fs
}

fn frameset_bytes(fs: &FrameSet) -> usize {
    fs.len() * (24 + fs.stations.len() * (24 + 32 + 1 + 8 + 8))
}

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

    /// A session's tables, opened (their footers read).
    pub fn tables<'w>(&'w self, session: &'w Session) -> Result<SessionTables<'w>, IoError> {
        SessionTables::open(self, session)
    }

    /// A session's frames, every chunk (the sessions with a truth: short).
    pub fn frames(&self, session: &Session) -> Result<FrameSet, IoError> {
        let t = self.tables(session)?;
        let mut all = FrameSet::empty(&session.tracker.stations);
        for j in 0..t.chunks() {
            all.extend((*t.frames(j)?).clone());
        }
        Ok(all)
    }

    /// A session's aligned frames, every chunk (the sessions with a truth: short).
    pub fn aligned_all(&self, session: &Session, mode: AlignMode) -> Result<Aligned, IoError> {
        let t = self.tables(session)?;
        let mut all = FrameSet::empty(&session.tracker.stations);
        let mut ok = Vec::new();
        for j in 0..t.chunks() {
            let a = t.aligned(mode, j)?;
            all.extend(a.0.clone());
            ok.extend_from_slice(&a.1);
        }
        Ok((all, ok))
    }

    /// Each frame's fate in a variant's filters, every chunk (`selection.parquet`).
    pub fn selection_all(&self, variant: &str, session: &Session) -> Result<Vec<Fate>, IoError> {
        let path = layout::selection(&self.out, variant, &session.id);
        let t = crate::io::parquet::read::ParquetFile::open(&path)?.read(None, Some(&["status"]), &["status"])?;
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
                let q = quat_wxyz(qw[i], qx[i], qy[i], qz[i])?;
                (!x[i].is_nan()).then(|| (Vec3::new(x[i], y[i], z[i]), q))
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
        Ok(SensorTruth { ingest, poses, track })
    }
}

/// A session's truth at its frames: what the ingest found (clock, registration) and each
/// sensor's true pose per frame (`None` for frames without one).
pub struct SensorTruth {
    pub ingest: IngestTruth,
    pub poses: Vec<Option<Vec<(Vec3, Quat)>>>,
    /// The optical track they were read from (the direct fit refines the clock on it).
    pub track: Track,
}

/// A session's chunked tables: its records and frames opened, read a chunk at a time.
pub struct SessionTables<'w> {
    ws: &'w Workspace,
    pub session: &'w Session,
    records: ParquetFile,
    frames: ParquetFile,
    /// The first record of each chunk, and one past the last.
    first: Vec<u64>,
    /// Stations whose quaternions the records keep as reported.
    reported: Vec<u8>,
}

impl<'w> SessionTables<'w> {
    fn open(ws: &'w Workspace, session: &'w Session) -> Result<SessionTables<'w>, IoError> {
        let records = ParquetFile::open(&layout::records(&ws.out, &session.id))?;
        let frames = ParquetFile::open(&layout::frames(&ws.out, &session.id))?;
        let mut first = vec![0u64];
        for j in 0..records.row_groups() {
            first.push(first[j] + records.row_group_rows(j) as u64);
        }
        let reported = records
            .footer()
            .kv
            .get("pipeline.quaternion_reported")
            .and_then(|v| serde_json::from_str(v).ok())
            .unwrap_or_default();
        if frames.row_groups() != records.row_groups() {
            return Err(IoError::decode(
                frames.path(),
                crate::common::columns::DecodeError::NotTable("frames chunked as its records"),
            ));
        }
        Ok(SessionTables {
            ws,
            session,
            records,
            frames,
            first,
            reported,
        })
    }

    /// The session's chunks.
    pub fn chunks(&self) -> usize {
        self.records.row_groups()
    }

    /// The frames of each chunk, from the file's footer.
    pub fn frames_per_chunk(&self) -> Vec<usize> {
        (0..self.chunks()).map(|j| self.frames.row_group_rows(j)).collect()
    }

    /// The session's first record in chunk `j`.
    pub fn first_record(&self, j: usize) -> u64 {
        self.first[j]
    }

    /// The records' file footer (source hash and size, counts).
    pub fn records_footer(&self) -> crate::io::parquet::read::FileMetadata {
        self.records.footer()
    }

    /// Chunk `j`'s records (all but `line` and `byte_offset`), quaternions normalised.
    pub fn records(&self, j: usize) -> Result<Arc<RecordBuf>, IoError> {
        let path = self.records.path();
        self.ws.cache.get_or_load(
            (path, j),
            || {
                let t = self.records.read(Some(&[j]), Some(&records::READ), &["status"])?;
                RecordBuf::from_table(t, &self.reported).map_err(|e| IoError::decode(path, e))
            },
            |r| r.len() * 82,
        )
    }

    /// Chunk `j`'s frame index (`frames.parquet`; not its `session` strings, which nothing
    /// reads: a string a row to allocate and free).
    pub fn index(&self, j: usize) -> Result<FrameIndex, IoError> {
        let mut columns = vec!["frame".to_string(), "time_s".to_string()];
        columns.extend(self.session.tracker.stations.iter().map(|s| format!("s{s}_record")));
        let columns: Vec<&str> = columns.iter().map(String::as_str).collect();
        let t = self.frames.read(Some(&[j]), Some(&columns), &[])?;
        crate::ingest::frames::from_table(&t, &self.session.tracker.stations)
            .map_err(|e| IoError::decode(self.frames.path(), e))
    }

    /// Chunk `j`'s frames, gathered from its records.
    pub fn frames(&self, j: usize) -> Result<Arc<FrameSet>, IoError> {
        let path = self.frames.path();
        self.ws.cache.get_or_load(
            (path, j),
            || {
                let index = self.index(j)?;
                let recs = self.records(j)?;
                recs.frames(self.first[j], &index).map_err(|e| IoError::decode(path, e))
            },
            frameset_bytes,
        )
    }

    /// Chunk `j`'s frames with their positions only, from three of its records' columns:
    /// for readers of midpoints and distances (the summaries). `q`, `status`,
    /// `record_time` and `cycle` are left empty (a reader of them fails loudly).
    pub fn positions(&self, j: usize) -> Result<Arc<Positions>, IoError> {
        let path = self.records.path();
        self.ws.cache.get_or_load(
            (path, j),
            || {
                let index = self.index(j)?;
                let t = self.records.read(Some(&[j]), Some(&["x_mm", "y_mm", "z_mm"]), &[])?;
                let col = |n: &str| t.f64s(n).map_err(|e| IoError::decode(path, e));
                let (x, y, z) = (col("x_mm")?, col("y_mm")?, col("z_mm")?);
                let first = self.first[j];
                let mut fs = FrameSet::empty(&index.stations);
                for (k, recs) in index.record.iter().enumerate() {
                    let mut pk = Vec::with_capacity(recs.len());
                    for &r in recs {
                        let i = r
                            .checked_sub(first)
                            .map(|i| i as usize)
                            .filter(|&i| i < x.len())
                            .ok_or_else(|| {
                                IoError::decode(
                                    path,
                                    crate::common::columns::DecodeError::NotTable("records of these frames"),
                                )
                            })?;
                        pk.push(Vec3::new(x[i], y[i], z[i]));
                    }
                    fs.p[k] = pk;
                }
                fs.record = index.record;
                fs.frame = index.frame;
                fs.time_s = index.time_s;
                Ok(Positions(fs))
            },
            |p| p.0.len() * (16 + p.0.stations.len() * 32),
        )
    }

    /// Chunk `j`'s aligned frames: with `none` its frames, with `interpolate` the poses of
    /// `aligned-interpolate.parquet` (the frames' own where they could not be aligned).
    pub fn aligned(&self, mode: AlignMode, j: usize) -> Result<Arc<Aligned>, IoError> {
        let path = layout::aligned(&self.ws.out, &self.session.id, mode);
        let frames_path = self.frames.path();
        let key: &Path = match mode {
            AlignMode::None => frames_path,
            AlignMode::Interpolate => &path,
        };
        self.ws.cache.get_or_load(
            (key, j),
            || {
                let frames = renormalised((*self.frames(j)?).clone());
                match mode {
                    AlignMode::None => {
                        let n = frames.len();
                        Ok((frames, vec![true; n]))
                    }
                    AlignMode::Interpolate => {
                        let t = ParquetFile::open(&path)?.read(Some(&[j]), None, &[])?;
                        crate::pairs::tables::aligned_from(&t, frames).map_err(|e| IoError::decode(&path, e))
                    }
                }
            },
            |a| frameset_bytes(&a.0) + a.1.len(),
        )
    }

    /// Chunk `j`'s pair errors before correction (`pair-errors-MODE.parquet`), for its
    /// aligned `frames`.
    pub fn pair_errors(
        &self,
        mode: AlignMode,
        j: usize,
        object: &Object,
        frames: &FrameSet,
    ) -> Result<Arc<PairErrorTable>, IoError> {
        let path = layout::pair_errors(&self.ws.out, &self.session.id, mode);
        self.ws.cache.get_or_load(
            (&path, j),
            || {
                let t = ParquetFile::open(&path)?.read(
                    Some(&[j]),
                    Some(&["distance_error_mm", "vector_error_mm", "rotation_error_deg"]),
                    &[],
                )?;
                crate::pairs::tables::pair_errors_from(&t, object, frames).map_err(|e| IoError::decode(&path, e))
            },
            |e| e.errors.len() * 48,
        )
    }

    /// Chunk `j`'s frames' fates in a variant's filters (`selection.parquet`).
    pub fn selection(&self, variant: &str, j: usize) -> Result<Vec<Fate>, IoError> {
        let path = layout::selection(&self.ws.out, variant, &self.session.id);
        let t = ParquetFile::open(&path)?.read(Some(&[j]), Some(&["status"]), &["status"])?;
        crate::filter::selection::from_table(&t).map_err(|e| IoError::decode(&path, e))
    }
}
