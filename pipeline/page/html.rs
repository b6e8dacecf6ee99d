//! HTML pieces of the report page: escaping, tables, embedded figures (base64 data URIs,
//! so the page makes no request), and its style sheet (screen at 1400 px, and print).

use std::fmt::Write as _;

/// `s` with `& < > "` escaped, for text and attribute values.
pub fn esc(s: &str) -> String {
    let mut o = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => o.push_str("&amp;"),
            '<' => o.push_str("&lt;"),
            '>' => o.push_str("&gt;"),
            '"' => o.push_str("&quot;"),
            _ => o.push(c),
        }
    }
    o
}

/// A table: a header row and body rows of cells already escaped (or HTML); columns
/// after the first are right-aligned (numbers).
pub fn table(head: &[&str], rows: &[Vec<String>]) -> String {
    let mut t = String::from("<table>\n<thead><tr>");
    for h in head {
        let _ = write!(t, "<th>{}</th>", esc(h));
    }
    t.push_str("</tr></thead>\n<tbody>\n");
    for r in rows {
        t.push_str("<tr>");
        for (i, c) in r.iter().enumerate() {
            if i == 0 {
                let _ = write!(t, "<td>{c}</td>");
            } else {
                let _ = write!(t, "<td class=\"n\">{c}</td>");
            }
        }
        t.push_str("</tr>\n");
    }
    t.push_str("</tbody>\n</table>\n");
    t
}

/// A figure from SVG text, embedded as a data URI (an `<img>`, so that a browser says
/// whether it decoded), with its caption.
pub fn figure(svg: &str, caption: &str) -> String {
    format!(
        "<figure><img alt=\"{}\" src=\"data:image/svg+xml;base64,{}\"><figcaption>{}</figcaption></figure>\n",
        esc(caption),
        crate::common::base64::encode(svg.as_bytes()),
        esc(caption)
    )
}

/// The page's style sheet: readable at 1400 px, printable (figures and tables kept whole,
/// no background colours needed).
pub const CSS: &str = r#"
:root { color-scheme: light; }
body { font: 15px/1.45 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; color: #1b1b1b; margin: 0; background: #fff; }
main { max-width: 1320px; margin: 0 auto; padding: 24px 32px 64px; }
h1 { font-size: 26px; margin: 0 0 4px; }
h2 { font-size: 20px; margin: 36px 0 10px; border-bottom: 1px solid #ccc; padding-bottom: 4px; }
h3 { font-size: 16px; margin: 22px 0 8px; }
p.meta { color: #555; margin: 0 0 18px; }
table { border-collapse: collapse; margin: 8px 0 16px; font-variant-numeric: tabular-nums; }
th, td { padding: 3px 10px; border-bottom: 1px solid #e2e2e2; text-align: left; vertical-align: top; }
th { background: #f3f3f3; font-weight: 600; }
td.n { text-align: right; white-space: nowrap; }
.verdict { padding: 12px 16px; border-radius: 6px; margin: 12px 0; font-size: 17px; }
.ok { background: #e6f4ea; border: 1px solid #7bc47f; }
.bad { background: #fde8e8; border: 1px solid #e07a7a; }
.warn { background: #fff4db; border: 1px solid #e0b44a; }
ul.problems li { margin: 2px 0; }
figure { margin: 12px 0 24px; }
figure img { max-width: 100%; height: auto; border: 1px solid #eee; }
figcaption { color: #555; font-size: 13px; }
.figures { display: grid; grid-template-columns: repeat(auto-fill, minmax(600px, 1fr)); gap: 8px 24px; }
code { font-size: 13px; }
@media print {
  body { font-size: 10pt; }
  main { max-width: none; padding: 0; }
  h2 { break-after: avoid; }
  table, figure { break-inside: avoid; }
  .figures { display: block; }
  .verdict { border-width: 2px; }
}
"#;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn text_is_escaped() {
        assert_eq!(esc("a<b & \"c\">"), "a&lt;b &amp; &quot;c&quot;&gt;");
        let t = table(&["x<y"], &[vec!["1".into(), "2".into()]]);
        assert!(t.contains("<th>x&lt;y</th>") && t.contains("<td class=\"n\">2</td>"));
    }
}
