//! Variants and sweeps: a study's `variants:` and `sweeps:` expanded into the list of
//! [`Variant`]s that run.
//!
//! An override names a parameter by its dotted path under `stages` (`fit.degree`,
//! `filter.calibration.subsample.frames`) and is applied to the JSON form of the study's
//! `stages` (missing groups such as `subsample` are created), which is then read back
//! through the same typed, `deny_unknown_fields` path as the file itself and validated by
//! the same checks. Problems point at the override that caused them
//! (`sweeps[0].over[1].values[2]`, `variants[3].set.fit.degree`).
//!
//! Decisions:
//! - Without `variants` and `sweeps` the stages as written run as the variant `default`;
//!   with them, only the declared variants run (a variant with an empty `set` keeps the
//!   stages as written among them).
//! - A sweep is the cartesian product of its axes, the first axis varying slowest.
//! - `repeat: N` runs each point N times, adding 0 … N−1 to every `subsample.seed` (the
//!   calibration's and the validation's): the repeats differ exactly in their random
//!   choices. Repeats of a study without subsampling are identical, and say so (warning).
//! - Names: given, or `key=value` of each override (the parameter's last path segment; the
//!   whole path where two would clash) joined by `_`, after the sweep's name; repeats end
//!   in `_r1` … `_rN`. Names are folder names: letters, digits and `._=+-` only.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use serde_json::Value;

use crate::config::problem::{Findings, Problem, Seg, YamlPath};
use crate::config::raw::RawStudy;
use crate::config::stages::{RawStages, Stages, validate_stages};

/// A named set of stage parameters: everything after pair metrics runs once per variant.
#[derive(Clone, Debug, PartialEq)]
pub struct Variant {
    pub name: String,
    pub stages: Stages,
    pub raw: RawStages,
    /// The name without the repeat suffix: the repeats of one point share it.
    pub group: String,
    /// The sweep it belongs to.
    pub sweep: Option<String>,
    /// 1-based repeat, and the number of repeats.
    pub repeat: usize,
    pub repeats: usize,
    /// The overridden parameters as (dotted path, value as written), in declaration order:
    /// for a sweep, its axes first.
    pub params: Vec<(String, Value)>,
}

/// One variant to build: where it is declared and what it changes.
struct Spec {
    name: Option<String>,
    sweep: Option<String>,
    /// (path, value, where the value is written)
    overrides: Vec<(String, Value, YamlPath)>,
    repeats: usize,
    at: YamlPath,
}

/// Whether `name` can be a variant's (folder) name.
pub fn valid_name(name: &str) -> bool {
    !name.is_empty() && !name.starts_with('.') && name.chars().all(|c| c.is_ascii_alphanumeric() || "._=+-".contains(c))
}

/// A value as it appears in a derived name.
fn value_text(v: &Value) -> String {
    let raw = match v {
        Value::String(s) => s.clone(),
        Value::Array(a) if a.is_empty() => "none".into(),
        Value::Array(a) => a.iter().map(value_text).collect::<Vec<_>>().join("+"),
        Value::Object(m) => m
            .iter()
            .map(|(k, v)| format!("{k}-{}", value_text(v)))
            .collect::<Vec<_>>()
            .join("+"),
        Value::Null => "none".into(),
        other => other.to_string(),
    };
    raw.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || "._=+-".contains(c) {
                c
            } else {
                '-'
            }
        })
        .collect()
}

/// `key=value` parts of a derived name: the last path segment, or the whole path where
/// two overrides end in the same segment.
fn derived_name(prefix: Option<&str>, overrides: &[(String, Value, YamlPath)]) -> String {
    let last = |p: &str| p.rsplit('.').next().unwrap_or(p).to_string();
    let mut count: BTreeMap<String, usize> = BTreeMap::new();
    for (p, _, _) in overrides {
        *count.entry(last(p)).or_default() += 1;
    }
    let mut parts: Vec<String> = prefix.map(str::to_string).into_iter().collect();
    for (p, v, _) in overrides {
        let key = if count[&last(p)] > 1 { p.clone() } else { last(p) };
        parts.push(format!("{key}={}", value_text(v)));
    }
    if parts.is_empty() {
        "base".into()
    } else {
        parts.join("_")
    }
}

/// Sets `path` (dotted) in `root`, creating missing groups.
/// Why an override's path cannot be set.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
enum SetPathError {
    #[error("{0:?} is not a dotted parameter path")]
    NotAPath(String),
    #[error("{0} is a value, not a group of parameters")]
    NotAGroup(String),
}

fn set_path(root: &mut Value, path: &str, value: Value) -> Result<(), SetPathError> {
    let segs: Vec<&str> = path.split('.').collect();
    if segs.iter().any(|s| s.is_empty()) {
        return Err(SetPathError::NotAPath(path.to_string()));
    }
    let mut node = root;
    for (i, seg) in segs.iter().enumerate() {
        if node.is_null() {
            *node = Value::Object(Default::default());
        }
        let Value::Object(map) = node else {
            return Err(SetPathError::NotAGroup(segs[..i].join(".")));
        };
        if i + 1 == segs.len() {
            map.insert(seg.to_string(), value);
            return Ok(());
        }
        node = map.entry(seg.to_string()).or_insert(Value::Null);
    }
    unreachable!("a path has at least one segment")
}

/// Adds `r` to every `subsample.seed`; whether there was one.
fn shift_seeds(stages: &mut Value, r: u64) -> bool {
    let mut any = false;
    for role in ["calibration", "validation"] {
        if let Some(sub) = stages.pointer_mut(&format!("/filter/{role}/subsample"))
            && let Value::Object(m) = sub
        {
            let seed = m.get("seed").and_then(Value::as_u64).unwrap_or(0);
            m.insert("seed".into(), Value::from(seed.wrapping_add(r)));
            any = true;
        }
    }
    any
}

/// The variants of a study (and problems in `f`). `base` is the validated `stages`.
pub fn expand(raw: &RawStudy, base: &Stages, base_dir: &Path, f: &mut Findings) -> Vec<Variant> {
    if raw.variants.is_empty() && raw.sweeps.is_empty() {
        return vec![Variant {
            name: "default".into(),
            stages: base.clone(),
            raw: raw.stages.clone(),
            group: "default".into(),
            sweep: None,
            repeat: 1,
            repeats: 1,
            params: Vec::new(),
        }];
    }
    let mut specs = Vec::new();
    for (i, v) in raw.variants.iter().enumerate() {
        let at = YamlPath::root().key("variants").index(i);
        specs.push(Spec {
            name: v.name.clone(),
            sweep: None,
            overrides: v
                .set
                .iter()
                .map(|(k, val)| (k.clone(), val.clone(), at.key("set").key(k)))
                .collect(),
            repeats: v.repeat,
            at,
        });
    }
    for (i, s) in raw.sweeps.iter().enumerate() {
        specs.extend(sweep_specs(s, &YamlPath::root().key("sweeps").index(i), f));
    }
    let base_json = serde_json::to_value(&raw.stages).expect("serialisable");
    let mut out: Vec<Variant> = Vec::new();
    let mut names: BTreeMap<String, YamlPath> = BTreeMap::new();
    for spec in specs {
        build(&spec, &base_json, base_dir, (&mut out, &mut names), f);
    }
    check_reference_names(raw, &out, f);
    out
}

/// The points of a sweep: the cartesian product of its axes, first axis slowest.
fn sweep_specs(s: &crate::config::raw::RawSweep, at: &YamlPath, f: &mut Findings) -> Vec<Spec> {
    if s.over.is_empty() || s.over.iter().any(|a| a.values.is_empty()) {
        f.errors.push(
            Problem::error(at.key("over"), "a sweep needs at least one parameter, each with values")
                .expected("over: [{param: fit.degree, values: [2, 3, 4]}]"),
        );
        return Vec::new();
    }
    let mut seen = BTreeSet::new();
    for (j, a) in s.over.iter().enumerate() {
        if !seen.insert(&a.param) || s.set.contains_key(&a.param) {
            f.errors.push(
                Problem::error(
                    at.key("over").index(j).key("param"),
                    "this parameter is set twice in the sweep",
                )
                .found(a.param.clone()),
            );
        }
    }
    let mut points: Vec<Vec<usize>> = vec![Vec::new()];
    for a in &s.over {
        points = points
            .into_iter()
            .flat_map(|p| {
                (0..a.values.len()).map(move |k| {
                    let mut q = p.clone();
                    q.push(k);
                    q
                })
            })
            .collect();
    }
    let mut specs = Vec::new();
    for p in points {
        let mut overrides: Vec<(String, Value, YamlPath)> = s
            .over
            .iter()
            .zip(&p)
            .enumerate()
            .map(|(j, (a, &k))| {
                (
                    a.param.clone(),
                    a.values[k].clone(),
                    at.key("over").index(j).key("values").index(k),
                )
            })
            .collect();
        let shared: Vec<(String, Value, YamlPath)> = s
            .set
            .iter()
            .map(|(k, v)| (k.clone(), v.clone(), at.key("set").key(k)))
            .collect();
        let name = derived_name(Some(&s.name), &overrides);
        overrides.extend(shared);
        specs.push(Spec {
            name: Some(name),
            sweep: Some(s.name.clone()),
            overrides,
            repeats: s.repeat,
            at: at.clone(),
        });
    }
    if !valid_name(&s.name) {
        f.errors.push(
            Problem::error(at.key("name"), "a sweep's name must be letters, digits and ._=+-").found(s.name.clone()),
        );
    }
    specs
}

/// A spec's variants (one per repeat), appended to `out`; their names in `names`.
fn build(
    spec: &Spec,
    base_json: &Value,
    base_dir: &Path,
    (out, names): (&mut Vec<Variant>, &mut BTreeMap<String, YamlPath>),
    f: &mut Findings,
) {
    if spec.repeats == 0 {
        f.errors
            .push(Problem::error(spec.at.key("repeat"), "must be at least 1").found("0"));
        return;
    }
    let mut json = base_json.clone();
    let mut bad = false;
    for (path, value, at) in &spec.overrides {
        if let Err(e) = set_path(&mut json, path, value.clone()) {
            f.errors
                .push(Problem::error(at.clone(), e.to_string()).found(path.clone()));
            bad = true;
        }
    }
    if bad {
        return;
    }
    let group = spec.name.clone().unwrap_or_else(|| derived_name(None, &spec.overrides));
    if !valid_name(&group) {
        f.errors.push(
            Problem::error(
                spec.at.key("name"),
                "a variant's name must be letters, digits and ._=+-",
            )
            .found(group.clone()),
        );
        return;
    }
    for r in 0..spec.repeats {
        let mut j = json.clone();
        let random = shift_seeds(&mut j, r as u64);
        if spec.repeats > 1 && !random && r == 0 {
            f.warnings.push(Problem::warning(
                spec.at.key("repeat"),
                "the repeats are identical: no filter.*.subsample draws frames at random",
            ));
        }
        let Some((raw_stages, stages)) = stages_of(spec, j, base_dir, f) else {
            break;
        };
        let name = if spec.repeats > 1 {
            format!("{group}_r{}", r + 1)
        } else {
            group.clone()
        };
        if let Some(first) = names.get(&name) {
            f.errors.push(Problem::error(
                spec.at.clone(),
                format!("variant name {name:?} is used twice (first at {first})"),
            ));
            break;
        }
        names.insert(name.clone(), spec.at.clone());
        out.push(Variant {
            name,
            stages,
            raw: raw_stages,
            group: group.clone(),
            sweep: spec.sweep.clone(),
            repeat: r + 1,
            repeats: spec.repeats,
            params: spec.overrides.iter().map(|(p, v, _)| (p.clone(), v.clone())).collect(),
        });
    }
}

/// The overridden `stages` read back through the typed path and validated; problems are
/// pointed at the override that caused them. `None` when there is one.
fn stages_of(spec: &Spec, json: Value, base_dir: &Path, f: &mut Findings) -> Option<(RawStages, Stages)> {
    let raw_stages: RawStages = match serde_path_to_error::deserialize(json) {
        Ok(s) => s,
        Err(e) => {
            let inner = e.path().to_string();
            let at = culprit(&spec.overrides, &YamlPath::parse(&inner)).unwrap_or_else(|| spec.at.clone());
            f.errors.push(Problem::error(at, e.inner().to_string()).found(inner));
            return None;
        }
    };
    let mut local = Findings::default();
    let stages = validate_stages(&raw_stages, base_dir, &YamlPath::root().key("stages"), &mut local);
    let mut failed = false;
    for mut p in local.errors {
        let param = YamlPath(p.path.0.iter().skip(1).cloned().collect());
        // a problem of the stages as written is reported there already
        if let Some(at) = culprit(&spec.overrides, &param) {
            p.path = at;
            f.errors.push(p);
        }
        failed = true;
    }
    f.file_problems.extend(local.file_problems);
    (!failed).then_some((raw_stages, stages))
}

/// Every `reference.rows` key must name a variant or a variant group.
fn check_reference_names(raw: &RawStudy, variants: &[Variant], f: &mut Findings) {
    let Some(reference) = &raw.reference else { return };
    for name in reference.rows.keys() {
        if !variants.iter().any(|v| v.name == *name || v.group == *name) {
            let groups: Vec<&str> = variants.iter().map(|v| v.group.as_str()).collect();
            let mut p = Problem::error(
                YamlPath::root().key("reference").key("rows").key(name),
                "no variant or variant group has this name",
            )
            .found(name.clone());
            if let Some(h) = crate::config::problem::closest(name, groups.iter().copied()) {
                p = p.hint(format!("did you mean {h:?}?"));
            }
            f.errors.push(p);
        }
    }
}

/// The override responsible for a problem at parameter path `param` (under `stages`).
fn culprit(overrides: &[(String, Value, YamlPath)], param: &YamlPath) -> Option<YamlPath> {
    let keys: Vec<String> = param
        .0
        .iter()
        .filter_map(|s| match s {
            Seg::Key(k) => Some(k.clone()),
            Seg::Index(_) => None,
        })
        .collect();
    overrides
        .iter()
        .filter(|(p, _, _)| {
            let segs: Vec<&str> = p.split('.').collect();
            let n = segs.len().min(keys.len());
            n > 0 && segs[..n].iter().zip(&keys[..n]).all(|(a, b)| a == b)
        })
        .max_by_key(|(p, _, _)| p.len())
        .map(|(_, _, at)| at.clone())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn load(text: &str) -> Result<crate::config::load::Loaded, crate::config::load::StudyError> {
        crate::config::load::load_str(text, "t.yaml", Path::new("."))
    }

    const HEAD: &str = "version: 1\nname: t\ntracker: {format: fastrak_ascii, stations: [1, 2], units: in}\nobject:\n  stations:\n    - {station: 1, position_mm: [0, 0, 0], euler_deg: [0, 0, 0]}\n    - {station: 2, position_mm: [100, 0, 0], euler_deg: [0, 0, 0]}\nsessions: [{id: a, role: calibration, file: a.log}]\n";

    #[test]
    fn sweeps_expand_into_the_cartesian_product_with_repeats() {
        let text = format!(
            "{HEAD}stages:\n  filter:\n    calibration: {{subsample: {{frames: 10, seed: 7}}}}\nsweeps:\n  - name: frames\n    set: {{fit.degree: 2}}\n    over:\n      - {{param: filter.calibration.subsample.frames, values: [5, 25]}}\n      - {{param: fit.method, values: [difference, gradient]}}\n    repeat: 3\n"
        );
        let l = load(&text).unwrap();
        let v = &l.study.variants;
        assert_eq!(v.len(), 12);
        assert_eq!(v[0].name, "frames_frames=5_method=difference_r1");
        assert_eq!(v[11].name, "frames_frames=25_method=gradient_r3");
        assert_eq!(v[0].group, "frames_frames=5_method=difference");
        assert_eq!(v[0].stages.fit.degree, 2);
        assert_eq!(v[3].stages.fit.method, crate::fit::config::Method::Gradient);
        let seeds: Vec<u64> = v[..3]
            .iter()
            .map(|x| x.stages.filter_calibration.subsample.as_ref().unwrap().seed)
            .collect();
        assert_eq!(seeds, [7, 8, 9]);
        assert_eq!(v[6].stages.filter_calibration.subsample.as_ref().unwrap().frames, 25);
        assert_eq!(v[0].params[0].0, "filter.calibration.subsample.frames");
    }

    #[test]
    fn variants_create_missing_groups_and_derive_names() {
        let text = format!(
            "{HEAD}variants:\n  - set: {{filter.calibration.subsample.frames: 50, pairs.align: none}}\n  - name: reference\n"
        );
        let l = load(&text).unwrap();
        let v = &l.study.variants;
        assert_eq!(v.len(), 2);
        assert_eq!(v[0].name, "frames=50_align=none");
        assert_eq!(value_text(&serde_json::json!([])), "none");
        assert_eq!(
            value_text(&serde_json::json!({"frames": 5, "per_zone": true})),
            "frames-5+per_zone-true"
        );
        let s = v[0].stages.filter_calibration.subsample.as_ref().unwrap();
        assert_eq!((s.frames, s.seed), (50, 0));
        assert_eq!(v[1].name, "reference");
        assert_eq!(v[1].stages, l.study.stages);
    }

    #[test]
    fn bad_overrides_point_at_the_override() {
        let text = format!(
            "{HEAD}variants:\n  - set: {{fit.degre: 3}}\n  - set: {{fit.degree: 9}}\nsweeps:\n  - name: s\n    over: [{{param: fit.method, values: [difference, gradiant]}}]\n"
        );
        let e = load(&text).unwrap_err();
        let crate::config::load::StudyError::Invalid { problems, .. } = e else {
            panic!()
        };
        let paths: Vec<String> = problems.iter().map(|p| p.path.to_string()).collect();
        assert!(paths.contains(&"variants[0].set.fit.degre".to_string()), "{paths:?}");
        assert!(paths.contains(&"variants[1].set.fit.degree".to_string()), "{paths:?}");
        assert!(paths.contains(&"sweeps[0].over[0].values[1]".to_string()), "{paths:?}");
        let unknown = problems
            .iter()
            .find(|p| p.path.to_string() == "variants[0].set.fit.degre")
            .unwrap();
        assert!(unknown.message.contains("unknown field"), "{}", unknown.message);
        assert!(unknown.line > 0, "located in the file");
        let degree = problems
            .iter()
            .find(|p| p.path.to_string() == "variants[1].set.fit.degree")
            .unwrap();
        assert_eq!(degree.line, 11);
    }

    #[test]
    fn reference_rows_must_name_variants_or_groups() {
        let text = format!(
            "{HEAD}sweeps:\n  - {{name: s, over: [{{param: fit.degree, values: [2, 3]}}], repeat: 2}}\nreference:\n  source: thesis\n  rows:\n    s_degree=2: {{distance_mm: [6.0, 2.9]}}\n    s_degree=3_r1: {{rotation_deg: [0.5, 0.1]}}\n    s_degre=3: {{distance_mm: [1, 1]}}\n"
        );
        let Err(crate::config::load::StudyError::Invalid { problems, .. }) = load(&text) else {
            panic!("accepted")
        };
        assert_eq!(problems.len(), 1, "{problems:?}");
        assert_eq!(problems[0].path.to_string(), "reference.rows.s_degre=3");
        assert_eq!(problems[0].hint.as_deref(), Some("did you mean \"s_degree=3\"?"));
    }

    #[test]
    fn names_must_be_unique_and_repeats_need_randomness() {
        let text = format!("{HEAD}variants:\n  - {{name: x, set: {{fit.degree: 3}}}}\n  - {{name: x}}\n");
        assert!(load(&text).is_err());
        let text = format!("{HEAD}variants:\n  - {{name: y, repeat: 2}}\n");
        let l = load(&text).unwrap();
        assert_eq!(l.study.variants.len(), 2);
        assert!(l.warnings.iter().any(|w| w.message.contains("identical")));
    }
}
