//! The ingest stage's keys (`stages.ingest`): as written, and validated.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::config::problem::{Findings, Problem, YamlPath};

/// Parameters of the ingest stage.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawIngest {
    /// Re-split a line where records fused after a lost CR LF, when both halves validate.
    #[serde(default = "crate::config::defaults::yes")]
    pub resplit_fused_lines: bool,
    /// A session fails when more than this fraction of its lines are defective.
    #[serde(default = "half")]
    pub max_defective_fraction: f64,
}

impl Default for RawIngest {
    fn default() -> Self {
        RawIngest {
            resplit_fused_lines: true,
            max_defective_fraction: 0.5,
        }
    }
}

fn half() -> f64 {
    0.5
}

/// Validated ingest parameters.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Ingest {
    pub resplit_fused_lines: bool,
    pub max_defective_fraction: f64,
}

impl Ingest {
    /// `stages.ingest` validated; problems at `at`.
    pub fn validate(raw: &RawIngest, at: &YamlPath, f: &mut Findings) -> Ingest {
        if !(0.0..=1.0).contains(&raw.max_defective_fraction) {
            f.errors.push(
                Problem::error(at.key("max_defective_fraction"), "not a fraction")
                    .found(raw.max_defective_fraction.to_string())
                    .expected("a number from 0 to 1"),
            );
        }
        Ingest {
            resplit_fused_lines: raw.resplit_fused_lines,
            max_defective_fraction: raw.max_defective_fraction,
        }
    }
}
