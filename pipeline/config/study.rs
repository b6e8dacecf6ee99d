//! The validated study: what the stages take. Built from the raw types by
//! `config::validate`, which performs every check the schema cannot express and reports
//! all of them at once, each with its YAML path (the caller attaches lines and columns).

use std::collections::BTreeMap;
use std::path::PathBuf;

use crate::common::object::Object;
use crate::common::provenance::Provenance;
use crate::config::raw::{RawFormat, RawLengthUnit, RawRole, RawStudy, RawTracker};
use crate::config::stages::Stages;
use crate::config::variants::Variant;
use crate::formats::output_list::Layout;
use crate::formats::table::TableSettings;

/// A session's tracker settings, overrides applied, validated.
#[derive(Clone, Debug, PartialEq)]
pub struct Tracker {
    pub format: RawFormat,
    pub stations: Vec<u8>,
    /// Output list of each active station.
    pub lists: BTreeMap<u8, Vec<u16>>,
    /// Each active station's layout, for FASTRAK formats.
    pub layouts: BTreeMap<u8, Layout>,
    pub units: Option<RawLengthUnit>,
    pub rate_hz: f64,
    pub table: Option<TableSettings>,
    /// The same settings as written (overrides merged), for hashing and metadata.
    pub raw: RawTracker,
}

/// A validated session.
#[derive(Clone, Debug, PartialEq)]
pub struct Session {
    pub id: String,
    pub role: RawRole,
    /// Resolved path of the raw file.
    pub path: PathBuf,
    /// The path as it appears relative to the study file (provenance: the same on every
    /// machine and checkout).
    pub file: String,
    pub tracker: Tracker,
    /// Index of the `sessions` entry it comes from.
    pub entry: usize,
    /// The session's optical recording, resolved, and as written relative to the study.
    pub optical: Option<(PathBuf, String)>,
}

/// The object's optical markers (validated `optical` block).
#[derive(Clone, Debug, PartialEq)]
pub struct OpticalSetup {
    pub markers: Vec<(String, crate::common::geometry::Vec3)>,
    pub max_residual_mm: f64,
    pub max_lag_s: f64,
    pub register_within_mm: f64,
    /// A configured clock offset, s (none: estimated).
    pub offset_s: Option<f64>,
}

/// A validated study.
#[derive(Clone, Debug, PartialEq)]
pub struct Study {
    pub name: String,
    pub description: Option<String>,
    /// How the study file is named in messages.
    pub file: String,
    /// Folder paths are relative to.
    pub base_dir: PathBuf,
    pub output_dir: PathBuf,
    /// The calibration object (absent in studies of measurement sessions only).
    pub object: Option<Object>,
    /// The object's optical markers, for sessions with an optical recording.
    pub optical: Option<OpticalSetup>,
    /// Sessions sorted by id.
    pub sessions: Vec<Session>,
    /// The stages as the study file writes them.
    pub stages: Stages,
    /// The variants (without `variants` in the file: one, `default`, with `stages`).
    pub variants: Vec<Variant>,
    pub raw: RawStudy,
    /// blake3 of the canonical JSON of the raw study.
    pub hash: String,
}

/// A stage that needs the calibration object ran on a study without one.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("the study has no calibration object")]
pub struct NoObject;

impl Study {
    /// The provenance of a session's files of a stage after ingest: the study, the
    /// session, the stage and the configuration subtree they were made from.
    pub fn provenance(&self, session: &Session, stage: &str, config: &serde_json::Value) -> Provenance {
        Provenance::tool()
            .study(&self.name)
            .session(&session.id)
            .stage(stage)
            .config(config)
    }

    /// The calibration object (the plan runs the pair stages only when there is one).
    pub fn object(&self) -> Result<&Object, NoObject> {
        self.object.as_ref().ok_or(NoObject)
    }
}
