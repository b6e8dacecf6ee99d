//! The filter stage's keys (`stages.filter`, `stages.partition`): as written, and
//! validated. The defaults are the raw types' (an empty block keeps data quality only:
//! tracker flags and duplicates).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::common::geometry::Vec3;
use crate::common::zones::{Straddling, Zones};
use crate::config::problem::{Findings, Problem, YamlPath};

/// How pair errors are reduced over a frame's pairs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Reduce {
    /// The frame's largest pair error.
    Max,
    /// The frame's mean pair error (the thesis' "erreur moyenne").
    Mean,
}

/// Keep points with `normal · p <= offset_mm` (transmitter frame, mm).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct HalfSpace {
    pub normal: [f64; 3],
    pub offset_mm: f64,
}

/// Random subsampling.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Subsample {
    pub frames: usize,
    pub per_zone: bool,
    pub seed: u64,
}

/// The filters of one role (calibration or validation).
#[derive(Clone, Debug, PartialEq)]
pub struct FilterParams {
    pub max_distance_error_mm: Option<f64>,
    pub max_rotation_error_deg: Option<f64>,
    pub reduce: Reduce,
    pub sd_k: Option<f64>,
    pub max_radius_mm: Option<f64>,
    pub half_space: Option<HalfSpace>,
    pub drop_flagged: bool,
    pub drop_duplicates: bool,
    pub subsample: Option<Subsample>,
}

impl FilterParams {
    /// Data quality only: the filters of an empty `stages.filter.*` block.
    pub fn none() -> FilterParams {
        validate(&RawFilter::default(), &YamlPath::root(), &mut Findings::default())
    }
}

/// The filters of each role.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawFilterStage {
    /// Filters of the calibration frames the fit uses.
    #[serde(default)]
    pub calibration: RawFilter,
    /// Filters defining the validation sessions' `filtered` statistics (the `all`
    /// statistics use every frame).
    #[serde(default)]
    pub validation: RawFilter,
}

/// One role's filters (METHOD.md section 6). Frames failing any are dropped.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawFilter {
    /// Drop a frame whose distance error (reduced over its pairs) exceeds this, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_distance_error_mm: Option<f64>,
    /// Drop a frame whose rotation error (reduced over its pairs) exceeds this, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_rotation_error_deg: Option<f64>,
    /// How pair errors are reduced over a frame: `mean` (the thesis' "erreur moyenne") or `max`.
    #[serde(default = "default_reduce")]
    pub reduce: Reduce,
    /// Drop a frame when any pair exceeds mean + k·SD of the session's pairs, per metric.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sd_k: Option<f64>,
    /// Drop a frame with a sensor farther than this from the transmitter, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_radius_mm: Option<f64>,
    /// Drop a frame with a sensor beyond a plane: keep `normal · p <= offset_mm`
    /// (transmitter frame, Z down: `{normal: [0, 0, 1], offset_mm: 350}` keeps 30 cm above
    /// a belt at 650 mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_space: Option<RawHalfSpace>,
    /// Drop frames with a tracker status flag.
    #[serde(default = "crate::config::defaults::yes")]
    pub drop_flagged: bool,
    /// Drop frames identical to the previous one (a resting sensor).
    #[serde(default = "crate::config::defaults::yes")]
    pub drop_duplicates: bool,
    /// Keep only N randomly chosen frames (or N per zone), seeded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subsample: Option<RawSubsample>,
}

fn default_reduce() -> Reduce {
    Reduce::Mean
}

impl Default for RawFilter {
    fn default() -> Self {
        RawFilter {
            max_distance_error_mm: None,
            max_rotation_error_deg: None,
            reduce: default_reduce(),
            sd_k: None,
            max_radius_mm: None,
            half_space: None,
            drop_flagged: true,
            drop_duplicates: true,
            subsample: None,
        }
    }
}

/// A half-space of the transmitter frame.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawHalfSpace {
    /// Outward normal (need not be unit length).
    pub normal: [f64; 3],
    /// Offset along the unit normal, mm.
    pub offset_mm: f64,
}

/// Random subsampling of frames.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawSubsample {
    /// Frames to keep.
    pub frames: usize,
    /// Keep `frames` in each zone instead (a frame's zone is its centroid's).
    #[serde(default)]
    pub per_zone: bool,
    /// Seed of the random choice (each session draws its own stream from it).
    #[serde(default)]
    pub seed: u64,
}

/// Zones.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawPartition {
    /// Zone boundaries: distances from the transmitter, ascending, mm (`[400]`: proximal
    /// 0–400 mm and distal beyond, as in the thesis). Empty: one zone.
    #[serde(default)]
    pub boundaries_mm: Vec<f64>,
    /// Frames with sensors in different zones: `joint` (kept; zones fitted together, no
    /// jump at the boundary) or `drop` (the thesis).
    #[serde(default = "default_straddling")]
    pub straddling: Straddling,
}

fn default_straddling() -> Straddling {
    Straddling::Joint
}

impl Default for RawPartition {
    fn default() -> Self {
        RawPartition {
            boundaries_mm: Vec::new(),
            straddling: default_straddling(),
        }
    }
}

/// One role's filters validated (`stages.filter.calibration` or `.validation`); problems at `at`.
pub fn validate(r: &RawFilter, at: &YamlPath, f: &mut Findings) -> FilterParams {
    let positive = |v: Option<f64>, key: &str, f: &mut Findings| {
        if let Some(x) = v
            && !(x.is_finite() && x > 0.0)
        {
            f.errors
                .push(Problem::error(at.key(key), "must be positive").found(x.to_string()));
        }
    };
    positive(r.max_distance_error_mm, "max_distance_error_mm", f);
    positive(r.max_rotation_error_deg, "max_rotation_error_deg", f);
    positive(r.sd_k, "sd_k", f);
    positive(r.max_radius_mm, "max_radius_mm", f);
    let half_space = r.half_space.as_ref().and_then(|h| {
        let n = Vec3::from(h.normal);
        if n.norm() < 1e-12 {
            f.errors.push(
                Problem::error(at.key("half_space").key("normal"), "the normal is zero")
                    .found(format!("{:?}", h.normal)),
            );
            return None;
        }
        let u = n / n.norm();
        Some(HalfSpace {
            normal: [u.x, u.y, u.z],
            offset_mm: h.offset_mm,
        })
    });
    let subsample = r.subsample.as_ref().map(|s| {
        if s.frames == 0 {
            f.errors
                .push(Problem::error(at.key("subsample").key("frames"), "must be at least 1"));
        }
        Subsample {
            frames: s.frames,
            per_zone: s.per_zone,
            seed: s.seed,
        }
    });
    FilterParams {
        max_distance_error_mm: r.max_distance_error_mm,
        max_rotation_error_deg: r.max_rotation_error_deg,
        reduce: r.reduce,
        sd_k: r.sd_k,
        max_radius_mm: r.max_radius_mm,
        half_space,
        drop_flagged: r.drop_flagged,
        drop_duplicates: r.drop_duplicates,
        subsample,
    }
}

/// `stages.partition` validated: the zones; problems at `at`.
pub fn validate_partition(raw: &RawPartition, at: &YamlPath, f: &mut Findings) -> Zones {
    let b = &raw.boundaries_mm;
    for (i, x) in b.iter().enumerate() {
        if !(x.is_finite() && *x > 0.0) {
            f.errors.push(
                Problem::error(
                    at.key("boundaries_mm").index(i),
                    "a boundary must be a positive distance",
                )
                .found(x.to_string()),
            );
        }
    }
    if b.windows(2).any(|w| w[0] >= w[1]) {
        f.errors
            .push(Problem::error(at.key("boundaries_mm"), "boundaries must be ascending").found(format!("{b:?}")));
    }
    Zones {
        boundaries_mm: b.clone(),
    }
}
