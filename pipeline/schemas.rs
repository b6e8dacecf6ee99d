//! The JSON Schemas committed in `schemas/`: the study file's (generated from the raw
//! config types by schemars) and every table's column contract (from the [`TableSpec`]s).
//! `pipeline schemas` writes them; a test fails when the committed copies drift.
//!
//! [`TableSpec`]: crate::common::columns::TableSpec

use serde::Serialize;

fn pretty<T: Serialize>(v: &T) -> String {
    let mut s = serde_json::to_string_pretty(v).expect("serialisable");
    s.push('\n');
    s
}

/// `(file name, content)` of every schema.
pub fn all() -> Vec<(String, String)> {
    vec![
        ("study.schema.json".into(), pretty(&crate::config::raw::study_schema())),
        (
            "records.columns.json".into(),
            pretty(&crate::formats::records::spec(
                crate::common::columns::Storage::Reported,
            )),
        ),
        (
            "diagnostics.columns.json".into(),
            pretty(&crate::formats::diagnostics::spec()),
        ),
        (
            "frames.columns.json".into(),
            pretty(&crate::ingest::frames::spec(&[1, 2, 3, 4])),
        ),
        (
            "truth.columns.json".into(),
            pretty(&crate::simulate::session::truth_spec()),
        ),
        (
            "aligned.columns.json".into(),
            pretty(&crate::pairs::tables::aligned_spec(&[1, 2, 3, 4])),
        ),
        (
            "pair_errors.columns.json".into(),
            pretty(&crate::pairs::tables::pair_errors_spec()),
        ),
        (
            "selection.columns.json".into(),
            pretty(&crate::filter::selection::spec()),
        ),
        ("pairs.columns.json".into(), pretty(&crate::pairs::tables::spec())),
        ("corrected.columns.json".into(), pretty(&crate::apply::correct::spec())),
        ("summary.columns.json".into(), pretty(&crate::summarize::tables::spec())),
        (
            "coverage.columns.json".into(),
            pretty(&crate::summarize::coverage::spec()),
        ),
        (
            "optical_poses.columns.json".into(),
            pretty(&crate::truth::rigid::poses_spec()),
        ),
        ("absolute.columns.json".into(), pretty(&crate::truth::absolute::spec())),
        (
            "study-variants.columns.json".into(),
            pretty(&crate::study_tables::tables::variants_spec()),
        ),
        (
            "study-repeats.columns.json".into(),
            pretty(&crate::study_tables::tables::repeats_spec()),
        ),
        ("history.columns.json".into(), pretty(&crate::health::history::spec())),
        ("model.schema.json".into(), pretty(&crate::model::file::model_schema())),
    ]
}
