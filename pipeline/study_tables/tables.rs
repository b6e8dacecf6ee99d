//! `study/variants.parquet` and `study/repeats.parquet`: their contracts and rows.

use crate::common::columns::{ColumnData, ColumnType as T, Table, TableSpec, col};
use crate::study_tables::rows::{RepeatRow, STATS, VariantRow};

/// The contract of `study/variants.parquet`.
pub fn variants_spec() -> TableSpec {
    let mut columns = vec![
        col("variant", T::Utf8, None, "Variant name."),
        col("group", T::Utf8, None, "The variant without its repeat suffix."),
        col(
            "sweep",
            T::Utf8,
            None,
            "The sweep it belongs to (empty for a declared variant).",
        ),
        col("repeat", T::U64, None, "Repeat number, from 1."),
        col("params", T::Utf8, None, "The overridden parameters, as a JSON object."),
        col(
            "session",
            T::Utf8,
            None,
            "Session id, or `pooled` (every validation session's pairs).",
        ),
        col("role", T::Utf8, None, "calibration or validation."),
        col("scope", T::Utf8, None, "`all` frames or the `filtered` ones."),
        col(
            "metric",
            T::Utf8,
            None,
            "`distance`, `vector` (mm) or `rotation` (degrees) error.",
        ),
        col("frames", T::U64, None, "Calibration frames the fit used."),
        col("n", T::U64, None, "Pairs."),
    ];
    columns.extend(crate::summarize::tables::stat_columns());
    TableSpec {
        name: "study-variants",
        version: 1,
        description: "Every variant's overall pair error statistics before and after correction.",
        columns,
        per_station_pattern: None,
    }
}

pub fn variants_table(rows: &[VariantRow]) -> Table {
    let s = |f: &dyn Fn(&VariantRow) -> String| ColumnData::Str(rows.iter().map(f).collect());
    let u = |f: &dyn Fn(&VariantRow) -> u64| ColumnData::U64(rows.iter().map(f).collect());
    let mut columns = vec![
        s(&|r| r.variant.clone()),
        s(&|r| r.group.clone()),
        s(&|r| r.sweep.clone()),
        u(&|r| r.repeat as u64),
        s(&|r| r.params.clone()),
        s(&|r| r.session.clone()),
        s(&|r| r.role.clone()),
        s(&|r| r.scope.clone()),
        s(&|r| r.metric.clone()),
        u(&|r| r.frames as u64),
        u(&|r| r.before.n as u64),
    ];
    for when in 0..2 {
        for k in 0..6 {
            columns.push(ColumnData::F64(
                rows.iter()
                    .map(|r| (if when == 0 { &r.before } else { &r.after }).values()[k])
                    .collect(),
            ));
        }
    }
    columns.push(ColumnData::F64(rows.iter().map(VariantRow::reduction_pct).collect()));
    Table { columns }
}

/// The contract of `study/repeats.parquet`.
pub fn repeats_spec() -> TableSpec {
    let mut columns = vec![
        col(
            "group",
            T::Utf8,
            None,
            "Variant group (a variant without its repeat suffix).",
        ),
        col("sweep", T::Utf8, None, "The sweep it belongs to."),
        col(
            "params",
            T::Utf8,
            None,
            "The overridden parameters, as a JSON object (seeds of the first repeat).",
        ),
        col("session", T::Utf8, None, "Session id, or `pooled`."),
        col("role", T::Utf8, None, "calibration or validation."),
        col("scope", T::Utf8, None, "`all` or `filtered`."),
        col(
            "metric",
            T::Utf8,
            None,
            "`distance`, `vector` (mm) or `rotation` (degrees) error.",
        ),
        col("repeats", T::U64, None, "Repeats."),
        col(
            "frames_mean",
            T::F64,
            None,
            "Calibration frames used, mean over repeats.",
        ),
        col(
            "before_mean",
            T::F64,
            None,
            "Mean error before correction, mean over repeats.",
        ),
    ];
    for s in STATS {
        for (k, what) in [("mean", "mean"), ("sd", "SD")] {
            columns.push(col(
                format!("after_{s}_{k}"),
                T::F64,
                None,
                format!("{what} over repeats of the {s} after correction."),
            ));
        }
    }
    columns.push(col(
        "reduction_pct_mean",
        T::F64,
        Some("%"),
        "Reduction of the mean, mean over repeats.",
    ));
    columns.push(col(
        "reduction_pct_sd",
        T::F64,
        Some("%"),
        "Reduction of the mean, SD over repeats.",
    ));
    TableSpec {
        name: "study-repeats",
        version: 1,
        description: "Statistics after correction across the repeats of each variant group.",
        columns,
        per_station_pattern: None,
    }
}

pub fn repeats_table(rows: &[RepeatRow]) -> Table {
    let s = |f: &dyn Fn(&RepeatRow) -> String| ColumnData::Str(rows.iter().map(f).collect());
    let fl = |f: &dyn Fn(&RepeatRow) -> f64| ColumnData::F64(rows.iter().map(f).collect());
    let mut columns = vec![
        s(&|r| r.group.clone()),
        s(&|r| r.sweep.clone()),
        s(&|r| r.params.clone()),
        s(&|r| r.session.clone()),
        s(&|r| r.role.clone()),
        s(&|r| r.scope.clone()),
        s(&|r| r.metric.clone()),
        ColumnData::U64(rows.iter().map(|r| r.repeats as u64).collect()),
        fl(&|r| r.frames.0),
        fl(&|r| r.before_mean.0),
    ];
    for k in 0..6 {
        columns.push(fl(&|r| r.after[k].0));
        columns.push(fl(&|r| r.after[k].1));
    }
    columns.push(fl(&|r| r.reduction_pct.0));
    columns.push(fl(&|r| r.reduction_pct.1));
    Table { columns }
}
