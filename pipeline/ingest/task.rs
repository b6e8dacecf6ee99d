//! The `ingest` stage: one raw file → `records.parquet`, `frames.parquet` and
//! `diagnostics.parquet` in the session's folder.
//!
//! The file is read in 1 MiB pieces through the decompressor and the blake3 hasher, the
//! pure reader state machines of [`crate::formats`] turn the bytes into records, and the
//! records are cut into the session's chunks (whole tracker cycles, about
//! [`CHUNK_RECORDS`] records: the row groups of every per-session table), each assembled
//! into frames. A chunk is encoded (both tables' row groups) while the next is read
//! (`rayon::join`: on two threads at once when there are two), then appended to the
//! files in order. Memory stays bounded by two chunks, whatever the size of the log.
//!
//! A session fails — with an error naming the file and what to check — when the file is
//! missing or empty, when no record can be read (with the record lengths seen and the
//! output lists that would match them), when an active station never appears, or when
//! more than `max_defective_fraction` of the lines are defective. A failed session leaves
//! no output behind: its files are written to temporaries that are only renamed at the end.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use crate::common::columns::Storage;
use crate::common::frameset::FrameIndex;
use crate::common::provenance::Provenance;
use crate::config::raw::RawFormat;
use crate::config::study::Session;
use crate::formats::diagnostics::{self, Diagnostic, Reason, count_by_reason};
use crate::formats::fastrak::FastrakSettings;
use crate::formats::fastrak_ascii::{AsciiReader, length_hint};
use crate::formats::fastrak_binary::BinaryReader;
use crate::formats::records::{self, CHUNK_RECORDS, RecordBuf};
use crate::formats::source::{Source, SourceDigest};
use crate::formats::table::{TableError, TableReader, TimeOrigin};
use crate::ingest::config::Ingest;
use crate::ingest::frames::{self, FrameAssembler, FrameCounts};
use crate::io::parquet::error::ParquetError;
use crate::io::parquet::write::{EncodedRowGroup, RowGroupEncoder, TableWriter};
use crate::layout;

/// Version of the ingest stage's output; bumped when the same input would give other rows.
pub const STAGE_VERSION: u32 = 2;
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
    progress: &(dyn Fn(u64) + Sync),
) -> Result<IngestOutcome, IngestError> {
    let settings = match session.tracker.format {
        RawFormat::Table => None,
        _ => Some(fastrak_settings(session, params)),
    };
    let reported = settings
        .as_ref()
        .map(FastrakSettings::reported_quaternions)
        .unwrap_or_default();
    let kv = Provenance::tool()
        .session(&session.id)
        .with("role", session.role.name())
        .with("source.path", session.file.clone())
        .with(
            "quaternion_reported",
            serde_json::to_string(&reported).expect("serialisable"),
        )
        .config(&config_of(session, params));
    let s = stream(session, params, (out, &kv), cancel, progress)?;
    let (by_reason, defective) = verdict(&session.path, &s, params)?;
    commit(session, out, s, &kv, (by_reason, defective))
}

/// One chunk of a session as read: its records, numbered from `first`, and their frames.
struct Chunk {
    first: u64,
    records: RecordBuf,
    frames: FrameIndex,
}

/// The raw file read through the reader, cut into chunks of whole cycles and assembled
/// into frames.
struct Chunker<'a> {
    path: PathBuf,
    stations: Vec<u8>,
    source: Source,
    reader: Reader,
    piece: Vec<u8>,
    /// Records read and not yet in a chunk.
    buf: RecordBuf,
    eof: bool,
    assembler: FrameAssembler,
    diags: Vec<Diagnostic>,
    next_record: u64,
    per_station: BTreeMap<u8, u64>,
    bytes_read: u64,
    cancel: &'a AtomicBool,
    progress: &'a (dyn Fn(u64) + Sync),
}

impl Chunker<'_> {
    /// Reads the next piece of the file into the reader.
    fn read_piece(&mut self) -> Result<(), IngestError> {
        use std::io::Read as _;
        crate::io::fault::point(crate::io::fault::Point::Chunk);
        if self.cancel.load(Ordering::Relaxed) {
            return Err(IngestError::Interrupted);
        }
        let read_err = |source| IngestError::Read {
            path: self.path.clone(),
            source,
        };
        let mut filled = 0;
        while filled < self.piece.len() {
            match self.source.read(&mut self.piece[filled..]) {
                Ok(0) => break,
                Ok(n) => filled += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(read_err(e)),
            }
        }
        (self.progress)(self.source.position());
        self.bytes_read += filled as u64;
        let table_err = |source| IngestError::Table {
            path: self.path.clone(),
            source,
        };
        if filled > 0 {
            self.reader
                .feed(&self.piece[..filled], &mut self.buf, &mut self.diags)
                .map_err(table_err)?;
        }
        if filled < self.piece.len() {
            self.reader.finish(&mut self.buf, &mut self.diags).map_err(table_err)?;
            self.eof = true;
        }
        if self.next_record + (self.buf.len() as u64) == 0 && self.reader.lines() >= EARLY_ABORT_LINES {
            return Err(no_records(&self.path, &self.reader, &self.diags));
        }
        Ok(())
    }

    /// Where the records read end a chunk: the first cycle boundary at or after
    /// [`CHUNK_RECORDS`] records.
    fn cut(&self) -> Option<usize> {
        let c = &self.buf.cycle;
        (CHUNK_RECORDS.max(1)..c.len()).find(|&i| c[i] != c[i - 1])
    }

    /// The next chunk, `None` at the end of the file.
    fn next_chunk(&mut self) -> Result<Option<Chunk>, IngestError> {
        let at = loop {
            if let Some(at) = self.cut() {
                break at;
            }
            if self.eof {
                break self.buf.len();
            }
            self.read_piece()?;
        };
        if at == 0 {
            return Ok(None);
        }
        let rest = self.buf.split_off(at);
        let records = std::mem::replace(&mut self.buf, rest);
        for &s in &records.station {
            *self.per_station.entry(s).or_insert(0) += 1;
        }
        let mut frames = FrameIndex::new(&self.stations);
        let first = self.next_record;
        self.assembler.push(&records, first, &mut frames, &mut self.diags);
        // the chunk ends a cycle: the next record (if any) starts another
        self.assembler.finish(&mut frames, &mut self.diags);
        self.next_record += records.len() as u64;
        Ok(Some(Chunk { first, records, frames }))
    }
}

/// A session's file read through: the reader, the writers (not committed yet), the
/// diagnostics and the source's digest.
struct Streamed {
    reader: Reader,
    records: TableWriter,
    frames: TableWriter,
    written: u64,
    per_station: BTreeMap<u8, u64>,
    frame_counts: FrameCounts,
    diags: Vec<Diagnostic>,
    digest: SourceDigest,
    bytes_read: u64,
}

/// A chunk's row groups of `records.parquet` and `frames.parquet`.
fn encode(
    (records_enc, frames_enc): (&RowGroupEncoder, &RowGroupEncoder),
    session: &str,
    c: Chunk,
) -> Result<(EncodedRowGroup, EncodedRowGroup), ParquetError> {
    let Chunk {
        first,
        mut records,
        mut frames,
    } = c;
    let r = records_enc.encode(records.take_table(session, first))?;
    let f = frames_enc.encode(frames::take_table(&mut frames, session))?;
    Ok((r, f))
}

/// Streams the file through the reader, the frame assembler and the writers, a chunk
/// being encoded while the next is read.
fn stream(
    session: &Session,
    params: &Ingest,
    (out, kv): (&Path, &Provenance),
    cancel: &AtomicBool,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Streamed, IngestError> {
    let path = session.path.clone();
    let source = Source::open(&path).map_err(|source| IngestError::Read {
        path: path.clone(),
        source,
    })?;
    let stations = &session.tracker.stations;
    // ASCII and table values are decimal text (a dictionary of them is small); binary
    // logs hold float32 values
    let pose = match session.tracker.format {
        RawFormat::FastrakBinary => Storage::Smooth,
        _ => Storage::Reported,
    };
    let mut records = TableWriter::create(&layout::records(out, &session.id), &records::spec(pose), kv)?;
    let mut frames_w = TableWriter::create(&layout::frames(out, &session.id), &frames::spec(stations), kv)?;
    let encoders = (records.encoder(), frames_w.encoder());
    let mut chunker = Chunker {
        path: path.clone(),
        stations: stations.clone(),
        source,
        reader: Reader::new(session, params),
        piece: vec![0; CHUNK],
        buf: RecordBuf::default(),
        eof: false,
        assembler: FrameAssembler::new(stations),
        diags: Vec::new(),
        next_record: 0,
        per_station: stations.iter().map(|&s| (s, 0)).collect(),
        bytes_read: 0,
        cancel,
        progress,
    };
    let mut next = chunker.next_chunk()?;
    while let Some(c) = next {
        let (following, encoded) = rayon::join(
            || chunker.next_chunk(),
            || encode((&encoders.0, &encoders.1), &session.id, c),
        );
        let (r, f) = encoded?;
        records.append(r)?;
        frames_w.append(f)?;
        next = following?;
    }
    let Chunker {
        reader,
        source,
        diags,
        next_record,
        per_station,
        bytes_read,
        assembler,
        ..
    } = chunker;
    let digest = source.finish().map_err(|source| IngestError::Read { path, source })?;
    Ok(Streamed {
        reader,
        records,
        frames: frames_w,
        written: next_record,
        per_station,
        frame_counts: assembler.counts,
        diags,
        digest,
        bytes_read,
    })
}

/// Whether the session stands (a file that is not empty, records, every active station,
/// few enough defective lines); returns the diagnostics by reason and the defective lines.
fn verdict(path: &Path, s: &Streamed, params: &Ingest) -> Result<(BTreeMap<&'static str, u64>, u64), IngestError> {
    let path = path.to_path_buf();
    let (reader, diags) = (&s.reader, &s.diags);
    if s.bytes_read == 0 {
        return Err(IngestError::Empty { path });
    }
    if s.written == 0 {
        return Err(no_records(&path, reader, diags));
    }
    if let Some((&station, _)) = s.per_station.iter().find(|(_, n)| **n == 0) {
        let seen: Vec<String> = s.per_station.iter().map(|(s, n)| format!("{s}: {n}")).collect();
        return Err(IngestError::StationAbsent {
            path,
            station,
            seen: seen.join(", "),
        });
    }
    let by_reason = count_by_reason(diags);
    let defective = diags.iter().filter(|d| d.reason.is_defect()).count() as u64;
    let lines = reader.lines().max(s.written);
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
        mut records,
        frames: mut frames_w,
        written,
        per_station,
        frame_counts,
        diags,
        digest,
        ..
    } = s;
    let parse_counts = serde_json::json!({
        "lines": reader.lines(),
        "records": written,
        "records_per_station": per_station,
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
            serde_json::to_string(&frame_counts).expect("serialisable"),
        ),
        ("pipeline.time_origin", reader.time_origin()),
    ];
    let id = &session.id;
    let mut diag_w = TableWriter::create(&layout::diagnostics(out, id), &diagnostics::spec(), kv)?;
    for (k, v) in &end_kv {
        records.metadata(k, v.clone());
        frames_w.metadata(k, v.clone());
        diag_w.metadata(k, v.clone());
    }
    diag_w.write(diagnostics::to_table(&session.id, &diags))?;
    records.finish()?;
    frames_w.finish()?;
    diag_w.finish()?;
    Ok(IngestOutcome {
        lines: reader.lines(),
        records: written,
        records_per_station: per_station,
        frames: frame_counts,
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
