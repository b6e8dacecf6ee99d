//! The diagnostics table: one row per rejected line or record, per skipped reply, per
//! re-split fused line and per incomplete tracker cycle, with where it was and why.
//!
//! Nothing the readers drop is dropped silently: every row here is counted by reason in
//! the Parquet metadata (`pipeline.parse_counts`) and in `pipeline inspect`.

use std::collections::BTreeMap;
use std::fmt;

use crate::common::columns::{ColumnData, ColumnType as T, Table, TableSpec, col};

/// Why a line or record was not turned into a record as it stood.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Reason {
    /// A `2…` reply to a command, skipped (never parsed as a pose).
    ReplyRecord,
    /// The header is not `0[1-4][ A-Za-z]`.
    BadHeader,
    /// The header is valid but the line's length does not match the station's output list.
    WrongLength,
    /// Two records fused after a lost CR LF whose halves do not both validate.
    FusedRecords,
    /// A fused line re-split into two valid records (informational: both were kept).
    FusedResplit,
    /// The last line, without a line ending, is shorter or longer than a record.
    TruncatedLastLine,
    /// Right length, but a field is not a number of the expected format.
    BadField,
    /// Bytes outside printable ASCII in an ASCII log.
    BinaryData,
    /// A station the study's `tracker.stations` does not list.
    UnexpectedStation,
    /// An empty line.
    EmptyLine,
    /// A value is missing or not finite (tables), or a rotation is degenerate.
    BadValue,
    /// Binary logs: bytes skipped to find the next valid record.
    Resync,
    /// A tracker cycle without exactly one record of every station (not made a frame).
    IncompleteCycle,
    /// A table row whose time goes backwards or repeats (kept out of frames).
    TimeOrder,
}

impl Reason {
    /// All reasons, in the order reports list them.
    pub const ALL: [Reason; 14] = [
        Reason::ReplyRecord,
        Reason::BadHeader,
        Reason::WrongLength,
        Reason::FusedRecords,
        Reason::FusedResplit,
        Reason::TruncatedLastLine,
        Reason::BadField,
        Reason::BinaryData,
        Reason::UnexpectedStation,
        Reason::EmptyLine,
        Reason::BadValue,
        Reason::Resync,
        Reason::IncompleteCycle,
        Reason::TimeOrder,
    ];

    /// The snake_case name used in tables and reports.
    pub fn name(self) -> &'static str {
        match self {
            Reason::ReplyRecord => "reply_record",
            Reason::BadHeader => "bad_header",
            Reason::WrongLength => "wrong_length",
            Reason::FusedRecords => "fused_records",
            Reason::FusedResplit => "fused_resplit",
            Reason::TruncatedLastLine => "truncated_last_line",
            Reason::BadField => "bad_field",
            Reason::BinaryData => "binary_data",
            Reason::UnexpectedStation => "unexpected_station",
            Reason::EmptyLine => "empty_line",
            Reason::BadValue => "bad_value",
            Reason::Resync => "resync",
            Reason::IncompleteCycle => "incomplete_cycle",
            Reason::TimeOrder => "time_order",
        }
    }

    pub fn from_name(s: &str) -> Option<Reason> {
        Reason::ALL.into_iter().find(|r| r.name() == s)
    }

    /// Whether a line with this reason is a *defective line* (lost data), as opposed to a
    /// reply that is skipped by design, an informational re-split, or a cycle-level note.
    pub fn is_defect(self) -> bool {
        !matches!(
            self,
            Reason::ReplyRecord | Reason::FusedResplit | Reason::IncompleteCycle | Reason::TimeOrder
        )
    }
}

impl fmt::Display for Reason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One diagnostics row.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    /// 1-based line (0 for binary logs).
    pub line: u64,
    pub byte_offset: u64,
    /// The station, when the header was readable.
    pub station: Option<u8>,
    pub reason: Reason,
    /// What was expected and what was found.
    pub detail: String,
    /// The start of the offending bytes, non-printable bytes escaped as `\xNN`.
    pub excerpt: String,
}

/// Printable excerpt of raw bytes, at most `max` bytes of input.
pub fn excerpt(bytes: &[u8], max: usize) -> String {
    let mut s = String::new();
    for &b in bytes.iter().take(max) {
        match b {
            b'\\' => s.push_str("\\\\"),
            0x20..=0x7e => s.push(b as char),
            b'\r' => s.push_str("\\r"),
            b'\n' => s.push_str("\\n"),
            b'\t' => s.push_str("\\t"),
            _ => s.push_str(&format!("\\x{b:02x}")),
        }
    }
    if bytes.len() > max {
        s.push('…');
    }
    s
}

/// Counts of diagnostics by reason.
pub fn count_by_reason(diags: &[Diagnostic]) -> BTreeMap<&'static str, u64> {
    let mut m = BTreeMap::new();
    for d in diags {
        *m.entry(d.reason.name()).or_insert(0) += 1;
    }
    m
}

/// The rows as a [`Table`] matching [`spec`].
pub fn to_table(session: &str, diags: &[Diagnostic]) -> Table {
    Table {
        columns: vec![
            ColumnData::ConstStr(session.to_string(), diags.len()),
            ColumnData::U64(diags.iter().map(|d| d.line).collect()),
            ColumnData::U64(diags.iter().map(|d| d.byte_offset).collect()),
            ColumnData::OptU8(diags.iter().map(|d| d.station).collect()),
            ColumnData::Str(diags.iter().map(|d| d.reason.name().to_string()).collect()),
            ColumnData::Bool(diags.iter().map(|d| d.reason.is_defect()).collect()),
            ColumnData::Str(diags.iter().map(|d| d.detail.clone()).collect()),
            ColumnData::Str(diags.iter().map(|d| d.excerpt.clone()).collect()),
        ],
    }
}

/// The contract of `diagnostics.parquet`.
pub fn spec() -> TableSpec {
    TableSpec {
        name: "diagnostics",
        version: 1,
        description: "One row per rejected line or record, skipped reply, re-split fused line or incomplete cycle.",
        columns: vec![
            col("session", T::Utf8, None, "Session id from the study."),
            col("line", T::U64, None, "1-based line of the source (0 for binary logs)."),
            col(
                "byte_offset",
                T::U64,
                Some("byte"),
                "Offset in the decompressed source.",
            ),
            col("station", T::U8, None, "Station from the header, when readable.").nullable(),
            col(
                "reason",
                T::Utf8,
                None,
                "reply_record, bad_header, wrong_length, fused_records, fused_resplit, truncated_last_line, bad_field, binary_data, unexpected_station, empty_line, bad_value, resync, incomplete_cycle, time_order.",
            ),
            col(
                "defect",
                T::Bool,
                None,
                "True when data was lost (not a skipped reply, a re-split or a cycle note).",
            ),
            col("detail", T::Utf8, None, "What was expected and what was found."),
            col(
                "excerpt",
                T::Utf8,
                None,
                "Start of the offending bytes, non-printable bytes as \\xNN.",
            ),
        ],
        per_station_pattern: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn excerpt_escapes_and_truncates() {
        assert_eq!(excerpt(b"01 \x00\xff\r", 80), "01 \\x00\\xff\\r");
        assert_eq!(excerpt(b"abcdef", 3), "abc…");
    }

    #[test]
    fn names_round_trip() {
        for r in Reason::ALL {
            assert_eq!(Reason::from_name(r.name()), Some(r));
        }
    }
}
