//! The Parquet writer: a [`TableSpec`]'s columns, each encoded and compressed as its
//! [`Storage`] says, written atomically.
//!
//! Two ways in. [`TableWriter::write`] takes rows in batches of any size and cuts row
//! groups of [`ROW_GROUP_ROWS`] (the small tables). [`TableWriter::append`] takes row groups
//! already encoded by a [`RowGroupEncoder`] — on any thread, so that a stage encodes its
//! chunks in parallel — and writes them in the order given: the file is the same whatever
//! the number of threads. Nothing time- or host-dependent is written.

use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_schema::{Field, Schema};
use parquet::arrow::ArrowSchemaConverter;
use parquet::arrow::add_encoded_arrow_schema_to_metadata;
use parquet::arrow::arrow_writer::{ArrowColumnChunk, ArrowRowGroupWriterFactory, compute_leaves};
use parquet::basic::{Compression, Encoding, ZstdLevel};
use parquet::file::metadata::KeyValue;
use parquet::file::properties::{EnabledStatistics, WriterProperties};
use parquet::file::writer::SerializedFileWriter;
use parquet::schema::types::ColumnPath;

use super::arrays::{array, data_type};
use super::error::{Mismatch, ParquetError};
use crate::common::columns::{ColumnData, ColumnType, Storage, Table, TableSpec};
use crate::common::provenance::Provenance;
use crate::io::atomic::AtomicFile;

/// zstd level of every zstd-compressed column (1: fast; our floats compress little better
/// at higher levels).
const ZSTD_LEVEL: i32 = 1;
/// Rows per row group of [`TableWriter::write`].
pub const ROW_GROUP_ROWS: usize = 1 << 18;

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

/// Each column's encoding and compression, from its storage.
fn properties(spec: &TableSpec, kv: Vec<KeyValue>) -> WriterProperties {
    let zstd = Compression::ZSTD(ZstdLevel::try_new(ZSTD_LEVEL).expect("valid level"));
    let mut b = WriterProperties::builder()
        .set_compression(zstd)
        .set_dictionary_enabled(false)
        .set_statistics_enabled(EnabledStatistics::Chunk)
        .set_max_row_group_row_count(Some(ROW_GROUP_ROWS))
        .set_key_value_metadata(Some(kv));
    for c in &spec.columns {
        let path = ColumnPath::from(c.name.as_str());
        // no min/max statistics on floats and strings: nothing reads them, and they cost
        // 4 % of ingest (floats) and of apply (the pair and zone labels, compared value by
        // value); the integer indices keep theirs (row-group pruning on frame, record)
        if matches!(c.ty, ColumnType::F64 | ColumnType::Utf8) {
            b = b.set_column_statistics_enabled(path.clone(), EnabledStatistics::None);
        }
        b = match c.storage {
            Storage::Dictionary => b.set_column_dictionary_enabled(path, true),
            Storage::Reported => b
                .set_column_dictionary_enabled(path.clone(), true)
                .set_column_compression(path, Compression::LZ4_RAW),
            Storage::Delta => b.set_column_encoding(path, Encoding::DELTA_BINARY_PACKED),
            // byte-stream split puts the exponent bytes together: smaller and faster to
            // compress (readable by pyarrow >= 2 and polars)
            Storage::Smooth => b.set_column_encoding(path, Encoding::BYTE_STREAM_SPLIT),
            Storage::Computed => b
                .set_column_encoding(path.clone(), Encoding::BYTE_STREAM_SPLIT)
                .set_column_compression(path, Compression::LZ4_RAW),
        };
    }
    b.build()
}

/// Encodes rows of one table into row groups, on any thread.
pub struct RowGroupEncoder {
    factory: ArrowRowGroupWriterFactory,
    schema: Arc<Schema>,
    spec: TableSpec,
    path: PathBuf,
}

/// One row group, encoded and compressed, waiting to be appended to its file.
pub struct EncodedRowGroup {
    chunks: Vec<ArrowColumnChunk>,
    rows: usize,
}

impl EncodedRowGroup {
    pub fn rows(&self) -> usize {
        self.rows
    }
}

impl RowGroupEncoder {
    /// `t` as one row group.
    pub fn encode(&self, t: Table) -> Result<EncodedRowGroup, ParquetError> {
        let perr = |source| ParquetError::Parquet {
            path: self.path.clone(),
            source,
        };
        if t.columns.len() != self.spec.columns.len() {
            return Err(self.contract(Mismatch::Columns {
                given: t.columns.len(),
                table: self.spec.name,
                expected: self.spec.columns.len(),
            }));
        }
        let rows = t.rows();
        if let Some(c) = t.columns.iter().zip(&self.spec.columns).find(|(d, _)| d.len() != rows) {
            return Err(self.contract(Mismatch::Data {
                column: c.1.name.clone(),
                expected: c.1.ty,
            }));
        }
        let writers = self.factory.create_column_writers(0).map_err(perr)?;
        let mut chunks = Vec::with_capacity(writers.len());
        for ((mut w, (spec, data)), field) in writers
            .into_iter()
            .zip(self.spec.columns.iter().zip(t.columns))
            .zip(self.schema.fields())
        {
            let a = array(spec, data).map_err(|m| self.contract(m))?;
            for leaf in compute_leaves(field, &a).map_err(perr)? {
                w.write(&leaf).map_err(perr)?;
            }
            chunks.push(w.close().map_err(perr)?);
        }
        Ok(EncodedRowGroup { chunks, rows })
    }

    fn contract(&self, mismatch: Mismatch) -> ParquetError {
        ParquetError::Contract {
            path: self.path.clone(),
            mismatch,
        }
    }
}

/// A Parquet file being written, row group by row group.
pub struct TableWriter {
    writer: SerializedFileWriter<AtomicFile>,
    encoder: Arc<RowGroupEncoder>,
    /// Rows given to [`TableWriter::write`] not yet in a row group.
    pending: Option<Table>,
    rows: u64,
}

impl TableWriter {
    /// Starts `path` for a table of `spec`, with its provenance as key-value metadata (the
    /// table name, contract version and units are added before it).
    pub fn create(path: &Path, spec: &TableSpec, provenance: &Provenance) -> Result<TableWriter, ParquetError> {
        let perr = |source| ParquetError::Parquet {
            path: path.to_path_buf(),
            source,
        };
        let schema = Arc::new(arrow_schema(spec));
        let mut kv = vec![
            KeyValue::new("pipeline.table".to_string(), spec.name.to_string()),
            KeyValue::new("pipeline.table_version".to_string(), spec.version.to_string()),
            KeyValue::new("pipeline.units".to_string(), units_map(spec)),
        ];
        kv.extend(
            provenance
                .entries()
                .iter()
                .map(|(k, v)| KeyValue::new(k.clone(), v.clone())),
        );
        let mut props = properties(spec, kv);
        add_encoded_arrow_schema_to_metadata(&schema, &mut props);
        let parquet_schema = ArrowSchemaConverter::new()
            .with_coerce_types(props.coerce_types())
            .convert(&schema)
            .map_err(perr)?;
        let file = AtomicFile::create(path).map_err(|source| ParquetError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let writer =
            SerializedFileWriter::new(file, parquet_schema.root_schema_ptr(), Arc::new(props)).map_err(perr)?;
        let factory = ArrowRowGroupWriterFactory::try_new(&writer, schema.clone()).map_err(perr)?;
        Ok(TableWriter {
            writer,
            encoder: Arc::new(RowGroupEncoder {
                factory,
                schema,
                spec: spec.clone(),
                path: path.to_path_buf(),
            }),
            pending: None,
            rows: 0,
        })
    }

    /// The encoder of this file's row groups, to encode them on other threads.
    pub fn encoder(&self) -> Arc<RowGroupEncoder> {
        self.encoder.clone()
    }

    /// Appends an encoded row group (after any rows given to [`TableWriter::write`]).
    pub fn append(&mut self, g: EncodedRowGroup) -> Result<(), ParquetError> {
        self.flush_pending()?;
        self.append_now(g)
    }

    fn append_now(&mut self, g: EncodedRowGroup) -> Result<(), ParquetError> {
        let perr = |source| ParquetError::Parquet {
            path: self.encoder.path.clone(),
            source,
        };
        let mut rg = self.writer.next_row_group().map_err(perr)?;
        for c in g.chunks {
            c.append_to_row_group(&mut rg).map_err(perr)?;
        }
        rg.close().map_err(perr)?;
        self.rows += g.rows as u64;
        Ok(())
    }

    /// Encodes `t` as one row group and appends it.
    pub fn write_row_group(&mut self, t: Table) -> Result<(), ParquetError> {
        let g = self.encoder.encode(t)?;
        self.append(g)
    }

    /// Appends rows; row groups of [`ROW_GROUP_ROWS`] are cut as they fill.
    pub fn write(&mut self, t: Table) -> Result<(), ParquetError> {
        if t.rows() == 0 {
            return Ok(());
        }
        let spec = &self.encoder.spec;
        if t.columns.len() != spec.columns.len() {
            return Err(self.encoder.contract(Mismatch::Columns {
                given: t.columns.len(),
                table: spec.name,
                expected: spec.columns.len(),
            }));
        }
        let mut t = match self.pending.take() {
            None => t,
            Some(mut p) => {
                concat(&mut p, t);
                p
            }
        };
        while t.rows() >= ROW_GROUP_ROWS {
            let rest = split_off(&mut t, ROW_GROUP_ROWS);
            let g = self.encoder.encode(t)?;
            self.append_now(g)?;
            t = rest;
        }
        if t.rows() > 0 {
            self.pending = Some(t);
        }
        Ok(())
    }

    fn flush_pending(&mut self) -> Result<(), ParquetError> {
        if let Some(t) = self.pending.take() {
            let g = self.encoder.encode(t)?;
            self.append_now(g)?;
        }
        Ok(())
    }

    /// Adds key-value metadata known only at the end (counts, source hash).
    pub fn metadata(&mut self, key: &str, value: String) {
        self.writer
            .append_key_value_metadata(KeyValue::new(key.to_string(), value));
    }

    /// Writes the footer and renames the file into place. Returns the rows written.
    pub fn finish(mut self) -> Result<u64, ParquetError> {
        self.flush_pending()?;
        let path = self.encoder.path.clone();
        let file = self.writer.into_inner().map_err(|source| ParquetError::Parquet {
            path: path.clone(),
            source,
        })?;
        file.commit().map_err(|source| ParquetError::Io { path, source })?;
        Ok(self.rows)
    }
}

/// Appends `b`'s rows to `a` (same columns).
fn concat(a: &mut Table, b: Table) {
    for (x, y) in a.columns.iter_mut().zip(b.columns) {
        let n = x.len();
        match (x, y) {
            (ColumnData::U64(x), ColumnData::U64(y)) => x.extend(y),
            (ColumnData::U32(x), ColumnData::U32(y)) => x.extend(y),
            (ColumnData::U8(x), ColumnData::U8(y)) => x.extend(y),
            (ColumnData::OptU8(x), ColumnData::OptU8(y)) => x.extend(y),
            (ColumnData::OptU64(x), ColumnData::OptU64(y)) => x.extend(y),
            (ColumnData::I64(x), ColumnData::I64(y)) => x.extend(y),
            (ColumnData::F64(x), ColumnData::F64(y)) => x.extend(y),
            (ColumnData::Bool(x), ColumnData::Bool(y)) => x.extend(y),
            (ColumnData::Str(x), ColumnData::Str(y)) => x.extend(y),
            (ColumnData::Char(x), ColumnData::Char(y)) => x.extend(y),
            (ColumnData::ConstStr(s, m), ColumnData::ConstStr(t, k)) if *s == t => *m += k,
            (x, y) => {
                // mixed representations of one string column: materialise both
                let mut v = strings(std::mem::replace(x, ColumnData::Str(Vec::new())));
                debug_assert_eq!(v.len(), n);
                v.extend(strings(y));
                *x = ColumnData::Str(v);
            }
        }
    }
}

/// A string column's values, one string per row.
fn strings(d: ColumnData) -> Vec<String> {
    match d {
        ColumnData::Str(v) => v,
        ColumnData::Char(v) => v.iter().map(|&b| char::from(b).to_string()).collect(),
        ColumnData::ConstStr(s, n) => vec![s; n],
        ColumnData::Labels(k, v) => k.iter().map(|&i| v[i as usize].clone()).collect(),
        _ => Vec::new(),
    }
}

/// Splits `t` at row `at`: `t` keeps the first rows, the rest is returned.
fn split_off(t: &mut Table, at: usize) -> Table {
    let columns = t
        .columns
        .iter_mut()
        .map(|c| match c {
            ColumnData::U64(v) => ColumnData::U64(v.split_off(at)),
            ColumnData::U32(v) => ColumnData::U32(v.split_off(at)),
            ColumnData::U8(v) => ColumnData::U8(v.split_off(at)),
            ColumnData::OptU8(v) => ColumnData::OptU8(v.split_off(at)),
            ColumnData::OptU64(v) => ColumnData::OptU64(v.split_off(at)),
            ColumnData::I64(v) => ColumnData::I64(v.split_off(at)),
            ColumnData::F64(v) => ColumnData::F64(v.split_off(at)),
            ColumnData::Bool(v) => ColumnData::Bool(v.split_off(at)),
            ColumnData::Str(v) => ColumnData::Str(v.split_off(at)),
            ColumnData::Char(v) => ColumnData::Char(v.split_off(at)),
            ColumnData::ConstStr(s, n) => {
                let rest = *n - at;
                *n = at;
                ColumnData::ConstStr(s.clone(), rest)
            }
            ColumnData::Labels(k, v) => ColumnData::Labels(k.split_off(at), v.clone()),
        })
        .collect();
    Table { columns }
}

/// Writes a whole table at once.
pub fn write_table(path: &Path, spec: &TableSpec, t: Table, provenance: &Provenance) -> Result<u64, ParquetError> {
    let mut w = TableWriter::create(path, spec, provenance)?;
    w.write(t)?;
    w.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::columns::col;
    use crate::io::parquet::read::{ParquetFile, read_table};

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
        // the Arrow schema says strings, whatever travelled as a dictionary
        assert_eq!(
            r.table
                .columns
                .iter()
                .filter(|c| matches!(c, ColumnData::Str(_)))
                .count(),
            2
        );
    }

    #[test]
    fn labels_come_back_as_labels_merged_across_row_groups() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.parquet");
        let s = spec();
        let mut w = TableWriter::create(&p, &s, &Provenance::default()).unwrap();
        let mut a = table();
        a.columns[3] = ColumnData::Labels(vec![1, 0, 1], Arc::from(vec!["kept".to_string(), "radius".to_string()]));
        let mut b = table();
        b.columns[3] = ColumnData::Labels(
            vec![0, 0, 2],
            Arc::from(vec!["radius".into(), "x".into(), "kept".into()]),
        );
        w.write_row_group(a).unwrap();
        w.write_row_group(b).unwrap();
        w.finish().unwrap();
        let f = ParquetFile::open(&p).unwrap();
        assert_eq!(f.row_groups(), 2);
        let t = f.read(None, Some(&["st"]), &["st"]).unwrap();
        let (k, v) = t.labels("st").unwrap();
        let names: Vec<&str> = k.iter().map(|&i| v[i as usize].as_str()).collect();
        assert_eq!(names, ["radius", "kept", "radius", "radius", "radius", "kept"]);
        let second = f.read(Some(&[1]), Some(&["i"]), &[]).unwrap();
        assert_eq!(second.u64s("i").unwrap(), [0, 1, 2]);
        assert!(f.read(Some(&[2]), None, &[]).is_err());
    }

    #[test]
    fn a_read_gives_the_values_whether_it_moves_them_or_copies_them() {
        // a read is one batch: without nulls its vectors become the columns, with nulls
        // (NaN in a nullable f64 column) they are copied; both must give the values
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.parquet");
        let mut w = TableWriter::create(&p, &spec(), &Provenance::default()).unwrap();
        w.write_row_group(table()).unwrap();
        let mut b = table();
        b.columns[1] = ColumnData::U64(vec![7, 8, 9]);
        b.columns[2] = ColumnData::F64(vec![0.5, -0.0, 1e300]);
        w.write_row_group(b).unwrap();
        w.finish().unwrap();
        let f = ParquetFile::open(&p).unwrap();
        let second = f.read(Some(&[1]), Some(&["i", "x_mm"]), &[]).unwrap();
        assert_eq!(second.u64s("i").unwrap(), [7, 8, 9]);
        let x = second.f64s("x_mm").unwrap();
        assert_eq!(
            x.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            [0.5f64, -0.0, 1e300].map(f64::to_bits)
        );
        let both = f.read(None, Some(&["i", "x_mm"]), &[]).unwrap();
        assert_eq!(both.u64s("i").unwrap(), [0, 1, 2, 7, 8, 9]);
        let x = both.f64s("x_mm").unwrap();
        assert!(x[1].is_nan());
        assert_eq!([x[0], x[2], x[3], x[5]], [1.5, -2.25, 0.5, 1e300]);
        assert!(x[4] == 0.0 && x[4].is_sign_negative());
    }

    #[test]
    fn same_rows_same_bytes_whatever_the_thread_that_encodes() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b, c) = (
            dir.path().join("a.parquet"),
            dir.path().join("b.parquet"),
            dir.path().join("c.parquet"),
        );
        write_table(&a, &spec(), table(), &Provenance::default()).unwrap();
        write_table(&b, &spec(), table(), &Provenance::default()).unwrap();
        let mut w = TableWriter::create(&c, &spec(), &Provenance::default()).unwrap();
        let enc = w.encoder();
        let g = std::thread::spawn(move || enc.encode(table()).unwrap()).join().unwrap();
        w.append(g).unwrap();
        w.finish().unwrap();
        let bytes = std::fs::read(&a).unwrap();
        assert_eq!(bytes, std::fs::read(&b).unwrap());
        assert_eq!(bytes, std::fs::read(&c).unwrap());
    }

    #[test]
    fn each_column_is_stored_as_its_spec_says() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("t.parquet");
        let mut s = spec();
        s.columns[2] = s.columns[2].clone().stored(Storage::Computed);
        write_table(&p, &s, table(), &Provenance::default()).unwrap();
        let file = std::fs::File::open(&p).unwrap();
        let r = parquet::file::reader::SerializedFileReader::new(file).unwrap();
        use parquet::file::reader::FileReader;
        let rg = r.metadata().row_group(0);
        let of = |i: usize| (rg.column(i).compression(), rg.column(i).encodings().collect::<Vec<_>>());
        assert!(matches!(of(2).0, Compression::LZ4_RAW));
        assert!(of(2).1.contains(&Encoding::BYTE_STREAM_SPLIT));
        assert!(matches!(of(1).0, Compression::ZSTD(_)));
        assert!(of(1).1.contains(&Encoding::DELTA_BINARY_PACKED));
        assert!(of(3).1.contains(&Encoding::RLE_DICTIONARY));
        // the reported decimals: a dictionary, lz4
        s.columns[2] = s.columns[2].clone().stored(Storage::Reported);
        write_table(&p, &s, table(), &Provenance::default()).unwrap();
        let r = parquet::file::reader::SerializedFileReader::new(std::fs::File::open(&p).unwrap()).unwrap();
        let c = r.metadata().row_group(0).column(2).clone();
        assert!(matches!(c.compression(), Compression::LZ4_RAW));
        assert!(c.encodings().any(|e| e == Encoding::RLE_DICTIONARY));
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
