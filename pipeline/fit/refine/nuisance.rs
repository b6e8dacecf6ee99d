//! The nuisance field (`fit::refine`'s docs): the stations and the sensor terms estimated
//! with a field of higher degree than the study's, on every n-th calibration frame, then
//! held while the study's field is fitted.

use crate::common::object::Object;
use crate::fit::config::FitParams;
use crate::fit::data::{FitData, FitError, Fitted, SensorFit};
use crate::fit::prepare::{self, Block, Prepared, frame_count_rule, prepare};
use crate::model::file::NuisanceReport;

use super::sensors::Terms;
use super::{RefinedObject, joint};

/// What the nuisance fit (module docs, "The nuisance field") leaves for the study's:
/// the stations and terms to hold, and what the model reports of them.
pub(super) struct Held {
    pub(super) object: Object,
    pub(super) terms: [Terms; 2],
    /// The stations are among the held (`refine_object`).
    pub(super) stations: bool,
    /// Per stage, the nuisance fit's fold-out changes of its extra columns (per block, per
    /// fold: `Finished::station_folds`).
    pub(super) folds: [Vec<Vec<Vec<f64>>>; 2],
    pub(super) refined: Option<RefinedObject>,
    pub(super) sensor_terms: Option<SensorFit>,
    /// The fit that estimated them: its degree and frames (`joint` reports its own, with
    /// stride 1; [`fit`] then says which of the study's frames it had).
    pub(super) report: NuisanceReport,
}

/// Fits the fields jointly with the object's stations (`refine_object`), the sensor terms
/// (`sensor_terms`) or both (see the module's docs): estimated with the nuisance field,
/// then held while the study's field is fitted, when the nuisance field's degree is
/// higher than the study's.
pub(crate) fn fit(
    object: &Object,
    data: &FitData,
    params: &FitParams,
    prep: Prepared,
    blocks: &[Block],
    warnings: Vec<String>,
) -> Result<Fitted, FitError> {
    if params.refine_object && prep.k < 3 {
        return Err(FitError::RefineNeedsStations { stations: prep.k });
    }
    let degree = params.nuisance_field_degree();
    if degree == params.degree {
        return joint(object, data, params, prep, blocks, warnings, None).map(|(f, _)| f);
    }
    let stride = data.frames().div_ceil(params.nuisance_frames).max(1);
    let sub = data.every(stride);
    let nuisance = FitParams {
        degree,
        ..params.clone()
    };
    let report = NuisanceReport {
        degree,
        frames: sub.frames(),
        stride,
    };
    let wrap = |e: FitError| FitError::Nuisance {
        what: params.extra_parameters(),
        degree,
        frames: report.frames,
        source: Box::new(e),
    };
    let held = (|| {
        let prep_n = prepare(object, &sub, &nuisance)?;
        let blocks_n = prepare::blocks(&prep_n, &nuisance)?;
        frame_count_rule(&prep_n, &blocks_n, &nuisance)?;
        if blocks_n.len() != blocks.len() {
            return Err(FitError::Numerical(
                "the nuisance fit's blocks are not the study's".into(),
            ));
        }
        joint(object, &sub, &nuisance, prep_n, &blocks_n, Vec::new(), None).map(|(_, h)| h)
    })()
    // a refusal for the motion the calibration lacks is the data's, whatever the field
    .map_err(|e| match e {
        FitError::ObjectInseparable { .. } => e,
        e => wrap(e),
    })?;
    let held = Held { report, ..held };
    joint(object, data, params, prep, blocks, warnings, Some(held)).map(|(f, _)| f)
}
