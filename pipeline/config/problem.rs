//! A problem found in a study file: where (file, line, column, YAML path), what was found,
//! what was expected, and a suggestion when a name looks misspelt.

use std::fmt;

/// One segment of a YAML path.
#[derive(Clone, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Seg {
    Key(String),
    Index(usize),
}

/// A YAML path such as `sessions[2].tracker.units`.
#[derive(Clone, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct YamlPath(pub Vec<Seg>);

impl YamlPath {
    pub fn root() -> YamlPath {
        YamlPath(Vec::new())
    }
    /// Whether `self` is `other` or lies under it.
    pub fn starts_with(&self, other: &YamlPath) -> bool {
        self.0.starts_with(&other.0)
    }
    pub fn key(&self, k: &str) -> YamlPath {
        let mut v = self.0.clone();
        v.push(Seg::Key(k.to_string()));
        YamlPath(v)
    }
    pub fn index(&self, i: usize) -> YamlPath {
        let mut v = self.0.clone();
        v.push(Seg::Index(i));
        YamlPath(v)
    }
    /// Parses `a.b[2].c`.
    pub fn parse(s: &str) -> YamlPath {
        let mut segs = Vec::new();
        for part in s.split('.').filter(|p| !p.is_empty()) {
            let (name, rest) = part.split_once('[').map_or((part, ""), |(n, r)| (n, r));
            if !name.is_empty() {
                segs.push(Seg::Key(name.to_string()));
            }
            for idx in rest.split('[') {
                if let Ok(i) = idx.trim_end_matches(']').parse() {
                    segs.push(Seg::Index(i));
                }
            }
        }
        YamlPath(segs)
    }
}

impl fmt::Display for YamlPath {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.0.is_empty() {
            return f.write_str("(top level)");
        }
        for (i, s) in self.0.iter().enumerate() {
            match s {
                Seg::Key(k) if i == 0 => write!(f, "{k}")?,
                Seg::Key(k) => write!(f, ".{k}")?,
                Seg::Index(n) => write!(f, "[{n}]")?,
            }
        }
        Ok(())
    }
}

/// Severity of a problem: errors make a study invalid, warnings do not.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Severity {
    Error,
    Warning,
}

/// One problem of a study.
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    pub severity: Severity,
    /// 1-based line and column in the study file (0 when unknown).
    pub line: usize,
    pub col: usize,
    pub path: YamlPath,
    /// What is wrong.
    pub message: String,
    /// The offending value as written, if any.
    pub found: Option<String>,
    /// What was expected.
    pub expected: Option<String>,
    /// A suggestion ("did you mean …").
    pub hint: Option<String>,
}

impl Problem {
    pub fn error(path: YamlPath, message: impl Into<String>) -> Problem {
        Problem {
            severity: Severity::Error,
            line: 0,
            col: 0,
            path,
            message: message.into(),
            found: None,
            expected: None,
            hint: None,
        }
    }
    pub fn warning(path: YamlPath, message: impl Into<String>) -> Problem {
        Problem {
            severity: Severity::Warning,
            ..Problem::error(path, message)
        }
    }
    pub fn found(mut self, v: impl Into<String>) -> Problem {
        self.found = Some(v.into());
        self
    }
    pub fn expected(mut self, v: impl Into<String>) -> Problem {
        self.expected = Some(v.into());
        self
    }
    pub fn hint(mut self, v: impl Into<String>) -> Problem {
        self.hint = Some(v.into());
        self
    }
    pub fn at(mut self, line: usize, col: usize) -> Problem {
        self.line = line;
        self.col = col;
        self
    }

    /// `file:line:col: error: path: message (found …; expected …; hint)`.
    pub fn render(&self, file: &str) -> String {
        let sev = match self.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        let mut s = if self.line > 0 {
            format!(
                "{file}:{}:{}: {sev}: {}: {}",
                self.line, self.col, self.path, self.message
            )
        } else {
            format!("{file}: {sev}: {}: {}", self.path, self.message)
        };
        if let Some(f) = &self.found {
            s.push_str(&format!("\n    found:    {f}"));
        }
        if let Some(e) = &self.expected {
            s.push_str(&format!("\n    expected: {e}"));
        }
        if let Some(h) = &self.hint {
            s.push_str(&format!("\n    hint:     {h}"));
        }
        s
    }
}

/// Levenshtein distance between two strings (by characters).
pub fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for (i, ca) in a.chars().enumerate() {
        cur[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

/// The candidate closest to `word`, if it is close enough to be a likely misspelling
/// (case-insensitive): the only candidate `word` is a prefix of (3 characters or more), or
/// the nearest within an edit distance of a third of the word's length (at least 1).
pub fn closest<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let lw = word.to_lowercase();
    let candidates: Vec<&'a str> = candidates.into_iter().collect();
    if lw.chars().count() >= 3 {
        let prefixed: Vec<&'a str> = candidates
            .iter()
            .copied()
            .filter(|c| c.to_lowercase().starts_with(&lw) && c.len() > lw.len())
            .collect();
        if prefixed.len() == 1 {
            return Some(prefixed[0]);
        }
    }
    let limit = (word.chars().count() / 3).max(1);
    candidates
        .into_iter()
        .map(|c| (edit_distance(&lw, &c.to_lowercase()), c))
        .filter(|(d, _)| *d <= limit)
        .min_by_key(|(d, c)| (*d, c.len()))
        .map(|(_, c)| c)
}

/// What validation found besides errors.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Findings {
    pub errors: Vec<Problem>,
    pub warnings: Vec<Problem>,
    /// Missing files and empty globs: errors for `check`, per-session failures for `run`.
    pub file_problems: Vec<Problem>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_and_suggestions() {
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(closest("degre", ["degree", "method", "ridge"]), Some("degree"));
        assert_eq!(closest("calib", ["calibration", "validation"]), Some("calibration"));
        assert_eq!(closest("ca", ["calibration", "validation"]), None);
        assert_eq!(
            closest("Calibraton", ["calibration", "validation"]),
            Some("calibration")
        );
        assert_eq!(closest("zzz", ["degree"]), None);
    }

    #[test]
    fn paths_print_and_parse() {
        let p = YamlPath::root().key("sessions").index(2).key("tracker").key("units");
        assert_eq!(p.to_string(), "sessions[2].tracker.units");
        assert_eq!(YamlPath::parse("sessions[2].tracker.units"), p);
        assert_eq!(YamlPath::parse("a[1][2]").0.len(), 3);
    }
}
