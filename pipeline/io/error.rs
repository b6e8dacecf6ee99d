//! What can go wrong reading or writing an output file: always with the file's path.

use std::path::{Path, PathBuf};

use crate::common::columns::DecodeError;
use crate::io::parquet::error::ParquetError;

/// An output file that could not be read, decoded or written.
#[derive(Debug, thiserror::Error)]
pub enum IoError {
    #[error(transparent)]
    Parquet(#[from] ParquetError),
    #[error("{path}: {source}")]
    File { path: PathBuf, source: std::io::Error },
    #[error("{path}: {source}")]
    Json { path: PathBuf, source: serde_json::Error },
    /// The file was read but does not hold what its contract says.
    #[error("{path}: {source}")]
    Decode { path: PathBuf, source: DecodeError },
}

impl IoError {
    pub fn file(path: &Path, source: std::io::Error) -> IoError {
        IoError::File {
            path: path.to_path_buf(),
            source,
        }
    }

    pub fn decode(path: &Path, source: impl Into<DecodeError>) -> IoError {
        IoError::Decode {
            path: path.to_path_buf(),
            source: source.into(),
        }
    }
}
