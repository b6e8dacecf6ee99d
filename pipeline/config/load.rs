//! Loading a study: the file read, parsed, checked and validated (see the folder's doc),
//! or every problem found.

use std::path::{Path, PathBuf};

use crate::config::problem::{Problem, YamlPath};
use crate::config::study::Study;
use crate::config::{raw, schema_check, validate, yaml};

/// The study compiled into the binary: `configs/default.yaml`, which runs on
/// `sample_sessions/`. Its paths are relative to `configs/` under the current directory.
pub const DEFAULT_STUDY: &str = include_str!("../../configs/default.yaml");
/// How the embedded study is named in messages.
pub const DEFAULT_STUDY_NAME: &str = "configs/default.yaml (embedded)";

/// A loaded study and what validation noticed besides errors.
#[derive(Clone, Debug)]
pub struct Loaded {
    pub study: Study,
    pub warnings: Vec<Problem>,
    /// Missing files and globs matching nothing (errors for `check`; for `run`, the
    /// sessions concerned fail and the others run).
    pub file_problems: Vec<Problem>,
    /// The parsed tree, to locate problems found later.
    pub tree: yaml::Node,
}

/// Why a study cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum StudyError {
    #[error("cannot read the study file {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("{file}: the study has {} problem(s)", problems.len())]
    Invalid { file: String, problems: Vec<Problem> },
}

impl StudyError {
    /// Every problem, rendered one per paragraph.
    pub fn render(&self) -> String {
        match self {
            StudyError::Read { .. } => self.to_string(),
            StudyError::Invalid { file, problems } => {
                problems.iter().map(|p| p.render(file)).collect::<Vec<_>>().join("\n")
            }
        }
    }
}

/// Loads and validates a study file.
pub fn load(path: &Path) -> Result<Loaded, StudyError> {
    let text = std::fs::read_to_string(path).map_err(|source| StudyError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let base = path.parent().map(Path::to_path_buf).unwrap_or_default();
    let base = if base.as_os_str().is_empty() {
        PathBuf::from(".")
    } else {
        base
    };
    load_str(&text, &path.to_string_lossy(), &base)
}

/// Loads the embedded default study, relative to `./configs`.
pub fn load_default() -> Result<Loaded, StudyError> {
    load_str(DEFAULT_STUDY, DEFAULT_STUDY_NAME, Path::new("configs"))
}

/// Loads a study from text; `file` names it in messages, `base_dir` anchors its paths.
pub fn load_str(text: &str, file: &str, base_dir: &Path) -> Result<Loaded, StudyError> {
    let invalid = |problems: Vec<Problem>| StudyError::Invalid {
        file: file.to_string(),
        problems,
    };
    let tree = yaml::parse(text).map_err(|e| {
        invalid(vec![
            Problem::error(YamlPath::root(), format!("YAML syntax: {}", e.message)).at(e.line, e.col),
        ])
    })?;
    let schema = raw::study_schema();
    let checked = schema_check::check(&tree, &schema);
    let locate = |ps: Vec<Problem>| -> Vec<Problem> {
        ps.into_iter()
            .map(|p| {
                let n = tree.nearest(&p.path);
                let (line, col) = (n.line, n.col);
                p.at(line, col)
            })
            .collect()
    };
    if !checked.problems.is_empty() {
        // the semantic problems of what the structure allows to check, in the same pass
        let mut problems = checked.problems;
        if let Some(raw) = checked
            .value
            .and_then(|v| serde_path_to_error::deserialize::<_, raw::RawStudy>(v).ok())
        {
            let (_, findings) = validate::validate(&raw, file, base_dir);
            let under_dropped = |p: &Problem| checked.dropped.iter().any(|d| p.path.starts_with(d));
            problems.extend(locate(findings.errors).into_iter().filter(|p| !under_dropped(p)));
        }
        return Err(invalid(problems));
    }
    let value = checked.value.expect("no problems means a value");
    let raw: raw::RawStudy = serde_path_to_error::deserialize(value).map_err(|e| {
        let path = YamlPath::parse(&e.path().to_string());
        let node = tree.nearest(&path);
        invalid(vec![
            Problem::error(path.clone(), e.inner().to_string()).at(node.line, node.col),
        ])
    })?;
    let (study, findings) = validate::validate(&raw, file, base_dir);
    let errors = locate(findings.errors);
    if !errors.is_empty() {
        return Err(invalid(errors));
    }
    Ok(Loaded {
        study: study.expect("no errors means a study"),
        warnings: locate(findings.warnings),
        file_problems: locate(findings.file_problems),
        tree,
    })
}
