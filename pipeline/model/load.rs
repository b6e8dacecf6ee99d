//! Reading a model file: the one place the model is read from disk (its parsing and
//! checks are [`crate::model::file::Model::parse`], pure).

use std::path::Path;

use crate::model::file::{Model, ModelError};

/// Reads and checks the model file at `path`.
pub fn load(path: &Path) -> Result<Model, ModelError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ModelError::Read {
        path: shown.clone(),
        source,
    })?;
    Model::parse(&text, &shown)
}
