//! The study file as written: serde types with `deny_unknown_fields`, a doc comment per
//! field (they become the JSON Schema's descriptions) and defaults visible here.
//!
//! These types only describe the file's shape; the validation (`config::validate`) turns
//! them into the validated types the stages take, after the semantic checks (stations
//! that exist, output lists that parse, ids that are unique, …). The `stages` block is
//! composed of each stage's own keys (`config::stages`, and `STAGE/config.rs`).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::config::stages::RawStages;

/// A study: which raw recordings to read, how the tracker was set up, the calibration
/// object, and the parameters of the stages.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawStudy {
    /// Version of the study file format. Only `1` exists.
    pub version: u32,
    /// Name of the study, used in reports and table captions.
    pub name: String,
    /// Free text describing the study.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
    /// Output folder, relative to the study file (`pipeline run --out` overrides it).
    #[serde(default = "default_output")]
    pub output: String,
    /// How the tracker was set up. Sessions can override parts of it.
    pub tracker: RawTracker,
    /// The rigid calibration object: each station's pose in the object frame. Required
    /// when the study has calibration or validation sessions.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub object: Option<RawObject>,
    /// The sessions: raw files named one by one or by glob.
    pub sessions: Vec<RawSession>,
    /// Parameters of the stages.
    #[serde(default)]
    pub stages: RawStages,
    /// Named variants: overrides of `stages`. When the study declares variants or sweeps,
    /// the stages as written run only through them (declare a variant with an empty `set`
    /// to keep them as a reference).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub variants: Vec<RawVariant>,
    /// Sweeps: every combination of the listed values, each a variant.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub sweeps: Vec<RawSweep>,
    /// Published figures to print next to ours in the study tables (say, the thesis').
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub reference: Option<RawReference>,
    /// The optical markers on the calibration object, for sessions with an optical
    /// recording (ground truth).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub optical: Option<RawOpticalSetup>,
}

/// The object's optical markers.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawOpticalSetup {
    /// Each marker's label in the recordings (`Subject:Marker`, or the marker alone) and
    /// its position in the object frame, mm. At least 3, not collinear.
    pub markers: Vec<RawMarker>,
    /// An optical frame whose rigid fit leaves a larger RMS residual is dropped (a
    /// mislabelled or swapped marker), mm.
    #[serde(default = "two_mm")]
    pub max_residual_mm: f64,
    /// The clock offset (optical time = tracker time + offset) is searched within ±this, s.
    #[serde(default = "two_s")]
    pub max_lag_s: f64,
    /// The lab frame is registered onto the transmitter frame from the measured positions
    /// of the sensors within this distance of the transmitter (where distortion is
    /// smallest; a few seconds held close to it, a registration dwell, do best), mm.
    #[serde(default = "register_within")]
    pub register_within_mm: f64,
    /// A known clock offset (optical time = tracker time + offset), s: used instead of the
    /// one estimated by matching the two recordings' speed profiles.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub offset_s: Option<f64>,
}

fn two_s() -> f64 {
    2.0
}

fn register_within() -> f64 {
    450.0
}

fn two_mm() -> f64 {
    2.0
}

/// One optical marker.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawMarker {
    pub label: String,
    pub position_mm: [f64; 3],
}

/// Published results, by variant or variant group.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawReference {
    /// Where they come from, for the tables' captions ("thesis table 4.5").
    pub source: String,
    /// Variant or variant-group name → the published mean error after correction and its SD.
    pub rows: std::collections::BTreeMap<String, RawReferenceRow>,
}

/// One published result: `[mean, sd]` of the error after correction.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawReferenceRow {
    /// Distance error, mm: `[mean, sd]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_mm: Option<[f64; 2]>,
    /// Rotation error, degrees: `[mean, sd]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rotation_deg: Option<[f64; 2]>,
}

/// A variant: the stages with some parameters changed.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawVariant {
    /// Name (letters, digits and `._=+-`); derived from the overrides when absent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Overrides: a parameter's dotted path under `stages` and its value, e.g.
    /// `fit.degree: 6` or `filter.calibration.subsample: {frames: 100, seed: 1}`.
    #[serde(default)]
    pub set: std::collections::BTreeMap<String, serde_json::Value>,
    /// Runs with `repeat` seeds (every `subsample.seed` plus 0, 1, …): the spread of a
    /// random choice.
    #[serde(default = "one_repeat")]
    pub repeat: usize,
}

/// A sweep: the cartesian product of some parameters' values.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawSweep {
    /// Prefix of the variants' names and name of the sweep's tables and figures.
    pub name: String,
    /// Overrides shared by every point of the sweep.
    #[serde(default)]
    pub set: std::collections::BTreeMap<String, serde_json::Value>,
    /// The swept parameters, in order (the first varies slowest).
    pub over: Vec<RawSweepAxis>,
    /// Runs every point with `repeat` seeds (every `subsample.seed` plus 0, 1, …); the
    /// tables give the mean and SD across repeats (the thesis drew 3 subsets per size).
    #[serde(default = "one_repeat")]
    pub repeat: usize,
}

/// One swept parameter.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawSweepAxis {
    /// Dotted path under `stages`, e.g. `filter.calibration.subsample.frames`.
    pub param: String,
    /// Its values.
    pub values: Vec<serde_json::Value>,
}

fn one_repeat() -> usize {
    1
}

fn default_output() -> String {
    "out".into()
}

/// Format of the raw files.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RawFormat {
    /// FASTRAK ASCII records (the serial stream in continuous mode).
    FastrakAscii,
    /// FASTRAK binary records (mode `f`): float32 values.
    FastrakBinary,
    /// A table of poses (CSV and similar), read through `tracker.table`.
    Table,
}

/// A length unit.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
pub enum RawLengthUnit {
    /// Inches (the FASTRAK default).
    #[serde(rename = "in")]
    Inch,
    /// Centimetres (FASTRAK after the `u` command).
    #[serde(rename = "cm")]
    Centimetre,
    /// Millimetres.
    #[serde(rename = "mm")]
    Millimetre,
    /// Metres.
    #[serde(rename = "m")]
    Metre,
}

/// The tracker's settings.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawTracker {
    /// Format of the raw files: `fastrak_ascii`, `fastrak_binary` or `table`.
    pub format: RawFormat,
    /// Active stations (receivers), e.g. `[1, 2, 3, 4]`. FASTRAK samples them in this
    /// (ascending) order, one per 1/`rate_hz` slot.
    pub stations: Vec<u8>,
    /// Output list of every station (the `O` command), e.g. `[2, 4, 1]`, the factory
    /// default: position, Euler angles, CR LF.
    #[serde(default = "default_output_list")]
    pub output_list: Vec<u16>,
    /// Stations whose output list differs from `output_list`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub station_output_lists: Vec<RawStationList>,
    /// Position unit of FASTRAK records: `in` (the tracker's default) or `cm` (after the
    /// `u` command). Required for FASTRAK formats: a log does not say which was active.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub units: Option<RawLengthUnit>,
    /// Tracker slot rate in Hz: records per second over all stations (FASTRAK: 120, so
    /// each of 4 stations is sampled at 30 Hz, 8.33 ms after the previous one).
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// Column mapping, required for `format: table`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table: Option<RawTableMapping>,
}

fn default_output_list() -> Vec<u16> {
    vec![2, 4, 1]
}
fn default_rate() -> f64 {
    120.0
}

/// One station's own output list.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawStationList {
    /// The station.
    pub station: u8,
    /// Its output list, e.g. `[2, 11, 1]`.
    pub output_list: Vec<u16>,
}

/// Tracker settings of one session that differ from the study's `tracker`.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawTrackerOverride {
    /// Active stations of this session, if they differ.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stations: Option<Vec<u8>>,
    /// Format of this session's file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub format: Option<RawFormat>,
    /// Output list of every station in this session.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output_list: Option<Vec<u16>>,
    /// Stations whose output list differs, in this session.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub station_output_lists: Option<Vec<RawStationList>>,
    /// Position unit of this session's records.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub units: Option<RawLengthUnit>,
    /// Tracker slot rate of this session, Hz.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rate_hz: Option<f64>,
    /// Column mapping of this session's table.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub table: Option<RawTableMapping>,
}

/// Field delimiter of a table.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RawDelimiter {
    /// Detected from the header line: `,`, tab or `;`, else runs of blanks.
    #[default]
    Auto,
    Comma,
    Tab,
    Semicolon,
    /// Runs of spaces or tabs.
    Whitespace,
}

/// Unit of a time column.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RawTimeUnit {
    S,
    Ms,
    Us,
    Ns,
}

/// How to read poses from a table.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawTableMapping {
    /// Field delimiter.
    #[serde(default)]
    pub delimiter: RawDelimiter,
    /// 1-based line holding the column names; lines before it are skipped.
    #[serde(default = "one")]
    pub header_line: u64,
    /// Lines (after the header) starting with this text are skipped.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub comment_prefix: Option<String>,
    /// The time column; without it, records get the nominal tracker slot time.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub time: Option<RawTimeColumn>,
    /// A column whose value is the same for the rows of one sample (one frame).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sample_column: Option<String>,
    /// A column giving the station of each row (one row per station per sample).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub station_column: Option<String>,
    /// Column groups: one per station when stations sit side by side in a row, or a single
    /// group without `station` when `station_column` says which station a row is.
    pub groups: Vec<RawColumnGroup>,
}

fn one() -> u64 {
    1
}

/// A time column.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawTimeColumn {
    /// Column name as in the header.
    pub column: String,
    /// Unit of its values: `s`, `ms`, `us` or `ns` (integer epoch nanoseconds are kept exact).
    pub unit: RawTimeUnit,
}

/// One station's columns in a table.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawColumnGroup {
    /// The station these columns belong to (omit when `station_column` is set).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub station: Option<u8>,
    /// Position columns: x, y, z.
    pub position: [String; 3],
    /// Unit of the position columns.
    pub position_unit: RawLengthUnit,
    /// Quaternion columns listed as w, x, y, z, whatever their order in the file.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quaternion_wxyz: Option<[String; 4]>,
    /// Euler angle columns: azimuth, elevation, roll, in degrees (FASTRAK convention).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub euler_deg: Option<[String; 3]>,
}

/// The calibration object.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawObject {
    /// Name of the object, for reports.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub name: Option<String>,
    /// Each station's pose in the object frame (METHOD.md section 2).
    pub stations: Vec<RawStationPose>,
}

/// A station's pose on the calibration object.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawStationPose {
    /// The station.
    pub station: u8,
    /// Position of the sensor in the object frame, millimetres.
    pub position_mm: [f64; 3],
    /// Orientation of the sensor in the object frame: a unit quaternion `[w, x, y, z]`
    /// (give this or `euler_deg`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quaternion_wxyz: Option<[f64; 4]>,
    /// Orientation as FASTRAK Euler angles `[azimuth, elevation, roll]` in degrees
    /// (`R = Rz(az) · Ry(el) · Rx(roll)`; give this or `quaternion_wxyz`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub euler_deg: Option<[f64; 3]>,
}

/// What a session is for.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Deserialize, Serialize, JsonSchema)]
#[serde(rename_all = "snake_case")]
pub enum RawRole {
    /// A sweep of the calibration object: the fit learns the distortion from it.
    Calibration,
    /// A recording of the calibration object kept out of the fit, to measure the correction.
    Validation,
    /// A recording of sensors anywhere (a subject): corrected, without pair metrics.
    Measurement,
}

/// A session, or a glob of sessions.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawSession {
    /// Session id: letters, digits, `-`, `_`, `.`. Required with `file`; with `glob`, a
    /// prefix for the ids, which are the matched file names without their extensions.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub id: Option<String>,
    /// `calibration`, `validation` or `measurement`.
    pub role: RawRole,
    /// The raw file, relative to the study file (`.gz` and `.zst` are read transparently).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub file: Option<String>,
    /// A glob relative to the study file (`raw/val_*.log.zst`); every match is a session.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub glob: Option<String>,
    /// Tracker settings of this session that differ from the study's `tracker`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tracker: Option<RawTrackerOverride>,
    /// The session's optical recording (Vicon Nexus CSV or C3D, `.gz`/`.zst` read
    /// transparently), relative to the study file; needs the study's `optical` block.
    /// Only with `file`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub optical: Option<String>,
}

impl RawLengthUnit {
    /// Millimetres per unit.
    pub fn mm(self) -> f64 {
        match self {
            RawLengthUnit::Inch => 25.4,
            RawLengthUnit::Centimetre => 10.0,
            RawLengthUnit::Millimetre => 1.0,
            RawLengthUnit::Metre => 1000.0,
        }
    }
    /// Millimetres per unit as an exact ratio.
    pub fn scale(self) -> crate::formats::fields::Scale {
        use crate::formats::fields::Scale;
        match self {
            RawLengthUnit::Inch => Scale { num: 254, den: 10 },
            RawLengthUnit::Centimetre => Scale { num: 10, den: 1 },
            RawLengthUnit::Millimetre => Scale::ONE,
            RawLengthUnit::Metre => Scale { num: 1000, den: 1 },
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            RawLengthUnit::Inch => "in",
            RawLengthUnit::Centimetre => "cm",
            RawLengthUnit::Millimetre => "mm",
            RawLengthUnit::Metre => "m",
        }
    }
}

impl RawRole {
    pub fn name(self) -> &'static str {
        match self {
            RawRole::Calibration => "calibration",
            RawRole::Validation => "validation",
            RawRole::Measurement => "measurement",
        }
    }
}

impl RawFormat {
    pub fn name(self) -> &'static str {
        match self {
            RawFormat::FastrakAscii => "fastrak_ascii",
            RawFormat::FastrakBinary => "fastrak_binary",
            RawFormat::Table => "table",
        }
    }
}

/// The JSON Schema of study files (draft 7, which editors' YAML language servers read).
pub fn study_schema() -> serde_json::Value {
    let schema = schemars::generate::SchemaSettings::draft07()
        .into_generator()
        .into_root_schema_for::<RawStudy>();
    serde_json::to_value(schema).expect("schemas serialise")
}
