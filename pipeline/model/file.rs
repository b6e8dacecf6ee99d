//! The distortion model: the artifact a lab keeps and reuses for months (`model.json`,
//! schema `schemas/model.schema.json`), and its evaluation.
//!
//! For a measured pose `(p, q)` (METHOD.md section 4), in the zone `z` of `|p|`:
//!
//! * `u = (p − c_z) / s_z` (per axis), the zone's normalised coordinates;
//! * `f_p(p) = Σ_t a_t φ_t(u)` (mm) and `f_q(p) = v = Σ_t b_t φ_t(u)` (three components each);
//! * corrected pose: `p' = p + f_p(p)`, `q' = q_e ⊗ q` with `q_e = (√(1 − |v|²), v)`.
//!
//! Near a zone boundary, an optional blending band of width `blend_mm` mixes the two zones'
//! fields linearly in `|p|`. `q_e` is undefined for `|v| ≥ 1` (far extrapolation): such a
//! record is **refused** — left without a corrected pose and counted — never clipped.
//! Every corrected record also says whether `p` lies outside the box of the calibration
//! data of its zone.

use std::collections::BTreeMap;

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::common::geometry::{Quat, Vec3, canonical};
use crate::common::zones::{Straddling, Zones};
use crate::model::basis::{Basis, BasisKind};
use crate::model::uncertainty::{Evaluator, Reach, Sensor, UncertaintyError};

/// The value of `format` in every model file.
pub const MODEL_FORMAT: &str = "pipeline-distortion-model";
/// The model file version this tool writes and reads.
pub const MODEL_VERSION: u32 = 7;

/// Three polynomials (x, y, z components), coefficients in the order of `exponents`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Field3 {
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    pub z: Vec<f64>,
}

impl Field3 {
    pub fn zeros(n: usize) -> Field3 {
        Field3 {
            x: vec![0.0; n],
            y: vec![0.0; n],
            z: vec![0.0; n],
        }
    }
    pub fn component(&self, c: usize) -> &Vec<f64> {
        [&self.x, &self.y, &self.z][c]
    }
    pub fn component_mut(&mut self, c: usize) -> &mut Vec<f64> {
        match c {
            0 => &mut self.x,
            1 => &mut self.y,
            _ => &mut self.z,
        }
    }
}

/// One zone's polynomials and normalisation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ModelZone {
    pub index: usize,
    /// Distance range from the transmitter, mm (`r_max_mm` absent: unbounded).
    pub r_min_mm: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub r_max_mm: Option<f64>,
    /// Normalisation: `u = (p − centre_mm) / scale_mm`, per axis (the centre and half-range
    /// of the calibration data's box in this zone).
    pub centre_mm: [f64; 3],
    pub scale_mm: [f64; 3],
    /// Box of the calibration data in this zone, mm.
    pub box_min_mm: [f64; 3],
    pub box_max_mm: [f64; 3],
    /// Calibration frames with a sensor in this zone.
    pub frames: usize,
    /// Position error field `f_p`, mm.
    pub position: Field3,
    /// Orientation error field `f_q` (the error quaternion's vector part).
    pub orientation: Field3,
}

/// How the unobservable constants (METHOD.md section 5.4) were fixed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Constants {
    /// `zero_at_centre` (the default), `truth`, `reference_pose` or `direct`.
    pub method: String,
    /// In words.
    pub detail: String,
    /// With `truth` or `reference_pose`: the global rigid motion the reference fixed
    /// (METHOD.md 5.4), applied after the polynomials: `p'' = r p' + t`, `q'' = r ⊗ q'`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub frame: Option<RigidMotion>,
}

/// A rigid motion `x ↦ r x + t` (transmitter frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RigidMotion {
    /// Rotation, unit quaternion `[w, x, y, z]`.
    pub rotation_wxyz: [f64; 4],
    pub translation_mm: [f64; 3],
}

impl RigidMotion {
    pub fn new(r: &Quat, t: &Vec3) -> RigidMotion {
        RigidMotion {
            rotation_wxyz: crate::common::geometry::wxyz(r),
            translation_mm: (*t).into(),
        }
    }

    /// The rotation and translation (an invalid quaternion is the identity).
    pub fn parts(&self) -> (Quat, Vec3) {
        let [w, x, y, z] = self.rotation_wxyz;
        (
            crate::common::geometry::quat_wxyz(w, x, y, z).unwrap_or_else(Quat::identity),
            Vec3::from(self.translation_mm),
        )
    }
}

/// Diagnostics of one stage of the fit (orientation or position).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct StageReport {
    /// Iterations done (Gauss–Newton, gradient iterations or IRLS).
    pub iterations: usize,
    /// Why it stopped.
    pub stop: String,
    /// RMS of the pair residuals before and after (degrees for orientation, mm for position).
    pub rms_before: f64,
    pub rms_after: f64,
    /// Columns of the design (unknowns per component) and its numerical rank.
    pub columns: usize,
    pub rank: usize,
    /// Extreme singular values of the (normalised, weighted, regularised) design.
    pub smallest_singular_value: f64,
    pub largest_singular_value: f64,
}

/// Diagnostics of the whole fit.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct FitReport {
    /// `difference` or `gradient`.
    pub method: String,
    /// `qr` or `svd`.
    pub solver: String,
    /// Ridge weights (position in mm², orientation in quaternion units²), if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ridge: Option<RidgeReport>,
    /// Huber threshold (in robust standard deviations), if a robust loss was used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub huber_k: Option<f64>,
    /// Calibration frames and pairs used.
    pub frames: usize,
    pub pairs: usize,
    pub orientation: StageReport,
    pub position: StageReport,
    /// Non-fatal remarks (few frames, extrapolation, …).
    #[serde(default)]
    pub warnings: Vec<String>,
    /// How the degree and ridge were chosen by cross-validation (`fit.select`), if they were.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub selection: Option<SelectionReport>,
    /// The field `object_refined` and `sensor_terms` were estimated with, when it is not
    /// the model's (`fit.nuisance_degree`, `fit.nuisance_frames`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub nuisance: Option<NuisanceReport>,
}

/// The field the stations and the sensor terms were estimated with, before the model's
/// field was fitted with them held (`fit::refine`, "The nuisance field").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct NuisanceReport {
    /// Its total degree.
    pub degree: usize,
    /// The calibration frames it was fitted on (every `stride`-th of the model's).
    pub frames: usize,
    pub stride: usize,
}

/// One candidate's result.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct CandidateScore {
    pub degree: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ridge: Option<RidgeReport>,
    /// With `fit.sensor_terms`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub sensor_terms: bool,
    /// Mean over folds of (distance ratio + rotation ratio) / 2; absent when refused.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub score: Option<f64>,
    /// Mean over folds of the held-out mean distance error after / before correction.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_ratio: Option<f64>,
    /// The same for the rotation error.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation_ratio: Option<f64>,
    /// Per fold, the score.
    #[serde(default)]
    pub fold_scores: Vec<f64>,
    /// Why a fold could not be fitted.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refused: Option<String>,
    /// Held-out frames left out of the score (`|f_q| ≥ 1` at a sensor).
    #[serde(default)]
    pub frames_refused: usize,
}

/// The selection, as recorded in the model file.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct SelectionReport {
    /// How the folds were made and what the score is.
    pub method: String,
    pub folds: usize,
    pub candidates: Vec<CandidateScore>,
    pub chosen_degree: usize,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chosen_ridge: Option<RidgeReport>,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub chosen_sensor_terms: bool,
}

/// Ridge regularisation that was used.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RidgeReport {
    pub position: f64,
    pub orientation: f64,
    pub degree_weighted: bool,
}

/// The tracker settings of the calibration sessions: applying the model to recordings made
/// with other settings is refused unless explicitly allowed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct TrackerInfo {
    pub format: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub units: Option<String>,
    /// Output list of each station (key: station number).
    pub output_lists: BTreeMap<String, Vec<u16>>,
    pub rate_hz: f64,
}

/// A calibration session the model was fitted from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SourceSession {
    pub id: String,
    pub file: String,
    pub blake3: String,
    pub bytes: u64,
    pub frames_used: usize,
}

/// Where the model comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Provenance {
    pub study: String,
    /// Hash of the study subtree the fit depends on.
    pub config_hash: String,
    pub variant: String,
    pub tool_version: String,
    pub calibration_sessions: Vec<SourceSession>,
}

/// A fitted distortion model, as stored in `model.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Model {
    /// Always `pipeline-distortion-model`.
    pub format: String,
    /// Model file version (this tool: 7; version 1 had no `uncertainty`, 4 no `object_refined`,
    /// 5 no `sensor_terms`, 6 no `fit.nuisance`).
    pub version: u32,
    /// What the numbers mean.
    pub about: String,
    pub basis: BasisKind,
    pub degree: usize,
    /// Exponents `[a, b, c]` of each term, and their readable names.
    pub exponents: Vec<[u8; 3]>,
    pub terms: Vec<String>,
    /// Zone boundaries (distance from the transmitter), mm.
    pub boundaries_mm: Vec<f64>,
    pub straddling: Straddling,
    /// Width of the blending band around each boundary, mm (0: none).
    pub blend_mm: f64,
    pub zones: Vec<ModelZone>,
    pub constants: Constants,
    pub fit: FitReport,
    pub tracker: TrackerInfo,
    pub provenance: Provenance,
    /// What the model knows of its own error (object-only fits; absent for the direct fit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uncertainty: Option<crate::model::uncertainty::Uncertainty>,
    /// The object's stations as the fit refined them (`fit.refine_object`); the pair
    /// errors after correction are measured against them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object_refined: Option<crate::model::object::ObjectRefined>,
    /// Each station's receiver coil error (`fit.sensor_terms`), corrected on its records.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_terms: Option<crate::model::sensors::SensorTerms>,
}

/// What the `about` field says.
pub const ABOUT: &str = "Distortion model of an electromagnetic tracker. For a measured position p (mm, transmitter frame) in zone z (by |p|): u = (p - centre_mm) / scale_mm per axis; f_p(p) = sum_t position.c[t] * phi_t(u) (mm) and v = f_q(p) = sum_t orientation.c[t] * phi_t(u), with phi_t the basis term of exponents[t] (monomials u^a, or Legendre products P_a). Corrected pose: p' = p + f_p(p); q' = q_e * q (Hamilton, w first, error applied on the left in the transmitter frame) with q_e = (sqrt(1 - |v|^2), v); records with |v| >= 1 are refused. When sensor_terms is given, a record of one of its stations adds that station's terms to f_p and v first (see sensor_terms.form). When constants.frame is given (constants fixed by a reference), the corrected pose is then moved by it: p'' = r p' + t, q'' = r * q'.";

/// Why a model file cannot be used.
#[derive(Debug, thiserror::Error)]
pub enum ModelError {
    #[error("{path}: cannot read the model: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("{path}: not a model file: {message}")]
    Parse { path: String, message: String },
    #[error(
        "{path}: model file version {found} is not supported by this tool (it reads version {MODEL_VERSION}); refit the model or use the tool version that wrote it ({tool})"
    )]
    Version { path: String, found: u32, tool: String },
    #[error("{path}: {source}")]
    Invalid { path: String, source: Inconsistent },
}

/// What a model is made of besides its coefficients: basis, degree, zones, and the fit
/// method's name.
#[derive(Clone, Debug, PartialEq)]
pub struct Shape<'a> {
    pub basis: BasisKind,
    pub degree: usize,
    pub zones: &'a Zones,
    pub straddling: Straddling,
    pub method: &'a str,
}

/// A model file whose parts do not fit together.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Inconsistent {
    #[error("its {exponents} exponents do not match a degree-{degree} basis")]
    Exponents { exponents: usize, degree: usize },
    #[error("{zones} zones for {boundaries} boundaries")]
    Zones { zones: usize, boundaries: usize },
    #[error("zone {zone}: {coefficients} coefficients, the basis has {terms}")]
    Coefficients {
        zone: usize,
        coefficients: usize,
        terms: usize,
    },
    #[error("zone {zone}: scale_mm must be positive")]
    Scale { zone: usize },
    #[error(transparent)]
    Uncertainty(#[from] crate::model::uncertainty::UncertaintyError),
    #[error(transparent)]
    RefinedObject(#[from] crate::model::object::Mismatch),
    #[error(transparent)]
    SensorTerms(#[from] crate::model::sensors::Invalid),
}

impl Model {
    /// A model of these fitted zones and nothing else (no diagnostics, no provenance): what
    /// model selection evaluates on held-out frames.
    pub fn bare(shape: &Shape, zones: Vec<ModelZone>) -> Model {
        let b = crate::model::basis::Basis::new(shape.basis, shape.degree);
        let stage = StageReport {
            iterations: 0,
            stop: String::new(),
            rms_before: 0.0,
            rms_after: 0.0,
            columns: 0,
            rank: 0,
            smallest_singular_value: 0.0,
            largest_singular_value: 0.0,
        };
        Model {
            format: MODEL_FORMAT.into(),
            version: MODEL_VERSION,
            about: ABOUT.into(),
            basis: shape.basis,
            degree: shape.degree,
            exponents: b.terms.clone(),
            terms: (0..b.len()).map(|t| b.term_name(t)).collect(),
            boundaries_mm: shape.zones.boundaries_mm.clone(),
            straddling: shape.straddling,
            blend_mm: 0.0,
            zones,
            constants: Constants {
                method: "zero_at_centre".into(),
                detail: String::new(),
                frame: None,
            },
            fit: FitReport {
                method: shape.method.into(),
                solver: String::new(),
                ridge: None,
                huber_k: None,
                frames: 0,
                pairs: 0,
                orientation: stage.clone(),
                position: stage,
                warnings: Vec::new(),
                selection: None,
                nuisance: None,
            },
            tracker: TrackerInfo::default(),
            provenance: Provenance {
                study: String::new(),
                config_hash: String::new(),
                variant: String::new(),
                tool_version: env!("CARGO_PKG_VERSION").into(),
                calibration_sessions: Vec::new(),
            },
            uncertainty: None,
            object_refined: None,
            sensor_terms: None,
        }
    }

    /// A model file's text, parsed and checked; `p` names the file in errors.
    pub fn parse(text: &str, p: &str) -> Result<Model, ModelError> {
        let p = p.to_string();
        let v: serde_json::Value = serde_json::from_str(text).map_err(|e| ModelError::Parse {
            path: p.clone(),
            message: e.to_string(),
        })?;
        if v.get("format").and_then(|f| f.as_str()) != Some(MODEL_FORMAT) {
            return Err(ModelError::Parse {
                path: p,
                message: format!("its `format` is not {MODEL_FORMAT:?}"),
            });
        }
        let found = v.get("version").and_then(|x| x.as_u64()).unwrap_or(0) as u32;
        if found != MODEL_VERSION {
            let tool = v
                .pointer("/provenance/tool_version")
                .and_then(|t| t.as_str())
                .unwrap_or("unknown")
                .to_string();
            return Err(ModelError::Version { path: p, found, tool });
        }
        let m: Model = serde_json::from_value(v).map_err(|e| ModelError::Parse {
            path: p.clone(),
            message: e.to_string(),
        })?;
        m.check().map_err(|source| ModelError::Invalid { path: p, source })?;
        Ok(m)
    }

    /// Structural consistency (lengths, zones, degree).
    pub fn check(&self) -> Result<(), Inconsistent> {
        let basis = Basis::new(self.basis, self.degree);
        if self.exponents != basis.terms {
            return Err(Inconsistent::Exponents {
                exponents: self.exponents.len(),
                degree: self.degree,
            });
        }
        if self.zones.len() != self.boundaries_mm.len() + 1 {
            return Err(Inconsistent::Zones {
                zones: self.zones.len(),
                boundaries: self.boundaries_mm.len(),
            });
        }
        for z in &self.zones {
            for f in [&z.position, &z.orientation] {
                for c in 0..3 {
                    if f.component(c).len() != basis.len() {
                        return Err(Inconsistent::Coefficients {
                            zone: z.index,
                            coefficients: f.component(c).len(),
                            terms: basis.len(),
                        });
                    }
                }
            }
            if z.scale_mm.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
                return Err(Inconsistent::Scale { zone: z.index });
            }
        }
        self.evaluator().transpose()?;
        if let Some(t) = &self.sensor_terms {
            t.check()?;
        }
        Ok(())
    }

    /// The evaluator of the model's uncertainty, if it has one.
    fn evaluator(&self) -> Option<Result<Evaluator, crate::model::uncertainty::UncertaintyError>> {
        let phi0 = Basis::new(self.basis, self.degree).at_zero();
        self.uncertainty
            .as_ref()
            .map(|u| Evaluator::new(u, self.zones.len(), phi0))
    }

    /// A model ready to evaluate.
    pub fn compile(&self) -> CompiledModel {
        CompiledModel {
            basis: Basis::new(self.basis, self.degree),
            frame: self.constants.frame.as_ref().map(RigidMotion::parts),
            // a model that fails `check` here was built in code, not read: it has no usable
            // uncertainty
            uncertainty: self.evaluator().and_then(Result::ok),
            reach: None,
            sensors: self.sensor_terms.as_ref().map(|t| t.compile()),
            model: self.clone(),
        }
    }
}

/// The result of correcting one pose.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Corrected {
    pub p: Vec3,
    pub q: Quat,
    pub zone: usize,
    /// Outside the calibration data's box of its zone.
    pub outside_box: bool,
    /// No calibration sensor position within the extrapolation distance.
    pub extrapolated: bool,
    /// False when `|f_q| >= 1`: no corrected pose (`p`, `q` are the measured ones).
    pub ok: bool,
}

/// A model with its basis, for fast evaluation.
#[derive(Clone, Debug, PartialEq)]
pub struct CompiledModel {
    pub basis: Basis,
    /// `constants.frame`, parsed.
    pub frame: Option<(Quat, Vec3)>,
    /// `uncertainty`, ready to evaluate.
    pub uncertainty: Option<Evaluator>,
    /// The calibration coverage dilated by the apply's extrapolation distance
    /// ([`CompiledModel::with_reach`]); none: `extrapolated` is `outside_box`.
    pub reach: Option<std::sync::Arc<Reach>>,
    /// `sensor_terms`, by station.
    pub sensors: Option<crate::model::sensors::CompiledTerms>,
    pub model: Model,
}

impl CompiledModel {
    /// The model with its coverage dilated by `extrapolation_mm` (a model without an
    /// uncertainty keeps `extrapolated = outside_box`).
    pub fn with_reach(mut self, extrapolation_mm: f64) -> Result<CompiledModel, UncertaintyError> {
        self.reach = match &self.model.uncertainty {
            Some(u) => Some(u.coverage.shared_reach(extrapolation_mm)?),
            None => None,
        };
        Ok(self)
    }

    /// Zone of a measured position.
    pub fn zone(&self, p: &Vec3) -> usize {
        let r = p.norm();
        self.model.boundaries_mm.partition_point(|&b| b <= r)
    }

    /// `(f_p, f_q)` of zone `z` at `p`; `phi` is scratch of the basis' length.
    #[inline]
    pub fn fields(&self, z: usize, p: &Vec3, phi: &mut [f64]) -> (Vec3, Vec3) {
        let zone = &self.model.zones[z];
        let u = [
            (p.x - zone.centre_mm[0]) / zone.scale_mm[0],
            (p.y - zone.centre_mm[1]) / zone.scale_mm[1],
            (p.z - zone.centre_mm[2]) / zone.scale_mm[2],
        ];
        self.basis.eval(u, phi);
        // the six sums in one pass over the basis values, each in term order (as `Sum`,
        // from −0.0)
        let (p, o) = (&zone.position, &zone.orientation);
        let n = phi.len();
        let cols = [&p.x[..n], &p.y[..n], &p.z[..n], &o.x[..n], &o.y[..n], &o.z[..n]];
        let mut acc = [-0.0f64; 6];
        for (t, f) in phi.iter().enumerate() {
            for k in 0..6 {
                acc[k] += cols[k][t] * f;
            }
        }
        (Vec3::new(acc[0], acc[1], acc[2]), Vec3::new(acc[3], acc[4], acc[5]))
    }

    /// `(f_p, f_q)` at `p`, blended near boundaries; and the zone.
    pub fn fields_at(&self, p: &Vec3, phi: &mut [f64]) -> (Vec3, Vec3, usize) {
        let z = self.zone(p);
        let (fp, fq) = self.fields(z, p, phi);
        let half = self.model.blend_mm / 2.0;
        if half > 0.0 {
            let r = p.norm();
            // the nearest boundary, below (z - 1 | z) or above (z | z + 1)
            for (k, &b) in self.model.boundaries_mm.iter().enumerate() {
                if (r - b).abs() < half {
                    let w = (r - (b - half)) / (2.0 * half); // 0 at the inner edge, 1 at the outer
                    let (fpa, fqa) = self.fields(k, p, phi);
                    let (fpb, fqb) = self.fields(k + 1, p, phi);
                    return (fpa * (1.0 - w) + fpb * w, fqa * (1.0 - w) + fqb * w, z);
                }
            }
        }
        (fp, fq, z)
    }

    /// What the uncertainty needs of a measured position `p` of zone `z` (the fields'
    /// derivatives, into `w`; `phi` scratch of the basis' length); false when the model
    /// has no covariance. The blending band is not propagated: the zone's own field's
    /// uncertainty is used.
    pub fn sensor(&self, z: usize, p: &Vec3, phi: &mut [f64], w: &mut Sensor) -> bool {
        let Some(ev) = self.uncertainty.as_ref().filter(|e| e.has_covariance()) else {
            return false;
        };
        let zone = &self.model.zones[z];
        let u = [0, 1, 2].map(|a| (p[a] - zone.centre_mm[a]) / zone.scale_mm[a]);
        self.basis.eval(u, phi);
        ev.sensor(z, phi, w)
    }

    /// The 95 % bounds of the correction's own error at a measured position (position mm,
    /// rotation degrees; NaN without a covariance), widened by its distance to the
    /// calibration data.
    pub fn record_bounds(&self, z: usize, p: &Vec3, phi: &mut [f64], w: &mut Sensor) -> (f64, f64) {
        match self.sensor(z, p, phi, w) {
            true => {
                let ev = self.uncertainty.as_ref().expect("a covariance");
                ev.record(w, ev.widening_at(p))
            }
            false => (f64::NAN, f64::NAN),
        }
    }

    /// Corrects a measured pose by the fields alone (no station: no sensor terms).
    #[inline]
    pub fn correct(&self, p: &Vec3, q: &Quat, phi: &mut [f64]) -> Corrected {
        self.correct_station(None, p, q, phi)
    }

    /// Corrects a measured pose of `station` (its sensor terms, if any, with the fields).
    #[inline]
    pub fn correct_station(&self, station: Option<u8>, p: &Vec3, q: &Quat, phi: &mut [f64]) -> Corrected {
        self.correct_with(station, p, q, self.fields_at(p, phi))
    }

    /// [`Self::correct_station`] given the fields at `p` as [`Self::fields_at`] gives them
    /// ([`Self::correct_each`] computes them for many poses at once).
    #[inline]
    pub fn correct_with(&self, station: Option<u8>, p: &Vec3, q: &Quat, fields: (Vec3, Vec3, usize)) -> Corrected {
        let (mut fp, mut v, zone) = fields;
        if let Some((dp, dv)) = station.and_then(|s| self.sensors.as_ref()?.at(s, p, q)) {
            fp += dp;
            v += dv;
        }
        let zb = &self.model.zones[zone];
        let outside_box = (0..3).any(|a| p[a] < zb.box_min_mm[a] || p[a] > zb.box_max_mm[a]);
        let extrapolated = self.reach.as_ref().map_or(outside_box, |r| r.extrapolated(p));
        match self.corrected_by(p, q, &fp, &v) {
            None => Corrected {
                p: *p,
                q: *q,
                zone,
                outside_box,
                extrapolated,
                ok: false,
            },
            Some((p, q)) => Corrected {
                p,
                q,
                zone,
                outside_box,
                extrapolated,
                ok: true,
            },
        }
    }

    /// A measured pose corrected by the fields `(f_p, f_q)` (and moved by the constants'
    /// frame); none when `|f_q| >= 1`.
    #[inline]
    pub fn corrected_by(&self, p: &Vec3, q: &Quat, fp: &Vec3, v: &Vec3) -> Option<(Vec3, Quat)> {
        let n2 = v.norm_squared();
        if n2.is_nan() || n2 >= 1.0 {
            return None;
        }
        let qe = nalgebra::UnitQuaternion::new_unchecked(nalgebra::Quaternion::new((1.0 - n2).sqrt(), v.x, v.y, v.z));
        let (p, q) = match &self.frame {
            None => (p + fp, qe * q),
            Some((r, t)) => (r * (p + fp) + t, r * qe * q),
        };
        Some((p, canonical(q)))
    }
}

/// The JSON Schema of model files (draft 7).
pub fn model_schema() -> serde_json::Value {
    let schema = schemars::generate::SchemaSettings::draft07()
        .into_generator()
        .into_root_schema_for::<Model>();
    serde_json::to_value(schema).expect("serialisable")
}

#[cfg(test)]
#[path = "file_tests.rs"]
pub(crate) mod tests;
