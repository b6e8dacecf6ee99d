//! The records table: one row per accepted tracker record (one station, one instant).
//!
//! Positions are in millimetres in the transmitter frame, orientations unit quaternions
//! `(w, x, y, z)` with `w >= 0` (METHOD.md section 1), whatever the raw item was.
//! `time_s` is the nominal time of the record's slot in the tracker cycle for FASTRAK
//! logs (which carry no clock), or the host time a table provides, relative to the first
//! record (`pipeline.time_origin` in the file metadata gives the origin).

use crate::common::columns::{
    ColumnData, ColumnSpec, ColumnType as T, DecodeError, PoseColumns, PoseComponent, Table, TableSpec, col,
    pose_columns,
};

/// Columnar buffer of records, filled by the readers and drained in batches.
///
/// Absent values (a list without an orientation item) are NaN.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RecordBuf {
    /// 1-based line of the source (0 for binary logs, which have no lines).
    pub line: Vec<u64>,
    /// Byte offset of the record in the (decompressed) source.
    pub byte_offset: Vec<u64>,
    pub station: Vec<u8>,
    /// The raw status byte: a space when normal, a letter when the tracker flags the record.
    pub status: Vec<u8>,
    /// Tracker cycle the record belongs to (the frame grouping key).
    pub cycle: Vec<u64>,
    pub time_s: Vec<f64>,
    pub pose: PoseColumns,
}

/// One record, as the readers produce it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Record {
    pub line: u64,
    pub byte_offset: u64,
    pub station: u8,
    pub status: u8,
    pub cycle: u64,
    pub time_s: f64,
    /// Millimetres; NaN when the list has no position.
    pub p: [f64; 3],
    /// `(w, x, y, z)`; NaN when the list has no orientation.
    pub q: [f64; 4],
}

impl RecordBuf {
    pub fn len(&self) -> usize {
        self.station.len()
    }
    pub fn is_empty(&self) -> bool {
        self.station.is_empty()
    }

    pub fn push(&mut self, r: &Record) {
        self.line.push(r.line);
        self.byte_offset.push(r.byte_offset);
        self.station.push(r.station);
        self.status.push(r.status);
        self.cycle.push(r.cycle);
        self.time_s.push(r.time_s);
        self.pose.push(&r.p, &r.q);
    }

    pub fn get(&self, i: usize) -> Record {
        let (p, q) = self.pose.get(i);
        Record {
            line: self.line[i],
            byte_offset: self.byte_offset[i],
            station: self.station[i],
            status: self.status[i],
            cycle: self.cycle[i],
            time_s: self.time_s[i],
            p,
            q,
        }
    }

    /// Empties the buffer, keeping its allocations.
    pub fn clear(&mut self) {
        for v in [&mut self.line, &mut self.byte_offset, &mut self.cycle] {
            v.clear();
        }
        self.station.clear();
        self.status.clear();
        self.time_s.clear();
        self.pose.clear();
    }

    /// Moves the rows out as a [`Table`] matching [`spec`], numbering records from
    /// `first_record`; the buffer is left empty.
    pub fn take_table(&mut self, session: &str, first_record: u64) -> Table {
        let n = self.len();
        let t = std::mem::take(self);
        let mut columns = vec![
            ColumnData::ConstStr(session.to_string(), n),
            ColumnData::U64((first_record..first_record + n as u64).collect()),
            ColumnData::U64(t.line),
            ColumnData::U64(t.byte_offset),
            ColumnData::U8(t.station),
            ColumnData::Char(t.status),
            ColumnData::U64(t.cycle),
            ColumnData::F64(t.time_s),
        ];
        columns.extend(t.pose.into_data());
        Table { columns }
    }

    /// Rebuilds a buffer from a table read back from a records file.
    pub fn from_table(t: &Table) -> Result<RecordBuf, DecodeError> {
        let u64s = |i: usize| match &t.columns.get(i)? {
            ColumnData::U64(v) => Some(v.clone()),
            _ => None,
        };
        let u8s = |i: usize| match &t.columns.get(i)? {
            ColumnData::U8(v) | ColumnData::Char(v) => Some(v.clone()),
            ColumnData::Str(v) => Some(v.iter().map(|s| s.bytes().next().unwrap_or(b' ')).collect()),
            _ => None,
        };
        let f64s = |i: usize| match &t.columns.get(i)? {
            ColumnData::F64(v) => Some(v.clone()),
            _ => None,
        };
        let decoded = (|| {
            Some(RecordBuf {
                line: u64s(2)?,
                byte_offset: u64s(3)?,
                station: u8s(4)?,
                status: u8s(5)?,
                cycle: u64s(6)?,
                time_s: f64s(7)?,
                pose: PoseColumns {
                    x: f64s(8)?,
                    y: f64s(9)?,
                    z: f64s(10)?,
                    qw: f64s(11)?,
                    qx: f64s(12)?,
                    qy: f64s(13)?,
                    qz: f64s(14)?,
                },
            })
        })();
        decoded.ok_or(DecodeError::NotTable("records"))
    }
}

/// The contract of `records.parquet`.
pub fn spec() -> TableSpec {
    TableSpec {
        name: "records",
        version: 1,
        description: "One row per accepted tracker record, in source order.",
        columns: vec![
            col("session", T::Utf8, None, "Session id from the study."),
            col(
                "record",
                T::U64,
                None,
                "Index of the accepted record in the session, from 0.",
            ),
            col(
                "line",
                T::U64,
                None,
                "1-based line of the source file (0 for binary logs).",
            ),
            col(
                "byte_offset",
                T::U64,
                Some("byte"),
                "Offset of the record in the decompressed source.",
            ),
            col("station", T::U8, None, "Station (receiver) number, 1-4."),
            col(
                "status",
                T::Utf8,
                None,
                "Tracker status byte: a space when normal, a letter when flagged.",
            ),
            col("cycle", T::U64, None, "Tracker cycle (frame grouping key)."),
            col(
                "time_s",
                T::F64,
                Some("s"),
                "Nominal slot time (FASTRAK) or host time (tables), from the first record.",
            ),
        ]
        .into_iter()
        .chain(
            pose_columns("", |c| match c {
                PoseComponent::Position(a) => format!("Position {a} in the transmitter frame."),
                PoseComponent::Orientation('w') => "Orientation quaternion, scalar part (w >= 0).".into(),
                PoseComponent::Orientation(a) => format!("Orientation quaternion, {a}."),
            })
            .into_iter()
            .map(ColumnSpec::nullable),
        )
        .collect(),
        per_station_pattern: None,
    }
}
