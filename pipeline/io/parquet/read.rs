//! The Parquet reader: a file's footer read once ([`ParquetFile`]), then any of its row
//! groups and columns, each read independently (so row groups decode in parallel).
//!
//! Decoding is most of a read's cost, and a string costs an allocation per row: callers
//! name the columns they use, and the string columns they only compare (statuses, pairs,
//! zones) come back as labels — indices into the column's few values.

use std::collections::BTreeMap;
use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use arrow_schema::{DataType, Field, Schema};
use parquet::arrow::ProjectionMask;
use parquet::arrow::arrow_reader::{ArrowReaderMetadata, ArrowReaderOptions, ParquetRecordBatchReaderBuilder};
use parquet::file::metadata::KeyValue;

use super::arrays::{append_owned, empty, label_type};
use super::error::ParquetError;
use super::split;
use crate::common::columns::{ColumnData, NamedTable, Table};

/// Rows decoded per batch at most: a read of fewer rows (a row group, a small file) is
/// one batch, whose vectors become the columns without a copy.
const BATCH_ROWS: usize = 1 << 22;

/// A Parquet file whose footer has been read.
#[derive(Clone)]
pub struct ParquetFile {
    path: PathBuf,
    metadata: ArrowReaderMetadata,
}

/// What a Parquet file's footer says.
#[derive(Clone, Debug)]
pub struct FileMetadata {
    pub kv: BTreeMap<String, String>,
    pub schema: Arc<Schema>,
    pub rows: u64,
}

fn kv_of(kv: Option<&Vec<KeyValue>>) -> BTreeMap<String, String> {
    kv.map(|v| {
        v.iter()
            .filter_map(|k| Some((k.key.clone(), k.value.clone()?)))
            .collect()
    })
    .unwrap_or_default()
}

impl ParquetFile {
    /// Opens `path` and reads its footer.
    pub fn open(path: &Path) -> Result<ParquetFile, ParquetError> {
        let file = File::open(path).map_err(|source| ParquetError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let metadata =
            ArrowReaderMetadata::load(&file, ArrowReaderOptions::new()).map_err(|source| ParquetError::Parquet {
                path: path.to_path_buf(),
                source,
            })?;
        Ok(ParquetFile {
            path: path.to_path_buf(),
            metadata,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Row groups in the file.
    pub fn row_groups(&self) -> usize {
        self.metadata.metadata().num_row_groups()
    }

    /// Rows of row group `i`.
    pub fn row_group_rows(&self, i: usize) -> usize {
        self.metadata.metadata().row_group(i).num_rows() as usize
    }

    /// The footer: key-value metadata, Arrow schema, rows.
    pub fn footer(&self) -> FileMetadata {
        let md = self.metadata.metadata().file_metadata();
        FileMetadata {
            kv: kv_of(md.key_value_metadata()),
            schema: self.metadata.schema().clone(),
            rows: md.num_rows() as u64,
        }
    }

    /// Reads the named columns (all of them with `None`) of the given row groups (all with
    /// `None`), in file order; the string columns named in `labels` come back as
    /// [`ColumnData::Labels`]. Columns not in the file are absent from the result
    /// ([`NamedTable::column`] gives `None`).
    pub fn read(
        &self,
        groups: Option<&[usize]>,
        columns: Option<&[&str]>,
        labels: &[&str],
    ) -> Result<NamedTable, ParquetError> {
        let path = &self.path;
        let perr = |source| ParquetError::Parquet {
            path: path.to_path_buf(),
            source,
        };
        if let Some(&index) = groups.and_then(|g| g.iter().find(|&&i| i >= self.row_groups())) {
            return Err(ParquetError::RowGroup {
                path: path.clone(),
                index,
                groups: self.row_groups(),
            });
        }
        let io = |source| ParquetError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = File::open(path).map_err(io)?;
        let schema = self.metadata.schema().clone();
        let wanted = |f: &Field| columns.is_none_or(|names| names.contains(&f.name().as_str()));
        let as_label = |f: &Field| labels.contains(&f.name().as_str()) && f.data_type() == &DataType::Utf8;
        let indices: Vec<usize> = (0..schema.fields().len())
            .filter(|&i| wanted(&schema.fields()[i]))
            .collect();
        let fields: Vec<Field> = indices.iter().map(|&i| schema.fields()[i].as_ref().clone()).collect();
        let mut out: Vec<ColumnData> = fields
            .iter()
            .map(|f| empty(f.data_type(), f.is_nullable(), as_label(f)))
            .collect();
        let all: Vec<usize> = (0..self.row_groups()).collect();
        let groups = groups.unwrap_or(&all);
        // the byte-stream split floats decoded here (`split`), the rest by the crate
        let split = self.split_columns(&indices, groups);
        let shared = if split.contains(&true) {
            Some(Arc::new(file.try_clone().map_err(io)?))
        } else {
            None
        };
        for (slot, &i) in indices.iter().enumerate().filter(|&(slot, _)| split[slot]) {
            let ColumnData::F64(v) = &mut out[slot] else {
                unreachable!("a DOUBLE column reads as F64")
            };
            let nullable = self.metadata.parquet_schema().column(i).max_def_level() == 1;
            let file = shared.as_ref().expect("opened for the split columns");
            for &g in groups {
                let rg = self.metadata.metadata().row_group(g);
                split::read_chunk(file, rg.column(i), nullable, rg.num_rows() as usize, v).map_err(perr)?;
            }
        }
        let rest: Vec<usize> = (0..indices.len()).filter(|&slot| !split[slot]).collect();
        if !rest.is_empty() {
            let metadata = if rest.iter().any(|&slot| as_label(&fields[slot])) {
                // a schema hint: these strings as dictionaries
                let hint = Schema::new_with_metadata(
                    schema
                        .fields()
                        .iter()
                        .map(|f| {
                            if wanted(f) && as_label(f) {
                                f.as_ref().clone().with_data_type(label_type())
                            } else {
                                f.as_ref().clone()
                            }
                        })
                        .collect::<Vec<_>>(),
                    schema.metadata().clone(),
                );
                let options = ArrowReaderOptions::new().with_schema(Arc::new(hint));
                ArrowReaderMetadata::try_new(self.metadata.metadata().clone(), options).map_err(perr)?
            } else {
                self.metadata.clone()
            };
            let b = ParquetRecordBatchReaderBuilder::new_with_metadata(file, metadata).with_row_groups(groups.to_vec());
            let mask = ProjectionMask::roots(b.parquet_schema(), rest.iter().map(|&slot| indices[slot]));
            let rows: usize = groups.iter().map(|&i| self.row_group_rows(i)).sum();
            let reader = b
                .with_projection(mask)
                .with_batch_size(rows.clamp(1, BATCH_ROWS))
                .build()
                .map_err(perr)?;
            for batch in reader {
                let batch = batch.map_err(|source| ParquetError::Arrow {
                    path: path.to_path_buf(),
                    source,
                })?;
                let (_, arrays, _) = batch.into_parts();
                for (&slot, arr) in rest.iter().zip(arrays) {
                    append_owned(&mut out[slot], arr).map_err(|mismatch| ParquetError::Contract {
                        path: path.to_path_buf(),
                        mismatch,
                    })?;
                }
            }
        }
        Ok(NamedTable {
            names: fields.iter().map(|f| f.name().clone()).collect(),
            units: fields.iter().map(|f| f.metadata().get("unit").cloned()).collect(),
            table: Table { columns: out },
            metadata: self.footer().kv,
        })
    }

    /// Which of these columns (Arrow field indices) [`split`] decodes in these row groups:
    /// a flat schema's `Float64` columns whose every chunk it can decode.
    pub(super) fn split_columns(&self, indices: &[usize], groups: &[usize]) -> Vec<bool> {
        let schema = self.metadata.schema();
        let leaves = self.metadata.parquet_schema();
        let flat = leaves.num_columns() == schema.fields().len();
        indices
            .iter()
            .map(|&i| {
                flat && schema.fields()[i].data_type() == &DataType::Float64
                    && groups
                        .iter()
                        .all(|&g| split::decodable(&leaves.column(i), self.metadata.metadata().row_group(g).column(i)))
            })
            .collect()
    }
}

/// Reads the key-value metadata and schema of a Parquet file without its data.
pub fn read_metadata(path: &Path) -> Result<FileMetadata, ParquetError> {
    Ok(ParquetFile::open(path)?.footer())
}

/// Reads a whole Parquet file into memory (the small tables).
pub fn read_table(path: &Path) -> Result<NamedTable, ParquetError> {
    ParquetFile::open(path)?.read(None, None, &[])
}

/// Reads only the named columns of a whole file.
pub fn read_columns(path: &Path, names: &[&str]) -> Result<NamedTable, ParquetError> {
    ParquetFile::open(path)?.read(None, Some(names), &[])
}
