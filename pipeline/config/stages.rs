//! The `stages` block: one key per stage, each stage's own keys in its folder
//! (`STAGE/config.rs`: the raw serde types with their defaults and doc comments, and their
//! validation). This composes them, as written ([`RawStages`]) and validated ([`Stages`]).

use std::path::Path;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::apply::config::{ApplyParams, RawApply};
use crate::config::problem::{Findings, YamlPath};
use crate::filter::config::{FilterParams, RawFilterStage, RawPartition};
use crate::fit::config::{FitParams, RawFit, RawReferencePose, SelectParams};
use crate::ingest::config::{Ingest, RawIngest};
use crate::pairs::config::{AlignMode, RawPairs};
use crate::summarize::config::RawSummarize;

/// Parameters of the stages, one key per stage.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawStages {
    /// Reading raw files into records, diagnostics and frames.
    #[serde(default)]
    pub ingest: RawIngest,
    /// Station time alignment and pair errors.
    #[serde(default)]
    pub pairs: RawPairs,
    /// Which frames are used: for the fit (calibration) and for the filtered validation
    /// statistics.
    #[serde(default)]
    pub filter: RawFilterStage,
    /// Zones by distance from the transmitter.
    #[serde(default)]
    pub partition: RawPartition,
    /// The fit of the distortion model.
    #[serde(default)]
    pub fit: RawFit,
    /// Correcting the sessions with the model.
    #[serde(default)]
    pub apply: RawApply,
    /// The summary tables.
    #[serde(default)]
    pub summarize: RawSummarize,
}

/// The validated stages.
#[derive(Clone, Debug, PartialEq)]
pub struct Stages {
    pub ingest: Ingest,
    pub align: AlignMode,
    pub filter_calibration: FilterParams,
    pub filter_validation: FilterParams,
    /// Zones and straddling policy are also in `fit`.
    pub fit: FitParams,
    /// Model selection by cross-validation, if asked for.
    pub select: Option<SelectParams>,
    /// Constants from a known pose of a station, if given (validated numbers; the session
    /// and station are checked when the fit runs).
    pub reference_pose: Option<RawReferencePose>,
    pub apply: ApplyParams,
    pub bin_mm: f64,
    /// The bound outlined on the uncertainty map, mm.
    pub map_bound_mm: f64,
    /// Draw the variant's figures.
    pub figures: bool,
    /// The calibration health check (`crate::health`).
    pub health: crate::health::config::RawHealth,
}

/// Validates the stage parameters written at `at` (`stages`, or a variant's); `base_dir`
/// resolves a given model file.
pub fn validate_stages(raw: &RawStages, base_dir: &Path, at: &YamlPath, f: &mut Findings) -> Stages {
    let ingest = Ingest::validate(&raw.ingest, &at.key("ingest"), f);
    let fa = at.key("filter");
    let filter_calibration = crate::filter::config::validate(&raw.filter.calibration, &fa.key("calibration"), f);
    let filter_validation = crate::filter::config::validate(&raw.filter.validation, &fa.key("validation"), f);
    let zones = crate::filter::config::validate_partition(&raw.partition, &at.key("partition"), f);
    let boundaries = zones.boundaries_mm.clone();
    let (fit, select) = crate::fit::config::validate(&raw.fit, (zones, raw.partition.straddling), &at.key("fit"), f);
    let apply = crate::apply::config::validate(&raw.apply, &boundaries, base_dir, &at.key("apply"), f);
    crate::summarize::config::validate(&raw.summarize, &at.key("summarize"), f);
    Stages {
        ingest,
        align: raw.pairs.align,
        filter_calibration,
        filter_validation,
        reference_pose: raw.fit.reference_pose.clone(),
        fit,
        select,
        apply,
        bin_mm: raw.summarize.bin_mm,
        map_bound_mm: raw.summarize.map_bound_mm,
        figures: raw.summarize.figures,
        health: raw.summarize.health.clone(),
    }
}
