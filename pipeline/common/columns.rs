//! Column contracts: every table the pipeline writes is described by a [`TableSpec`]
//! (name, type, nullability, unit, meaning of each column), and its data travels as a
//! [`Table`] of typed columns.
//!
//! The specs are the single source of truth: the Parquet writer takes field types and
//! `unit` metadata from them, the reader checks files against them, and
//! `pipeline schemas` writes them to `schemas/*.columns.json` (a test keeps the committed
//! copies from drifting). Units are also part of the column names (`x_mm`, `time_s`).

use std::collections::BTreeMap;

use serde::Serialize;

/// Physical type of a column. Floats are f64 throughout.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ColumnType {
    U64,
    U32,
    U8,
    I64,
    F64,
    Bool,
    Utf8,
}

/// How a column is stored: its Parquet encoding and compression, chosen per kind of
/// values by measurement (ARCHITECTURE.md, "Lean outputs", has the figures).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Storage {
    /// Byte-stream split, zstd: floats that vary smoothly or regularly (times), and the
    /// small tables' floats.
    Smooth,
    /// Byte-stream split, lz4: computed floats, whose low mantissa bytes are noise (zstd
    /// saves 3 % of them at twice the time).
    Computed,
    /// Dictionary, lz4: floats read from decimal text (a few thousand distinct values per
    /// row group: a third of their byte-stream-split size). Four stages read them back;
    /// lz4 rather than zstd makes their indices 9–17 % larger and a run 5 % faster.
    Reported,
    /// Delta binary packed, zstd: indices and counters.
    Delta,
    /// Dictionary, zstd: labels (strings, stations, flags).
    Dictionary,
}

impl Storage {
    /// The storage of a column of type `ty` unless its spec says otherwise.
    pub fn default_for(ty: ColumnType) -> Storage {
        match ty {
            ColumnType::F64 => Storage::Smooth,
            ColumnType::U64 | ColumnType::U32 | ColumnType::I64 => Storage::Delta,
            ColumnType::U8 | ColumnType::Bool | ColumnType::Utf8 => Storage::Dictionary,
        }
    }
}

/// One column of a table contract.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ColumnSpec {
    pub name: String,
    #[serde(rename = "type")]
    pub ty: ColumnType,
    pub nullable: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub unit: Option<&'static str>,
    pub description: String,
    pub storage: Storage,
}

impl ColumnSpec {
    pub fn new(
        name: impl Into<String>,
        ty: ColumnType,
        unit: Option<&'static str>,
        description: impl Into<String>,
    ) -> Self {
        ColumnSpec {
            name: name.into(),
            ty,
            nullable: false,
            unit,
            description: description.into(),
            storage: Storage::default_for(ty),
        }
    }
    /// The same column, allowed to hold nulls.
    pub fn nullable(mut self) -> Self {
        self.nullable = true;
        self
    }
    /// The same column, stored as `storage`.
    pub fn stored(mut self, storage: Storage) -> Self {
        self.storage = storage;
        self
    }
}

/// A table contract.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TableSpec {
    /// Table name, also the Parquet file's stem (`records` → `records.parquet`).
    pub name: &'static str,
    /// Version of the contract; bumped when a column changes meaning or type.
    pub version: u32,
    pub description: &'static str,
    pub columns: Vec<ColumnSpec>,
    /// For tables with per-station column groups: how the group's names are formed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub per_station_pattern: Option<&'static str>,
}

impl TableSpec {
    /// Index of a column by name.
    pub fn index(&self, name: &str) -> Option<usize> {
        self.columns.iter().position(|c| c.name == name)
    }
}

/// Values of one column.
///
/// `F64` columns marked nullable in their spec encode null as NaN in memory (the stages
/// never produce NaN for a present value: non-finite input is rejected at ingest).
#[derive(Clone, Debug, PartialEq)]
pub enum ColumnData {
    U64(Vec<u64>),
    U32(Vec<u32>),
    U8(Vec<u8>),
    /// Nullable u8 (a station number that may be unknown, say).
    OptU8(Vec<Option<u8>>),
    /// Nullable u64.
    OptU64(Vec<Option<u64>>),
    I64(Vec<i64>),
    F64(Vec<f64>),
    Bool(Vec<bool>),
    Str(Vec<String>),
    /// Single ASCII characters stored as one-character strings (tracker status letters).
    Char(Vec<u8>),
    /// The same string in every row (the session id), without materialising it per row.
    ConstStr(String, usize),
    /// Strings from a few distinct values (pair names, statuses, zones): each row's index
    /// into `values`. Written as a dictionary, read back so by [`NamedTable::labels`].
    Labels(Vec<u16>, std::sync::Arc<[String]>),
}

impl ColumnData {
    pub fn len(&self) -> usize {
        match self {
            ColumnData::U64(v) => v.len(),
            ColumnData::U32(v) => v.len(),
            ColumnData::U8(v) => v.len(),
            ColumnData::OptU8(v) => v.len(),
            ColumnData::OptU64(v) => v.len(),
            ColumnData::I64(v) => v.len(),
            ColumnData::F64(v) => v.len(),
            ColumnData::Bool(v) => v.len(),
            ColumnData::Str(v) => v.len(),
            ColumnData::Char(v) => v.len(),
            ColumnData::ConstStr(_, n) => *n,
            ColumnData::Labels(k, _) => k.len(),
        }
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// Rows of a table: one [`ColumnData`] per column of its spec, in order.
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    pub columns: Vec<ColumnData>,
}

impl Table {
    pub fn rows(&self) -> usize {
        self.columns.first().map_or(0, ColumnData::len)
    }
}

/// A table with its column names: what the Parquet reader returns, and what the stages'
/// decoders take (an in-memory value: decoding does no IO).
#[derive(Clone, Debug, PartialEq)]
pub struct NamedTable {
    pub names: Vec<String>,
    pub table: Table,
    /// The file's key-value metadata.
    pub metadata: BTreeMap<String, String>,
    /// Each column's `unit` field metadata, if any.
    pub units: Vec<Option<String>>,
}

/// A column a decoder needs is absent or of another type.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("column {name} ({expected}) is missing")]
pub struct ColumnError {
    pub name: String,
    pub expected: &'static str,
}

/// A table read back does not hold what its contract says.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DecodeError {
    #[error(transparent)]
    Column(#[from] ColumnError),
    #[error("station {station} has no position or no orientation in its records (check the output list)")]
    NoPose { station: u8 },
    #[error("{rows} pair rows for {frames} frames of {pairs} pairs")]
    PairRows { rows: usize, frames: usize, pairs: usize },
    #[error("unknown {column} {value:?}")]
    Unknown { column: &'static str, value: String },
    #[error("not a {0} table")]
    NotTable(&'static str),
    #[error(transparent)]
    Station(#[from] crate::common::object::MissingStation),
    #[error("fewer than two optical frames")]
    TooShort,
}

impl NamedTable {
    /// The column called `name`.
    pub fn column(&self, name: &str) -> Option<&ColumnData> {
        self.names
            .iter()
            .position(|n| n == name)
            .map(|i| &self.table.columns[i])
    }

    fn missing(name: &str, expected: &'static str) -> ColumnError {
        ColumnError {
            name: name.to_string(),
            expected,
        }
    }

    /// Moves the column called `name` out of the table (an empty column of its type left
    /// behind).
    pub fn take(&mut self, name: &str) -> Option<ColumnData> {
        let i = self.names.iter().position(|n| n == name)?;
        use std::mem::take;
        Some(match &mut self.table.columns[i] {
            ColumnData::U64(v) => ColumnData::U64(take(v)),
            ColumnData::U32(v) => ColumnData::U32(take(v)),
            ColumnData::U8(v) => ColumnData::U8(take(v)),
            ColumnData::OptU8(v) => ColumnData::OptU8(take(v)),
            ColumnData::OptU64(v) => ColumnData::OptU64(take(v)),
            ColumnData::I64(v) => ColumnData::I64(take(v)),
            ColumnData::F64(v) => ColumnData::F64(take(v)),
            ColumnData::Bool(v) => ColumnData::Bool(take(v)),
            ColumnData::Str(v) => ColumnData::Str(take(v)),
            ColumnData::Char(v) => ColumnData::Char(take(v)),
            ColumnData::ConstStr(s, n) => ColumnData::ConstStr(take(s), take(n)),
            ColumnData::Labels(k, v) => ColumnData::Labels(take(k), v.clone()),
        })
    }

    /// Moves the f64 column `name` out of the table.
    pub fn take_f64s(&mut self, name: &str) -> Result<Vec<f64>, ColumnError> {
        match self.take(name) {
            Some(ColumnData::F64(v)) => Ok(v),
            _ => Err(Self::missing(name, "f64")),
        }
    }

    /// Moves the u64 column `name` out of the table.
    pub fn take_u64s(&mut self, name: &str) -> Result<Vec<u64>, ColumnError> {
        match self.take(name) {
            Some(ColumnData::U64(v)) => Ok(v),
            _ => Err(Self::missing(name, "u64")),
        }
    }

    /// The f64 column `name`.
    pub fn f64s(&self, name: &str) -> Result<&[f64], ColumnError> {
        match self.column(name) {
            Some(ColumnData::F64(v)) => Ok(v),
            _ => Err(Self::missing(name, "f64")),
        }
    }

    /// The u64 column `name`.
    pub fn u64s(&self, name: &str) -> Result<&[u64], ColumnError> {
        match self.column(name) {
            Some(ColumnData::U64(v)) => Ok(v),
            _ => Err(Self::missing(name, "u64")),
        }
    }

    /// The string column `name`.
    pub fn strs(&self, name: &str) -> Result<&[String], ColumnError> {
        match self.column(name) {
            Some(ColumnData::Str(v)) => Ok(v),
            _ => Err(Self::missing(name, "utf8")),
        }
    }

    /// The label column `name` (a string column read as labels): each row's index into
    /// the values.
    pub fn labels(&self, name: &str) -> Result<(&[u16], &[String]), ColumnError> {
        match self.column(name) {
            Some(ColumnData::Labels(k, v)) => Ok((k, v)),
            _ => Err(Self::missing(name, "labels")),
        }
    }

    /// The boolean column `name`.
    pub fn bools(&self, name: &str) -> Result<&[bool], ColumnError> {
        match self.column(name) {
            Some(ColumnData::Bool(v)) => Ok(v),
            _ => Err(Self::missing(name, "bool")),
        }
    }
}

/// The seven pose columns of a buffer, in the order of [`pose_columns`]: position (mm)
/// and orientation quaternion `(w, x, y, z)`; NaN where absent.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PoseColumns {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
    pub qw: Vec<f64>,
    pub qx: Vec<f64>,
    pub qy: Vec<f64>,
    pub qz: Vec<f64>,
}

impl PoseColumns {
    pub fn push(&mut self, p: &[f64; 3], q: &[f64; 4]) {
        self.x.push(p[0]);
        self.y.push(p[1]);
        self.z.push(p[2]);
        self.qw.push(q[0]);
        self.qx.push(q[1]);
        self.qy.push(q[2]);
        self.qz.push(q[3]);
    }

    /// Row `i`'s position and orientation.
    pub fn get(&self, i: usize) -> ([f64; 3], [f64; 4]) {
        (
            [self.x[i], self.y[i], self.z[i]],
            [self.qw[i], self.qx[i], self.qy[i], self.qz[i]],
        )
    }

    /// Empties the columns, keeping their allocations.
    pub fn clear(&mut self) {
        for v in [
            &mut self.x,
            &mut self.y,
            &mut self.z,
            &mut self.qw,
            &mut self.qx,
            &mut self.qy,
            &mut self.qz,
        ] {
            v.clear();
        }
    }

    /// The columns as table data, in [`pose_columns`]' order.
    pub fn into_data(self) -> [ColumnData; 7] {
        [self.x, self.y, self.z, self.qw, self.qx, self.qy, self.qz].map(ColumnData::F64)
    }
}

/// One component of a pose, as [`pose_columns`] names and describes it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PoseComponent {
    /// `x`, `y` or `z` of the position (mm).
    Position(char),
    /// `w`, `x`, `y` or `z` of the orientation quaternion (unit).
    Orientation(char),
}

/// The seven columns of a pose, `{prefix}x_mm, y_mm, z_mm` (mm) and `{prefix}qw, qx, qy,
/// qz` (unit), each described by `describe`: the pose columns every table shares.
pub fn pose_columns(prefix: &str, describe: impl Fn(PoseComponent) -> String) -> Vec<ColumnSpec> {
    let position = ['x', 'y', 'z'].map(|a| {
        col(
            format!("{prefix}{a}_mm"),
            ColumnType::F64,
            Some("mm"),
            describe(PoseComponent::Position(a)),
        )
    });
    let orientation = ['w', 'x', 'y', 'z'].map(|a| {
        col(
            format!("{prefix}q{a}"),
            ColumnType::F64,
            Some("1"),
            describe(PoseComponent::Orientation(a)),
        )
    });
    position.into_iter().chain(orientation).collect()
}

/// Shorthand used by the spec builders.
pub(crate) fn col(
    name: impl Into<String>,
    ty: ColumnType,
    unit: Option<&'static str>,
    description: impl Into<String>,
) -> ColumnSpec {
    ColumnSpec::new(name, ty, unit, description)
}
