//! How a model's constants are fixed (METHOD.md 5.4): pair data cannot see a global rigid
//! motion of the corrected data, so the fit fixes both fields to zero at the
//! normalisation centre and a reference then moves the corrected poses rigidly — the
//! optical truth of the calibration sessions (`constants.method: truth`) or a station's
//! known pose over a time window (`fit.reference_pose`, which wins when given). The
//! direct fit fits its constants against the truth. The model file says which
//! (`constants.method`, `constants.detail`, `constants.frame`).

use crate::common::geometry::{Vec3, angle_deg, canonical, quat_from_fastrak_euler_deg};
use crate::common::object::{MissingStation, Object};
use crate::common::zones::Straddling;
use crate::config::variants::Variant;
use crate::config::{study::Session, study::Study};
use crate::fit::config::FitParams;
use crate::fit::config::RawReferencePose;
use crate::io::error::IoError;
use crate::model::basis::BasisKind;
use crate::model::file::{Constants, Model, RigidMotion};
use crate::truth::registration::{Registration, register};
use crate::workspace::Workspace;

/// Why the constants cannot be fixed from the reference given.
#[derive(Debug, thiserror::Error)]
pub enum ConstantsError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Stations(#[from] MissingStation),
    #[error(
        "{positions} corrected calibration sensor positions have an optical truth: too few to fix the constants from it"
    )]
    TooFewTruths { positions: usize },
    #[error("stages.fit.reference_pose.session: the study has no session `{session}`")]
    NoSession { session: String },
    #[error("stages.fit.reference_pose.station: session {session} has no station {station} (it has {stations:?})")]
    NoStation {
        session: String,
        station: u8,
        stations: Vec<u8>,
    },
    #[error(
        "stages.fit.reference_pose: no corrected record of station {station} in [{from_s}, {to_s}] s of session {session} (its records span {first:.2} to {last:.2} s)"
    )]
    EmptyWindow {
        station: u8,
        from_s: f64,
        to_s: f64,
        session: String,
        first: f64,
        last: f64,
    },
}

/// The fit's own constants: both fields zero at the normalisation centre (METHOD.md 5.4).
pub fn zero_at_centre(params: &FitParams) -> Constants {
    let zero_note = match params.basis {
        BasisKind::Monomial => "the constant term is dropped",
        BasisKind::Legendre => {
            "the constant coefficient is set to -sum_t c_t phi_t(0), as even Legendre products are not zero there"
        }
    };
    Constants {
        method: "zero_at_centre".into(),
        detail: format!(
            "Pair data cannot see a global rigid motion of the corrected data (METHOD.md 5.4). Both fields are zero at the normalisation centre of {} ({zero_note}){}; relative metrics do not depend on this choice.",
            if params.straddling == Straddling::Drop || params.zones.count() == 1 {
                "each zone"
            } else {
                "zone 0; the other zones' constants are fitted from the straddling pairs"
            },
            ", fixed before the position stage"
        ),
        frame: None,
    }
}

/// The direct fit's constants: fitted with the other coefficients.
pub fn direct() -> Constants {
    Constants {
        method: "direct".into(),
        detail: "Fitted with the other coefficients against the optical truth, registered onto the transmitter frame from measured poses near the transmitter (the ingest's truth.json): a misregistration is absorbed by the constants and linear terms.".into(),
        frame: None,
    }
}

/// Constants from the optical truth of the calibration sessions: the rigid motion that
/// takes `model`'s corrected calibration poses onto their registered truth (positions of
/// every sensor of the fitted frames, trimmed).
pub fn from_truth(
    ws: &Workspace,
    variant: &Variant,
    sessions: &[&Session],
    object: &Object,
    model: &Model,
) -> Result<Constants, ConstantsError> {
    let compiled = model.compile();
    let (mut from, mut to) = (Vec::new(), Vec::new());
    for s in sessions {
        let aligned = ws.aligned_all(s, variant.stages.align)?;
        let frames = &aligned.0;
        let fates = ws.selection_all(&variant.name, s)?;
        let map = object.station_map(&frames.stations)?;
        let truth = ws.sensor_truth(s, object, frames)?;
        let reg = Registration::from_ingest(&truth.ingest);
        let (corrected, ok) = crate::apply::correct::correct_frames(&compiled, frames);
        for f in (0..frames.len()).filter(|&f| fates[f].is_none() && ok[f]) {
            let Some(t) = &truth.poses[f] else { continue };
            for (st, &i) in map.iter().enumerate() {
                from.push(corrected.p[i][f]);
                to.push(reg.map(&t[st].0, &t[st].1).0);
            }
        }
    }
    let g = register(&from, &to).ok_or(ConstantsError::TooFewTruths { positions: from.len() })?;
    let (r, t) = (g.rotation(), Vec3::from(g.translation_mm));
    Ok(Constants {
        method: "truth".into(),
        detail: format!(
            "Fixed from the optical truth of the calibration sessions: the fit's constants (fields zero at the normalisation centre) were followed by the rigid motion that takes the corrected poses of the {} calibration sensor positions onto their truth, registered from measured poses near the transmitter ({} left out by the trimming; residual {:.2} mm RMS); it rotates by {:.3} deg.",
            g.used + g.trimmed,
            g.trimmed,
            g.residual_mm,
            angle_deg(&r)
        ),
        frame: Some(RigidMotion::new(&r, &t)),
    })
}

/// Constants from a station's known pose over a time window (`fit.reference_pose`): the
/// rigid motion taking the station's mean corrected pose in the window onto the known one.
pub fn from_reference(
    study: &Study,
    ws: &Workspace,
    model: &Model,
    rp: &RawReferencePose,
) -> Result<Constants, ConstantsError> {
    let session = study
        .sessions
        .iter()
        .find(|s| s.id == rp.session)
        .ok_or_else(|| ConstantsError::NoSession {
            session: rp.session.clone(),
        })?;
    let frames = ws.frames(session)?;
    let k = frames
        .station_index(rp.station)
        .ok_or_else(|| ConstantsError::NoStation {
            session: session.id.clone(),
            station: rp.station,
            stations: frames.stations.clone(),
        })?;
    let compiled = model.compile();
    let mut phi = vec![0.0; compiled.basis.len()];
    let (mut ps, mut qs) = (Vec::new(), Vec::new());
    for f in 0..frames.len() {
        let t = frames.record_time[k][f];
        if t < rp.from_s || t > rp.to_s {
            continue;
        }
        let c = compiled.correct_station(Some(frames.stations[k]), &frames.p[k][f], &frames.q[k][f], &mut phi);
        if c.ok {
            ps.push(c.p);
            qs.push(c.q);
        }
    }
    if ps.is_empty() {
        return Err(ConstantsError::EmptyWindow {
            station: rp.station,
            from_s: rp.from_s,
            to_s: rp.to_s,
            session: session.id.clone(),
            first: frames.record_time[k].first().copied().unwrap_or(f64::NAN),
            last: frames.record_time[k].last().copied().unwrap_or(f64::NAN),
        });
    }
    let n = ps.len() as f64;
    let mean_p = ps.iter().sum::<Vec3>() / n;
    let spread = (ps.iter().map(|p| (p - mean_p).norm_squared()).sum::<f64>() / n).sqrt();
    // the chordal mean of the orientations (signs aligned with the first)
    let mut acc = nalgebra::Vector4::zeros();
    for q in &qs {
        acc += if q.coords.dot(&qs[0].coords) < 0.0 {
            -q.coords
        } else {
            q.coords
        };
    }
    let mean_q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::from(acc));
    let known_q = quat_from_fastrak_euler_deg(rp.euler_deg[0], rp.euler_deg[1], rp.euler_deg[2]);
    let r = canonical(known_q * mean_q.inverse());
    let t = Vec3::from(rp.position_mm) - r * mean_p;
    Ok(Constants {
        method: "reference_pose".into(),
        detail: format!(
            "Fixed from the known pose of station {} of session {} over {}–{} s ({} records, positions within {spread:.2} mm RMS of their mean): after the polynomials (fields zero at the normalisation centre), the rigid motion taking that station's mean corrected pose onto the known one (rotation {:.3} deg).",
            rp.station,
            session.id,
            rp.from_s,
            rp.to_s,
            ps.len(),
            angle_deg(&r)
        ),
        frame: Some(RigidMotion::new(&r, &t)),
    })
}
