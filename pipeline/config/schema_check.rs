//! Checks a YAML tree against the study's JSON Schema — the one generated from the raw
//! config types and committed in `schemas/` — and reports *every* structural problem at
//! once: unknown keys (with a suggestion), missing required keys, wrong types, values
//! outside an enumeration or a range, lists of the wrong length, duplicate keys.
//!
//! At the same time it turns the tree into a JSON value typed by the schema (a plain
//! scalar becomes a string, an integer or a boolean according to what the schema wants
//! there), which serde then deserialises into the raw types. The schema is therefore the
//! single description of the file's structure: the types generate it, the checker obeys it.
//!
//! It understands the subset of JSON Schema (draft 7) that schemars emits for our types:
//! `$ref`/`definitions`, `allOf` with one member, `type` (one or several), `enum`, `const`,
//! `oneOf`/`anyOf`, `properties`/`required`/`additionalProperties`, `items`,
//! `minItems`/`maxItems`, `minimum`/`maximum` (and their exclusive forms).
//!
//! **Repair, for one pass.** A key whose value is wrong, when the key is optional, is left
//! out of the value and its path listed in [`Checked::dropped`]: the rest of the study
//! can still be checked semantically in the same pass (a degree of 9 next to a misspelt
//! key), the semantic problems under a dropped path being left out (they would be about
//! its default, not what was written). A wrong required key, or a wrong list item (which
//! cannot be left out without renumbering the list), makes its parent wrong in turn.

use serde_json::{Map, Value};

use super::problem::{Problem, YamlPath, closest};
use super::yaml::{Kind, Node};

/// What checking a tree found.
#[derive(Clone, Debug, PartialEq)]
pub struct Checked {
    /// The tree typed by the schema, wrong optional keys left out; `None` when the root
    /// itself is wrong.
    pub value: Option<Value>,
    /// Every structural problem.
    pub problems: Vec<Problem>,
    /// The optional keys left out of `value` because their value was wrong.
    pub dropped: Vec<YamlPath>,
}

/// Checks `node` against `root` (a whole schema with its definitions).
pub fn check(node: &Node, root: &Value) -> Checked {
    let mut c = Checker {
        root,
        problems: Vec::new(),
        dropped: Vec::new(),
    };
    let value = c.check(node, root, &YamlPath::root());
    Checked {
        value,
        problems: c.problems,
        dropped: c.dropped,
    }
}

struct Checker<'a> {
    root: &'a Value,
    problems: Vec<Problem>,
    dropped: Vec<YamlPath>,
}

fn at(node: &Node, path: &YamlPath, message: impl Into<String>) -> Problem {
    Problem::error(path.clone(), message).at(node.line, node.col)
}

fn describe(node: &Node) -> String {
    match &node.kind {
        Kind::Scalar { text, plain: true } if node.is_null() => {
            if text.is_empty() {
                "nothing (null)".into()
            } else {
                format!("{text} (null)")
            }
        }
        Kind::Scalar { text, .. } => format!("{text:?}"),
        Kind::Seq(items) => format!("a list of {} items", items.len()),
        Kind::Map(_) => "a mapping".into(),
    }
}

fn type_phrase(t: &str, s: &Value) -> String {
    let range = match (
        s.get("minimum").and_then(Value::as_f64),
        s.get("maximum").and_then(Value::as_f64),
    ) {
        (Some(a), Some(b)) => format!(" from {a} to {b}"),
        (Some(a), None) if a == 0.0 && t == "integer" => " (0 or more)".to_string(),
        (Some(a), None) => format!(" of at least {a}"),
        (None, Some(b)) => format!(" of at most {b}"),
        _ => String::new(),
    };
    match t {
        "integer" => format!("an integer{range}"),
        "number" => format!("a number{range}"),
        "string" => "a string".into(),
        "boolean" => "true or false".into(),
        "array" => "a list".into(),
        "object" => "a mapping".into(),
        "null" => "nothing (null)".into(),
        other => other.to_string(),
    }
}

/// First sentence of a schema's description, for "expected" texts.
fn summary(s: &Value) -> Option<String> {
    let d = s.get("description")?.as_str()?;
    let first = d.split("\n\n").next().unwrap_or(d).replace('\n', " ");
    Some(first.trim().to_string())
}

fn parse_int(text: &str) -> Option<i64> {
    let t = text.strip_prefix('+').unwrap_or(text);
    if t.is_empty() || !t.trim_start_matches('-').chars().all(|c| c.is_ascii_digit()) {
        return None;
    }
    t.parse().ok()
}

fn parse_number(text: &str) -> Option<f64> {
    let t = text.strip_prefix('+').unwrap_or(text);
    let ok = !t.is_empty()
        && t.chars()
            .all(|c| c.is_ascii_digit() || matches!(c, '-' | '+' | '.' | 'e' | 'E'))
        && t.chars().any(|c| c.is_ascii_digit());
    if !ok {
        return None;
    }
    t.parse::<f64>().ok().filter(|v| v.is_finite())
}

fn parse_bool(text: &str) -> Option<bool> {
    match text {
        "true" | "True" | "TRUE" => Some(true),
        "false" | "False" | "FALSE" => Some(false),
        _ => None,
    }
}

impl<'a> Checker<'a> {
    fn resolve(&self, mut s: &'a Value) -> &'a Value {
        for _ in 0..64 {
            if let Some(r) = s.get("$ref").and_then(Value::as_str) {
                let mut target = self.root;
                for part in r.trim_start_matches("#/").split('/') {
                    match target.get(part) {
                        Some(t) => target = t,
                        None => return s,
                    }
                }
                s = target;
                continue;
            }
            if let Some(all) = s.get("allOf").and_then(Value::as_array)
                && all.len() == 1
                && s.get("type").is_none()
            {
                s = &all[0];
                continue;
            }
            break;
        }
        s
    }

    fn push(&mut self, p: Problem) {
        self.problems.push(p);
    }

    fn check(&mut self, node: &Node, schema: &'a Value, path: &YamlPath) -> Option<Value> {
        let s = self.resolve(schema);
        if s == &Value::Bool(true) {
            return Some(to_json_untyped(node));
        }
        if let Some(alts) = s.get("oneOf").or_else(|| s.get("anyOf")).and_then(Value::as_array) {
            return self.alternatives(node, s, alts, path);
        }
        if let Some(allowed) = s.get("enum").and_then(Value::as_array) {
            return self.enumeration(node, allowed, path, s);
        }
        if let Some(c) = s.get("const") {
            return self.enumeration(node, std::slice::from_ref(c), path, s);
        }
        let types: Vec<&str> = match s.get("type") {
            Some(Value::String(t)) => vec![t.as_str()],
            Some(Value::Array(ts)) => ts.iter().filter_map(Value::as_str).collect(),
            _ => return Some(to_json_untyped(node)),
        };
        if node.is_null() && types.contains(&"null") {
            return Some(Value::Null);
        }
        for t in &types {
            if let Some(v) = self.typed(node, t, s, path) {
                return v;
            }
        }
        let expected: Vec<String> = types
            .iter()
            .filter(|t| **t != "null")
            .map(|t| type_phrase(t, s))
            .collect();
        let mut p = at(node, path, format!("expected {}", expected.join(" or "))).found(describe(node));
        p.hint = summary(s);
        self.push(p);
        None
    }

    /// `Some(result)` if the node has the shape of `t` (the result may still be `None` if
    /// something inside is wrong); `None` if it does not have that shape at all.
    fn typed(&mut self, node: &Node, t: &str, s: &'a Value, path: &YamlPath) -> Option<Option<Value>> {
        match (t, &node.kind) {
            ("object", Kind::Map(entries)) => Some(self.object(node, entries, s, path)),
            ("array", Kind::Seq(items)) => Some(self.array(node, items, s, path)),
            ("string", Kind::Scalar { text, .. }) if !node.is_null() => Some(Some(Value::String(text.clone()))),
            ("boolean", Kind::Scalar { text, plain: true }) => parse_bool(text).map(|b| Some(Value::Bool(b))),
            ("integer", Kind::Scalar { text, plain: true }) => {
                let i = parse_int(text)?;
                Some(self.range(node, i as f64, s, path).then(|| Value::from(i)))
            }
            ("number", Kind::Scalar { text, plain: true }) => {
                let v = parse_number(text)?;
                let n = serde_json::Number::from_f64(v)?;
                Some(self.range(node, v, s, path).then_some(Value::Number(n)))
            }
            _ => None,
        }
    }

    fn range(&mut self, node: &Node, v: f64, s: &Value, path: &YamlPath) -> bool {
        let get = |k: &str| s.get(k).and_then(Value::as_f64);
        let bad = match () {
            _ if get("minimum").is_some_and(|m| v < m) => Some(format!("at least {}", get("minimum").unwrap())),
            _ if get("maximum").is_some_and(|m| v > m) => Some(format!("at most {}", get("maximum").unwrap())),
            _ if get("exclusiveMinimum").is_some_and(|m| v <= m) => {
                Some(format!("more than {}", get("exclusiveMinimum").unwrap()))
            }
            _ if get("exclusiveMaximum").is_some_and(|m| v >= m) => {
                Some(format!("less than {}", get("exclusiveMaximum").unwrap()))
            }
            _ => None,
        };
        match bad {
            Some(e) => {
                self.push(at(node, path, "value out of range").found(describe(node)).expected(e));
                false
            }
            None => true,
        }
    }

    fn object(&mut self, node: &Node, entries: &[(Node, Node)], s: &'a Value, path: &YamlPath) -> Option<Value> {
        let props = s.get("properties").and_then(Value::as_object);
        let additional = s.get("additionalProperties");
        let mut out = Map::new();
        let mut ok = true;
        let mut seen: Vec<&str> = Vec::new();
        for (k, v) in entries {
            let Kind::Scalar { text: key, .. } = &k.kind else {
                self.push(at(k, path, "keys must be plain names"));
                continue;
            };
            let child = path.key(key);
            if seen.contains(&key.as_str()) {
                self.push(at(k, &child, format!("duplicate key {key:?}")));
                continue;
            }
            seen.push(key);
            let sub = props.and_then(|p| p.get(key.as_str()));
            let sub = match (sub, additional) {
                (Some(sub), _) => sub,
                (None, Some(Value::Bool(false))) | (None, None) if props.is_some() => {
                    let names: Vec<&str> = props
                        .map(|p| p.keys().map(String::as_str).collect())
                        .unwrap_or_default();
                    let hint = closest(key, names.iter().copied());
                    let where_ = if path.0.is_empty() {
                        "the study".to_string()
                    } else {
                        path.to_string()
                    };
                    let mut p = at(k, &child, format!("unknown key {key:?} in {where_}"))
                        .expected(format!("one of: {}", names.join(", ")));
                    p.hint = hint.map(|h| format!("did you mean {h:?}?"));
                    self.push(p);
                    continue;
                }
                (None, Some(a)) => a,
                (None, None) => &Value::Bool(true),
            };
            let required = s
                .get("required")
                .and_then(Value::as_array)
                .is_some_and(|r| r.iter().any(|x| x.as_str() == Some(key.as_str())));
            match self.check(v, sub, &child) {
                Some(val) => {
                    out.insert(key.clone(), val);
                }
                None if required => ok = false,
                None => self.dropped.push(child),
            }
        }
        if let Some(req) = s.get("required").and_then(Value::as_array) {
            for r in req.iter().filter_map(Value::as_str) {
                if !seen.contains(&r) {
                    let sub = props.and_then(|p| p.get(r)).map(|sub| self.resolve(sub));
                    let mut p = at(node, &path.key(r), format!("missing required key {r:?}"));
                    p.expected = sub.and_then(summary);
                    self.push(p);
                    ok = false;
                }
            }
        }
        ok.then_some(Value::Object(out))
    }

    fn array(&mut self, node: &Node, items: &[Node], s: &'a Value, path: &YamlPath) -> Option<Value> {
        let min = s.get("minItems").and_then(Value::as_u64);
        let max = s.get("maxItems").and_then(Value::as_u64);
        let n = items.len() as u64;
        if min.is_some_and(|m| n < m) || max.is_some_and(|m| n > m) {
            let expected = match (min, max) {
                (Some(a), Some(b)) if a == b => format!("{a} items"),
                (Some(a), Some(b)) => format!("{a} to {b} items"),
                (Some(a), None) => format!("at least {a} items"),
                (None, Some(b)) => format!("at most {b} items"),
                (None, None) => unreachable!(),
            };
            self.push(
                at(node, path, "wrong number of items")
                    .found(describe(node))
                    .expected(expected),
            );
            return None;
        }
        let item_schema = s.get("items").unwrap_or(&Value::Bool(true));
        let mut out = Vec::with_capacity(items.len());
        let mut ok = true;
        for (i, it) in items.iter().enumerate() {
            match self.check(it, item_schema, &path.index(i)) {
                Some(v) => out.push(v),
                None => ok = false,
            }
        }
        ok.then_some(Value::Array(out))
    }

    fn enumeration(&mut self, node: &Node, allowed: &[Value], path: &YamlPath, s: &Value) -> Option<Value> {
        let names: Vec<String> = allowed
            .iter()
            .map(|v| v.as_str().map_or_else(|| v.to_string(), str::to_string))
            .collect();
        if let Kind::Scalar { text, .. } = &node.kind
            && let Some(i) = names.iter().position(|n| n == text)
        {
            return Some(allowed[i].clone());
        }
        let text = match &node.kind {
            Kind::Scalar { text, .. } => text.clone(),
            _ => String::new(),
        };
        let hint = closest(&text, names.iter().map(String::as_str)).map(|h| format!("did you mean {h:?}?"));
        let mut p = at(node, path, "unknown value")
            .found(describe(node))
            .expected(format!("one of: {}", names.join(", ")));
        p.hint = hint.or_else(|| summary(s));
        self.push(p);
        None
    }

    fn alternatives(&mut self, node: &Node, s: &'a Value, alts: &'a [Value], path: &YamlPath) -> Option<Value> {
        let resolved: Vec<&'a Value> = alts.iter().map(|a| self.resolve(a)).collect();
        let is_null_schema = |a: &Value| a.get("type").and_then(Value::as_str) == Some("null");
        if node.is_null() && resolved.iter().any(|a| is_null_schema(a)) {
            return Some(Value::Null);
        }
        let non_null: Vec<&'a Value> = resolved.into_iter().filter(|a| !is_null_schema(a)).collect();
        if non_null.len() == 1 {
            return self.check(node, non_null[0], path);
        }
        // string constants (documented enum variants)
        let consts: Vec<Value> = non_null
            .iter()
            .filter_map(|a| {
                a.get("const")
                    .cloned()
                    .or_else(|| a.get("enum").and_then(Value::as_array).cloned().map(Value::Array))
            })
            .flat_map(|v| match v {
                Value::Array(vs) => vs,
                v => vec![v],
            })
            .collect();
        let tagged: Vec<(&str, &'a Value)> = non_null
            .iter()
            .filter_map(|a| {
                let req = a.get("required")?.as_array()?;
                (req.len() == 1 && a.get("type").and_then(Value::as_str) == Some("object"))
                    .then(|| (req[0].as_str().unwrap_or(""), *a))
            })
            .collect();
        if let Kind::Map(entries) = &node.kind
            && entries.len() == 1
            && !tagged.is_empty()
        {
            let (k, _) = &entries[0];
            if let Kind::Scalar { text, .. } = &k.kind {
                if let Some((_, alt)) = tagged.iter().find(|(t, _)| t == text) {
                    return self.check(node, alt, path);
                }
                let names: Vec<&str> = tagged.iter().map(|(t, _)| *t).collect();
                let hint = closest(text, names.iter().copied()).map(|h| format!("did you mean {h:?}?"));
                let mut p = at(k, &path.key(text), format!("unknown kind {text:?}"))
                    .expected(format!("one of: {}", names.join(", ")));
                p.hint = hint;
                self.push(p);
                return None;
            }
        }
        if matches!(node.kind, Kind::Scalar { .. }) && !consts.is_empty() {
            let scalars_ok = consts.clone();
            let other: Vec<&'a Value> = non_null
                .iter()
                .copied()
                .filter(|a| a.get("const").is_none() && a.get("enum").is_none())
                .collect();
            if other.is_empty() {
                return self.enumeration(node, &scalars_ok, path, s);
            }
        }
        // try each alternative on a scratch checker; keep the best
        let mut best: Option<(usize, Vec<Problem>)> = None;
        for alt in &non_null {
            let mut scratch = Checker {
                root: self.root,
                problems: Vec::new(),
                dropped: Vec::new(),
            };
            if let Some(v) = scratch.check(node, alt, path)
                && scratch.problems.is_empty()
            {
                return Some(v);
            }
            let n = scratch.problems.len();
            if best.as_ref().is_none_or(|(b, _)| n < *b) {
                best = Some((n, scratch.problems));
            }
        }
        match best {
            Some((_, ps)) if !ps.is_empty() => self.problems.extend(ps),
            _ => {
                self.push(at(node, path, "value does not match any allowed form").found(describe(node)));
            }
        }
        None
    }
}

/// A node as JSON without a schema (used only where the schema allows anything).
fn to_json_untyped(node: &Node) -> Value {
    match &node.kind {
        _ if node.is_null() => Value::Null,
        Kind::Scalar { text, plain } => {
            if *plain {
                if let Some(b) = parse_bool(text) {
                    return Value::Bool(b);
                }
                if let Some(i) = parse_int(text) {
                    return Value::from(i);
                }
                if let Some(n) = parse_number(text).and_then(serde_json::Number::from_f64) {
                    return Value::Number(n);
                }
            }
            Value::String(text.clone())
        }
        Kind::Seq(items) => Value::Array(items.iter().map(to_json_untyped).collect()),
        Kind::Map(entries) => Value::Object(
            entries
                .iter()
                .map(|(k, v)| {
                    let key = match &k.kind {
                        Kind::Scalar { text, .. } => text.clone(),
                        _ => String::new(),
                    };
                    (key, to_json_untyped(v))
                })
                .collect(),
        ),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::yaml::parse;
    use serde_json::json;

    fn schema() -> Value {
        json!({
            "type": "object",
            "additionalProperties": false,
            "required": ["name", "degree"],
            "properties": {
                "name": {"type": "string", "description": "Name of the thing.\n\nMore."},
                "degree": {"type": "integer", "minimum": 1, "maximum": 6},
                "scale": {"type": ["number", "null"]},
                "flag": {"type": "boolean"},
                "role": {"$ref": "#/definitions/Role"},
                "xyz": {"type": "array", "items": {"type": "number"}, "minItems": 3, "maxItems": 3},
                "robust": {"oneOf": [
                    {"type": "string", "const": "none"},
                    {"type": "object", "required": ["huber"], "additionalProperties": false,
                     "properties": {"huber": {"type": "number", "exclusiveMinimum": 0}}}
                ]}
            },
            "definitions": {
                "Role": {"oneOf": [{"type": "string", "const": "calibration"}, {"type": "string", "const": "validation"}]}
            }
        })
    }

    fn run(text: &str) -> (Option<Value>, Vec<Problem>) {
        let c = check(&parse(text).unwrap(), &schema());
        (c.value, c.problems)
    }

    #[test]
    fn wrong_optional_keys_are_left_out_and_listed_wrong_required_ones_are_not() {
        let c = check(
            &parse("name: a\ndegree: 4\nflag: maybe\nxyz: [1, 2]\nextra: 1\n").unwrap(),
            &schema(),
        );
        assert_eq!(c.problems.len(), 3, "{:?}", c.problems);
        assert_eq!(c.value, Some(json!({"name": "a", "degree": 4})));
        let dropped: Vec<String> = c.dropped.iter().map(|p| p.to_string()).collect();
        assert_eq!(dropped, ["flag", "xyz"]);
        let c = check(&parse("name: a\ndegree: 9\nflag: true\n").unwrap(), &schema());
        assert_eq!((c.value, c.problems.len()), (None, 1), "a wrong required key");
    }

    #[test]
    fn good_document_is_typed_by_the_schema() {
        let (v, p) = run(
            "name: 001\ndegree: 4\nscale: 2\nflag: true\nrole: validation\nxyz: [1, 2.5, -3e2]\nrobust: {huber: 1.5}\n",
        );
        assert!(p.is_empty(), "{p:?}");
        assert_eq!(
            v.unwrap(),
            json!({"name": "001", "degree": 4, "scale": 2.0, "flag": true, "role": "validation", "xyz": [1.0, 2.5, -300.0], "robust": {"huber": 1.5}})
        );
    }

    #[test]
    fn every_problem_is_reported_with_its_place() {
        let (v, p) =
            run("degre: 4\ndegree: nine\nflag: yes\nrole: calib\nxyz: [1, 2]\nrobust: {hubr: 1}\nrobust: none\n");
        assert!(v.is_none());
        let msgs: Vec<String> = p
            .iter()
            .map(|p| format!("{}:{} {} {}", p.line, p.col, p.path, p.message))
            .collect();
        assert!(
            msgs.contains(&"1:1 degre unknown key \"degre\" in the study".to_string()),
            "{msgs:#?}"
        );
        assert_eq!(p[0].hint.as_deref(), Some("did you mean \"degree\"?"));
        assert!(
            msgs.contains(&"2:9 degree expected an integer from 1 to 6".to_string()),
            "{msgs:#?}"
        );
        assert!(
            msgs.contains(&"3:7 flag expected true or false".to_string()),
            "{msgs:#?}"
        );
        assert!(msgs.contains(&"4:7 role unknown value".to_string()), "{msgs:#?}");
        let role = p.iter().find(|p| p.path.to_string() == "role").unwrap();
        assert_eq!(role.hint.as_deref(), Some("did you mean \"calibration\"?"));
        assert!(msgs.contains(&"5:6 xyz wrong number of items".to_string()), "{msgs:#?}");
        assert!(
            msgs.iter().any(|m| m.starts_with("6:10 robust.hubr unknown kind")),
            "{msgs:#?}"
        );
        assert!(
            msgs.contains(&"7:1 robust duplicate key \"robust\"".to_string()),
            "{msgs:#?}"
        );
        let missing = p
            .iter()
            .find(|p| p.message.contains("missing required key \"name\""))
            .unwrap();
        assert_eq!(missing.expected.as_deref(), Some("Name of the thing."));
        assert_eq!(p.len(), 8, "{msgs:#?}");
    }

    #[test]
    fn ranges_and_nulls() {
        let (_, p) = run("name: a\ndegree: 0\nscale: ~\nrobust: {huber: 0}\n");
        let msgs: Vec<String> = p.iter().map(|p| format!("{} {:?}", p.path, p.expected)).collect();
        assert_eq!(
            msgs,
            vec!["degree Some(\"at least 1\")", "robust.huber Some(\"more than 0\")"]
        );
    }
}
