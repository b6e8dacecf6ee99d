//! The fit's input (calibration frames) and output (fitted zones and diagnostics), and
//! why a fit is refused.

use crate::common::geometry::{Quat, Vec3};
use crate::model::file::{ModelZone, StageReport};
use crate::model::uncertainty::BlockCovariance;

/// Calibration frames: `k` sensors per frame (the object's stations, in object order),
/// frame-major.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FitData {
    pub k: usize,
    pub p: Vec<Vec3>,
    pub q: Vec<Quat>,
}

impl FitData {
    pub fn frames(&self) -> usize {
        self.p.len().checked_div(self.k).unwrap_or(0)
    }

    /// Every `stride`-th frame, from the first (in recording order).
    pub fn every(&self, stride: usize) -> FitData {
        let (k, stride) = (self.k, stride.max(1));
        let frames = (0..self.frames()).step_by(stride);
        FitData {
            k,
            p: frames
                .clone()
                .flat_map(|f| self.p[f * k..(f + 1) * k].iter().copied())
                .collect(),
            q: frames
                .flat_map(|f| self.q[f * k..(f + 1) * k].iter().copied())
                .collect(),
        }
    }
}

/// Why a fit was refused.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FitError {
    #[error("no calibration frame is left to fit (check the calibration sessions and their filters)")]
    NoFrames,
    #[error(
        "zone {zone} ({label}) has no calibration frame; move or remove the boundary, or widen the calibration sweep"
    )]
    EmptyZone { zone: usize, label: String },
    #[error(
        "zone {zone} ({label}) has {frames} calibration frames; a degree-{degree} fit ({terms} terms) needs at least {needed} without ridge (METHOD.md 5.5: 2(R-1)/(K-1)). Record more frames, lower fit.degree, or add fit.ridge"
    )]
    TooFewFrames {
        zone: usize,
        label: String,
        frames: usize,
        needed: usize,
        degree: usize,
        terms: usize,
    },
    #[error(
        "no calibration frame straddles the boundary at {boundary_mm} mm, so the offset between the zones is undetermined; sweep across it, or use partition.straddling: drop"
    )]
    NoStraddling { boundary_mm: f64 },
    #[error(
        "the {stage} design is rank-deficient (rank {rank} of {columns}, smallest singular value {smallest:.3e}){hint}; add fit.ridge, lower fit.degree, or record frames that cover the volume"
    )]
    RankDeficient {
        stage: &'static str,
        rank: usize,
        columns: usize,
        smallest: f64,
        hint: String,
    },
    #[error("the fit failed numerically: {0}")]
    Numerical(String),
    #[error(
        "the fit's temporary file (its factorisation of a long calibration, in the temporary directory: TMPDIR, else /tmp) could not be written or read back: {0}; free some space there, or point TMPDIR at a disk with room"
    )]
    Spill(String),
    #[error(
        "fit.refine_object needs an object of at least 3 stations ({stations} here): with fewer the mounting cannot be told from the field"
    )]
    RefineNeedsStations { stations: usize },
    #[error(
        "fit.refine_object: the calibration's orientations do not vary enough to tell the stations' mounting from the field ({stage} stage: information ratio {ratio:.1e}, below {limit:.0e}): {motion}. Turn the object about every axis during the sweep (tens of degrees each), or set refine_object: false"
    )]
    ObjectInseparable {
        stage: &'static str,
        ratio: f64,
        limit: f64,
        motion: String,
    },
    #[error("the fit failed numerically: |f_q| >= 1 at a calibration sensor")]
    OrientationOutOfRange,
    #[error("the fit failed numerically: {truth} true poses for {measured} measured ones")]
    TruthCount { truth: usize, measured: usize },
    #[error(
        "fit.method: direct fits against an optical truth: it needs calibration sessions with `optical` recordings (and cannot be used by fit.select)"
    )]
    DirectNeedsTruth,
    #[error("fit.method: direct is plain least squares, as in Ikits et al.: remove fit.ridge and fit.huber_k")]
    DirectIsPlain,
    #[error(
        "the fit failed numerically: model selection: no candidate could be fitted on every fold (first: {first}); lower the degrees, add ridge candidates or record more frames"
    )]
    NoCandidate { first: String },
    #[error(
        "estimating {what} with a degree-{degree} field on {frames} calibration frames (fit.nuisance_degree, fit.nuisance_frames): {source}"
    )]
    Nuisance {
        what: &'static str,
        degree: usize,
        frames: usize,
        source: Box<FitError>,
    },
}

impl FitError {
    /// The error of the fit's temporary file ([`FitError::Spill`]).
    pub(crate) fn spill(e: std::io::Error) -> FitError {
        FitError::Spill(e.to_string())
    }
}

/// The fitted zones and the fit's diagnostics.
#[derive(Clone, Debug, PartialEq)]
pub struct Fitted {
    pub zones: Vec<ModelZone>,
    pub orientation: StageReport,
    pub position: StageReport,
    pub frames: usize,
    pub pairs: usize,
    pub warnings: Vec<String>,
    /// The fields' estimation covariance (object-only fits; none for the direct fit).
    pub covariance: Option<FieldCovariance>,
    /// The refined object (`fit.refine_object`).
    pub refined: Option<crate::fit::refine::RefinedObject>,
    /// The sensor terms (`fit.sensor_terms`).
    pub sensor_terms: Option<SensorFit>,
    /// The field those were estimated with, when not the model's.
    pub nuisance: Option<crate::model::file::NuisanceReport>,
}

/// The sensor terms the fit estimated.
#[derive(Clone, Debug, PartialEq)]
pub struct SensorFit {
    /// Per station (object order): the coil error's components as the orientation stage
    /// and the position stage estimated them (dimensionless), and their standard errors.
    pub orientation: Vec<[f64; 6]>,
    pub position: Vec<[f64; 6]>,
    pub orientation_se: Vec<[f64; 6]>,
    pub position_se: Vec<[f64; 6]>,
    /// The terms' information, smallest eigenvalue over largest (orientation stage,
    /// position stage), given the field: reported, not refused (even a calibration that
    /// never turns the object separates the terms exactly, `tests_sensors`).
    pub separability: [f64; 2],
}

/// Per fitted block, each field's estimation covariance.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FieldCovariance {
    pub orientation: Vec<BlockCovariance>,
    pub position: Vec<BlockCovariance>,
    /// Per block, its calibration frames (in time order: the folds are their chunks).
    pub blocks: Vec<Vec<usize>>,
}
