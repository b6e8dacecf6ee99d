//! The absolute errors of a corrected session against its optical truth, before and after
//! correction → `absolute.parquet` and the variant's `truth.json` (see
//! [`crate::truth::absolute`] for the registrations: the truth before correction is
//! registered by the ingest's transform, after correction by one refined onto the
//! corrected poses, jointly with the clock offset: [`crate::truth::joint`]).

use crate::common::frameset::FrameSet;
use crate::common::geometry::{Quat, Vec3, angle_deg};
use crate::common::object::{MissingStation, Object};
use crate::common::provenance::Provenance;
use crate::config::study::Session;
use crate::config::variants::Variant;
use crate::io::error::IoError;
use crate::io::json::write_json;
use crate::io::parquet::{error::ParquetError, write::write_table};
use crate::layout;
use crate::truth::absolute::{self, AbsoluteError, TruthReport};
use crate::truth::registration::Registration;
use crate::workspace::Workspace;

/// Why the absolute errors could not be computed.
#[derive(Debug, thiserror::Error)]
pub enum TruthError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Write(#[from] ParquetError),
    #[error(transparent)]
    Stations(#[from] MissingStation),
    #[error("session {session}: {frames} corrected frames have an optical truth: too few to register it")]
    TooFew { session: String, frames: usize },
}

/// A session's frames as measured and corrected.
pub struct Corrected<'a> {
    /// Aligned frames, as measured.
    pub frames: &'a FrameSet,
    pub corrected: &'a FrameSet,
    /// Per frame: every sensor could be corrected.
    pub ok: &'a [bool],
}

/// Computes and writes the absolute errors of a corrected session.
pub fn absolute_errors(
    variant: &Variant,
    session: &Session,
    object: &Object,
    c: &Corrected,
    meta: &Provenance,
    ws: &Workspace,
) -> Result<TruthReport, TruthError> {
    let (frames, corrected, ok) = (c.frames, c.corrected, c.ok);
    let map = object.station_map(&frames.stations)?;
    // the track read once: the truth at the ingest's offset, then at the refined one
    let ingest = ws.ingest_truth(session)?;
    let track = ws.track(session)?;
    let truth_before = crate::truth::track::sensor_truth(object, &track, &frames.time_s, ingest.offset_s);
    let reg_before = Registration::from_ingest(&ingest);
    // the registration and the clock offset refined jointly against the corrected poses
    let joint = crate::truth::joint::estimate(
        object,
        &track,
        &frames.time_s,
        &|f, s| ok[f].then(|| corrected.p[map[s]][f]),
        ingest.offset_s,
        &reg_before,
    )
    .ok_or_else(|| TruthError::TooFew {
        session: session.id.clone(),
        frames: (0..frames.len())
            .filter(|&f| ok[f] && truth_before[f].is_some())
            .count(),
    })?;
    let reg_after = joint.registration.clone();
    let truth_after = crate::truth::track::sensor_truth(object, &track, &frames.time_s, joint.offset_s);
    let errors = absolute::absolute_errors(
        &truth_before,
        &truth_after,
        &|f, s| (frames.p[map[s]][f], frames.q[map[s]][f]),
        &|f, s| ok[f].then(|| (corrected.p[map[s]][f], corrected.q[map[s]][f])),
        &reg_before,
        &reg_after,
    );
    let stations: Vec<u8> = map.iter().map(|&i| frames.stations[i]).collect();
    write_table(
        &layout::absolute(ws.out(), &variant.name, &session.id),
        &absolute::spec(),
        absolute::to_table(&session.id, &errors, &frames.frame, &stations),
        meta,
    )?;
    let mean = |g: &dyn Fn(&AbsoluteError) -> f64| {
        let v: Vec<f64> = errors.iter().map(g).filter(|x| !x.is_nan()).collect();
        v.iter().sum::<f64>() / v.len().max(1) as f64
    };
    let lab: Vec<Vec3> = truth_after
        .iter()
        .flatten()
        .flat_map(|t| t.iter().map(|x| x.0))
        .collect();
    let centroid = lab.iter().sum::<Vec3>() / lab.len().max(1) as f64;
    let report = TruthReport {
        offset_s: ingest.offset_s,
        offset_uncertainty_s: ingest.offset_uncertainty_s,
        refinement_deg: angle_deg(&(reg_after.rotation() * reg_before.rotation().inverse())),
        refinement_mm: (reg_after.map(&centroid, &Quat::identity()).0 - reg_before.map(&centroid, &Quat::identity()).0)
            .norm(),
        registration: reg_before,
        refined: reg_after,
        refined_offset_s: joint.offset_s,
        refined_offset_uncertainty_s: joint.offset_uncertainty_s,
        refined_rotation_uncertainty_deg: joint.rotation_uncertainty_deg,
        refined_translation_uncertainty_mm: joint.translation_uncertainty_mm,
        frames: frames.len(),
        frames_with_truth: truth_before.iter().filter(|t| t.is_some()).count(),
        mean_position_mm: [mean(&|e| e.position_mm[0]), mean(&|e| e.position_mm[1])],
        mean_orientation_deg: [mean(&|e| e.orientation_deg[0]), mean(&|e| e.orientation_deg[1])],
    };
    write_json(&layout::truth_report(ws.out(), &variant.name, &session.id), &report)?;
    Ok(report)
}
