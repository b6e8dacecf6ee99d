//! The fit task: a variant's calibration sessions → `model.json` (path in
//! [`crate::layout`]). Gathers the kept calibration frames ([`calibration`]), chooses the
//! degree and ridge when asked ([`crate::fit::select`]), fits ([`crate::fit::solve`]),
//! fixes the constants ([`constants`]) and writes the model file.
//!
//! [`calibration`]: crate::fit::calibration
//! [`constants`]: crate::fit::constants

use crate::config::study::NoObject;

use crate::common::object::Object;
use crate::config::variants::Variant;
use crate::config::{study::Session, study::Study};
use crate::fit::calibration::{self, Calibration, CalibrationError};
use crate::fit::config::FitParams;
use crate::fit::config::Method;
use crate::fit::constants::{self, ConstantsError};
use crate::fit::data::{FitError, Fitted};
use crate::fit::prepare::FOLDS;
use crate::fit::solve;
use crate::fit::uncertainty::{coverage, noise_model, widening};
use crate::io::error::IoError;
use crate::io::json::write_json;
use crate::layout;
use crate::model::coverage::Coverage;
use crate::model::file::{FitReport, Model, Provenance, RidgeReport, SelectionReport};
use crate::model::uncertainty::{CONFIDENCE, Plane, Uncertainty, Volume, Widening};
use crate::workspace::Workspace;

/// Version of the fit stage's output (7: the nuisance field of `refine_object` and
/// `sensor_terms`, and the direct fit's clocks and registrations refined, `fit::direct`).
pub const STAGE_VERSION: u32 = 7;

/// What the fit task produced.
#[derive(Clone, Debug, PartialEq)]
pub struct FitOutcome {
    /// What the residuals below are of: `pair` (object-only fits) or `truth` (direct).
    pub residuals: &'static str,
    pub frames: usize,
    pub orientation_rms: (f64, f64),
    pub position_rms: (f64, f64),
    pub warnings: Vec<String>,
}

/// Why a variant's model could not be fitted.
#[derive(Debug, thiserror::Error)]
pub enum FitTaskError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    NoObject(#[from] NoObject),
    #[error(transparent)]
    Calibration(#[from] CalibrationError),
    #[error("fit: {0}")]
    Fit(#[from] FitError),
    #[error(transparent)]
    Constants(#[from] ConstantsError),
}

/// Fits a variant's model from its calibration sessions (those whose filter task
/// succeeded); `missing` names those that failed before it, for the model's warnings.
pub fn run(
    study: &Study,
    variant: &Variant,
    sessions: &[&Session],
    missing: &[String],
    ws: &Workspace,
) -> Result<FitOutcome, FitTaskError> {
    let object = study.object()?;
    let direct = variant.stages.fit.method == Method::Direct;
    let mut cal = calibration::gather(ws, variant, sessions, object, direct)?;
    let (params, selection) = match &variant.stages.select {
        Some(sp) => {
            let (p, r) = crate::fit::select::select(object, &cal.data, &variant.stages.fit, sp)?;
            (p, Some(r))
        }
        None => (variant.stages.fit.clone(), None),
    };
    // the calibration's coverage depends on its positions alone: made on the other core
    // while the fit's one-thread parts (its preparation, the chain of its QR and of its
    // `Qᵀb`) leave it idle
    let (fitted, cover) = if direct {
        let fitted = crate::fit::direct::fit(object, &mut cal, &params)?;
        (fitted, coverage(&cal.data))
    } else {
        let (fitted, cover) = rayon::join(|| solve::fit(object, &cal.data, &params), || coverage(&cal.data));
        (fitted?, cover)
    };
    let mut warnings = fitted.warnings.clone();
    for m in missing {
        warnings.push(format!(
            "calibration session {m} failed before the fit and was not used"
        ));
    }
    let fit = Fit {
        params,
        fitted,
        selection,
        warnings,
    };
    let mut bare = Model::bare(&fit.params.shape(), fit.fitted.zones.clone());
    bare.blend_mm = variant.stages.apply.blend_mm;
    bare.sensor_terms = fit.fitted.sensor_terms.as_ref().map(|t| t.to_file(object));
    // the pair errors after correction are measured against the refined object, if any
    let refined = fit.fitted.refined.as_ref().map(|r| r.object.clone());
    let geometry = refined.as_ref().unwrap_or(object);
    let uncertainty = uncertainty_of(geometry, &bare, &cal, calibration_volume(variant), &fit.fitted, cover);
    let mut model = assemble(study, variant, sessions, cal, &fit);
    model.uncertainty = uncertainty;
    model.sensor_terms = bare.sensor_terms.clone();
    model.object_refined = fit
        .fitted
        .refined
        .as_ref()
        .map(|r| crate::model::object::ObjectRefined::of(r, object));
    let Fit { fitted, warnings, .. } = fit;
    if let (false, Some(rp)) = (direct, &variant.stages.reference_pose) {
        model.constants = constants::from_reference(study, ws, &model, rp)?;
    } else if !direct && !sessions.is_empty() && sessions.iter().all(|s| ws.has_truth(s)) {
        model.constants = constants::from_truth(ws, variant, sessions, geometry, &model)?;
    }
    write_json(&layout::model(ws.out(), &variant.name), &model)?;
    Ok(FitOutcome {
        residuals: if direct { "truth" } else { "pair" },
        frames: fitted.frames,
        orientation_rms: (fitted.orientation.rms_before, fitted.orientation.rms_after),
        position_rms: (fitted.position.rms_before, fitted.position.rms_after),
        warnings,
    })
}

/// What the model knows of its own error (`crate::model::uncertainty`), from the fit's
/// covariance, the calibration's own pair errors after correction and its positions.
/// A direct fit has no covariance (its bounds are null) but its noise and coverage.
fn uncertainty_of(
    object: &Object,
    model: &Model,
    cal: &Calibration,
    volume: Option<Volume>,
    fitted: &Fitted,
    coverage: Coverage,
) -> Option<Uncertainty> {
    let data = &cal.data;
    let (cov, method) = match fitted.covariance.clone() {
        Some(c) => (c, UNCERTAINTY_METHOD),
        None => (
            Default::default(),
            "Direct fit: no covariance (the bounds are null); the noise and the coverage only.",
        ),
    };
    let noise = noise_model(object, data, &model.compile());
    let mut u = Uncertainty {
        method: method.into(),
        confidence: CONFIDENCE,
        folds: FOLDS,
        orientation: cov.orientation.clone(),
        position: cov.position.clone(),
        noise,
        coverage,
        widening: Widening::none(),
    };
    let mut unwidened = model.clone();
    unwidened.uncertainty = Some(u.clone());
    u.widening = widening(object, data, &cal.beyond, volume, &unwidened.compile(), &cov);
    Some(u)
}

/// The volume the calibration was filtered to (none without volume filters).
fn calibration_volume(variant: &Variant) -> Option<Volume> {
    let f = &variant.stages.filter_calibration;
    (f.max_radius_mm.is_some() || f.half_space.is_some()).then(|| Volume {
        max_radius_mm: f.max_radius_mm,
        half_space: f.half_space.map(|h| Plane {
            normal: h.normal,
            offset_mm: h.offset_mm,
        }),
    })
}

/// What `uncertainty.method` says.
const UNCERTAINTY_METHOD: &str = "Grouped jackknife of each field's coefficients over folds of consecutive calibration frames: leaving fold f out moves the solution by -(G - H_f)^-1 g_f (G the design's Gram matrix with the ridge, H_f and g_f the fold's Gram matrix and scores at the residuals), and Cov = (F-1)/F sum_f of their outer products; propagated to a pose through the basis, relative to the gauge (fields zero at the reference zone's centre). Pair bounds add, in quadrature, the calibration's own 95% pair errors after correction by distance of the pair midpoint from the transmitter. Beyond the data the correction term widens by factors measured on held-out folds (within the calibration's volume) and on the calibration frames its volume filters dropped (beyond it). Bounds are 95%.";

/// A fit's result: the parameters used (chosen by selection, if any), the fitted zones and
/// diagnostics, the selection's report and the warnings.
struct Fit {
    params: FitParams,
    fitted: Fitted,
    selection: Option<SelectionReport>,
    warnings: Vec<String>,
}

/// The model file of a fit, its constants as the fit left them.
fn assemble(study: &Study, variant: &Variant, sessions: &[&Session], cal: Calibration, fit: &Fit) -> Model {
    let Fit {
        params,
        fitted,
        selection,
        warnings,
    } = fit;
    let direct = params.method == Method::Direct;
    let config = serde_json::json!({
        "stage": "fit",
        "variant": variant.name,
        "pairs": variant.raw.pairs,
        "filter": variant.raw.filter.calibration,
        "partition": variant.raw.partition,
        "fit": variant.raw.fit,
        "blend_mm": variant.raw.apply.blend_mm,
        "object": study.raw.object,
        "sessions": cal.sources.iter().map(|p| (&p.id, &p.blake3)).collect::<Vec<_>>(),
    });
    Model {
        blend_mm: variant.stages.apply.blend_mm,
        constants: if direct {
            constants::direct()
        } else {
            constants::zero_at_centre(params)
        },
        fit: FitReport {
            method: params.method.name().into(),
            solver: format!("{:?}", params.solver).to_lowercase(),
            ridge: params.ridge.map(|r| RidgeReport {
                position: r.position,
                orientation: r.orientation,
                degree_weighted: r.degree_weighted,
            }),
            huber_k: params.huber_k,
            frames: fitted.frames,
            pairs: fitted.pairs,
            orientation: fitted.orientation.clone(),
            position: fitted.position.clone(),
            warnings: warnings.clone(),
            selection: selection.clone(),
            nuisance: fitted.nuisance.clone(),
        },
        tracker: sessions
            .first()
            .map(|s| crate::apply::correct::tracker_info(&s.tracker))
            .unwrap_or_default(),
        provenance: Provenance {
            study: study.name.clone(),
            config_hash: crate::common::provenance::config_hash(&config),
            variant: variant.name.clone(),
            tool_version: crate::common::provenance::TOOL_VERSION.into(),
            calibration_sessions: cal.sources,
        },
        ..Model::bare(&params.shape(), fitted.zones.clone())
    }
}
