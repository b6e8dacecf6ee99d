//! The semantic checks of a study, all at once: everything the schema cannot express
//! (stations that exist, output lists that parse, ids that are unique, files that exist,
//! parameters in range), each problem with its YAML path; the result is the validated
//! [`Study`].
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

use crate::common::geometry::Vec3;
use crate::common::object::Object;
use crate::config::object::validate_object;
use crate::config::paths::{as_written, clean_path, stem, valid_id};
use crate::config::problem::{Findings, Problem, YamlPath};
use crate::config::raw::{RawOpticalSetup, RawRole, RawSession, RawStudy, RawTrackerOverride};
use crate::config::stages::validate_stages;
use crate::config::study::{OpticalSetup, Session, Study, Tracker};
use crate::config::tracker::{merged_tracker, validate_tracker};
use crate::config::variants::Variant;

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
    let object = study_object(raw, &mut f);
    let stages = validate_stages(&raw.stages, base_dir, &YamlPath::root().key("stages"), &mut f);
    if raw.sessions.is_empty() {
        f.errors.push(Problem::error(
            YamlPath::root().key("sessions"),
            "the study has no session",
        ));
    }
    let sessions = validate_sessions(raw, (base_tracker.as_ref(), object.as_ref()), base_dir, &mut f);
    // A problem of the study's tracker is found again for every session inheriting it.
    for list in [&mut f.errors, &mut f.warnings] {
        let mut seen = BTreeSet::new();
        list.retain(|p| seen.insert((p.path.clone(), p.message.clone())));
    }
    let optical = raw.optical.as_ref().map(|o| validate_optical(o, &mut f));
    let variants = crate::config::variants::expand(raw, &stages, base_dir, &mut f);
    check_direct_fits(&variants, &sessions, &mut f);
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

/// The calibration object, required when a session is not a measurement.
fn study_object(raw: &RawStudy, f: &mut Findings) -> Option<Object> {
    let needs_object = raw.sessions.iter().any(|s| s.role != RawRole::Measurement);
    match &raw.object {
        Some(o) => validate_object(o, &raw.tracker.stations, f),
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
    }
}

/// Every session of every `sessions` entry, sorted by id.
fn validate_sessions(
    raw: &RawStudy,
    (base_tracker, object): (Option<&Tracker>, Option<&Object>),
    base_dir: &Path,
    f: &mut Findings,
) -> Vec<Session> {
    let mut sessions: Vec<Session> = Vec::new();
    let mut ids: BTreeMap<String, YamlPath> = BTreeMap::new();
    for (i, s) in raw.sessions.iter().enumerate() {
        let sp = YamlPath::root().key("sessions").index(i);
        let tracker = match &s.tracker {
            Some(o) if overrides_any(o) => {
                let merged = merged_tracker(&raw.tracker, Some(o));
                validate_tracker(&merged, &|k: &str| override_path(o, &sp, k), true, f)
            }
            _ => base_tracker.cloned(),
        };
        check_optical_entry(raw, s, &sp, f);
        for (id, path, idp) in session_files(s, &sp, base_dir, f) {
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
            if let (Some(t), Some(o)) = (&tracker, object)
                && s.role != RawRole::Measurement
                && !has_object_stations(&id, t, o, &sp, f)
            {
                continue;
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
                    let shown = as_written(&p, o, base_dir);
                    (p, shown)
                });
                sessions.push(Session {
                    id,
                    role: s.role,
                    file: as_written(&path, s.file.as_deref().or(s.glob.as_deref()).unwrap_or(""), base_dir),
                    path,
                    tracker: t.clone(),
                    entry: i,
                    optical,
                });
            }
        }
    }
    sessions.sort_by(|a, b| a.id.cmp(&b.id));
    sessions
}

/// Whether a session's tracker override sets anything.
fn overrides_any(o: &RawTrackerOverride) -> bool {
    o.stations.is_some()
        || o.rate_hz.is_some()
        || o.format.is_some()
        || o.units.is_some()
        || o.output_list.is_some()
        || o.station_output_lists.is_some()
        || o.table.is_some()
}

/// Where a tracker field of a session is written: at the override when it sets it, else
/// at the study's `tracker`.
fn override_path(o: &RawTrackerOverride, sp: &YamlPath, k: &str) -> YamlPath {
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
        sp.key("tracker").key(k)
    } else {
        YamlPath::root().key("tracker").key(k)
    }
}

/// An entry's `optical` needs `file` and the study's `optical` block.
fn check_optical_entry(raw: &RawStudy, s: &RawSession, sp: &YamlPath, f: &mut Findings) {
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
}

/// The sessions an entry names: `(id, path, where the id comes from)`, by `file` or by
/// `glob` (sorted).
fn session_files(s: &RawSession, sp: &YamlPath, base_dir: &Path, f: &mut Findings) -> Vec<(String, PathBuf, YamlPath)> {
    let mut files = Vec::new();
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
                        Problem::error(sp.key("file"), "raw file not found").found(path.to_string_lossy().to_string()),
                    );
                }
                files.push((id.clone(), path, sp.key("id")));
            }
        },
        (None, Some(pattern)) => match glob::glob(&base_dir.join(pattern).to_string_lossy()) {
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
                    f.file_problems
                        .push(Problem::error(sp.key("glob"), "the glob matches no file").found(pattern.clone()));
                }
                for p in matched {
                    let id = format!("{}{}", s.id.clone().unwrap_or_default(), stem(&p));
                    files.push((id, p, sp.key("glob")));
                }
            }
        },
    }
    files
}

/// Whether a calibration or validation session has every station of the object.
fn has_object_stations(id: &str, t: &Tracker, o: &Object, sp: &YamlPath, f: &mut Findings) -> bool {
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
    }
    missing.is_empty()
}

/// The `optical` block validated: markers that fix a pose, positive thresholds.
fn validate_optical(o: &RawOpticalSetup, f: &mut Findings) -> OpticalSetup {
    let at = YamlPath::root().key("optical");
    let markers: Vec<(String, Vec3)> = o
        .markers
        .iter()
        .map(|m| (m.label.clone(), Vec3::from(m.position_mm)))
        .collect();
    let pts: Vec<Vec3> = markers.iter().map(|m| m.1).collect();
    if crate::truth::rigid::kabsch(&pts, &pts).is_none() {
        f.errors.push(
            Problem::error(at.key("markers"), "the markers do not fix the object's pose")
                .expected("at least 3 markers, not collinear"),
        );
    }
    if !(o.max_residual_mm.is_finite() && o.max_residual_mm > 0.0) {
        f.errors
            .push(Problem::error(at.key("max_residual_mm"), "must be positive").found(o.max_residual_mm.to_string()));
    }
    for (v, k) in [(o.max_lag_s, "max_lag_s"), (o.register_within_mm, "register_within_mm")] {
        if !(v.is_finite() && v > 0.0) {
            f.errors
                .push(Problem::error(at.key(k), "must be positive").found(v.to_string()));
        }
    }
    let offset_s = o.offset_s.filter(|v| {
        let ok = v.is_finite();
        if !ok {
            f.errors
                .push(Problem::error(at.key("offset_s"), "must be a number of seconds").found(v.to_string()));
        }
        ok
    });
    OpticalSetup {
        markers,
        max_residual_mm: o.max_residual_mm,
        max_lag_s: o.max_lag_s,
        register_within_mm: o.register_within_mm,
        offset_s,
    }
}

/// The direct fit needs an optical truth for every calibration session: said now, not
/// after the ingest.
fn check_direct_fits(variants: &[Variant], sessions: &[Session], f: &mut Findings) {
    let direct = crate::fit::config::Method::Direct;
    if let Some(v) = variants.iter().find(|v| v.stages.fit.method == direct)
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
}
