//! What can go wrong reading or writing a Parquet file, with the file it concerns.

use std::path::PathBuf;

use arrow_schema::DataType;

use crate::common::columns::ColumnType;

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
    #[error("{path}: row group {index} asked for, the file has {groups}")]
    RowGroup { path: PathBuf, index: usize, groups: usize },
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
