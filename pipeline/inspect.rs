//! `pipeline inspect FILE`: what a raw log or one of the pipeline's Parquet files holds.
//!
//! For a raw FASTRAK log it finds the output list from the record lengths when none is
//! given (among the lists seen in practice), the stations from the headers, parses the
//! log with the real readers and reports records per station, the nominal rates, rejected
//! lines by reason (with their first line numbers), complete frames and value ranges. For
//! a Parquet file it reports the table, its provenance metadata, and per column the type,
//! unit, range and nulls — plus records per station and the observed rate for a records
//! table, and counts by reason for a diagnostics table.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use crate::common::columns::ColumnData;
use crate::common::frameset::FrameIndex;
use crate::config::raw::RawLengthUnit;
use crate::formats::diagnostics::Diagnostic;
use crate::formats::fastrak::FastrakSettings;
use crate::formats::fastrak_ascii::AsciiReader;
use crate::formats::fastrak_binary::BinaryReader;
use crate::formats::output_list::{COMMON_LISTS, Encoding, Layout};
use crate::formats::records::RecordBuf;
use crate::formats::source::{Source, for_each_chunk};
use crate::ingest::frames::FrameAssembler;

/// What the file is (`Auto`: look at it).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InspectFormat {
    Auto,
    FastrakAscii,
    FastrakBinary,
    Parquet,
    /// A Vicon Nexus CSV export or a C3D file.
    Optical,
}

/// What to describe (the CLI's `pipeline inspect` options).
#[derive(Clone, Debug, PartialEq)]
pub struct InspectRequest {
    /// The file (raw log, possibly .gz/.zst, or .parquet).
    pub file: PathBuf,
    pub format: InspectFormat,
    /// FASTRAK output list (default: guessed from the record lengths).
    pub output_list: Option<Vec<u16>>,
    /// Position unit of the log (default: inches, FASTRAK's default).
    pub units: Option<RawLengthUnit>,
    /// Active stations (default: those seen in the headers).
    pub stations: Option<Vec<u8>>,
}

/// Why a file cannot be inspected.
#[derive(Debug, thiserror::Error)]
pub enum InspectError {
    #[error("{}: {source}", path.display())]
    Read { path: PathBuf, source: std::io::Error },
    #[error(transparent)]
    Parquet(#[from] crate::io::parquet::error::ParquetError),
    #[error("{}: {source}", path.display())]
    Optical {
        path: PathBuf,
        source: crate::formats::optical::OpticalError,
    },
    #[error("{}: the file is empty", path.display())]
    Empty { path: PathBuf },
    #[error("{}: binary log: give --output-list (binary records cannot be sized from their content)", path.display())]
    BinaryNeedsList { path: PathBuf },
    #[error("{}: no common output list has records of {len} bytes: give --output-list", path.display())]
    NoCommonList { path: PathBuf, len: usize },
    #[error("{}: {source}", path.display())]
    List {
        path: PathBuf,
        source: crate::formats::output_list::ListError,
    },
    #[error("{}: no record header 0[1-4] found: is this a FASTRAK log?", path.display())]
    NoHeader { path: PathBuf },
}

/// Runs the command; returns the report.
pub fn run(args: &InspectRequest) -> Result<String, InspectError> {
    let path = &args.file;
    let mut head = [0u8; 4];
    let is_parquet = std::fs::File::open(path)
        .and_then(|mut f| std::io::Read::read_exact(&mut f, &mut head))
        .map(|_| &head == b"PAR1")
        .unwrap_or(false);
    match args.format {
        InspectFormat::Parquet => parquet(path),
        InspectFormat::Auto if is_parquet => parquet(path),
        InspectFormat::Optical => optical(path),
        InspectFormat::Auto if looks_optical(path) => optical(path),
        _ => raw(args),
    }
}

/// C3D (key byte 0x50 at offset 1 of a 512-byte header) or a Nexus CSV (`Trajectories`
/// in its first lines).
fn looks_optical(path: &std::path::Path) -> bool {
    let Ok(src) = Source::open(path) else { return false };
    let mut data = Vec::with_capacity(4096);
    if std::io::Read::read_to_end(&mut std::io::Read::take(src, 4096), &mut data).is_err() {
        return false;
    }
    if data.len() >= 512 && data[1] == 0x50 {
        return true;
    }
    String::from_utf8_lossy(&data)
        .lines()
        .take(8)
        .any(|l| l.trim_start_matches([',', '\t']).starts_with("Trajectories"))
}

/// What an optical recording holds: markers, frames, rate, gaps per marker, value ranges.
fn optical(path: &std::path::Path) -> Result<String, InspectError> {
    let (data, compression) = read_all(path)?;
    let o = crate::formats::optical::read(&data).map_err(|source| InspectError::Optical {
        path: path.to_path_buf(),
        source,
    })?;
    let mut out = String::new();
    let n = o.n_frames();
    let _ = writeln!(
        out,
        "file: {}\noptical recording (compression {compression}): {} markers, {n} frames at {} Hz ({:.2} s), frames {}..{}",
        path.display(),
        o.markers.len(),
        o.rate_hz,
        n as f64 / o.rate_hz,
        o.frames.first().copied().unwrap_or(0),
        o.frames.last().copied().unwrap_or(0)
    );
    let _ = writeln!(
        out,
        "{:<32} {:>8} {:>22} {:>22} {:>22}",
        "marker", "missing", "x range (mm)", "y range (mm)", "z range (mm)"
    );
    for (m, label) in o.markers.iter().enumerate() {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for f in 0..n {
            if let Some(p) = o.at(f, m) {
                for a in 0..3 {
                    lo[a] = lo[a].min(p[a]);
                    hi[a] = hi[a].max(p[a]);
                }
            }
        }
        let range = |a: usize| {
            if lo[a].is_finite() {
                format!("{:.1} .. {:.1}", lo[a], hi[a])
            } else {
                "-".to_string()
            }
        };
        let _ = writeln!(
            out,
            "{label:<32} {:>8} {:>22} {:>22} {:>22}",
            o.missing(m),
            range(0),
            range(1),
            range(2)
        );
    }
    Ok(out)
}

fn read_all(path: &std::path::Path) -> Result<(Vec<u8>, &'static str), InspectError> {
    let read = |source| InspectError::Read {
        path: path.to_path_buf(),
        source,
    };
    let mut s = Source::open(path).map_err(read)?;
    let mut data = Vec::new();
    for_each_chunk(&mut s, 1 << 20, read, |c, _| {
        data.extend_from_slice(c);
        Ok(())
    })?;
    let c = s.compression.name();
    Ok((data, c))
}

fn raw(args: &InspectRequest) -> Result<String, InspectError> {
    let path = &args.file;
    let (data, compression) = read_all(path)?;
    if data.is_empty() {
        return Err(InspectError::Empty { path: path.clone() });
    }
    let sample = &data[..data.len().min(1 << 16)];
    let printable = sample
        .iter()
        .filter(|&&b| (0x20..0x7f).contains(&b) || b == b'\r' || b == b'\n')
        .count();
    let binary = match args.format {
        InspectFormat::FastrakBinary => true,
        InspectFormat::FastrakAscii => false,
        _ => (printable as f64) < 0.9 * sample.len() as f64,
    };
    let mut out = String::new();
    let _ = writeln!(
        out,
        "file: {}\nsize: {} bytes ({} after decompression; compression {compression})",
        path.display(),
        std::fs::metadata(path).map(|m| m.len()).unwrap_or(0),
        data.len()
    );
    let (lengths, seen_stations) = headers(&data, binary);
    let list = output_list(args, binary, &lengths, &mut out)?;
    let encoding = if binary { Encoding::Binary } else { Encoding::Ascii };
    let layout = Layout::new(&list, encoding).map_err(|source| InspectError::List {
        path: path.clone(),
        source,
    })?;
    let stations: Vec<u8> = args
        .stations
        .clone()
        .unwrap_or_else(|| seen_stations.iter().copied().collect());
    if stations.is_empty() {
        return Err(InspectError::NoHeader { path: path.clone() });
    }
    let unit = args.units.unwrap_or(RawLengthUnit::Inch);
    let _ = writeln!(
        out,
        "format: {}, stations {stations:?}, units {} {}",
        if binary { "FASTRAK binary" } else { "FASTRAK ASCII" },
        unit.name(),
        if args.units.is_none() {
            "(assumed: FASTRAK's default; give --units)"
        } else {
            ""
        }
    );
    let settings = FastrakSettings {
        stations: stations.clone(),
        layouts: stations.iter().map(|&s| (s, layout.clone())).collect(),
        scale: unit.scale(),
        rate_hz: 120.0,
        resplit_fused: true,
    };
    parse_and_describe(&data, binary, settings, &mut out);
    Ok(out)
}

/// Record lengths by header (ASCII) and the stations the headers name.
fn headers(data: &[u8], binary: bool) -> (BTreeMap<usize, u64>, std::collections::BTreeSet<u8>) {
    let mut lengths: BTreeMap<usize, u64> = BTreeMap::new();
    let mut seen_stations = std::collections::BTreeSet::new();
    if !binary {
        for line in data.split(|&b| b == b'\n') {
            let line = line.strip_suffix(b"\r").unwrap_or(line);
            if crate::formats::fastrak::valid_header(line) {
                *lengths.entry(line.len()).or_insert(0) += 1;
                seen_stations.insert(line[1] - b'0');
            }
        }
    } else {
        for w in data.windows(3) {
            if crate::formats::fastrak::valid_header(w) {
                seen_stations.insert(w[1] - b'0');
            }
        }
    }
    (lengths, seen_stations)
}

/// The output list given, or guessed from the most common record length (ASCII only).
fn output_list(
    args: &InspectRequest,
    binary: bool,
    lengths: &BTreeMap<usize, u64>,
    out: &mut String,
) -> Result<Vec<u16>, InspectError> {
    let path = &args.file;
    if let Some(l) = &args.output_list {
        let _ = writeln!(out, "output list: {l:?}");
        return Ok(l.clone());
    }
    if binary {
        return Err(InspectError::BinaryNeedsList { path: path.clone() });
    }
    let common = lengths.iter().max_by_key(|(_, n)| **n).map(|(l, _)| *l);
    let guess = common.and_then(|len| {
        COMMON_LISTS
            .iter()
            .find(|c| Layout::new(c, Encoding::Ascii).is_ok_and(|l| l.line_len() == len))
    });
    match guess {
        Some(g) => {
            let _ = writeln!(
                out,
                "output list: {g:?} (guessed from the most common record length, {} bytes; give --output-list to override)",
                common.unwrap_or(0)
            );
            Ok(g.to_vec())
        }
        None => {
            let _ = writeln!(out, "record lengths (header 0[1-4]): {lengths:?}");
            Err(InspectError::NoCommonList {
                path: path.clone(),
                len: common.unwrap_or(0),
            })
        }
    }
}

/// Parses the log with the real readers and the frame assembler; describes what they found.
fn parse_and_describe(data: &[u8], binary: bool, settings: FastrakSettings, out: &mut String) {
    let stations = settings.stations.clone();
    let mut recs = RecordBuf::default();
    let mut diags: Vec<Diagnostic> = Vec::new();
    let lines = if binary {
        let mut r = BinaryReader::new(settings);
        r.feed(data, &mut recs, &mut diags);
        r.finish(&mut recs, &mut diags);
        None
    } else {
        let mut r = AsciiReader::new(settings);
        r.feed(data, &mut recs, &mut diags);
        r.finish(&mut recs, &mut diags);
        Some(r.stats.lines)
    };
    let mut frames = FrameIndex::new(&stations);
    let mut asm = FrameAssembler::new(&stations);
    asm.push(&recs, 0, &mut frames, &mut diags);
    asm.finish(&mut frames, &mut diags);
    if let Some(l) = lines {
        let _ = writeln!(out, "lines: {l}");
    }
    let _ = writeln!(out, "records: {}", recs.len());
    describe_records(out, &recs, &stations, 120.0);
    let _ = writeln!(
        out,
        "frames (complete cycles): {}; incomplete cycles: {} missing a station, {} with a station repeated",
        asm.counts.frames, asm.counts.missing_station, asm.counts.repeated_station
    );
    describe_diagnostics(out, &diags);
}

fn describe_records(out: &mut String, recs: &RecordBuf, stations: &[u8], rate_hz: f64) {
    for &s in stations {
        let idx: Vec<usize> = (0..recs.len()).filter(|&i| recs.station[i] == s).collect();
        let _ = write!(
            out,
            "  station {s}: {} records, nominal {:.2} Hz",
            idx.len(),
            rate_hz / stations.len() as f64
        );
        let range = |v: &Vec<f64>| {
            let (lo, hi) = idx
                .iter()
                .map(|&i| v[i])
                .filter(|x| !x.is_nan())
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| (a.min(x), b.max(x)));
            if lo.is_finite() {
                format!("[{lo:.1}, {hi:.1}]")
            } else {
                "none".into()
            }
        };
        let flagged = idx.iter().filter(|&&i| recs.status[i] != b' ').count();
        let _ = writeln!(
            out,
            "; x {} y {} z {} mm; {flagged} flagged by the tracker",
            range(&recs.pose.x),
            range(&recs.pose.y),
            range(&recs.pose.z)
        );
    }
}

fn describe_diagnostics(out: &mut String, diags: &[Diagnostic]) {
    let mut by: BTreeMap<&str, (u64, Vec<u64>)> = BTreeMap::new();
    for d in diags {
        let e = by.entry(d.reason.name()).or_default();
        e.0 += 1;
        if e.1.len() < 5 {
            e.1.push(if d.line > 0 { d.line } else { d.byte_offset });
        }
    }
    if by.is_empty() {
        let _ = writeln!(out, "rejected lines: none");
        return;
    }
    let _ = writeln!(
        out,
        "diagnostics by reason (first lines, or byte offsets for binary logs):"
    );
    for (reason, (n, first)) in by {
        let _ = writeln!(out, "  {reason:<20} {n:>7}  {first:?}");
    }
}

fn parquet(path: &std::path::Path) -> Result<String, InspectError> {
    let t = crate::io::parquet::read::read_table(path)?;
    let mut out = String::new();
    let _ = writeln!(
        out,
        "file: {}\ntable: {} (contract version {}), {} rows, {} columns",
        path.display(),
        t.metadata
            .get("pipeline.table")
            .map_or("(not a pipeline table)", String::as_str),
        t.metadata.get("pipeline.table_version").map_or("?", String::as_str),
        t.table.rows(),
        t.names.len()
    );
    let _ = writeln!(out, "metadata:");
    for (k, v) in &t.metadata {
        if k == "ARROW:schema" {
            continue;
        }
        let v = if v.len() > 300 {
            format!("{}…", &v[..300])
        } else {
            v.clone()
        };
        let _ = writeln!(out, "  {k}: {v}");
    }
    let _ = writeln!(out, "columns:");
    for (i, name) in t.names.iter().enumerate() {
        let unit = t.units[i].as_deref().map(|u| format!(" [{u}]")).unwrap_or_default();
        let _ = writeln!(out, "  {name}{unit}: {}", column_summary(&t.table.columns[i]));
    }
    let table = t.metadata.get("pipeline.table").map(String::as_str);
    if table == Some("records")
        && let (Some(ColumnData::U8(st)), Some(ColumnData::F64(time))) = (t.column("station"), t.column("time_s"))
    {
        let stations: std::collections::BTreeSet<u8> = st.iter().copied().collect();
        for s in stations {
            let times: Vec<f64> = st.iter().zip(time).filter(|(x, _)| **x == s).map(|(_, t)| *t).collect();
            let mut dts: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).filter(|d| *d > 0.0).collect();
            dts.sort_by(f64::total_cmp);
            let rate = dts.get(dts.len() / 2).map_or(0.0, |d| 1.0 / d);
            let _ = writeln!(
                out,
                "  station {s}: {} records, observed rate {rate:.2} Hz (median interval)",
                times.len()
            );
        }
    }
    if table == Some("diagnostics")
        && let Some(ColumnData::Str(reasons)) = t.column("reason")
    {
        let mut by: BTreeMap<&str, u64> = BTreeMap::new();
        for r in reasons {
            *by.entry(r.as_str()).or_insert(0) += 1;
        }
        let _ = writeln!(out, "by reason: {by:?}");
    }
    Ok(out)
}

/// A column's type, range and nulls (or distinct values), in a few words.
fn column_summary(c: &ColumnData) -> String {
    match c {
        ColumnData::F64(v) => {
            let vals: Vec<f64> = v.iter().copied().filter(|x| !x.is_nan()).collect();
            let (lo, hi) = vals
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| (a.min(x), b.max(x)));
            format!(
                "f64 {}{}",
                if vals.is_empty() {
                    "all null".to_string()
                } else {
                    format!("[{lo:.4}, {hi:.4}]")
                },
                if vals.len() < v.len() {
                    format!(", {} null", v.len() - vals.len())
                } else {
                    String::new()
                }
            )
        }
        ColumnData::U64(v) => format!(
            "u64 [{}, {}]",
            v.iter().min().copied().unwrap_or(0),
            v.iter().max().copied().unwrap_or(0)
        ),
        ColumnData::U8(v) => format!(
            "u8 [{}, {}]",
            v.iter().min().copied().unwrap_or(0),
            v.iter().max().copied().unwrap_or(0)
        ),
        ColumnData::OptU8(v) => format!("u8, {} null", v.iter().filter(|x| x.is_none()).count()),
        ColumnData::Str(v) => {
            let distinct: std::collections::BTreeSet<&str> = v.iter().map(String::as_str).collect();
            if distinct.len() <= 6 {
                format!("utf8 {:?}", distinct)
            } else {
                format!("utf8, {} distinct", distinct.len())
            }
        }
        ColumnData::Bool(v) => format!("bool, {} true", v.iter().filter(|b| **b).count()),
        other => format!("{} values", other.len()),
    }
}
