//! The study file as written: serde types with `deny_unknown_fields`, a doc comment per
//! field (they become the JSON Schema's descriptions) and defaults visible here.
//!
//! These types only describe the file's shape. [`super::study`] turns them into the
//! validated types the stages take, after the semantic checks (stations that exist,
//! output lists that parse, ids that are unique, …).

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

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

/// Parameters of the stages, one key per stage.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawStages {
    /// Reading raw files into records, diagnostics and frames.
    #[serde(default)]
    pub ingest: RawIngest,
    /// Station time alignment and pair errors.
    #[serde(default)]
    pub pairs: RawPairs,
    /// Which frames are used: for the fit (calibration) and for the filtered validation
    /// statistics.
    #[serde(default)]
    pub filter: RawFilterStage,
    /// Zones by distance from the transmitter.
    #[serde(default)]
    pub partition: RawPartition,
    /// The fit of the distortion model.
    #[serde(default)]
    pub fit: RawFit,
    /// Correcting the sessions with the model.
    #[serde(default)]
    pub apply: RawApply,
    /// The summary tables.
    #[serde(default)]
    pub summarize: RawSummarize,
}

/// Parameters of the pairs stage.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawPairs {
    /// `interpolate`: each station's trajectory resampled to the frame's common time
    /// (cubic positions, spherical orientations; frames next to gaps dropped); `none`: the
    /// poses as sampled, 8.3 ms apart (the thesis).
    #[serde(default = "default_align")]
    pub align: crate::pairs::align::AlignMode,
}

fn default_align() -> crate::pairs::align::AlignMode {
    crate::pairs::align::AlignMode::Interpolate
}

impl Default for RawPairs {
    fn default() -> Self {
        RawPairs { align: default_align() }
    }
}

/// The filters of each role.
#[derive(Clone, Debug, Default, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawFilterStage {
    /// Filters of the calibration frames the fit uses.
    #[serde(default)]
    pub calibration: RawFilter,
    /// Filters defining the validation sessions' `filtered` statistics (the `all`
    /// statistics use every frame).
    #[serde(default)]
    pub validation: RawFilter,
}

/// One role's filters (METHOD.md section 6). Frames failing any are dropped.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawFilter {
    /// Drop a frame whose distance error (reduced over its pairs) exceeds this, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_distance_error_mm: Option<f64>,
    /// Drop a frame whose rotation error (reduced over its pairs) exceeds this, degrees.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_rotation_error_deg: Option<f64>,
    /// How pair errors are reduced over a frame: `mean` (the thesis' "erreur moyenne") or `max`.
    #[serde(default = "default_reduce")]
    pub reduce: crate::filter::rules::Reduce,
    /// Drop a frame when any pair exceeds mean + k·SD of the session's pairs, per metric.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sd_k: Option<f64>,
    /// Drop a frame with a sensor farther than this from the transmitter, mm.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_radius_mm: Option<f64>,
    /// Drop a frame with a sensor beyond a plane: keep `normal · p <= offset_mm`
    /// (transmitter frame, Z down: `{normal: [0, 0, 1], offset_mm: 350}` keeps 30 cm above
    /// a belt at 650 mm).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub half_space: Option<RawHalfSpace>,
    /// Drop frames with a tracker status flag.
    #[serde(default = "yes")]
    pub drop_flagged: bool,
    /// Drop frames identical to the previous one (a resting sensor).
    #[serde(default = "yes")]
    pub drop_duplicates: bool,
    /// Keep only N randomly chosen frames (or N per zone), seeded.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subsample: Option<RawSubsample>,
}

fn default_reduce() -> crate::filter::rules::Reduce {
    crate::filter::rules::Reduce::Mean
}

impl Default for RawFilter {
    fn default() -> Self {
        RawFilter {
            max_distance_error_mm: None,
            max_rotation_error_deg: None,
            reduce: default_reduce(),
            sd_k: None,
            max_radius_mm: None,
            half_space: None,
            drop_flagged: true,
            drop_duplicates: true,
            subsample: None,
        }
    }
}

/// A half-space of the transmitter frame.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawHalfSpace {
    /// Outward normal (need not be unit length).
    pub normal: [f64; 3],
    /// Offset along the unit normal, mm.
    pub offset_mm: f64,
}

/// Random subsampling of frames.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawSubsample {
    /// Frames to keep.
    pub frames: usize,
    /// Keep `frames` in each zone instead (a frame's zone is its centroid's).
    #[serde(default)]
    pub per_zone: bool,
    /// Seed of the random choice (each session draws its own stream from it).
    #[serde(default)]
    pub seed: u64,
}

/// Zones.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawPartition {
    /// Zone boundaries: distances from the transmitter, ascending, mm (`[400]`: proximal
    /// 0–400 mm and distal beyond, as in the thesis). Empty: one zone.
    #[serde(default)]
    pub boundaries_mm: Vec<f64>,
    /// Frames with sensors in different zones: `joint` (kept; zones fitted together, no
    /// jump at the boundary) or `drop` (the thesis).
    #[serde(default = "default_straddling")]
    pub straddling: crate::common::zones::Straddling,
}

fn default_straddling() -> crate::common::zones::Straddling {
    crate::common::zones::Straddling::Joint
}

impl Default for RawPartition {
    fn default() -> Self {
        RawPartition {
            boundaries_mm: Vec::new(),
            straddling: default_straddling(),
        }
    }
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
    pub basis: crate::model::basis::BasisKind,
    /// Total degree of the polynomials, 1 to 6 (thesis: 4, 35 terms).
    #[serde(default = "default_degree")]
    pub degree: usize,
    /// `difference` (exact rows) or `gradient` (the thesis' midpoint form, iterated).
    #[serde(default = "default_method")]
    pub method: crate::fit::solve::Method,
    /// `qr` or `svd`.
    #[serde(default = "default_solver")]
    pub solver: crate::fit::solve::Solver,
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

fn default_basis() -> crate::model::basis::BasisKind {
    crate::model::basis::BasisKind::Legendre
}
fn default_degree() -> usize {
    4
}
fn default_method() -> crate::fit::solve::Method {
    crate::fit::solve::Method::Difference
}
fn default_solver() -> crate::fit::solve::Solver {
    crate::fit::solve::Solver::Qr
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

/// Parameters of apply.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawApply {
    /// A model file to use instead of fitting one (relative to the study): the daily use,
    /// with a model fitted months ago.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model: Option<String>,
    /// Width of a band around each zone boundary where the zones' fields are blended, mm.
    #[serde(default)]
    pub blend_mm: f64,
    /// Also write the corrected poses as CSV, for tools that read no Parquet.
    #[serde(default)]
    pub csv: bool,
    /// Apply the model to sessions in other units or with other output lists than its
    /// calibration sessions (refused by default).
    #[serde(default)]
    pub allow_other_tracker_settings: bool,
    /// Write every corrected record (`corrected.parquet`). `false` keeps only the pair
    /// errors after correction of calibration and validation sessions (`pairs.parquet`),
    /// for sweeps whose variants are compared by their tables; measurement sessions are
    /// always written.
    #[serde(default = "yes")]
    pub records: bool,
}

impl Default for RawApply {
    fn default() -> Self {
        RawApply {
            model: None,
            blend_mm: 0.0,
            csv: false,
            allow_other_tracker_settings: false,
            records: true,
        }
    }
}

/// Parameters of the summaries.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawSummarize {
    /// Width of the distance-from-transmitter bins, mm.
    #[serde(default = "default_bin")]
    pub bin_mm: f64,
    /// Draw the variant's figures (error against distance from the transmitter, the
    /// calibration frames coloured by error) as SVG and PNG. The study's sweep figures are
    /// always drawn.
    #[serde(default = "yes")]
    pub figures: bool,
}

fn default_bin() -> f64 {
    100.0
}

impl Default for RawSummarize {
    fn default() -> Self {
        RawSummarize {
            bin_mm: default_bin(),
            figures: true,
        }
    }
}

/// Parameters of the ingest stage.
#[derive(Clone, Debug, PartialEq, Deserialize, Serialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RawIngest {
    /// Re-split a line where records fused after a lost CR LF, when both halves validate.
    #[serde(default = "yes")]
    pub resplit_fused_lines: bool,
    /// A session fails when more than this fraction of its lines are defective.
    #[serde(default = "half")]
    pub max_defective_fraction: f64,
}

impl Default for RawIngest {
    fn default() -> Self {
        RawIngest {
            resplit_fused_lines: true,
            max_defective_fraction: 0.5,
        }
    }
}

fn yes() -> bool {
    true
}
fn half() -> f64 {
    0.5
}

/// The JSON Schema of study files (draft 7, which editors' YAML language servers read).
pub fn study_schema() -> serde_json::Value {
    let schema = schemars::generate::SchemaSettings::draft07()
        .into_generator()
        .into_root_schema_for::<RawStudy>();
    serde_json::to_value(schema).expect("schemas serialise")
}
