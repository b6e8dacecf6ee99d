//! The fit stage's keys (`stages.fit`): as written, and validated.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::common::zones::{Straddling, Zones};
use crate::config::problem::{Findings, Problem, YamlPath};
use crate::model::basis::BasisKind;
use crate::model::file::Shape;

/// Which rows the fit uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// Exact differences `φ(u_j) − φ(u_i)` (the default).
    Difference,
    /// The thesis' midpoint gradients `∇φ(u_m) · (u_j − u_i)`, iterated.
    Gradient,
    /// The prior work's fit of the errors against an optical truth, sensor by sensor
    /// (Ikits et al. 2001, METHOD.md section 8): needs calibration sessions with an
    /// optical recording; for comparison with the object-only methods.
    Direct,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Method::Difference => "difference",
            Method::Gradient => "gradient",
            Method::Direct => "direct",
        }
    }
}

/// How the least-squares problems are solved.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum Solver {
    /// Householder QR.
    Qr,
    /// Singular value decomposition.
    Svd,
}

/// Ridge regularisation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ridge {
    /// λ_p, for the position coefficients (mm²).
    pub position: f64,
    /// λ_q, for the orientation coefficients (quaternion units²).
    pub orientation: f64,
    /// Weight each coefficient by its term's degree squared.
    pub degree_weighted: bool,
}

/// Parameters of the fit.
#[derive(Clone, Debug, PartialEq)]
pub struct FitParams {
    pub basis: BasisKind,
    pub degree: usize,
    pub method: Method,
    pub solver: Solver,
    pub ridge: Option<Ridge>,
    /// Huber threshold in median pair residuals, if robust.
    pub huber_k: Option<f64>,
    pub max_iterations: usize,
    pub tolerance: f64,
    pub zones: Zones,
    pub straddling: Straddling,
    /// Estimate the object's station poses jointly with the fields (`fit::refine`).
    pub refine_object: bool,
    /// Estimate each station's receiver coil errors with the fields (`fit::refine::sensors`).
    pub sensor_terms: bool,
    /// The degree of the field the stations and the sensor terms are estimated with
    /// (`fit::refine`, "The nuisance field"); the fit's own degree when that is higher.
    pub nuisance_degree: usize,
    /// At most this many calibration frames (every n-th) for that estimate.
    pub nuisance_frames: usize,
}

impl FitParams {
    /// The defaults of METHOD.md: degree 4, difference rows, QR, no ridge, no robust loss,
    /// 30 iterations, tolerance 1e-6, one zone.
    pub fn default_for(degree: usize) -> FitParams {
        FitParams {
            basis: BasisKind::Legendre,
            degree,
            method: Method::Difference,
            solver: Solver::Qr,
            ridge: None,
            huber_k: None,
            max_iterations: 30,
            tolerance: 1e-6,
            zones: Zones::one(),
            straddling: Straddling::Joint,
            refine_object: false,
            sensor_terms: false,
            nuisance_degree: DEFAULT_NUISANCE_DEGREE,
            nuisance_frames: DEFAULT_NUISANCE_FRAMES,
        }
    }

    /// The degree the stations and the sensor terms are estimated with: the nuisance
    /// field's, or the fit's own when that is higher.
    pub fn nuisance_field_degree(&self) -> usize {
        self.nuisance_degree.max(self.degree)
    }

    /// What `refine_object` and `sensor_terms` add to the fields, in words.
    pub fn extra_parameters(&self) -> &'static str {
        match (self.refine_object, self.sensor_terms) {
            (true, true) => "the stations and sensor terms",
            (true, false) => "the stations",
            (false, true) => "the sensor terms",
            (false, false) => "nothing",
        }
    }

    /// The model's shape these parameters fit.
    pub fn shape(&self) -> Shape<'_> {
        Shape {
            basis: self.basis,
            degree: self.degree,
            zones: &self.zones,
            straddling: self.straddling,
            method: self.method.name(),
        }
    }
}

/// What to choose from.
#[derive(Clone, Debug, PartialEq)]
pub struct SelectParams {
    pub degrees: Vec<usize>,
    /// `None`: no ridge.
    pub ridges: Vec<Option<Ridge>>,
    /// `fit.sensor_terms` candidates (the variant's own when not asked).
    pub sensor_terms: Vec<bool>,
    pub folds: usize,
}

/// Robust loss of the fit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RawRobust {
    /// Ordinary least squares.
    None,
    /// Huber loss by iteratively reweighted least squares.
    Huber,
}

/// Parameters of the fit (METHOD.md section 5).
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawFit {
    /// `legendre` (products of Legendre polynomials, well conditioned) or `monomial`.
    #[serde(default = "default_basis")]
    pub basis: BasisKind,
    /// Total degree of the polynomials, 1 to 6 (thesis: 4, 35 terms).
    #[serde(default = "default_degree")]
    pub degree: usize,
    /// `difference` (exact rows) or `gradient` (the thesis' midpoint form, iterated).
    #[serde(default = "default_method")]
    pub method: Method,
    /// `qr` or `svd`.
    #[serde(default = "default_solver")]
    pub solver: Solver,
    /// Ridge regularisation of the non-constant coefficients.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ridge: Option<RawRidge>,
    /// `none` or `huber`.
    #[serde(default = "default_robust")]
    pub robust: RawRobust,
    /// Huber threshold, in median pair residuals.
    #[serde(default = "default_huber_k")]
    pub huber_k: f64,
    /// Iteration limit (Gauss–Newton, gradient iterations, IRLS).
    #[serde(default = "default_iterations")]
    pub max_iterations: usize,
    /// Stop when the objective's relative decrease falls below this.
    #[serde(default = "default_tolerance")]
    pub tolerance: f64,
    /// Choose the degree and the ridge by cross-validation on the calibration frames
    /// (contiguous blocks in recording order); `degree` and `ridge` above are then ignored.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub select: Option<RawSelect>,
    /// Fix the constants (METHOD.md 5.4) from a known pose of one station over a time
    /// window (the object or a sensor held in a fixture): the corrected poses are moved by
    /// the rigid motion that takes that station's mean corrected pose onto the known one.
    /// Without it, constants come from the optical truth when every calibration session
    /// has one, else both fields are zero at the normalisation centre.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference_pose: Option<RawReferencePose>,
    /// Estimate the object's station poses jointly with the fields (six parameters a
    /// station after the first; the first station's pose and the object's size are the
    /// gauge). The refined geometry is written to `model.json` as `object_refined`, and
    /// the pair errors after correction are measured against it.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub refine_object: bool,
    /// Estimate each station's receiver coil errors (the six components of its symmetric
    /// part, `model::receiver`) jointly with the fields: errors that depend on the
    /// sensor's orientation, not only its position. Written to `model.json` as
    /// `sensor_terms`; apply corrects every record of a station with them.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub sensor_terms: bool,
    /// With `refine_object` or `sensor_terms`: the total degree (1 to 6) of the field the
    /// stations and the sensor terms are estimated with, before the study's field is
    /// fitted with them held. A field that cannot follow the distortion leaves a misfit
    /// that the extra parameters take up; estimated with a field that can, they do not.
    /// The fit's own degree when that is higher.
    #[serde(default = "default_nuisance_degree")]
    pub nuisance_degree: usize,
    /// The calibration frames that estimate uses, at most (every n-th frame, in recording
    /// order): its cost bounded whatever the calibration's length.
    #[serde(default = "default_nuisance_frames")]
    pub nuisance_frames: usize,
}

/// The nuisance field's degree by default: the highest this tool fits.
pub const DEFAULT_NUISANCE_DEGREE: usize = 6;
/// The nuisance estimate's frames by default, at most.
pub const DEFAULT_NUISANCE_FRAMES: usize = 4096;
fn default_nuisance_degree() -> usize {
    DEFAULT_NUISANCE_DEGREE
}
fn default_nuisance_frames() -> usize {
    DEFAULT_NUISANCE_FRAMES
}

/// A station's known pose over a time window of a session.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawReferencePose {
    /// The session's id.
    pub session: String,
    /// The station's number.
    pub station: u8,
    /// The window, tracker time (the records' time), s.
    pub from_s: f64,
    pub to_s: f64,
    /// The known position, transmitter frame, mm.
    pub position_mm: [f64; 3],
    /// The known orientation, FASTRAK Euler angles (azimuth, elevation, roll), degrees.
    pub euler_deg: [f64; 3],
}

/// Model selection by cross-validation.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawSelect {
    /// Candidate degrees (1 to 6).
    pub degrees: Vec<usize>,
    /// Candidate ridges; `none` for no ridge.
    #[serde(default = "no_ridge")]
    pub ridge: Vec<RawRidgeCandidate>,
    /// Number of folds (contiguous blocks), at least 2.
    #[serde(default = "five")]
    pub folds: usize,
    /// Candidate `sensor_terms` (e.g. `[false, true]`: whether the sensors' own terms pay,
    /// by the same folds); absent: the fit's own `sensor_terms` only.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sensor_terms: Option<Vec<bool>>,
}

/// A ridge candidate: `none`, or the weights.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(untagged)]
pub enum RawRidgeCandidate {
    /// The word `none`: no ridge.
    None(RawNone),
    Ridge(RawRidge),
}

/// The word `none`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RawNone {
    None,
}

fn no_ridge() -> Vec<RawRidgeCandidate> {
    vec![RawRidgeCandidate::None(RawNone::None)]
}

fn five() -> usize {
    5
}

fn default_basis() -> BasisKind {
    BasisKind::Legendre
}
fn default_degree() -> usize {
    4
}
fn default_method() -> Method {
    Method::Difference
}
fn default_solver() -> Solver {
    Solver::Qr
}
fn default_robust() -> RawRobust {
    RawRobust::None
}
fn default_huber_k() -> f64 {
    2.0
}
fn default_iterations() -> usize {
    30
}
fn default_tolerance() -> f64 {
    1e-6
}

impl Default for RawFit {
    fn default() -> Self {
        RawFit {
            basis: default_basis(),
            degree: default_degree(),
            method: default_method(),
            solver: default_solver(),
            ridge: None,
            robust: default_robust(),
            huber_k: default_huber_k(),
            max_iterations: default_iterations(),
            tolerance: default_tolerance(),
            reference_pose: None,
            select: None,
            refine_object: false,
            sensor_terms: false,
            nuisance_degree: default_nuisance_degree(),
            nuisance_frames: default_nuisance_frames(),
        }
    }
}

/// Ridge weights.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawRidge {
    /// λ_p for the position coefficients, mm².
    #[serde(default)]
    pub position: f64,
    /// λ_q for the orientation coefficients, quaternion units².
    #[serde(default)]
    pub orientation: f64,
    /// Penalise each coefficient by its term's degree squared (high orders damped first).
    #[serde(default)]
    pub degree_weighted: bool,
}

/// `stages.fit` validated (with the zones of `stages.partition`): the fit's parameters and
/// the model selection's; problems at `at`.
pub fn validate(
    rf: &RawFit,
    (zones, straddling): (Zones, Straddling),
    at: &YamlPath,
    f: &mut Findings,
) -> (FitParams, Option<SelectParams>) {
    let fi = at;
    if !(1..=6).contains(&rf.degree) {
        f.errors.push(
            Problem::error(fi.key("degree"), "unsupported degree")
                .found(rf.degree.to_string())
                .expected("1 to 6"),
        );
    }
    if let Some(r) = &rf.ridge {
        for (v, k) in [(r.position, "position"), (r.orientation, "orientation")] {
            if !(v.is_finite() && v >= 0.0) {
                f.errors.push(
                    Problem::error(fi.key("ridge").key(k), "ridge weights must be 0 or more").found(v.to_string()),
                );
            }
        }
    }
    if !(rf.huber_k.is_finite() && rf.huber_k > 0.0) {
        f.errors
            .push(Problem::error(fi.key("huber_k"), "must be positive").found(rf.huber_k.to_string()));
    }
    if !(1..=6).contains(&rf.nuisance_degree) {
        f.errors.push(
            Problem::error(fi.key("nuisance_degree"), "unsupported degree")
                .found(rf.nuisance_degree.to_string())
                .expected("1 to 6"),
        );
    }
    if rf.nuisance_frames < 100 {
        f.errors.push(
            Problem::error(
                fi.key("nuisance_frames"),
                "too few frames to estimate the stations and terms from",
            )
            .found(rf.nuisance_frames.to_string())
            .expected("100 or more"),
        );
    }
    if rf.max_iterations == 0 {
        f.errors
            .push(Problem::error(fi.key("max_iterations"), "must be at least 1"));
    }
    if !(rf.tolerance.is_finite() && rf.tolerance > 0.0) {
        f.errors
            .push(Problem::error(fi.key("tolerance"), "must be positive").found(rf.tolerance.to_string()));
    }
    let select = rf.select.as_ref().map(|sel| {
        let at = fi.key("select");
        if sel.degrees.is_empty() || sel.degrees.iter().any(|d| !(1..=6).contains(d)) {
            f.errors.push(
                Problem::error(at.key("degrees"), "candidate degrees must be 1 to 6, at least one")
                    .found(format!("{:?}", sel.degrees)),
            );
        }
        if sel.folds < 2 {
            f.errors
                .push(Problem::error(at.key("folds"), "at least 2 folds").found(sel.folds.to_string()));
        }
        if sel.sensor_terms.as_ref().is_some_and(|s| s.is_empty()) {
            f.errors.push(Problem::error(
                at.key("sensor_terms"),
                "at least one candidate (true or false)",
            ));
        }
        // the candidates are scored on held-out pairs of fits without the truth
        // (`fit::select`): the direct fit would have nothing to be scored by
        if rf.method == Method::Direct {
            f.errors.push(
                Problem::error(
                    at.clone(),
                    "cross-validation scores fits of the object's pairs, not of the optical truth: the direct fit cannot be selected by it",
                )
                .expected("no `select` with method: direct (set `degree`), or method: difference or gradient"),
            );
        }
        if sel.ridge.is_empty() {
            f.errors.push(Problem::error(
                at.key("ridge"),
                "at least one candidate (`none` for no ridge)",
            ));
        }
        SelectParams {
            degrees: sel.degrees.iter().map(|d| (*d).clamp(1, 6)).collect(),
            ridges: sel
                .ridge
                .iter()
                .map(|r| match r {
                    RawRidgeCandidate::None(_) => None,
                    RawRidgeCandidate::Ridge(r) => Some(Ridge {
                        position: r.position,
                        orientation: r.orientation,
                        degree_weighted: r.degree_weighted,
                    }),
                })
                .collect(),
            sensor_terms: sel.sensor_terms.clone().unwrap_or_else(|| vec![rf.sensor_terms]),
            folds: sel.folds,
        }
    });
    if let Some(rp) = &rf.reference_pose {
        let at = fi.key("reference_pose");
        if !(rp.from_s.is_finite() && rp.to_s.is_finite() && rp.from_s < rp.to_s) {
            f.errors.push(
                Problem::error(at.key("to_s"), "the window must end after it starts")
                    .found(format!("{} to {} s", rp.from_s, rp.to_s)),
            );
        }
        if rp.position_mm.iter().chain(&rp.euler_deg).any(|v| !v.is_finite()) {
            f.errors.push(Problem::error(at, "the pose must be finite numbers"));
        }
    }
    let params = FitParams {
        basis: rf.basis,
        degree: rf.degree.clamp(1, 6),
        method: rf.method,
        solver: rf.solver,
        ridge: rf.ridge.as_ref().map(|r| Ridge {
            position: r.position,
            orientation: r.orientation,
            degree_weighted: r.degree_weighted,
        }),
        huber_k: (rf.robust == RawRobust::Huber).then_some(rf.huber_k),
        max_iterations: rf.max_iterations,
        tolerance: rf.tolerance,
        zones,
        straddling,
        refine_object: rf.refine_object,
        sensor_terms: rf.sensor_terms,
        nuisance_degree: rf.nuisance_degree.clamp(1, 6),
        nuisance_frames: rf.nuisance_frames.max(100),
    };
    if rf.sensor_terms && rf.method == Method::Direct {
        f.errors.push(
            Problem::error(
                fi.key("sensor_terms"),
                "the direct fit corrects each pose against its optical truth without the sensors' own terms",
            )
            .expected("sensor_terms with method: difference or gradient"),
        );
    }
    if rf.refine_object && rf.method == Method::Direct {
        f.errors.push(
            Problem::error(
                fi.key("refine_object"),
                "the direct fit does not use the object's geometry",
            )
            .expected("refine_object with method: difference or gradient"),
        );
    }
    (params, select)
}
