//! Parquet files from [`TableSpec`]s, with the arrow-rs `parquet` crate.
//!
//! Every file carries, in its Arrow schema, each column's `unit` and `description` as field
//! metadata (pyarrow and polars read them back), and in its key-value metadata the table
//! name and contract version, the units map, and the provenance the stage supplies.
//! Files are zstd-compressed and written atomically. Encodings are chosen per column type:
//! dictionary for strings and small integers, delta for the monotone u64 indices, plain
//! for floats. Nothing time- or host-dependent is written, so the same rows give the same
//! bytes.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_array::builder::StringBuilder;
use arrow_array::{
    Array, ArrayRef, BooleanArray, Float64Array, Int64Array, RecordBatch, StringArray, UInt8Array, UInt32Array,
    UInt64Array,
};
use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ArrowWriter;
use parquet::arrow::arrow_reader::ParquetRecordBatchReaderBuilder;
use parquet::basic::{Compression, Encoding, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::schema::types::ColumnPath;

use super::atomic::AtomicFile;
use crate::common::columns::{ColumnData, ColumnSpec, ColumnType, NamedTable, Table, TableSpec};
use crate::common::provenance::Provenance;

/// zstd level of every file (1: fast; our floats compress little better at higher levels).
const ZSTD_LEVEL: i32 = 1;
/// Rows per row group.
const ROW_GROUP_ROWS: usize = 1 << 18;

/// An IO failure with the file it concerns.
#[derive(Debug, thiserror::Error)]
pub enum ParquetError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}: {source}")]
    Parquet {
        path: PathBuf,
        source: parquet::errors::ParquetError,
    },
    #[error("{path}: {source}")]
    Arrow {
        path: PathBuf,
        source: arrow_schema::ArrowError,
    },
    #[error("{path}: {mismatch}")]
    Contract { path: PathBuf, mismatch: Mismatch },
}

/// Rows that do not fit a table's contract (a programming error, or a file of another
/// contract read back).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Mismatch {
    #[error("{given} columns given, the {table} contract has {expected}")]
    Columns {
        given: usize,
        table: &'static str,
        expected: usize,
    },
    #[error("column {column} is {expected:?} in the spec but got other data")]
    Data { column: String, expected: ColumnType },
    #[error("unsupported column type {0}")]
    Unsupported(DataType),
}

fn data_type(t: ColumnType) -> DataType {
    match t {
        ColumnType::U64 => DataType::UInt64,
        ColumnType::U32 => DataType::UInt32,
        ColumnType::U8 => DataType::UInt8,
        ColumnType::I64 => DataType::Int64,
        ColumnType::F64 => DataType::Float64,
        ColumnType::Bool => DataType::Boolean,
        ColumnType::Utf8 => DataType::Utf8,
    }
}

/// The Arrow schema of a spec, with unit and description as field metadata.
pub fn arrow_schema(spec: &TableSpec) -> Schema {
    let fields: Vec<Field> = spec
        .columns
        .iter()
        .map(|c| {
            let mut md = HashMap::new();
            if let Some(u) = c.unit {
                md.insert("unit".to_string(), u.to_string());
            }
            md.insert("description".to_string(), c.description.clone());
            Field::new(&c.name, data_type(c.ty), c.nullable).with_metadata(md)
        })
        .collect();
    Schema::new(fields)
}

/// `{"x_mm": "mm", …}` for every column with a unit.
pub fn units_map(spec: &TableSpec) -> String {
    let m: BTreeMap<&str, &str> = spec
        .columns
        .iter()
        .filter_map(|c| Some((c.name.as_str(), c.unit?)))
        .collect();
    serde_json::to_string(&m).expect("serialisable")
}

/// The Arrow array of a column; vectors move into Arrow buffers without a copy.
fn array(c: &ColumnSpec, d: ColumnData) -> Result<ArrayRef, Mismatch> {
    let bad = || Mismatch::Data {
        column: c.name.clone(),
        expected: c.ty,
    };
    Ok(match (c.ty, d) {
        (ColumnType::U64, ColumnData::U64(v)) => Arc::new(UInt64Array::from(v)),
        (ColumnType::U64, ColumnData::OptU64(v)) => Arc::new(UInt64Array::from(v)),
        (ColumnType::U32, ColumnData::U32(v)) => Arc::new(UInt32Array::from(v)),
        (ColumnType::U8, ColumnData::U8(v)) => Arc::new(UInt8Array::from(v)),
        (ColumnType::U8, ColumnData::OptU8(v)) => Arc::new(UInt8Array::from(v)),
        (ColumnType::I64, ColumnData::I64(v)) => Arc::new(Int64Array::from(v)),
        (ColumnType::F64, ColumnData::F64(v)) => {
            // NaN means null in nullable columns; most batches have none, and then the
            // array needs no validity buffer
            let nulls = (c.nullable && v.iter().any(|x| x.is_nan()))
                .then(|| arrow_buffer::NullBuffer::from_iter(v.iter().map(|x| !x.is_nan())));
            Arc::new(Float64Array::new(v.into(), nulls))
        }
        (ColumnType::Bool, ColumnData::Bool(v)) => Arc::new(BooleanArray::from(v)),
        (ColumnType::Utf8, ColumnData::Str(v)) => Arc::new(StringArray::from_iter_values(v.iter())),
        (ColumnType::Utf8, ColumnData::Char(v)) => {
            let mut b = StringBuilder::with_capacity(v.len(), v.len());
            for ch in v {
                b.append_value(char::from(ch).encode_utf8(&mut [0; 4]));
            }
            Arc::new(b.finish())
        }
        (ColumnType::Utf8, ColumnData::ConstStr(s, n)) => {
            let mut b = StringBuilder::with_capacity(n, n * s.len());
            for _ in 0..n {
                b.append_value(&s);
            }
            Arc::new(b.finish())
        }
        _ => return Err(bad()),
    })
}

fn properties(spec: &TableSpec, kv: Vec<KeyValue>) -> WriterProperties {
    let mut b = WriterProperties::builder()
        .set_compression(Compression::ZSTD(ZstdLevel::try_new(ZSTD_LEVEL).expect("valid level")))
        .set_dictionary_enabled(false)
        .set_statistics_enabled(EnabledStatistics::Chunk)
        .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
        .set_key_value_metadata(Some(kv));
    for c in &spec.columns {
        let path = ColumnPath::from(c.name.as_str());
        b = match c.ty {
            ColumnType::Utf8 | ColumnType::U8 | ColumnType::Bool => b.set_column_dictionary_enabled(path, true),
            ColumnType::U64 | ColumnType::U32 | ColumnType::I64 => {
                b.set_column_encoding(path, Encoding::DELTA_BINARY_PACKED)
            }
            // byte-stream split puts the exponent bytes together: zstd is faster and
            // smaller on it (readable by pyarrow >= 2 and polars)
            // no min/max statistics on floats: nothing reads them, and they cost 4 % of
            // ingest; the integer indices keep theirs (row-group pruning on frame, record)
            ColumnType::F64 => b
                .set_column_encoding(path.clone(), Encoding::BYTE_STREAM_SPLIT)
                .set_column_statistics_enabled(path, EnabledStatistics::None),
        };
    }
    b.build()
}

/// A Parquet file being written, batch by batch.
pub struct TableWriter {
    writer: ArrowWriter<AtomicFile>,
    schema: Arc<Schema>,
    spec: TableSpec,
    path: PathBuf,
    rows: u64,
}

impl TableWriter {
    /// Starts `path` for a table of `spec`, with its provenance as key-value metadata (the
    /// table name, contract version and units are added before it).
    pub fn create(path: &Path, spec: &TableSpec, provenance: &Provenance) -> Result<TableWriter, ParquetError> {
        let kv = provenance.entries();
        let schema = Arc::new(arrow_schema(spec));
        let mut all = vec![
            KeyValue::new("pipeline.table".to_string(), spec.name.to_string()),
            KeyValue::new("pipeline.table_version".to_string(), spec.version.to_string()),
            KeyValue::new("pipeline.units".to_string(), units_map(spec)),
        ];
        all.extend(kv.iter().map(|(k, v)| KeyValue::new(k.clone(), v.clone())));
        let file = AtomicFile::create(path).map_err(|source| ParquetError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let writer = ArrowWriter::try_new(file, schema.clone(), Some(properties(spec, all))).map_err(|source| {
            ParquetError::Parquet {
                path: path.to_path_buf(),
                source,
            }
        })?;
        Ok(TableWriter {
            writer,
            schema,
            spec: spec.clone(),
            path: path.to_path_buf(),
            rows: 0,
        })
    }

    /// Appends rows.
    pub fn write(&mut self, t: Table) -> Result<(), ParquetError> {
        if t.rows() == 0 {
            return Ok(());
        }
        if t.columns.len() != self.spec.columns.len() {
            return Err(ParquetError::Contract {
                path: self.path.clone(),
                mismatch: Mismatch::Columns {
                    given: t.columns.len(),
                    table: self.spec.name,
                    expected: self.spec.columns.len(),
                },
            });
        }
        let arrays = self
            .spec
            .columns
            .iter()
            .zip(t.columns)
            .map(|(c, d)| array(c, d))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|mismatch| ParquetError::Contract {
                path: self.path.clone(),
                mismatch,
            })?;
        let batch = RecordBatch::try_new(self.schema.clone(), arrays).map_err(|source| ParquetError::Arrow {
            path: self.path.clone(),
            source,
        })?;
        self.writer.write(&batch).map_err(|source| ParquetError::Parquet {
            path: self.path.clone(),
            source,
        })?;
        self.rows += batch.num_rows() as u64;
        Ok(())
    }

    /// Adds key-value metadata known only at the end (counts, source hash).
    pub fn metadata(&mut self, key: &str, value: String) {
        self.writer
            .append_key_value_metadata(KeyValue::new(key.to_string(), value));
    }

    /// Writes the footer and renames the file into place. Returns the rows written.
    pub fn finish(self) -> Result<u64, ParquetError> {
        let path = self.path;
        let file = self.writer.into_inner().map_err(|source| ParquetError::Parquet {
            path: path.clone(),
            source,
        })?;
        file.commit().map_err(|source| ParquetError::Io {
            path: path.clone(),
            source,
        })?;
        Ok(self.rows)
    }
}

/// Writes a whole table at once.
pub fn write_table(path: &Path, spec: &TableSpec, t: Table, provenance: &Provenance) -> Result<u64, ParquetError> {
    let mut w = TableWriter::create(path, spec, provenance)?;
    w.write(t)?;
    w.finish()
}

/// What a Parquet file's footer says.
#[derive(Clone, Debug)]
pub struct FileMetadata {
    pub kv: BTreeMap<String, String>,
    pub schema: Arc<Schema>,
    pub rows: u64,
}

/// Reads the key-value metadata and schema of a Parquet file without its data.
pub fn read_metadata(path: &Path) -> Result<FileMetadata, ParquetError> {
    let file = File::open(path).map_err(|source| ParquetError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let b = ParquetRecordBatchReaderBuilder::try_new(file).map_err(|source| ParquetError::Parquet {
        path: path.to_path_buf(),
        source,
    })?;
    let md = kv_of(b.metadata().file_metadata().key_value_metadata());
    let rows = b.metadata().file_metadata().num_rows() as u64;
    Ok(FileMetadata {
        kv: md,
        schema: b.schema().clone(),
        rows,
    })
}

fn kv_of(kv: Option<&Vec<KeyValue>>) -> BTreeMap<String, String> {
    kv.map(|v| {
        v.iter()
            .filter_map(|k| Some((k.key.clone(), k.value.clone()?)))
            .collect()
    })
    .unwrap_or_default()
}

/// Reads a whole Parquet file into memory (our per-session tables are small).
pub fn read_table(path: &Path) -> Result<NamedTable, ParquetError> {
    read_projected(path, None)
}

/// Reads only the named columns (all of them with `None`): decoding is most of a read's
/// cost, and string columns cost an allocation per row. Columns not in the file are
/// absent from the result ([`NamedTable::column`] gives `None`).
pub fn read_columns(path: &Path, names: &[&str]) -> Result<NamedTable, ParquetError> {
    read_projected(path, Some(names))
}

fn read_projected(path: &Path, only: Option<&[&str]>) -> Result<NamedTable, ParquetError> {
    let perr = |source| ParquetError::Parquet {
        path: path.to_path_buf(),
        source,
    };
    let file = File::open(path).map_err(|source| ParquetError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    let mut b = ParquetRecordBatchReaderBuilder::try_new(file).map_err(perr)?;
    let metadata = kv_of(b.metadata().file_metadata().key_value_metadata());
    if let Some(names) = only {
        let indices: Vec<usize> = b
            .schema()
            .fields()
            .iter()
            .enumerate()
            .filter(|(_, f)| names.contains(&f.name().as_str()))
            .map(|(i, _)| i)
            .collect();
        let mask = parquet::arrow::ProjectionMask::roots(b.parquet_schema(), indices);
        b = b.with_projection(mask);
    }
    let schema = match only {
        None => b.schema().clone(),
        Some(names) => std::sync::Arc::new(arrow_schema::Schema::new(
            b.schema()
                .fields()
                .iter()
                .filter(|f| names.contains(&f.name().as_str()))
                .cloned()
                .collect::<Vec<_>>(),
        )),
    };
    let names: Vec<String> = schema.fields().iter().map(|f| f.name().clone()).collect();
    let units: Vec<Option<String>> = schema
        .fields()
        .iter()
        .map(|f| f.metadata().get("unit").cloned())
        .collect();
    let reader = b.with_batch_size(1 << 16).build().map_err(perr)?;
    let mut columns: Vec<ColumnData> = schema
        .fields()
        .iter()
        .map(|f| match f.data_type() {
            DataType::UInt64 if f.is_nullable() => ColumnData::OptU64(Vec::new()),
            DataType::UInt64 => ColumnData::U64(Vec::new()),
            DataType::UInt32 => ColumnData::U32(Vec::new()),
            DataType::UInt8 if f.is_nullable() => ColumnData::OptU8(Vec::new()),
            DataType::UInt8 => ColumnData::U8(Vec::new()),
            DataType::Int64 => ColumnData::I64(Vec::new()),
            DataType::Float64 => ColumnData::F64(Vec::new()),
            DataType::Boolean => ColumnData::Bool(Vec::new()),
            _ => ColumnData::Str(Vec::new()),
        })
        .collect();
    for batch in reader {
        let batch = batch.map_err(|source| ParquetError::Arrow {
            path: path.to_path_buf(),
            source,
        })?;
        for (col, arr) in columns.iter_mut().zip(batch.columns()) {
            append(col, arr.as_ref()).map_err(|mismatch| ParquetError::Contract {
                path: path.to_path_buf(),
                mismatch,
            })?;
        }
    }
    Ok(NamedTable {
        names,
        table: Table { columns },
        metadata,
        units,
    })
}

fn append(col: &mut ColumnData, arr: &dyn Array) -> Result<(), Mismatch> {
    use arrow_array::cast::AsArray;
    use arrow_array::types::{Float64Type, Int64Type, UInt8Type, UInt32Type, UInt64Type};
    match col {
        ColumnData::U64(v) => v.extend(arr.as_primitive::<UInt64Type>().values().iter()),
        ColumnData::OptU64(v) => v.extend(arr.as_primitive::<UInt64Type>().iter()),
        ColumnData::U32(v) => v.extend(arr.as_primitive::<UInt32Type>().values().iter()),
        ColumnData::U8(v) => v.extend(arr.as_primitive::<UInt8Type>().values().iter()),
        ColumnData::OptU8(v) => v.extend(arr.as_primitive::<UInt8Type>().iter()),
        ColumnData::I64(v) => v.extend(arr.as_primitive::<Int64Type>().values().iter()),
        ColumnData::F64(v) => v.extend(arr.as_primitive::<Float64Type>().iter().map(|x| x.unwrap_or(f64::NAN))),
        ColumnData::Bool(v) => v.extend(arr.as_boolean().iter().map(|x| x.unwrap_or(false))),
        ColumnData::Str(v) => match arr.data_type() {
            DataType::Utf8 => v.extend(arr.as_string::<i32>().iter().map(|s| s.unwrap_or("").to_string())),
            DataType::LargeUtf8 => v.extend(arr.as_string::<i64>().iter().map(|s| s.unwrap_or("").to_string())),
            DataType::Utf8View => v.extend(arr.as_string_view().iter().map(|s| s.unwrap_or("").to_string())),
            other => return Err(Mismatch::Unsupported(other.clone())),
        },
        ColumnData::Char(_) | ColumnData::ConstStr(..) => {
            unreachable!("not produced by the reader")
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::columns::col;

    fn spec() -> TableSpec {
        TableSpec {
            name: "t",
            version: 1,
            description: "test",
            columns: vec![
                col("session", ColumnType::Utf8, None, "s"),
                col("i", ColumnType::U64, None, "index"),
                col("x_mm", ColumnType::F64, Some("mm"), "x").nullable(),
                col("st", ColumnType::Utf8, None, "status"),
                col("ok", ColumnType::Bool, None, "flag"),
                col("station", ColumnType::U8, None, "station").nullable(),
            ],
            per_station_pattern: None,
        }
    }

    fn table() -> Table {
        Table {
            columns: vec![
                ColumnData::ConstStr("cal".into(), 3),
                ColumnData::U64(vec![0, 1, 2]),
                ColumnData::F64(vec![1.5, f64::NAN, -2.25]),
                ColumnData::Char(vec![b' ', b'A', b' ']),
                ColumnData::Bool(vec![true, false, true]),
                ColumnData::OptU8(vec![Some(1), None, Some(4)]),
            ],
        }
    }

    #[test]
    fn round_trip_with_metadata_and_nulls() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.parquet");
        let mut w = TableWriter::create(&p, &spec(), &Provenance::default().session("cal")).unwrap();
        w.write(table()).unwrap();
        w.metadata("pipeline.counts", "{\"n\":3}".into());
        assert_eq!(w.finish().unwrap(), 3);
        let r = read_table(&p).unwrap();
        assert_eq!(r.names, vec!["session", "i", "x_mm", "st", "ok", "station"]);
        assert_eq!(r.column("session"), Some(&ColumnData::Str(vec!["cal".into(); 3])));
        match r.column("x_mm").unwrap() {
            ColumnData::F64(v) => assert!(v[0] == 1.5 && v[1].is_nan() && v[2] == -2.25),
            other => panic!("{other:?}"),
        }
        assert_eq!(
            r.column("st"),
            Some(&ColumnData::Str(vec![" ".into(), "A".into(), " ".into()]))
        );
        assert_eq!(
            r.column("station"),
            Some(&ColumnData::OptU8(vec![Some(1), None, Some(4)]))
        );
        assert_eq!(r.metadata["pipeline.session"], "cal");
        assert_eq!(r.metadata["pipeline.counts"], "{\"n\":3}");
        assert_eq!(r.metadata["pipeline.units"], "{\"x_mm\":\"mm\"}");
        assert_eq!(r.units[2].as_deref(), Some("mm"));
    }

    #[test]
    fn same_rows_same_bytes() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.parquet"), dir.path().join("b.parquet"));
        write_table(&a, &spec(), table(), &Provenance::default()).unwrap();
        write_table(&b, &spec(), table(), &Provenance::default()).unwrap();
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    }

    #[test]
    fn contract_mismatch_is_an_error_and_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("bad.parquet");
        let mut t = table();
        t.columns[1] = ColumnData::F64(vec![0.0; 3]);
        let e = write_table(&p, &spec(), t, &Provenance::default()).unwrap_err();
        assert!(e.to_string().contains("column i is U64"), "{e}");
        assert!(!p.exists());
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }
}
