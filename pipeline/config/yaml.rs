//! The only place that knows the YAML library: study text → a tree of [`Node`]s that keep
//! their line and column, so that every later problem can point at the offending text.
//!
//! Scalars keep their source text and whether they were quoted; they are typed later,
//! against the schema (a plain `001` is the string `"001"` where a string is expected, and
//! the integer 1 where an integer is). Aliases are expanded; a second document is an error.

use saphyr_parser::{Event, Parser, ScalarStyle};

/// A YAML node with its position (1-based line and column).
#[derive(Clone, Debug, PartialEq)]
pub struct Node {
    pub kind: Kind,
    pub line: usize,
    pub col: usize,
}

/// The shape of a node.
#[derive(Clone, Debug, PartialEq)]
pub enum Kind {
    /// A scalar; `plain` is false when it was quoted or a block scalar.
    Scalar {
        text: String,
        plain: bool,
    },
    Seq(Vec<Node>),
    /// Entries in file order; duplicate keys are kept here and reported by the checker.
    Map(Vec<(Node, Node)>),
}

impl Node {
    /// Whether this is a plain null (`~`, `null`, or nothing).
    pub fn is_null(&self) -> bool {
        matches!(&self.kind, Kind::Scalar { text, plain: true } if matches!(text.as_str(), "" | "~" | "null" | "Null" | "NULL"))
    }

    /// Follows a path of keys and indices.
    pub fn get(&self, path: &super::problem::YamlPath) -> Option<&Node> {
        use super::problem::Seg;
        let mut n = self;
        for seg in &path.0 {
            n = match (seg, &n.kind) {
                (Seg::Key(k), Kind::Map(entries)) => {
                    &entries
                        .iter()
                        .find(|(key, _)| matches!(&key.kind, Kind::Scalar { text, .. } if text == k))?
                        .1
                }
                (Seg::Index(i), Kind::Seq(items)) => items.get(*i)?,
                _ => return None,
            };
        }
        Some(n)
    }

    /// The deepest node along `path` that exists (for locating problems about missing keys).
    pub fn nearest(&self, path: &super::problem::YamlPath) -> &Node {
        let mut best = self;
        for n in 0..=path.0.len() {
            match self.get(&super::problem::YamlPath(path.0[..n].to_vec())) {
                Some(node) => best = node,
                None => break,
            }
        }
        best
    }
}

/// A YAML syntax error.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("{line}:{col}: {message}")]
pub struct SyntaxError {
    pub line: usize,
    pub col: usize,
    pub message: String,
}

/// Parses YAML text into a tree. An empty document is an empty map.
pub fn parse(text: &str) -> Result<Node, SyntaxError> {
    let mut parser = Parser::new_from_str(text);
    let mut stack: Vec<Frame> = Vec::new();
    let mut anchors: std::collections::HashMap<usize, Node> = std::collections::HashMap::new();
    let mut root: Option<Node> = None;
    let mut documents = 0;
    while let Some(ev) = parser.next_event() {
        let (ev, span) = ev.map_err(|e| SyntaxError {
            line: e.marker().line(),
            col: e.marker().col() + 1,
            message: e.info().to_string(),
        })?;
        let (line, col) = (span.start.line(), span.start.col() + 1);
        let node = match ev {
            Event::DocumentStart(_) => {
                documents += 1;
                if documents > 1 {
                    return Err(SyntaxError {
                        line,
                        col,
                        message: "a study file holds one YAML document".into(),
                    });
                }
                continue;
            }
            Event::StreamStart | Event::StreamEnd | Event::DocumentEnd | Event::Nothing => continue,
            Event::SequenceStart(anchor, _) => {
                stack.push(Frame {
                    node: Node {
                        kind: Kind::Seq(Vec::new()),
                        line,
                        col,
                    },
                    anchor,
                    key: None,
                });
                continue;
            }
            Event::MappingStart(anchor, _) => {
                stack.push(Frame {
                    node: Node {
                        kind: Kind::Map(Vec::new()),
                        line,
                        col,
                    },
                    anchor,
                    key: None,
                });
                continue;
            }
            Event::SequenceEnd | Event::MappingEnd => {
                let f = stack.pop().expect("balanced events");
                if f.anchor > 0 {
                    anchors.insert(f.anchor, f.node.clone());
                }
                f.node
            }
            Event::Scalar(text, style, anchor, _) => {
                let n = Node {
                    kind: Kind::Scalar {
                        text: text.into_owned(),
                        plain: style == ScalarStyle::Plain,
                    },
                    line,
                    col,
                };
                if anchor > 0 {
                    anchors.insert(anchor, n.clone());
                }
                n
            }
            Event::Alias(id) => match anchors.get(&id) {
                Some(n) => Node { line, col, ..n.clone() },
                None => {
                    return Err(SyntaxError {
                        line,
                        col,
                        message: "alias to an unknown anchor".into(),
                    });
                }
            },
        };
        match stack.last_mut() {
            None => root = Some(node),
            Some(parent) => match &mut parent.node.kind {
                Kind::Seq(items) => items.push(node),
                Kind::Map(entries) => match parent.key.take() {
                    None => parent.key = Some(node),
                    Some(k) => entries.push((k, node)),
                },
                Kind::Scalar { .. } => unreachable!("scalars have no children"),
            },
        }
    }
    Ok(root.unwrap_or(Node {
        kind: Kind::Map(Vec::new()),
        line: 1,
        col: 1,
    }))
}

struct Frame {
    node: Node,
    anchor: usize,
    key: Option<Node>,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::problem::YamlPath;

    #[test]
    fn tree_with_positions() {
        let t = parse("a: 1\nb:\n  - x\n  - 'y'\nc: {d: [1, 2]}\n").unwrap();
        let b1 = t.get(&YamlPath::parse("b[1]")).unwrap();
        assert_eq!(
            b1.kind,
            Kind::Scalar {
                text: "y".into(),
                plain: false
            }
        );
        assert_eq!((b1.line, b1.col), (4, 5));
        let d = t.get(&YamlPath::parse("c.d[1]")).unwrap();
        assert_eq!((d.line, d.col), (5, 12));
        assert!(t.get(&YamlPath::parse("c.e")).is_none());
        assert_eq!(t.nearest(&YamlPath::parse("c.e.f")).line, 5);
    }

    #[test]
    fn aliases_nulls_and_errors() {
        let t = parse("a: &x [1, 2]\nb: *x\nc:\nd: ~\n").unwrap();
        assert_eq!(
            t.get(&YamlPath::parse("b[1]")).unwrap().kind,
            Kind::Scalar {
                text: "2".into(),
                plain: true
            }
        );
        assert!(t.get(&YamlPath::parse("c")).unwrap().is_null());
        assert!(t.get(&YamlPath::parse("d")).unwrap().is_null());
        let e = parse("a: [1, 2\nb: 3\n").unwrap_err();
        assert!(e.line >= 1);
        assert!(parse("a: 1\n---\nb: 2\n").is_err());
        assert_eq!(parse("").unwrap().kind, Kind::Map(vec![]));
    }
}
