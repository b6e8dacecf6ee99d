//! The fit's input, gathered from the output folder: every kept frame of the calibration
//! sessions (their aligned poses, the object's stations in object order) and, for the
//! direct fit, each sensor's registered truth.

use crate::common::geometry::{Quat, Vec3};
use crate::common::object::MissingStation;
use crate::config::study::Session;
use crate::config::variants::Variant;
use crate::fit::data::FitData;
use crate::io::error::IoError;
use crate::io::parquet::read::read_metadata;
use crate::layout;
use crate::model::file::SourceSession;
use crate::truth::registration::Registration;
use crate::workspace::Workspace;

/// The calibration frames of a fit, with what they came from.
#[derive(Clone, Debug, Default)]
pub struct Calibration {
    pub data: FitData,
    /// The direct fit's truth per sensor (transmitter frame, registered by the ingest's
    /// transform: the fit's constants absorb what that registration misses); empty for
    /// object-only fits.
    pub truth_p: Vec<Vec3>,
    pub truth_q: Vec<Quat>,
    /// Each session, its source file and the frames it gave.
    pub sources: Vec<SourceSession>,
}

/// Why the calibration frames cannot be gathered.
#[derive(Debug, thiserror::Error)]
pub enum CalibrationError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Metadata(#[from] crate::io::parquet::error::ParquetError),
    #[error(transparent)]
    Stations(#[from] MissingStation),
    #[error("fit.method: direct needs an optical truth for every calibration session; {session} has {why}")]
    NoTruth { session: String, why: &'static str },
}

/// Gathers the kept frames of `sessions` for `variant`'s fit (`direct`: with their truth).
pub fn gather(
    ws: &Workspace,
    variant: &Variant,
    sessions: &[&Session],
    object: &crate::common::object::Object,
    direct: bool,
) -> Result<Calibration, CalibrationError> {
    let mut c = Calibration {
        data: FitData {
            k: object.stations.len(),
            ..FitData::default()
        },
        ..Calibration::default()
    };
    for s in sessions {
        let aligned = ws.aligned(s, variant.stages.align)?;
        let frames = &aligned.0;
        let fates = ws.selection(&variant.name, s)?;
        let map = object.station_map(&frames.stations)?;
        let mut kept: Vec<usize> = (0..frames.len()).filter(|&f| fates[f].is_none()).collect();
        if direct {
            if !ws.has_truth(s) {
                return Err(CalibrationError::NoTruth {
                    session: s.id.clone(),
                    why: if s.optical.is_none() {
                        "no `optical` recording"
                    } else {
                        "an optical recording whose clock or registration could not be estimated (see its ingest)"
                    },
                });
            }
            let truth = ws.sensor_truth(s, object, frames)?;
            let reg = Registration::from_ingest(&truth.ingest);
            kept.retain(|&f| truth.poses[f].is_some());
            for &f in &kept {
                for (p, q) in truth.poses[f].as_ref().expect("kept") {
                    let (p, q) = reg.map(p, q);
                    c.truth_p.push(p);
                    c.truth_q.push(q);
                }
            }
        }
        for &f in &kept {
            for &i in &map {
                c.data.p.push(frames.p[i][f]);
                c.data.q.push(frames.q[i][f]);
            }
        }
        let md = read_metadata(&layout::records(ws.out(), &s.id))?.kv;
        c.sources.push(SourceSession {
            id: s.id.clone(),
            file: s.file.clone(),
            blake3: md.get("pipeline.source.blake3").cloned().unwrap_or_default(),
            bytes: md
                .get("pipeline.source.bytes")
                .and_then(|b| b.parse().ok())
                .unwrap_or(0),
            frames_used: kept.len(),
        });
    }
    Ok(c)
}
