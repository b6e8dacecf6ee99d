//! The records table: one row per accepted tracker record (one station, one instant).
//!
//! Positions are in millimetres in the transmitter frame, orientations quaternions
//! `(w, x, y, z)` with `w >= 0` (METHOD.md section 1). A station whose output list has the
//! quaternion item (11) keeps it *as reported* — the four printed decimals, sign flipped
//! when `w < 0`, their norm within 10 % of 1 — and is listed in the file's
//! `pipeline.quaternion_reported`; the other items (Euler angles, direction cosines) become
//! the unit quaternion they describe. Kept as reported, a quaternion is lossless and a
//! third of the size (four decimals take a few thousand distinct values: dictionary
//! encoding); [`RecordBuf::normalise`] makes it the unit quaternion every stage uses, the
//! same to the bit as normalising at ingest.
//!
//! `time_s` is the nominal time of the record's slot in the tracker cycle for FASTRAK
//! logs (which carry no clock), or the host time a table provides, relative to the first
//! record (`pipeline.time_origin` in the file metadata gives the origin).
//!
//! The file's row groups are the session's *chunks*: runs of whole tracker cycles of about
//! [`CHUNK_RECORDS`] records, the same in every per-session table (frame `f`'s records are
//! in the row group of index `j` of `records.parquet` when frame `f` is in row group `j` of
//! `frames.parquet`), so that every stage reads, computes and writes a session chunk by
//! chunk, in parallel.

use crate::common::columns::{
    ColumnData, ColumnType as T, DecodeError, NamedTable, PoseColumns, PoseComponent, Storage, Table, TableSpec, col,
    pose_columns,
};
use crate::common::frameset::{FrameIndex, FrameSet};
use crate::common::geometry::{Quat, Vec3, quat_wxyz, wxyz};

/// Records per chunk, at least (a chunk ends with the cycle in progress): large enough
/// for a dictionary of reported values to pay, small enough for two threads to share a
/// long session evenly.
pub const CHUNK_RECORDS: usize = 1 << 16;

/// Columnar buffer of records, filled by the readers and drained in batches.
///
/// Absent values (a list without an orientation item) are NaN.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RecordBuf {
    /// 1-based line of the source (0 for binary logs, which have no lines); empty in
    /// records read back without it.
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
    /// `(w, x, y, z)`, as reported (item 11) or unit; NaN when the list has no
    /// orientation.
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
            line: self.line.get(i).copied().unwrap_or(0),
            byte_offset: self.byte_offset.get(i).copied().unwrap_or(0),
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

    /// Appends records `range` of `other`.
    pub fn extend_from(&mut self, other: &RecordBuf, range: std::ops::Range<usize>) {
        if other.line.len() == other.len() {
            self.line.extend_from_slice(&other.line[range.clone()]);
            self.byte_offset.extend_from_slice(&other.byte_offset[range.clone()]);
        }
        self.station.extend_from_slice(&other.station[range.clone()]);
        self.status.extend_from_slice(&other.status[range.clone()]);
        self.cycle.extend_from_slice(&other.cycle[range.clone()]);
        self.time_s.extend_from_slice(&other.time_s[range.clone()]);
        let (p, o) = (&mut self.pose, &other.pose);
        for (a, b) in [
            (&mut p.x, &o.x),
            (&mut p.y, &o.y),
            (&mut p.z, &o.z),
            (&mut p.qw, &o.qw),
            (&mut p.qx, &o.qx),
            (&mut p.qy, &o.qy),
            (&mut p.qz, &o.qz),
        ] {
            a.extend_from_slice(&b[range.clone()]);
        }
    }

    /// Splits the buffer at record `at`: `self` keeps the first records, the rest is
    /// returned.
    pub fn split_off(&mut self, at: usize) -> RecordBuf {
        let p = &mut self.pose;
        RecordBuf {
            line: self.line.split_off(at),
            byte_offset: self.byte_offset.split_off(at),
            station: self.station.split_off(at),
            status: self.status.split_off(at),
            cycle: self.cycle.split_off(at),
            time_s: self.time_s.split_off(at),
            pose: PoseColumns {
                x: p.x.split_off(at),
                y: p.y.split_off(at),
                z: p.z.split_off(at),
                qw: p.qw.split_off(at),
                qx: p.qx.split_off(at),
                qy: p.qy.split_off(at),
                qz: p.qz.split_off(at),
            },
        }
    }

    /// Makes the reported quaternions of `stations` unit quaternions (`q / |q|`, `w >= 0`).
    pub fn normalise(&mut self, stations: &[u8]) {
        if stations.is_empty() {
            return;
        }
        let p = &mut self.pose;
        for i in 0..self.station.len() {
            if !stations.contains(&self.station[i]) {
                continue;
            }
            if let Some(q) = quat_wxyz(p.qw[i], p.qx[i], p.qy[i], p.qz[i]) {
                [p.qw[i], p.qx[i], p.qy[i], p.qz[i]] = wxyz(&q);
            }
        }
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

    /// Rebuilds a buffer from records read back (the columns [`READ`] names; `line` and
    /// `byte_offset` stay empty when not read), the quaternions of the `reported` stations
    /// normalised.
    pub fn from_table(mut t: NamedTable, reported: &[u8]) -> Result<RecordBuf, DecodeError> {
        let status = match t.column("status") {
            Some(ColumnData::Labels(k, v)) => k
                .iter()
                .map(|&i| v[i as usize].bytes().next().unwrap_or(b' '))
                .collect(),
            Some(ColumnData::Str(v)) => v.iter().map(|s| s.bytes().next().unwrap_or(b' ')).collect(),
            _ => {
                return Err(crate::common::columns::ColumnError {
                    name: "status".into(),
                    expected: "utf8",
                }
                .into());
            }
        };
        let station = match t.take("station") {
            Some(ColumnData::U8(v)) => v,
            _ => {
                return Err(crate::common::columns::ColumnError {
                    name: "station".into(),
                    expected: "u8",
                }
                .into());
            }
        };
        let mut r = RecordBuf {
            line: t.take_u64s("line").unwrap_or_default(),
            byte_offset: t.take_u64s("byte_offset").unwrap_or_default(),
            station,
            status,
            cycle: t.take_u64s("cycle")?,
            time_s: t.take_f64s("time_s")?,
            pose: PoseColumns {
                x: t.take_f64s("x_mm")?,
                y: t.take_f64s("y_mm")?,
                z: t.take_f64s("z_mm")?,
                qw: t.take_f64s("qw")?,
                qx: t.take_f64s("qx")?,
                qy: t.take_f64s("qy")?,
                qz: t.take_f64s("qz")?,
            },
        };
        r.normalise(reported);
        Ok(r)
    }

    /// The frames of `index` whose records are these, the first being record
    /// `first_record` of the session: each station's pose, status and time in each frame.
    /// Fails if a station has no pose (its output list lacks position or orientation) or
    /// a record is not here.
    pub fn frames(&self, first_record: u64, index: &FrameIndex) -> Result<FrameSet, DecodeError> {
        let mut fs = FrameSet::empty(&index.stations);
        fs.frame = index.frame.clone();
        fs.time_s = index.time_s.clone();
        let n = self.len() as u64;
        let at = |r: u64| {
            r.checked_sub(first_record)
                .filter(|&i| i < n)
                .map(|i| i as usize)
                .ok_or(DecodeError::NotTable("records of these frames"))
        };
        let p = &self.pose;
        for (k, &s) in index.stations.iter().enumerate() {
            let recs = &index.record[k];
            let mut pk = Vec::with_capacity(recs.len());
            let mut qk = Vec::with_capacity(recs.len());
            let (mut st, mut tk) = (Vec::with_capacity(recs.len()), Vec::with_capacity(recs.len()));
            for &r in recs {
                let i = at(r)?;
                if p.x[i].is_nan() || p.qw[i].is_nan() {
                    return Err(DecodeError::NoPose { station: s });
                }
                pk.push(Vec3::new(p.x[i], p.y[i], p.z[i]));
                // normalised again, as every reader of frames always has (the same bits)
                qk.push(quat_wxyz(p.qw[i], p.qx[i], p.qy[i], p.qz[i]).unwrap_or_else(Quat::identity));
                st.push(self.status[i]);
                tk.push(self.time_s[i]);
            }
            fs.p[k] = pk;
            fs.q[k] = qk;
            fs.status[k] = st;
            fs.record_time[k] = tk;
            fs.record[k] = recs.clone();
        }
        // every record was found above
        fs.cycle = index.record[0]
            .iter()
            .map(|&r| self.cycle[(r - first_record) as usize])
            .collect();
        Ok(fs)
    }
}

/// The columns of `records.parquet` the stages read.
pub const READ: [&str; 11] = [
    "station", "status", "cycle", "time_s", "x_mm", "y_mm", "z_mm", "qw", "qx", "qy", "qz",
];

/// The contract of `records.parquet`, its poses stored as `pose` (ARCHITECTURE.md,
/// "Lean outputs": `reported` for text, `smooth` for the float32 values of binary logs).
pub fn spec(pose: Storage) -> TableSpec {
    TableSpec {
        name: "records",
        version: 2,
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
                PoseComponent::Orientation('w') => "Orientation quaternion, scalar part (w >= 0): as reported for the stations in pipeline.quaternion_reported (normalise before use), else unit.".into(),
                PoseComponent::Orientation(a) => format!("Orientation quaternion, {a}."),
            })
            .into_iter()
            .map(|c| c.nullable().stored(pose)),
        )
        .collect(),
        per_station_pattern: None,
    }
}
