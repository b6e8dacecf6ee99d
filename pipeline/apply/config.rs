//! The apply stage's keys (`stages.apply`): as written, and validated.

use std::path::{Path, PathBuf};

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::config::paths::{as_written, clean_path};
use crate::config::problem::{Findings, Problem, YamlPath};

/// Parameters of apply.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawApply {
    /// A model file to use instead of fitting one (relative to the study): the daily use,
    /// with a model fitted months ago.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// Width of a band around each zone boundary where the zones' fields are blended, mm.
    #[serde(default)]
    pub blend_mm: f64,
    /// Also write the corrected poses as CSV, for tools that read no Parquet.
    #[serde(default)]
    pub csv: bool,
    /// Apply the model to sessions in other units or with other output lists than its
    /// calibration sessions (refused by default).
    #[serde(default)]
    pub allow_other_tracker_settings: bool,
    /// Write every corrected record (`corrected.parquet`). `false` keeps only the pair
    /// errors after correction of calibration and validation sessions (`pairs.parquet`),
    /// for sweeps whose variants are compared by their tables; measurement sessions are
    /// always written.
    #[serde(default = "crate::config::defaults::yes")]
    pub records: bool,
    /// A record is `extrapolated` when no calibration sensor position lies within this
    /// distance of it, mm (to the 10 mm cells of the model's coverage).
    #[serde(default = "default_extrapolation_mm")]
    pub extrapolation_mm: f64,
}

/// The default of `extrapolation_mm`: a little more than the distance between the
/// calibration object's neighbouring sensors' sweeps (ARCHITECTURE.md says why).
pub const DEFAULT_EXTRAPOLATION_MM: f64 = 30.0;

fn default_extrapolation_mm() -> f64 {
    DEFAULT_EXTRAPOLATION_MM
}

impl Default for RawApply {
    fn default() -> Self {
        RawApply {
            model: None,
            blend_mm: 0.0,
            csv: false,
            allow_other_tracker_settings: false,
            records: true,
            extrapolation_mm: DEFAULT_EXTRAPOLATION_MM,
        }
    }
}

/// Validated apply parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct ApplyParams {
    /// A model file to use instead of fitting one.
    pub model: Option<PathBuf>,
    /// That file as the study names it (`config::paths::as_written`).
    pub model_file: Option<String>,
    pub blend_mm: f64,
    pub csv: bool,
    pub allow_other_tracker_settings: bool,
    /// Write the corrected records of calibration and validation sessions.
    pub records: bool,
    pub extrapolation_mm: f64,
}

/// `stages.apply` validated (`boundaries` are the zones'; the model file is resolved
/// against `base_dir`); problems at `at`.
pub fn validate(ap: &RawApply, b: &[f64], base_dir: &Path, at: &YamlPath, f: &mut Findings) -> ApplyParams {
    let min_gap = b
        .windows(2)
        .map(|w| w[1] - w[0])
        .chain(b.first().copied())
        .fold(f64::INFINITY, f64::min);
    if !(ap.blend_mm.is_finite() && ap.blend_mm >= 0.0) || (ap.blend_mm > 0.0 && ap.blend_mm >= min_gap) {
        f.errors.push(
            Problem::error(
                at.key("blend_mm"),
                "the blending band must be 0 or more, and narrower than the gaps between boundaries",
            )
            .found(ap.blend_mm.to_string()),
        );
    }
    if !(ap.extrapolation_mm.is_finite() && ap.extrapolation_mm > 0.0 && ap.extrapolation_mm <= 1000.0) {
        f.errors.push(
            Problem::error(
                at.key("extrapolation_mm"),
                "the extrapolation distance must be more than 0 and at most 1000 mm",
            )
            .found(ap.extrapolation_mm.to_string()),
        );
    }
    let model = ap.model.as_ref().map(|m| {
        let p = clean_path(&base_dir.join(m));
        if !p.is_file() {
            f.file_problems
                .push(Problem::error(at.key("model"), "model file not found").found(p.display().to_string()));
        }
        p
    });
    ApplyParams {
        model_file: ap
            .model
            .as_ref()
            .zip(model.as_ref())
            .map(|(m, p)| as_written(p, m, base_dir)),
        model,
        blend_mm: ap.blend_mm,
        csv: ap.csv,
        allow_other_tracker_settings: ap.allow_other_tracker_settings,
        records: ap.records,
        extrapolation_mm: ap.extrapolation_mm,
    }
}
