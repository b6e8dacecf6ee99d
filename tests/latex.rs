//! Paper tables that fit the paper (issue 15): every `.tex` the default and thesis studies
//! write compiles with pdflatex in a plain article, without a float too large for its page
//! and without a table wider than the text. Skipped with a visible reason where pdflatex
//! (with booktabs) is not installed; `PIPELINE_REQUIRE_LATEX=1` (set by `.ci/run` where it
//! installed it) makes that a failure.

use std::path::{Path, PathBuf};
use std::process::Command;

use crate::util::{pipeline, repo};

/// Every `.tex` under `dir`.
fn tex_files(dir: &Path) -> Vec<PathBuf> {
    crate::util::all_files(dir)
        .into_keys()
        .filter(|k| k.ends_with(".tex"))
        .map(|k| dir.join(k))
        .collect()
}

fn pdflatex() -> bool {
    let found = Command::new("pdflatex")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success())
        && Command::new("kpsewhich")
            .arg("booktabs.sty")
            .output()
            .is_ok_and(|o| o.status.success());
    if !found {
        let required = std::env::var("PIPELINE_REQUIRE_LATEX").is_ok_and(|v| v == "1");
        assert!(
            !required,
            "pdflatex with booktabs is missing and PIPELINE_REQUIRE_LATEX=1"
        );
        eprintln!(
            "NOTE: SKIPPED the LaTeX test: no pdflatex with booktabs (.ci/run installs texlive-latex-base and texlive-latex-recommended; PIPELINE_REQUIRE_LATEX=1 makes this a failure)"
        );
    }
    found
}

/// What pdflatex says of `table` in an article: the log's float and width complaints.
fn complaints(work: &Path, table: &Path) -> Vec<String> {
    // under a plain name: `\input` does not take the `=` and `_` of variant folders
    std::fs::copy(table, work.join("table.tex")).unwrap();
    let doc = "\\documentclass{article}\n\\usepackage{booktabs,graphicx,longtable}\n\\begin{document}\n\\input{table}\n\\end{document}\n";
    std::fs::write(work.join("doc.tex"), doc).unwrap();
    let o = Command::new("pdflatex")
        .args(["-interaction=nonstopmode", "-halt-on-error", "doc.tex"])
        .current_dir(work)
        .output()
        .unwrap();
    let log = std::fs::read_to_string(work.join("doc.log")).unwrap_or_default();
    let mut found: Vec<String> = log
        .lines()
        .filter(|l| l.contains("Float too large") || l.starts_with("Overfull \\hbox") || l.starts_with("! "))
        .map(str::to_string)
        .collect();
    if !o.status.success() && found.is_empty() {
        found.push(format!("pdflatex failed: {}", String::from_utf8_lossy(&o.stdout)));
    }
    found
}

fn check_study(study: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let r = pipeline(
        &repo(),
        &[
            "run",
            &format!("configs/{study}.yaml"),
            "--out",
            out.to_str().unwrap(),
            "--progress",
            "none",
        ],
    );
    assert_eq!(r.code, 0, "{}", r.all());
    let files = tex_files(&out);
    assert!(files.len() >= 2, "{study}: {files:?}");
    let mut bad = Vec::new();
    for f in &files {
        for c in complaints(dir.path(), f) {
            bad.push(format!("{}: {c}", f.strip_prefix(&out).unwrap().display()));
        }
    }
    assert!(bad.is_empty(), "{study}:\n{}", bad.join("\n"));
}

#[test]
fn the_default_study_tables_compile_and_fit_the_page() {
    if pdflatex() {
        check_study("default");
    }
}

/// thesis-frames: 57 variants, 19 of them repeated three times (one float of 66 rows before
/// the repeats were folded and long tables became longtables).
#[test]
fn the_thesis_frames_tables_compile_and_fit_the_page() {
    if pdflatex() {
        check_study("thesis-frames");
    }
}

/// A table longer than a page (80 variants, as a big sweep's) is a longtable that
/// pdflatex splits across pages, its header repeated, without complaint.
#[test]
fn a_table_longer_than_a_page_continues_on_the_next() {
    if !pdflatex() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let table = pipeline::common::latex::Table {
        caption: "A long sweep".into(),
        label: pipeline::common::latex::label("tab:long_sweep"),
        columns: "lrrrrrrr".into(),
        head: vec![
            "Variant & Frames & \\multicolumn{3}{c}{Distance error (mm)} & \\multicolumn{3}{c}{Rotation error ($^\\circ$)} \\\\".into(),
            " & & before & after & red. & before & after & red. \\\\".into(),
        ],
        rows: (0..80)
            .map(|i| {
                format!(
                    "{} & {i} & $4.79 \\pm 4.37$ & $0.64 \\pm 0.87$ & 87\\% & $1.17 \\pm 1.06$ & $0.21 \\pm 0.28$ & 82\\%",
                    pipeline::common::latex::escape(&format!("sweep_degree={i}_r1"))
                )
            })
            .collect(),
        gaps_after: Vec::new(),
    };
    let text = format!(
        "{}{}",
        pipeline::common::latex::preamble_comment("long"),
        table.render()
    );
    assert!(text.contains("\\begin{longtable}"));
    let file = dir.path().join("long.tex");
    std::fs::write(&file, text).unwrap();
    assert_eq!(complaints(dir.path(), &file), Vec::<String>::new());
    let log = std::fs::read_to_string(dir.path().join("doc.log")).unwrap();
    assert!(
        log.contains("(2 pages") || log.contains("(3 pages"),
        "one page only: {log}"
    );
}
