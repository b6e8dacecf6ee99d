//! The golden test: the outputs of three committed studies, byte for byte.
//!
//! `configs/default.yaml`, `configs/optical-truth.yaml` and `configs/correction-table.yaml`
//! are run on the sample sessions and the blake3 of every output file (the run manifests,
//! `runs/` and `stamps/` aside: they hold times, hosts and keys) is compared with
//! `tests/golden/NAME.digests`. An output changes only on purpose: regenerate the digests
//! with
//!
//! ```sh
//! PIPELINE_UPDATE_GOLDEN=1 cargo test --test integration golden
//! ```
//!
//! and say in the commit why they changed. The digests are of this machine's kind
//! (x86-64 with AVX2 and FMA: the fit's kernels are chosen at run time, and another
//! processor may round the last bits differently; see ARCHITECTURE.md).

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use crate::util::{pipeline, repo, tree};

/// `path → blake3` of a run's outputs.
fn digests(out: &Path) -> BTreeMap<String, String> {
    tree(out)
        .into_iter()
        .filter(|(k, _)| !is_run_record(k))
        .map(|(k, v)| (k, blake3::hash(&v).to_hex().to_string()))
        .collect()
}

/// The files that record a run rather than its results: manifests (also a shard's),
/// the run lock.
fn is_run_record(path: &str) -> bool {
    let name = path.rsplit('/').next().unwrap_or(path);
    (name.starts_with("manifest") && name.ends_with(".json")) || name.ends_with(".lock")
}

fn parse(text: &str) -> BTreeMap<String, String> {
    text.lines()
        .filter(|l| !l.starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let (h, p) = l.split_once("  ").expect("`DIGEST  PATH` lines");
            (p.to_string(), h.to_string())
        })
        .collect()
}

fn render(study: &str, d: &BTreeMap<String, String>) -> String {
    let mut s = format!(
        "# blake3 of every output of `pipeline run configs/{study}.yaml` (manifests, runs/ and stamps/ aside).\n# Regenerate: PIPELINE_UPDATE_GOLDEN=1 cargo test --test integration golden (and say why in the commit).\n"
    );
    for (p, h) in d {
        writeln!(s, "{h}  {p}").unwrap();
    }
    s
}

fn check(study: &str) {
    let out = tempfile::tempdir().unwrap();
    let r = pipeline(
        &repo(),
        &[
            "run",
            &format!("configs/{study}.yaml"),
            "--out",
            out.path().to_str().unwrap(),
            "--progress",
            "none",
        ],
    );
    assert_eq!(r.code, 0, "{}", r.all());
    let got = digests(out.path());
    assert!(got.len() > 10, "{study}: only {} outputs", got.len());
    let file = repo().join("tests/golden").join(format!("{study}.digests"));
    if std::env::var_os("PIPELINE_UPDATE_GOLDEN").is_some() {
        std::fs::create_dir_all(file.parent().unwrap()).unwrap();
        std::fs::write(&file, render(study, &got)).unwrap();
        eprintln!("NOTE: wrote {}", file.display());
        return;
    }
    let text = std::fs::read_to_string(&file)
        .unwrap_or_else(|e| panic!("{}: {e} (PIPELINE_UPDATE_GOLDEN=1 writes it)", file.display()));
    let want = parse(&text);
    let mut report = String::new();
    for (p, h) in &want {
        match got.get(p) {
            None => writeln!(report, "  missing: {p}").unwrap(),
            Some(g) if g != h => writeln!(report, "  changed: {p}").unwrap(),
            _ => {}
        }
    }
    for p in got.keys().filter(|p| !want.contains_key(*p)) {
        writeln!(report, "  new:     {p}").unwrap();
    }
    assert!(
        report.is_empty(),
        "the outputs of configs/{study}.yaml differ from {}:\n{report}an output changes only on purpose: if it is one, regenerate with PIPELINE_UPDATE_GOLDEN=1 cargo test --test integration golden and say why in the commit",
        file.display()
    );
}

#[test]
fn golden_default() {
    check("default");
}

#[test]
fn golden_optical_truth() {
    check("optical-truth");
}

#[test]
fn golden_correction_table() {
    check("correction-table");
}

#[test]
fn digest_files_round_trip() {
    let mut d = BTreeMap::new();
    d.insert("a/b.parquet".to_string(), "00ff".to_string());
    d.insert("c d.json".to_string(), "abcd".to_string());
    assert_eq!(parse(&render("x", &d)), d);
    assert!(is_run_record("manifest.json") && is_run_record("manifest.shard-0-of-2.json"));
    assert!(is_run_record("run.lock") && !is_run_record("variants/v/model.json"));
}
