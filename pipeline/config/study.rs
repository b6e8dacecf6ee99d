//! The validated study: what the stages take. Built from [`RawStudy`] by [`validate`],
//! which performs every check the schema cannot express and reports all of them at once,
//! each with its YAML path (the caller attaches lines and columns).
//!
//! Decisions written down here:
//! * Stations must be listed in ascending order: that is the order FASTRAK samples them,
//!   and the slot times depend on it.
//! * Every station of the object must be active; an active station that is not on the
//!   object is allowed (a warning: it is ingested, never paired).
//! * A missing raw file or a glob that matches nothing is a *file problem*: `pipeline
//!   check` reports it as an error, `pipeline run` fails that session only.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use super::problem::{Problem, YamlPath};
use super::raw::*;
use crate::common::geometry::{quat_from_fastrak_euler_deg, quat_wxyz};
use crate::common::object::{Object, StationPose};
use crate::common::provenance::Provenance;
use crate::formats::output_list::{Encoding, Layout};
use crate::formats::table::{GroupSettings, TableOrientation, TableSettings, TimeUnit};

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

/// Validated ingest parameters.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Ingest {
    pub resplit_fused_lines: bool,
    pub max_defective_fraction: f64,
}

/// Validated apply parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct ApplyParams {
    /// A model file to use instead of fitting one.
    pub model: Option<PathBuf>,
    pub blend_mm: f64,
    pub csv: bool,
    pub allow_other_tracker_settings: bool,
    /// Write the corrected records of calibration and validation sessions.
    pub records: bool,
}

/// The validated stages.
#[derive(Clone, Debug, PartialEq)]
pub struct Stages {
    pub ingest: Ingest,
    pub align: crate::pairs::align::AlignMode,
    pub filter_calibration: crate::filter::rules::FilterParams,
    pub filter_validation: crate::filter::rules::FilterParams,
    /// Zones and straddling policy are also in `fit`.
    pub fit: crate::fit::solve::FitParams,
    /// Model selection by cross-validation, if asked for.
    pub select: Option<crate::fit::select::SelectParams>,
    /// Constants from a known pose of a station, if given (validated numbers; the session
    /// and station are checked when the fit runs).
    pub reference_pose: Option<super::raw::RawReferencePose>,
    pub apply: ApplyParams,
    pub bin_mm: f64,
    /// Draw the variant's figures.
    pub figures: bool,
}

pub use super::variants::Variant;

fn validate_filter(r: &RawFilter, at: &YamlPath, f: &mut Findings) -> crate::filter::rules::FilterParams {
    let positive = |v: Option<f64>, key: &str, f: &mut Findings| {
        if let Some(x) = v
            && !(x.is_finite() && x > 0.0)
        {
            f.errors
                .push(Problem::error(at.key(key), "must be positive").found(x.to_string()));
        }
    };
    positive(r.max_distance_error_mm, "max_distance_error_mm", f);
    positive(r.max_rotation_error_deg, "max_rotation_error_deg", f);
    positive(r.sd_k, "sd_k", f);
    positive(r.max_radius_mm, "max_radius_mm", f);
    let half_space = r.half_space.as_ref().and_then(|h| {
        let n = crate::common::geometry::Vec3::from(h.normal);
        if n.norm() < 1e-12 {
            f.errors.push(
                Problem::error(at.key("half_space").key("normal"), "the normal is zero")
                    .found(format!("{:?}", h.normal)),
            );
            return None;
        }
        let u = n / n.norm();
        Some(crate::filter::rules::HalfSpace {
            normal: [u.x, u.y, u.z],
            offset_mm: h.offset_mm,
        })
    });
    let subsample = r.subsample.as_ref().map(|s| {
        if s.frames == 0 {
            f.errors
                .push(Problem::error(at.key("subsample").key("frames"), "must be at least 1"));
        }
        crate::filter::rules::Subsample {
            frames: s.frames,
            per_zone: s.per_zone,
            seed: s.seed,
        }
    });
    crate::filter::rules::FilterParams {
        max_distance_error_mm: r.max_distance_error_mm,
        max_rotation_error_deg: r.max_rotation_error_deg,
        reduce: r.reduce,
        sd_k: r.sd_k,
        max_radius_mm: r.max_radius_mm,
        half_space,
        drop_flagged: r.drop_flagged,
        drop_duplicates: r.drop_duplicates,
        subsample,
    }
}

/// Validates the stage parameters written at `at` (`stages`, or a variant's).
pub fn validate_stages(raw: &RawStages, base_dir: &Path, at: &YamlPath, f: &mut Findings) -> Stages {
    let ing = &raw.ingest;
    if !(0.0..=1.0).contains(&ing.max_defective_fraction) {
        f.errors.push(
            Problem::error(at.key("ingest").key("max_defective_fraction"), "not a fraction")
                .found(ing.max_defective_fraction.to_string())
                .expected("a number from 0 to 1"),
        );
    }
    let fa = at.key("filter");
    let filter_calibration = validate_filter(&raw.filter.calibration, &fa.key("calibration"), f);
    let filter_validation = validate_filter(&raw.filter.validation, &fa.key("validation"), f);
    let pa = at.key("partition");
    let b = &raw.partition.boundaries_mm;
    for (i, x) in b.iter().enumerate() {
        if !(x.is_finite() && *x > 0.0) {
            f.errors.push(
                Problem::error(
                    pa.key("boundaries_mm").index(i),
                    "a boundary must be a positive distance",
                )
                .found(x.to_string()),
            );
        }
    }
    if b.windows(2).any(|w| w[0] >= w[1]) {
        f.errors
            .push(Problem::error(pa.key("boundaries_mm"), "boundaries must be ascending").found(format!("{b:?}")));
    }
    let fi = at.key("fit");
    let rf = &raw.fit;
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
        if sel.ridge.is_empty() {
            f.errors.push(Problem::error(
                at.key("ridge"),
                "at least one candidate (`none` for no ridge)",
            ));
        }
        crate::fit::select::SelectParams {
            degrees: sel.degrees.iter().map(|d| (*d).clamp(1, 6)).collect(),
            ridges: sel
                .ridge
                .iter()
                .map(|r| match r {
                    super::raw::RawRidgeCandidate::None(_) => None,
                    super::raw::RawRidgeCandidate::Ridge(r) => Some(crate::fit::solve::Ridge {
                        position: r.position,
                        orientation: r.orientation,
                        degree_weighted: r.degree_weighted,
                    }),
                })
                .collect(),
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
    let ap = &raw.apply;
    let min_gap = b
        .windows(2)
        .map(|w| w[1] - w[0])
        .chain(b.first().copied())
        .fold(f64::INFINITY, f64::min);
    if !(ap.blend_mm.is_finite() && ap.blend_mm >= 0.0) || (ap.blend_mm > 0.0 && ap.blend_mm >= min_gap) {
        f.errors.push(
            Problem::error(
                at.key("apply").key("blend_mm"),
                "the blending band must be 0 or more, and narrower than the gaps between boundaries",
            )
            .found(ap.blend_mm.to_string()),
        );
    }
    let model = ap.model.as_ref().map(|m| {
        let p = clean_path(&base_dir.join(m));
        if !p.is_file() {
            f.file_problems.push(
                Problem::error(at.key("apply").key("model"), "model file not found").found(p.display().to_string()),
            );
        }
        p
    });
    if !(raw.summarize.bin_mm.is_finite() && raw.summarize.bin_mm > 0.0) {
        f.errors.push(
            Problem::error(at.key("summarize").key("bin_mm"), "must be positive")
                .found(raw.summarize.bin_mm.to_string()),
        );
    }
    let zones = crate::common::zones::Zones {
        boundaries_mm: b.clone(),
    };
    Stages {
        ingest: Ingest {
            resplit_fused_lines: ing.resplit_fused_lines,
            max_defective_fraction: ing.max_defective_fraction,
        },
        align: raw.pairs.align,
        filter_calibration,
        filter_validation,
        reference_pose: rf.reference_pose.clone(),
        fit: crate::fit::solve::FitParams {
            basis: rf.basis,
            degree: rf.degree.clamp(1, 6),
            method: rf.method,
            solver: rf.solver,
            ridge: rf.ridge.as_ref().map(|r| crate::fit::solve::Ridge {
                position: r.position,
                orientation: r.orientation,
                degree_weighted: r.degree_weighted,
            }),
            huber_k: (rf.robust == RawRobust::Huber).then_some(rf.huber_k),
            max_iterations: rf.max_iterations,
            tolerance: rf.tolerance,
            zones,
            straddling: raw.partition.straddling,
        },
        select,
        apply: ApplyParams {
            model,
            blend_mm: ap.blend_mm,
            csv: ap.csv,
            allow_other_tracker_settings: ap.allow_other_tracker_settings,
            records: ap.records,
        },
        bin_mm: raw.summarize.bin_mm,
        figures: raw.summarize.figures,
    }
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

/// What validation found besides errors.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Findings {
    pub errors: Vec<Problem>,
    pub warnings: Vec<Problem>,
    /// Missing files and empty globs: errors for `check`, per-session failures for `run`.
    pub file_problems: Vec<Problem>,
}

fn merged_tracker(base: &RawTracker, o: Option<&RawTrackerOverride>) -> RawTracker {
    let mut t = base.clone();
    if let Some(o) = o {
        if let Some(v) = &o.stations {
            t.stations = v.clone();
        }
        if let Some(v) = o.format {
            t.format = v;
        }
        if let Some(v) = &o.output_list {
            t.output_list = v.clone();
        }
        if let Some(v) = &o.station_output_lists {
            t.station_output_lists = v.clone();
        }
        if let Some(v) = o.units {
            t.units = Some(v);
        }
        if let Some(v) = o.rate_hz {
            t.rate_hz = v;
        }
        if let Some(v) = &o.table {
            t.table = Some(v.clone());
        }
    }
    t
}

/// Validates tracker settings given outside a study (`pipeline apply`); problems are
/// returned with their keys.
pub fn tracker_from_raw(t: &RawTracker) -> Result<Tracker, Vec<Problem>> {
    let mut f = Findings::default();
    let at = |k: &str| YamlPath::root().key("tracker").key(k);
    match validate_tracker(t, &at, true, &mut f) {
        Some(tr) if f.errors.is_empty() => Ok(tr),
        _ => Err(f.errors),
    }
}

/// Validates the tracker settings; `at` is where each field is written
/// (the study's `tracker` or a session's override).
fn validate_tracker(
    t: &RawTracker,
    at: &dyn Fn(&str) -> YamlPath,
    require_units: bool,
    f: &mut Findings,
) -> Option<Tracker> {
    let errors_before = f.errors.len();
    if t.stations.is_empty() {
        f.errors
            .push(Problem::error(at("stations"), "no active station").expected("a list such as [1, 2, 3, 4]"));
    }
    for (i, &s) in t.stations.iter().enumerate() {
        if !(1..=4).contains(&s) {
            f.errors.push(
                Problem::error(at("stations").index(i), "not a FASTRAK station")
                    .found(s.to_string())
                    .expected("1, 2, 3 or 4"),
            );
        }
    }
    if t.stations.windows(2).any(|w| w[0] >= w[1]) {
        f.errors.push(
            Problem::error(
                at("stations"),
                "stations must be listed once each, in ascending order (the order FASTRAK samples them)",
            )
            .found(format!("{:?}", t.stations)),
        );
    }
    if !(t.rate_hz.is_finite() && t.rate_hz > 0.0) {
        f.errors
            .push(Problem::error(at("rate_hz"), "the slot rate must be positive").found(t.rate_hz.to_string()));
    }
    let fastrak = matches!(t.format, RawFormat::FastrakAscii | RawFormat::FastrakBinary);
    if fastrak && t.units.is_none() && require_units {
        f.errors.push(
            Problem::error(at("units"), "units are required for FASTRAK logs")
                .expected("`in` (the tracker's default) or `cm` (after the `u` command)")
                .hint("a FASTRAK log does not record which unit was active"),
        );
    }
    let encoding = if t.format == RawFormat::FastrakBinary {
        Encoding::Binary
    } else {
        Encoding::Ascii
    };
    let mut lists: BTreeMap<u8, Vec<u16>> = t.stations.iter().map(|&s| (s, t.output_list.clone())).collect();
    let mut seen = BTreeSet::new();
    for (i, sl) in t.station_output_lists.iter().enumerate() {
        if !t.stations.contains(&sl.station) {
            f.errors.push(
                Problem::error(
                    at("station_output_lists").index(i).key("station"),
                    "station is not active",
                )
                .found(sl.station.to_string())
                .expected(format!("one of tracker.stations {:?}", t.stations)),
            );
        }
        if !seen.insert(sl.station) {
            f.errors.push(Problem::error(
                at("station_output_lists").index(i).key("station"),
                format!("station {} has two output lists", sl.station),
            ));
        }
        lists.insert(sl.station, sl.output_list.clone());
    }
    let mut layouts = BTreeMap::new();
    if fastrak {
        let check = |list: &Vec<u16>, path: YamlPath, f: &mut Findings| match Layout::new(list, encoding) {
            Ok(l) => {
                if l.position.is_none() {
                    f.warnings.push(Problem::warning(
                        path.clone(),
                        "the output list has no position item (2 or 52)",
                    ));
                }
                if !l.has_orientation() {
                    f.warnings.push(Problem::warning(
                        path,
                        "the output list has no orientation item (4, 5–7, 11 or their extended forms)",
                    ));
                }
                Some(l)
            }
            Err(e) => {
                f.errors
                    .push(Problem::error(path, e.to_string()).found(format!("{list:?}")));
                None
            }
        };
        let default_layout = check(&t.output_list, at("output_list"), f);
        for (i, sl) in t.station_output_lists.iter().enumerate() {
            if let Some(l) = check(
                &sl.output_list,
                at("station_output_lists").index(i).key("output_list"),
                f,
            ) {
                layouts.insert(sl.station, l);
            }
        }
        if let Some(l) = default_layout {
            for &s in &t.stations {
                layouts.entry(s).or_insert_with(|| l.clone());
            }
        }
    }
    let table = match (t.format, &t.table) {
        (RawFormat::Table, None) => {
            f.errors
                .push(Problem::error(at("table"), "format `table` needs a column mapping").expected("tracker.table"));
            None
        }
        (RawFormat::Table, Some(m)) => validate_table(m, t, &|k: &str| at("table").key(k), f),
        (_, Some(_)) => {
            f.warnings.push(Problem::warning(
                at("table"),
                "a column mapping is ignored for FASTRAK formats",
            ));
            None
        }
        _ => None,
    };
    (f.errors.len() == errors_before).then(|| Tracker {
        format: t.format,
        stations: t.stations.clone(),
        lists,
        layouts,
        units: t.units,
        rate_hz: t.rate_hz,
        table,
        raw: t.clone(),
    })
}

fn validate_table(
    m: &RawTableMapping,
    t: &RawTracker,
    at: &dyn Fn(&str) -> YamlPath,
    f: &mut Findings,
) -> Option<TableSettings> {
    let before = f.errors.len();
    if m.header_line == 0 {
        f.errors
            .push(Problem::error(at("header_line"), "lines are numbered from 1"));
    }
    if m.groups.is_empty() {
        f.errors
            .push(Problem::error(at("groups"), "no column group").expected("at least one group of position columns"));
    }
    let many = m.groups.len() > 1;
    if many && m.station_column.is_some() {
        f.errors.push(Problem::error(
            at("station_column"),
            "a station column and several groups exclude each other (side-by-side groups each name their station)",
        ));
    }
    let mut groups = Vec::new();
    let mut stations_seen = BTreeSet::new();
    for (i, g) in m.groups.iter().enumerate() {
        let gp = at("groups").index(i);
        match (g.station, &m.station_column) {
            (None, None) => f.errors.push(
                Problem::error(gp.key("station"), "the group needs a station")
                    .hint("or set tracker.table.station_column"),
            ),
            (Some(_), Some(_)) => f.errors.push(Problem::error(
                gp.key("station"),
                "give either the group's station or tracker.table.station_column, not both",
            )),
            _ => {}
        }
        if let Some(s) = g.station {
            if !t.stations.contains(&s) {
                f.errors.push(
                    Problem::error(gp.key("station"), "station is not active")
                        .found(s.to_string())
                        .expected(format!("one of tracker.stations {:?}", t.stations)),
                );
            }
            if !stations_seen.insert(s) {
                f.errors.push(Problem::error(
                    gp.key("station"),
                    format!("station {s} has two column groups"),
                ));
            }
        }
        let orientation = match (&g.quaternion_wxyz, &g.euler_deg) {
            (Some(q), None) => TableOrientation::QuaternionWxyz(q.clone()),
            (None, Some(e)) => TableOrientation::EulerDeg(e.clone()),
            (None, None) => {
                f.warnings.push(Problem::warning(
                    gp.clone(),
                    "no orientation columns: records will have no orientation",
                ));
                TableOrientation::None
            }
            (Some(_), Some(_)) => {
                f.errors.push(Problem::error(
                    gp.key("euler_deg"),
                    "give quaternion_wxyz or euler_deg, not both",
                ));
                TableOrientation::None
            }
        };
        groups.push(GroupSettings {
            station: g.station,
            position: g.position.clone(),
            mm_per_unit: g.position_unit.mm(),
            orientation,
        });
    }
    let delimiter = match m.delimiter {
        RawDelimiter::Auto => None,
        RawDelimiter::Comma => Some(b','),
        RawDelimiter::Tab => Some(b'\t'),
        RawDelimiter::Semicolon => Some(b';'),
        RawDelimiter::Whitespace => Some(b' '),
    };
    (f.errors.len() == before).then(|| TableSettings {
        delimiter,
        header_line: m.header_line,
        comment_prefix: m.comment_prefix.clone(),
        time: m.time.as_ref().map(|tc| {
            let unit = match tc.unit {
                RawTimeUnit::S => TimeUnit::S,
                RawTimeUnit::Ms => TimeUnit::Ms,
                RawTimeUnit::Us => TimeUnit::Us,
                RawTimeUnit::Ns => TimeUnit::Ns,
            };
            (tc.column.clone(), unit)
        }),
        sample_column: m.sample_column.clone(),
        station_column: m.station_column.clone(),
        groups,
        stations: t.stations.clone(),
        rate_hz: t.rate_hz,
    })
}

fn validate_object(o: &RawObject, stations: &[u8], f: &mut Findings) -> Option<Object> {
    let at = YamlPath::root().key("object").key("stations");
    let before = f.errors.len();
    if o.stations.len() < 2 {
        f.errors.push(
            Problem::error(at.clone(), "the calibration object needs at least 2 stations")
                .found(format!("{} station(s)", o.stations.len())),
        );
    }
    let mut out = Vec::new();
    let mut seen = BTreeSet::new();
    for (i, s) in o.stations.iter().enumerate() {
        let p = at.index(i);
        if !seen.insert(s.station) {
            f.errors.push(Problem::error(
                p.key("station"),
                format!("station {} is on the object twice", s.station),
            ));
        }
        if !stations.is_empty() && !stations.contains(&s.station) {
            f.errors.push(
                Problem::error(p.key("station"), "the object's station is not active")
                    .found(s.station.to_string())
                    .expected(format!("one of tracker.stations {stations:?}")),
            );
        }
        let r = match (s.quaternion_wxyz, s.euler_deg) {
            (Some(q), None) => {
                let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
                if (n - 1.0).abs() > 1e-3 {
                    f.errors.push(
                        Problem::error(p.key("quaternion_wxyz"), "not a unit quaternion")
                            .found(format!("{q:?} (norm {n:.4})"))
                            .expected("a quaternion [w, x, y, z] of norm 1"),
                    );
                    None
                } else {
                    quat_wxyz(q[0], q[1], q[2], q[3])
                }
            }
            (None, Some(e)) => Some(quat_from_fastrak_euler_deg(e[0], e[1], e[2])),
            (None, None) => {
                f.errors.push(
                    Problem::error(p.clone(), "the station's orientation on the object is missing")
                        .expected("quaternion_wxyz: [w, x, y, z] or euler_deg: [azimuth, elevation, roll]"),
                );
                None
            }
            (Some(_), Some(_)) => {
                f.errors.push(Problem::error(
                    p.key("euler_deg"),
                    "give quaternion_wxyz or euler_deg, not both",
                ));
                None
            }
        };
        let t = crate::common::geometry::Vec3::from(s.position_mm);
        if let Some(r) = r {
            out.push(StationPose {
                station: s.station,
                t,
                r,
            });
        }
    }
    out.sort_by_key(|s| s.station);
    for w in 0..out.len() {
        for v in w + 1..out.len() {
            if (out[w].t - out[v].t).norm() < 1.0 {
                f.errors.push(Problem::error(
                    at.clone(),
                    format!(
                        "stations {} and {} are less than 1 mm apart on the object",
                        out[w].station, out[v].station
                    ),
                ));
            }
        }
    }
    for s in stations {
        if !seen.contains(s) {
            f.warnings.push(Problem::warning(
                YamlPath::root().key("tracker").key("stations"),
                format!("station {s} is active but not on the calibration object: it is ingested but never paired"),
            ));
        }
    }
    (f.errors.len() == before).then(|| Object {
        name: o.name.clone(),
        stations: out,
    })
}

/// A session id must be usable as a folder name everywhere.
pub fn valid_id(id: &str) -> bool {
    !id.is_empty()
        && !id.starts_with('.')
        && id.len() <= 128
        && id
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

/// The file name without its extensions (`val_01.log.zst` → `val_01`).
pub fn stem(path: &Path) -> String {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    name.split('.').next().unwrap_or("").to_string()
}

/// `a/b/../c` → `a/c`, lexically (no file system access), keeping leading `..`s.
pub fn clean_path(path: &Path) -> PathBuf {
    use std::path::Component;
    let mut out: Vec<Component> = Vec::new();
    for c in path.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir if matches!(out.last(), Some(Component::Normal(_))) => {
                out.pop();
            }
            c => out.push(c),
        }
    }
    if out.is_empty() {
        PathBuf::from(".")
    } else {
        out.iter().collect()
    }
}

fn relative_display(path: &Path, base: &Path) -> String {
    pathdiff(path, &clean_path(base)).to_string_lossy().replace('\\', "/")
}

/// `path` relative to `base` when both are relative or both absolute (`../x` allowed).
fn pathdiff(path: &Path, base: &Path) -> PathBuf {
    use std::path::Component;
    let (p, b): (Vec<Component>, Vec<Component>) = (path.components().collect(), base.components().collect());
    if p.first().map(|c| matches!(c, Component::RootDir)) != b.first().map(|c| matches!(c, Component::RootDir)) {
        return path.to_path_buf();
    }
    let common = p.iter().zip(&b).take_while(|(x, y)| x == y).count();
    if b[common..].iter().any(|c| matches!(c, Component::ParentDir)) {
        return path.to_path_buf();
    }
    let mut out = PathBuf::new();
    for _ in common..b.len() {
        out.push("..");
    }
    for c in &p[common..] {
        out.push(c);
    }
    out
}

/// Validates a raw study. `base_dir` is the folder the study's paths are relative to.
pub fn validate(raw: &RawStudy, file: &str, base_dir: &Path) -> (Option<Study>, Findings) {
    let mut f = Findings::default();
    if raw.version != 1 {
        f.errors.push(
            Problem::error(YamlPath::root().key("version"), "unsupported study version")
                .found(raw.version.to_string())
                .expected("1"),
        );
    }
    let at_tracker = |k: &str| YamlPath::root().key("tracker").key(k);
    // The study's own units are needed only by sessions that do not set theirs.
    let base_needs_units = raw
        .sessions
        .iter()
        .any(|s| s.tracker.as_ref().is_none_or(|o| o.units.is_none()));
    let base_tracker = validate_tracker(&raw.tracker, &at_tracker, base_needs_units, &mut f);
    let needs_object = raw.sessions.iter().any(|s| s.role != RawRole::Measurement);
    let object = match &raw.object {
        Some(o) => validate_object(o, &raw.tracker.stations, &mut f),
        None if needs_object => {
            f.errors.push(
                Problem::error(
                    YamlPath::root().key("object"),
                    "calibration and validation sessions need the calibration object",
                )
                .expected("object: {stations: [{station, position_mm, euler_deg or quaternion_wxyz}, …]}"),
            );
            None
        }
        None => None,
    };
    let stages = validate_stages(&raw.stages, base_dir, &YamlPath::root().key("stages"), &mut f);
    if raw.sessions.is_empty() {
        f.errors.push(Problem::error(
            YamlPath::root().key("sessions"),
            "the study has no session",
        ));
    }
    let mut sessions: Vec<Session> = Vec::new();
    let mut ids: BTreeMap<String, YamlPath> = BTreeMap::new();
    for (i, s) in raw.sessions.iter().enumerate() {
        let sp = YamlPath::root().key("sessions").index(i);
        let tracker = match &s.tracker {
            None => base_tracker.clone(),
            Some(o) => {
                if o.stations.is_some()
                    || o.rate_hz.is_some()
                    || o.format.is_some()
                    || o.units.is_some()
                    || o.output_list.is_some()
                    || o.station_output_lists.is_some()
                    || o.table.is_some()
                {
                    let merged = merged_tracker(&raw.tracker, Some(o));
                    let sp2 = sp.clone();
                    let at = move |k: &str| {
                        // a field the override sets is reported there, others at tracker
                        let set = match k {
                            "stations" => o.stations.is_some(),
                            "format" => o.format.is_some(),
                            "output_list" => o.output_list.is_some(),
                            "station_output_lists" => o.station_output_lists.is_some(),
                            "units" => o.units.is_some(),
                            "rate_hz" => o.rate_hz.is_some(),
                            "table" => o.table.is_some(),
                            _ => false,
                        };
                        if set {
                            sp2.key("tracker").key(k)
                        } else {
                            YamlPath::root().key("tracker").key(k)
                        }
                    };
                    validate_tracker(&merged, &at, true, &mut f)
                } else {
                    base_tracker.clone()
                }
            }
        };
        if s.optical.is_some() && s.glob.is_some() {
            f.errors.push(
                Problem::error(sp.key("optical"), "an optical recording belongs to one session")
                    .expected("`optical` with `file`, not with `glob`"),
            );
        }
        if s.optical.is_some() && raw.optical.is_none() {
            f.errors.push(
                Problem::error(
                    sp.key("optical"),
                    "the study has no `optical` block naming the object's markers",
                )
                .expected("optical: {markers: [{label, position_mm}, …]} at the top level"),
            );
        }
        let mut files: Vec<(String, PathBuf, YamlPath)> = Vec::new();
        match (&s.file, &s.glob) {
            (Some(_), Some(_)) => f
                .errors
                .push(Problem::error(sp.key("glob"), "give `file` or `glob`, not both")),
            (None, None) => f.errors.push(
                Problem::error(sp.clone(), "the session names no raw file").expected("`file: path` or `glob: pattern`"),
            ),
            (Some(file), None) => match &s.id {
                None => f
                    .errors
                    .push(Problem::error(sp.key("id"), "a session given by `file` needs an `id`")),
                Some(id) => {
                    let path = clean_path(&base_dir.join(file));
                    if !path.is_file() {
                        f.file_problems.push(
                            Problem::error(sp.key("file"), "raw file not found")
                                .found(path.to_string_lossy().to_string()),
                        );
                    }
                    files.push((id.clone(), path, sp.key("id")));
                }
            },
            (None, Some(pattern)) => {
                let full = base_dir.join(pattern);
                match glob::glob(&full.to_string_lossy()) {
                    Err(e) => f
                        .errors
                        .push(Problem::error(sp.key("glob"), format!("not a valid glob: {e}")).found(pattern.clone())),
                    Ok(paths) => {
                        let mut matched: Vec<PathBuf> = paths
                            .filter_map(Result::ok)
                            .filter(|p| p.is_file())
                            .map(|p| clean_path(&p))
                            .collect();
                        matched.sort();
                        if matched.is_empty() {
                            f.file_problems.push(
                                Problem::error(sp.key("glob"), "the glob matches no file").found(pattern.clone()),
                            );
                        }
                        for p in matched {
                            let id = format!("{}{}", s.id.clone().unwrap_or_default(), stem(&p));
                            files.push((id, p, sp.key("glob")));
                        }
                    }
                }
            }
        }
        for (id, path, idp) in files {
            if !valid_id(&id) {
                f.errors.push(
                    Problem::error(idp.clone(), "not a valid session id")
                        .found(id.clone())
                        .expected("letters, digits, '-', '_' and '.', not starting with '.'"),
                );
                continue;
            }
            if let Some(first) = ids.get(&id) {
                f.errors.push(Problem::error(
                    idp.clone(),
                    format!("session id {id:?} is used twice (first at {first})"),
                ));
                continue;
            }
            ids.insert(id.clone(), idp);
            if let (Some(t), Some(o)) = (&tracker, &object)
                && s.role != RawRole::Measurement
            {
                let missing: Vec<u8> = o
                    .station_numbers()
                    .into_iter()
                    .filter(|st| !t.stations.contains(st))
                    .collect();
                if !missing.is_empty() {
                    f.errors.push(
                        Problem::error(
                            sp.key("tracker").key("stations"),
                            format!("session {id:?} lacks object station(s) {missing:?}"),
                        )
                        .expected("every station of the calibration object, for calibration and validation sessions"),
                    );
                    continue;
                }
            }
            if let Some(t) = &tracker {
                let optical = s.optical.as_ref().map(|o| {
                    let p = clean_path(&base_dir.join(o));
                    if !p.is_file() {
                        f.file_problems.push(
                            Problem::error(sp.key("optical"), "optical recording not found")
                                .found(p.to_string_lossy().to_string()),
                        );
                    }
                    let shown = relative_display(&p, base_dir);
                    (p, shown)
                });
                sessions.push(Session {
                    id,
                    role: s.role,
                    file: relative_display(&path, base_dir),
                    path,
                    tracker: t.clone(),
                    entry: i,
                    optical,
                });
            }
        }
    }
    sessions.sort_by(|a, b| a.id.cmp(&b.id));
    // A problem of the study's tracker is found again for every session inheriting it.
    for list in [&mut f.errors, &mut f.warnings] {
        let mut seen = BTreeSet::new();
        list.retain(|p| seen.insert((p.path.clone(), p.message.clone())));
    }
    let optical = raw.optical.as_ref().map(|o| {
        let at = YamlPath::root().key("optical");
        let markers: Vec<(String, crate::common::geometry::Vec3)> = o
            .markers
            .iter()
            .map(|m| (m.label.clone(), crate::common::geometry::Vec3::from(m.position_mm)))
            .collect();
        let pts: Vec<crate::common::geometry::Vec3> = markers.iter().map(|m| m.1).collect();
        if crate::truth::rigid::kabsch(&pts, &pts).is_none() {
            f.errors.push(
                Problem::error(at.key("markers"), "the markers do not fix the object's pose")
                    .expected("at least 3 markers, not collinear"),
            );
        }
        if !(o.max_residual_mm.is_finite() && o.max_residual_mm > 0.0) {
            f.errors.push(
                Problem::error(at.key("max_residual_mm"), "must be positive").found(o.max_residual_mm.to_string()),
            );
        }
        for (v, k) in [(o.max_lag_s, "max_lag_s"), (o.register_within_mm, "register_within_mm")] {
            if !(v.is_finite() && v > 0.0) {
                f.errors
                    .push(Problem::error(at.key(k), "must be positive").found(v.to_string()));
            }
        }
        OpticalSetup {
            markers,
            max_residual_mm: o.max_residual_mm,
            max_lag_s: o.max_lag_s,
            register_within_mm: o.register_within_mm,
            offset_s: o.offset_s.filter(|v| {
                let ok = v.is_finite();
                if !ok {
                    f.errors
                        .push(Problem::error(at.key("offset_s"), "must be a number of seconds").found(v.to_string()));
                }
                ok
            }),
        }
    });
    let variants = super::variants::expand(raw, &stages, base_dir, &mut f);
    // the direct fit needs an optical truth for every calibration session: say so now,
    // not after the ingest
    if let Some(v) = variants
        .iter()
        .find(|v| v.stages.fit.method == crate::fit::solve::Method::Direct)
        && let Some(s) = sessions
            .iter()
            .find(|s| s.role == RawRole::Calibration && s.optical.is_none())
    {
        f.errors.push(
            Problem::error(
                YamlPath::root().key("sessions").index(s.entry),
                format!(
                    "variant {} fits with `fit.method: direct`, which needs an optical truth for every calibration session; session {} has no `optical` recording",
                    v.name, s.id
                ),
            )
            .expected("an `optical: FILE` for each calibration session, or another fit.method"),
        );
    }
    if !f.errors.is_empty() {
        return (None, f);
    }
    let hash = blake3::hash(serde_json::to_string(raw).expect("serialisable").as_bytes())
        .to_hex()
        .to_string();
    let study = Study {
        name: raw.name.clone(),
        description: raw.description.clone(),
        file: file.to_string(),
        base_dir: base_dir.to_path_buf(),
        output_dir: clean_path(&base_dir.join(&raw.output)),
        object,
        optical,
        sessions,
        variants,
        stages,
        raw: raw.clone(),
        hash,
    };
    (Some(study), f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths() {
        assert_eq!(clean_path(Path::new("configs/../out")), PathBuf::from("out"));
        assert_eq!(clean_path(Path::new("../a/./b/../c")), PathBuf::from("../a/c"));
        assert_eq!(clean_path(Path::new("a/..")), PathBuf::from("."));
        assert_eq!(
            pathdiff(Path::new("sample_sessions/cal.log"), Path::new("configs")),
            PathBuf::from("../sample_sessions/cal.log")
        );
        assert_eq!(
            pathdiff(Path::new("configs/x.log"), Path::new("configs")),
            PathBuf::from("x.log")
        );
        assert_eq!(stem(Path::new("d/val_01.log.zst")), "val_01");
        assert!(valid_id("cal-01.a") && !valid_id(".hidden") && !valid_id("a b") && !valid_id(""));
    }
}
