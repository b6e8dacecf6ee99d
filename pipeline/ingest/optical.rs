//! The optical part of a session's ingest: its Vicon recording (Nexus CSV or C3D) → the
//! object's pose per optical frame (`optical-poses.parquet`), then, with the object known,
//! the clock offset and the registration of the lab frame onto the transmitter frame
//! (`truth.json`). A recording that cannot be read fails the session; when the clock or
//! the registration cannot be estimated (too few poses, no overlap) the session keeps its
//! tracker data, and the reason is reported.

use crate::common::geometry::Vec3;
use crate::common::object::{MissingStation, Object};
use crate::common::provenance::Provenance;
use crate::config::study::OpticalSetup;
use crate::config::{study::Session, study::Study};
use crate::formats::optical::Optical;
use crate::io::error::IoError;
use crate::io::json::write_json;
use crate::io::parquet::{error::ParquetError, write::write_table};
use crate::layout;
use crate::truth::clock::{self, ClockError, Offset};
use crate::truth::registration::{IngestTruth, register};
use crate::truth::rigid::{self, ObjectPoses, UnknownMarker};
use crate::truth::track::Track;
use crate::workspace::Workspace;

/// What the optical part of an ingest found.
#[derive(Clone, Debug, PartialEq)]
pub struct OpticalOutcome {
    pub frames: usize,
    pub markers: usize,
    pub rate_hz: f64,
    pub too_few_markers: usize,
    pub residual: usize,
    /// The clock and the registration (`truth.json`), when the study has an object.
    pub truth: Option<IngestTruth>,
    /// Why there is no clock or registration (too few optical poses, no overlap, …): the
    /// session's tracker data is kept, the truth is not.
    pub truth_problem: Option<String>,
}

/// Why a session's optical recording could not be ingested (the session fails).
#[derive(Debug, thiserror::Error)]
pub enum OpticalError {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Write(#[from] ParquetError),
    #[error("the study has no `optical` block")]
    NoSetup,
    #[error("{path}: {source}")]
    Read {
        path: std::path::PathBuf,
        source: crate::formats::optical::OpticalError,
    },
    #[error("{path}: {source}")]
    Markers {
        path: std::path::PathBuf,
        source: UnknownMarker,
    },
}

/// Why a session has no clock or registration (its tracker data is kept).
#[derive(Debug, thiserror::Error)]
pub enum NoTruth {
    #[error(transparent)]
    Io(#[from] IoError),
    #[error(transparent)]
    Stations(#[from] MissingStation),
    #[error("session {session}: only {poses} optical frames have an object pose; the clock cannot be estimated")]
    TooFewPoses { session: String, poses: usize },
    #[error("session {session}: {source}")]
    Clock { session: String, source: ClockError },
    #[error(
        "session {session}: {positions} sensor positions within {within_mm} mm of the transmitter with an optical pose: too few to register the lab frame (raise optical.register_within_mm, or record a registration dwell near the transmitter)"
    )]
    Registration {
        session: String,
        positions: usize,
        within_mm: f64,
    },
}

/// A session's optical recording → the object's pose per optical frame, and the clock and
/// registration; `None` for sessions without a recording.
pub fn run(study: &Study, session: &Session, ws: &Workspace) -> Result<Option<OpticalOutcome>, OpticalError> {
    let Some((path, shown)) = &session.optical else {
        return Ok(None);
    };
    let setup = study.optical.as_ref().ok_or(OpticalError::NoSetup)?;
    let mut bytes = Vec::new();
    let mut src = crate::formats::source::Source::open(path).map_err(|e| IoError::file(path, e))?;
    std::io::Read::read_to_end(&mut src, &mut bytes).map_err(|e| IoError::file(path, e))?;
    // the blake3 of the bytes on disk, hashed while they were read
    let digest = src.finish().map_err(|e| IoError::file(path, e))?;
    let optical = crate::formats::optical::read(&bytes).map_err(|source| OpticalError::Read {
        path: path.clone(),
        source,
    })?;
    let poses = rigid::object_poses(&optical, &setup.markers, setup.max_residual_mm).map_err(|source| {
        OpticalError::Markers {
            path: path.clone(),
            source,
        }
    })?;
    let config = serde_json::json!({"stage": "ingest-optical", "optical": study.raw.optical, "file": shown});
    let meta = Provenance::tool()
        .session(&session.id)
        .with("source.path", shown.clone())
        .with("source.blake3", digest.blake3)
        .config(&config);
    write_table(
        &layout::optical_poses(ws.out(), &session.id),
        &rigid::poses_spec(),
        rigid::poses_table(&session.id, &optical, &poses.poses, &poses.reasons),
        &meta,
    )?;
    let (mut truth, mut truth_problem) = (None, None);
    if let Some(object) = &study.object {
        match clock_and_registration(session, object, setup, &optical, &poses, ws) {
            Ok(t) => {
                write_json(&layout::truth(ws.out(), &session.id), &t)?;
                truth = Some(t);
            }
            Err(NoTruth::Io(e)) => return Err(e.into()),
            Err(e) => truth_problem = Some(e.to_string()),
        }
    }
    Ok(Some(OpticalOutcome {
        frames: optical.n_frames(),
        markers: optical.markers.len(),
        rate_hz: optical.rate_hz,
        too_few_markers: poses.too_few_markers,
        residual: poses.residual,
        truth,
        truth_problem,
    }))
}

/// The clock offset (from the object's speed in both recordings, or configured).
fn offset(
    session: &Session,
    object: &Object,
    setup: &OpticalSetup,
    optical: &Optical,
    poses: &ObjectPoses,
    (frames, map): (&crate::common::frameset::FrameSet, &[usize]),
) -> Result<Offset, NoTruth> {
    // the object's origin as each sensor sees it, averaged
    let origin = |f: usize| -> Vec3 {
        let mut c = Vec3::zeros();
        for (st, &i) in object.stations.iter().zip(map) {
            let w = frames.q[i][f] * st.r.inverse();
            c += frames.p[i][f] - w * st.t;
        }
        c / map.len() as f64
    };
    let tt: Vec<f64> = frames.time_s.clone();
    let tc: Vec<[f64; 3]> = (0..frames.len()).map(|f| origin(f).into()).collect();
    let valid: Vec<usize> = (0..poses.poses.len()).filter(|&k| poses.poses[k].is_some()).collect();
    let ot: Vec<f64> = valid
        .iter()
        .map(|&k| optical.frames[k] as f64 / optical.rate_hz)
        .collect();
    let oc: Vec<[f64; 3]> = valid.iter().map(|&k| poses.poses[k].expect("valid").t.into()).collect();
    if ot.len() < 10 {
        return Err(NoTruth::TooFewPoses {
            session: session.id.clone(),
            poses: ot.len(),
        });
    }
    match setup.offset_s {
        Some(offset_s) => Ok(Offset {
            offset_s,
            uncertainty_s: 0.0,
            correlation: 0.0,
        }),
        None => clock::estimate(
            &tt,
            &clock::speeds(&tt, &tc),
            &ot,
            &clock::speeds(&ot, &oc),
            setup.max_lag_s,
            4,
        )
        .map_err(|source| NoTruth::Clock {
            session: session.id.clone(),
            source,
        }),
    }
}

/// The clock offset and the rigid transform from the lab frame to the transmitter frame
/// (from the sensors' measured positions within `register_within_mm` of the transmitter,
/// where distortion is smallest, not zero: the apply stage refines it onto corrected poses).
fn clock_and_registration(
    session: &Session,
    object: &Object,
    setup: &OpticalSetup,
    optical: &Optical,
    poses: &ObjectPoses,
    ws: &Workspace,
) -> Result<IngestTruth, NoTruth> {
    let frames = ws.frames(session)?;
    let map = object.station_map(&frames.stations)?;
    let off = offset(session, object, setup, optical, poses, (&frames, &map))?;
    // every sensor within register_within_mm of the transmitter, at its own record time
    let track = Track {
        time_s: (0..poses.poses.len())
            .map(|k| optical.frames[k] as f64 / optical.rate_hz)
            .collect(),
        poses: poses.poses.iter().map(|p| p.as_ref().map(|p| (p.t, p.r))).collect(),
        rate_hz: optical.rate_hz,
    };
    let (mut lab, mut trk) = (Vec::new(), Vec::new());
    for f in 0..frames.len() {
        for (st, &i) in object.stations.iter().zip(&map) {
            let p = frames.p[i][f];
            if p.norm() > setup.register_within_mm {
                continue;
            }
            if let Some((c, r)) = track.at(frames.record_time[i][f] + off.offset_s) {
                lab.push(c + r * st.t);
                trk.push(p);
            }
        }
    }
    let reg = register(&lab, &trk).ok_or_else(|| NoTruth::Registration {
        session: session.id.clone(),
        positions: lab.len(),
        within_mm: setup.register_within_mm,
    })?;
    Ok(IngestTruth {
        offset_s: off.offset_s,
        offset_uncertainty_s: off.uncertainty_s,
        offset_correlation: off.correlation,
        rotation_wxyz: reg.rotation_wxyz,
        translation_mm: reg.translation_mm,
        registration_residual_mm: reg.residual_mm,
        registration_sensors: reg.used,
        registration_within_mm: setup.register_within_mm,
        note: format!(
            "registration from the measured (uncorrected) positions of the {} sensor records within {} mm of the transmitter ({} left out by the trimming), where distortion is smallest",
            reg.used + reg.trimmed,
            setup.register_within_mm,
            reg.trimmed
        ),
    })
}
