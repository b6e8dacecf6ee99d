//! The `ingest` stage: one raw file → `records.parquet`, `frames.parquet` and
//! `diagnostics.parquet` in the session's folder.
//!
//! This is the one stage that streams: the file is read in 1 MiB chunks through the
//! decompressor and the blake3 hasher, the pure reader state machines of
//! [`crate::formats`] turn the bytes into records, and every 64 Ki records the batch goes
//! to the frame assembler and both Parquet writers. Memory stays bounded by the batch and
//! the row group being encoded, whatever the size of the log.
//!
//! A session fails — with an error naming the file and what to check — when the file is
//! missing or empty, when no record can be read (with the record lengths seen and the
//! output lists that would match them), when an active station never appears, or when
//! more than `max_defective_fraction` of the lines are defective. A failed session leaves
//! no output behind: its files are written to temporaries that are only renamed at the end.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use crate::common::provenance::Provenance;
use crate::config::raw::RawFormat;
use crate::config::study::Session;
use crate::formats::diagnostics::{self, Diagnostic, Reason, count_by_reason};
use crate::formats::fastrak::FastrakSettings;
use crate::formats::fastrak_ascii::{AsciiReader, length_hint};
use crate::formats::fastrak_binary::BinaryReader;
use crate::formats::records::{self, RecordBuf};
use crate::formats::source::{Source, SourceDigest, for_each_chunk};
use crate::formats::table::{TableError, TableReader, TimeOrigin};
use crate::ingest::config::Ingest;
use crate::ingest::frames::{self, FrameAssembler, FrameBatch, FrameCounts};
use crate::io::parquet::{error::ParquetError, write::TableWriter};
use crate::layout;

/// Version of the ingest stage's output; bumped when the same input would give other rows.
pub const STAGE_VERSION: u32 = 1;
/// Records per batch handed to the writers.
const BATCH: usize = 1 << 16;
/// Bytes per read.
const CHUNK: usize = 1 << 20;
/// Lines read without a single record before giving up on a file.
const EARLY_ABORT_LINES: u64 = 5000;

/// What ingesting a session produced.
#[derive(Clone, Debug, PartialEq)]
pub struct IngestOutcome {
    pub lines: u64,
    pub records: u64,
    pub records_per_station: BTreeMap<u8, u64>,
    pub frames: FrameCounts,
    /// Diagnostics by reason.
    pub diagnostics: BTreeMap<&'static str, u64>,
    /// Lines that lost data (rejected lines; not replies, re-splits or cycle notes).
    pub defective: u64,
    pub source: SourceDigest,
    pub outputs: Vec<PathBuf>,
}

/// Why a session could not be ingested.
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    #[error("{path}: cannot read the raw file: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{path}: the file is empty")]
    Empty { path: PathBuf },
    #[error("{path}: no record could be read ({detail})")]
    NoRecords { path: PathBuf, detail: String },
    #[error(
        "{path}: {defective} of {lines} lines are defective, more than stages.ingest.max_defective_fraction = {max} ({detail})"
    )]
    TooManyDefects {
        path: PathBuf,
        defective: u64,
        lines: u64,
        max: f64,
        detail: String,
    },
    #[error("{path}: station {station} has no record in the log (records per station: {seen}); check tracker.stations")]
    StationAbsent { path: PathBuf, station: u8, seen: String },
    #[error("{path}: {source}")]
    Table { path: PathBuf, source: TableError },
    #[error("writing outputs: {0}")]
    Write(#[from] ParquetError),
    #[error("interrupted")]
    Interrupted,
}

enum Reader {
    Ascii(Box<AsciiReader>),
    Binary(Box<BinaryReader>),
    Table(Box<TableReader>),
}

impl Reader {
    fn lines(&self) -> u64 {
        match self {
            Reader::Ascii(r) => r.stats.lines,
            Reader::Binary(_) => 0,
            Reader::Table(r) => r.rows,
        }
    }
}

/// The canonical description of everything in the study that determines this session's
/// ingest outputs. Its blake3 is the file's `pipeline.config_hash`.
pub fn config_of(session: &Session, params: &Ingest) -> serde_json::Value {
    serde_json::json!({
        "stage": "ingest",
        "stage_version": STAGE_VERSION,
        "session": session.id,
        "role": session.role.name(),
        "file": session.file,
        "tracker": session.tracker.raw,
        "ingest": params,
    })
}

fn fastrak_settings(session: &Session, params: &Ingest) -> FastrakSettings {
    let t = &session.tracker;
    FastrakSettings {
        stations: t.stations.clone(),
        layouts: t.layouts.clone(),
        scale: t.units.expect("validated: FASTRAK formats have units").scale(),
        rate_hz: t.rate_hz,
        resplit_fused: params.resplit_fused_lines,
    }
}

/// Where batches of records go: the frame assembler and the two streaming writers.
struct Sink {
    session: String,
    records: TableWriter,
    frames: TableWriter,
    assembler: FrameAssembler,
    frame_batch: FrameBatch,
    written: u64,
    per_station: BTreeMap<u8, u64>,
}

impl Sink {
    /// Assembles the batch's frames and writes both tables; `buf` is left empty.
    fn flush(&mut self, buf: &mut RecordBuf, diags: &mut Vec<Diagnostic>) -> Result<(), IngestError> {
        if buf.is_empty() {
            return Ok(());
        }
        for &s in &buf.station {
            *self.per_station.entry(s).or_insert(0) += 1;
        }
        self.assembler.push(buf, self.written, &mut self.frame_batch, diags);
        let n = buf.len() as u64;
        self.records.write(buf.take_table(&self.session, self.written))?;
        self.frames.write(self.frame_batch.take_table(&self.session))?;
        self.written += n;
        Ok(())
    }

    /// Closes the last cycle.
    fn finish_frames(&mut self, diags: &mut Vec<Diagnostic>) -> Result<(), IngestError> {
        self.assembler.finish(&mut self.frame_batch, diags);
        self.frames.write(self.frame_batch.take_table(&self.session))?;
        Ok(())
    }
}

impl Reader {
    fn new(session: &Session, params: &Ingest) -> Reader {
        match session.tracker.format {
            RawFormat::FastrakAscii => Reader::Ascii(Box::new(AsciiReader::new(fastrak_settings(session, params)))),
            RawFormat::FastrakBinary => Reader::Binary(Box::new(BinaryReader::new(fastrak_settings(session, params)))),
            RawFormat::Table => Reader::Table(Box::new(TableReader::new(
                session.tracker.table.clone().expect("validated: tables have a mapping"),
            ))),
        }
    }

    fn feed(&mut self, chunk: &[u8], out: &mut RecordBuf, diags: &mut Vec<Diagnostic>) -> Result<(), TableError> {
        match self {
            Reader::Ascii(r) => r.feed(chunk, out, diags),
            Reader::Binary(r) => r.feed(chunk, out, diags),
            Reader::Table(r) => r.feed(chunk, out, diags)?,
        }
        Ok(())
    }

    fn finish(&mut self, out: &mut RecordBuf, diags: &mut Vec<Diagnostic>) -> Result<(), TableError> {
        match self {
            Reader::Ascii(r) => r.finish(out, diags),
            Reader::Binary(r) => r.finish(out, diags),
            Reader::Table(r) => r.finish(out, diags)?,
        }
        Ok(())
    }

    /// How records get their time, for the files' metadata.
    fn time_origin(&self) -> String {
        match self {
            Reader::Table(r) => match r.origin {
                Some(TimeOrigin::Integer(i)) => format!("{i} (first row, in the time column's unit)"),
                Some(TimeOrigin::Float(f)) => format!("{f} (first row, in the time column's unit)"),
                None => "nominal tracker slot time from the first record".to_string(),
            },
            _ => "nominal tracker slot time from the first record (FASTRAK logs carry no clock)".to_string(),
        }
    }
}

/// Ingests one session into its folder under `out` (`crate::layout`).
/// `progress` is told how many bytes of the file have been read.
pub fn run(
    session: &Session,
    params: &Ingest,
    out: &Path,
    cancel: &AtomicBool,
    progress: &dyn Fn(u64),
) -> Result<IngestOutcome, IngestError> {
    let kv = Provenance::tool()
        .session(&session.id)
        .with("role", session.role.name())
        .with("source.path", session.file.clone())
        .config(&config_of(session, params));
    let s = stream(session, params, (out, &kv), cancel, progress)?;
    let (by_reason, defective) = verdict(&session.path, &s, params)?;
    commit(session, out, s, &kv, (by_reason, defective))
}

/// A session's file read through: the reader, the writers (not committed yet), the
/// diagnostics and the source's digest.
struct Streamed {
    reader: Reader,
    sink: Sink,
    diags: Vec<Diagnostic>,
    digest: SourceDigest,
    bytes_read: u64,
}

/// Streams the file through the reader into the frame assembler and the writers.
fn stream(
    session: &Session,
    params: &Ingest,
    (out, kv): (&Path, &Provenance),
    cancel: &AtomicBool,
    progress: &dyn Fn(u64),
) -> Result<Streamed, IngestError> {
    let path = session.path.clone();
    let read_err = |source| IngestError::Read {
        path: path.clone(),
        source,
    };
    let table_err = |source| IngestError::Table {
        path: path.clone(),
        source,
    };
    let mut source = Source::open(&path).map_err(read_err)?;
    let mut reader = Reader::new(session, params);
    let stations = &session.tracker.stations;
    let mut sink = Sink {
        session: session.id.clone(),
        records: TableWriter::create(&layout::records(out, &session.id), &records::spec(), kv)?,
        frames: TableWriter::create(&layout::frames(out, &session.id), &frames::spec(stations), kv)?,
        assembler: FrameAssembler::new(stations),
        frame_batch: FrameBatch::new(stations),
        written: 0,
        per_station: stations.iter().map(|&s| (s, 0)).collect(),
    };
    let mut buf = RecordBuf::default();
    let mut diags: Vec<Diagnostic> = Vec::new();
    let mut bytes_read: u64 = 0;
    for_each_chunk(&mut source, CHUNK, read_err, |chunk, position| {
        crate::io::fault::point(crate::io::fault::Point::Chunk);
        if cancel.load(Ordering::Relaxed) {
            return Err(IngestError::Interrupted);
        }
        progress(position);
        bytes_read += chunk.len() as u64;
        reader.feed(chunk, &mut buf, &mut diags).map_err(table_err)?;
        if sink.written + (buf.len() as u64) == 0 && reader.lines() >= EARLY_ABORT_LINES {
            return Err(no_records(&path, &reader, &diags));
        }
        if buf.len() >= BATCH {
            sink.flush(&mut buf, &mut diags)?;
        }
        Ok(())
    })?;
    reader.finish(&mut buf, &mut diags).map_err(table_err)?;
    sink.flush(&mut buf, &mut diags)?;
    sink.finish_frames(&mut diags)?;
    let digest = source.finish().map_err(read_err)?;
    Ok(Streamed {
        reader,
        sink,
        diags,
        digest,
        bytes_read,
    })
}

/// Whether the session stands (a file that is not empty, records, every active station,
/// few enough defective lines); returns the diagnostics by reason and the defective lines.
fn verdict(path: &Path, s: &Streamed, params: &Ingest) -> Result<(BTreeMap<&'static str, u64>, u64), IngestError> {
    let path = path.to_path_buf();
    let (reader, sink, diags) = (&s.reader, &s.sink, &s.diags);
    if s.bytes_read == 0 {
        return Err(IngestError::Empty { path });
    }
    if sink.written == 0 {
        return Err(no_records(&path, reader, diags));
    }
    if let Some((&station, _)) = sink.per_station.iter().find(|(_, n)| **n == 0) {
        let seen: Vec<String> = sink.per_station.iter().map(|(s, n)| format!("{s}: {n}")).collect();
        return Err(IngestError::StationAbsent {
            path,
            station,
            seen: seen.join(", "),
        });
    }
    let by_reason = count_by_reason(diags);
    let defective = diags.iter().filter(|d| d.reason.is_defect()).count() as u64;
    let lines = reader.lines().max(sink.written);
    let max = params.max_defective_fraction;
    if defective as f64 > max * lines as f64 {
        let detail = match reader {
            Reader::Ascii(r) if by_reason.get("wrong_length").copied().unwrap_or(0) * 2 > defective => {
                length_hint(&r.stats, r.settings())
            }
            _ => format!("{by_reason:?}"),
        };
        return Err(IngestError::TooManyDefects {
            path,
            defective,
            lines,
            max,
            detail,
        });
    }
    Ok((by_reason, defective))
}

/// Adds what is known only at the end to the files' metadata (the source's size and hash,
/// the counts), writes the diagnostics and commits the three files.
fn commit(
    session: &Session,
    out: &Path,
    s: Streamed,
    kv: &Provenance,
    (by_reason, defective): (BTreeMap<&'static str, u64>, u64),
) -> Result<IngestOutcome, IngestError> {
    let Streamed {
        reader,
        mut sink,
        diags,
        digest,
        ..
    } = s;
    let parse_counts = serde_json::json!({
        "lines": reader.lines(),
        "records": sink.written,
        "records_per_station": sink.per_station,
        "defective_lines": defective,
        "diagnostics": by_reason,
    });
    let end_kv = [
        ("pipeline.source.bytes", digest.bytes.to_string()),
        ("pipeline.source.blake3", digest.blake3.clone()),
        ("pipeline.source.compression", digest.compression.name().to_string()),
        ("pipeline.parse_counts", parse_counts.to_string()),
        (
            "pipeline.frame_counts",
            serde_json::to_string(&sink.assembler.counts).expect("serialisable"),
        ),
        ("pipeline.time_origin", reader.time_origin()),
    ];
    let id = &session.id;
    let mut diag_w = TableWriter::create(&layout::diagnostics(out, id), &diagnostics::spec(), kv)?;
    for (k, v) in &end_kv {
        sink.records.metadata(k, v.clone());
        sink.frames.metadata(k, v.clone());
        diag_w.metadata(k, v.clone());
    }
    diag_w.write(diagnostics::to_table(&session.id, &diags))?;
    let frames = sink.assembler.counts.clone();
    sink.records.finish()?;
    sink.frames.finish()?;
    diag_w.finish()?;
    Ok(IngestOutcome {
        lines: reader.lines(),
        records: sink.written,
        records_per_station: sink.per_station,
        frames,
        diagnostics: by_reason,
        defective,
        source: digest,
        outputs: vec![
            layout::records(out, id),
            layout::frames(out, id),
            layout::diagnostics(out, id),
        ],
    })
}

fn no_records(path: &Path, reader: &Reader, diags: &[Diagnostic]) -> IngestError {
    let by = count_by_reason(diags);
    let binary = by.get(Reason::BinaryData.name()).copied().unwrap_or(0);
    let detail = match reader {
        Reader::Ascii(r) if binary * 2 > r.stats.lines => {
            "the file holds binary data, not ASCII records: is it a FASTRAK binary log (tracker.format: fastrak_binary)?"
                .to_string()
        }
        Reader::Ascii(r) if !r.stats.rejected_lengths.is_empty() => length_hint(&r.stats, r.settings()),
        Reader::Ascii(_) => format!("lines by reason: {by:?}; check tracker.format and tracker.output_list"),
        Reader::Binary(_) => {
            "no byte sequence validates as a binary record of the configured output list; check tracker.format (is it ASCII?) and tracker.output_list".to_string()
        }
        Reader::Table(_) => format!("rows by reason: {by:?}; check the column mapping"),
    };
    IngestError::NoRecords {
        path: path.to_path_buf(),
        detail,
    }
}
