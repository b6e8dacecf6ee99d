//! The summarize stage's keys (`stages.summarize`): as written, and validated.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::config::problem::{Findings, Problem, YamlPath};
use crate::health::config::RawHealth;

/// Parameters of the summaries.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawSummarize {
    /// Width of the distance-from-transmitter bins, mm.
    #[serde(default = "default_bin")]
    pub bin_mm: f64,
    /// Draw the variant's figures (error against distance from the transmitter, the
    /// calibration frames coloured by error) as SVG and PNG. The study's sweep figures are
    /// always drawn.
    #[serde(default = "crate::config::defaults::yes")]
    pub figures: bool,
    /// The calibration health check of the validation sessions (`crate::health`): on by
    /// default, `max_ratio: 2`, `baseline: calibration`.
    #[serde(default, skip_serializing_if = "RawHealth::is_default")]
    pub health: RawHealth,
    /// The bound outlined on the uncertainty map (the region where the correction's own
    /// 95 % position bound is within it), mm.
    #[serde(default = "default_map_bound")]
    pub map_bound_mm: f64,
}

fn default_map_bound() -> f64 {
    1.0
}

fn default_bin() -> f64 {
    100.0
}

impl Default for RawSummarize {
    fn default() -> Self {
        RawSummarize {
            bin_mm: default_bin(),
            figures: true,
            health: RawHealth::default(),
            map_bound_mm: default_map_bound(),
        }
    }
}

/// `stages.summarize` checked; problems at `at`.
pub fn validate(raw: &RawSummarize, at: &YamlPath, f: &mut Findings) {
    if !(raw.bin_mm.is_finite() && raw.bin_mm > 0.0) {
        f.errors
            .push(Problem::error(at.key("bin_mm"), "must be positive").found(raw.bin_mm.to_string()));
    }
    if !(raw.map_bound_mm.is_finite() && raw.map_bound_mm > 0.0) {
        f.errors
            .push(Problem::error(at.key("map_bound_mm"), "must be positive").found(raw.map_bound_mm.to_string()));
    }
    crate::health::config::validate(&raw.health, &at.key("health"), f);
}
