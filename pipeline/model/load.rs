//! Reading a model file: the one place the model is read from disk (its parsing and
//! checks are [`crate::model::file::Model::parse`], pure).

use std::path::Path;

use crate::model::file::{Model, ModelError};

/// Reads and checks the model file at `path`.
pub fn load(path: &Path) -> Result<Model, ModelError> {
    load_with_text(path).map(|(m, _)| m)
}

/// The model file at `path`, checked, and its text (for its hash).
pub fn load_with_text(path: &Path) -> Result<(Model, String), ModelError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| ModelError::Read {
        path: shown.clone(),
        source,
    })?;
    Ok((Model::parse(&text, &shown)?, text))
}
