//! `stages.summarize.health`: when a validation session's error after correction says the
//! calibration has gone stale.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::config::problem::{Findings, Problem, YamlPath};

/// What a validation session's errors after correction are compared with.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Baseline {
    /// The calibration sessions' own errors after correction, filtered frames (pooled over
    /// the calibration sessions, weighted by their pairs).
    #[default]
    Calibration,
    /// The median of the earlier runs' validation sessions in `OUT/history.parquet`, same
    /// variant (the calibration baseline while there is no earlier run).
    History,
}

impl Baseline {
    pub fn name(self) -> &'static str {
        match self {
            Baseline::Calibration => "calibration",
            Baseline::History => "history",
        }
    }
}

/// The health check of a variant's validation sessions.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawHealth {
    /// Check the validation sessions (on by default).
    #[serde(default = "crate::config::defaults::yes")]
    pub enabled: bool,
    /// A session is flagged when its mean distance or rotation error after correction
    /// (filtered frames) is more than this many times the baseline's.
    #[serde(default = "default_ratio")]
    pub max_ratio: f64,
    /// `calibration` or `history`.
    #[serde(default)]
    pub baseline: Baseline,
}

fn default_ratio() -> f64 {
    2.0
}

impl Default for RawHealth {
    fn default() -> Self {
        RawHealth {
            enabled: true,
            max_ratio: default_ratio(),
            baseline: Baseline::Calibration,
        }
    }
}

impl RawHealth {
    /// Whether it is the default (then left out of the study's canonical form, so that
    /// the studies written before it keep their hashes).
    pub fn is_default(&self) -> bool {
        *self == RawHealth::default()
    }
}

/// `stages.summarize.health` checked; problems at `at`.
pub fn validate(raw: &RawHealth, at: &YamlPath, f: &mut Findings) {
    if !(raw.max_ratio.is_finite() && raw.max_ratio >= 1.0) {
        f.errors.push(
            Problem::error(
                at.key("max_ratio"),
                "must be a number of at least 1 (a ratio to the baseline's error)",
            )
            .found(raw.max_ratio.to_string()),
        );
    }
}
