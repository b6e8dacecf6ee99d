//! `OUT/history.parquet`: every run's health rows, oldest first. A run reads it, adds its
//! rows and writes it again atomically (temporary then rename): a kill mid-write leaves
//! the previous file whole, so no earlier row is lost. A file that cannot be read is set
//! aside as `history.corrupt-UNIX.parquet` with a warning, and a new history started.

use std::path::Path;

use crate::common::columns::{ColumnData, ColumnType as T, DecodeError, NamedTable, Table, TableSpec, col};
use crate::common::provenance::Provenance;
use crate::health::check::HealthRow;
use crate::io::error::IoError;
use crate::io::parquet::{read::read_table, write::write_table};
use crate::layout;

/// The contract of `history.parquet`.
pub fn spec() -> TableSpec {
    TableSpec {
        name: "history",
        version: 1,
        description: "Calibration health: per run, variant and validation session, the errors after correction and the baseline they were compared with.",
        columns: vec![
            col(
                "run_started_unix_s",
                T::F64,
                Some("s"),
                "The run's start (its manifest's), Unix seconds.",
            ),
            col("run_date", T::Utf8, None, "The run's start, UTC (ISO 8601)."),
            col("variant", T::Utf8, None, "Variant of the study."),
            col("session", T::Utf8, None, "Validation session id."),
            col(
                "scope",
                T::Utf8,
                None,
                "`filtered` (the validation filters' frames) or `all`.",
            ),
            col("pairs", T::U64, None, "Pairs after correction."),
            col(
                "distance_mean_mm",
                T::F64,
                Some("mm"),
                "Mean distance error after correction.",
            ),
            col(
                "distance_p95_mm",
                T::F64,
                Some("mm"),
                "95th percentile of the distance error after correction.",
            ),
            col(
                "rotation_mean_deg",
                T::F64,
                Some("deg"),
                "Mean rotation error after correction.",
            ),
            col(
                "rotation_p95_deg",
                T::F64,
                Some("deg"),
                "95th percentile of the rotation error after correction.",
            ),
            col(
                "model_blake3",
                T::Utf8,
                None,
                "blake3 of the model file the variant applied (empty: none).",
            ),
            col(
                "baseline",
                T::Utf8,
                None,
                "`calibration`, `history` or `none` (nothing to compare with).",
            ),
            col(
                "baseline_distance_mm",
                T::F64,
                Some("mm"),
                "The baseline's mean distance error after correction (NaN: none).",
            )
            .nullable(),
            col(
                "baseline_rotation_deg",
                T::F64,
                Some("deg"),
                "The baseline's mean rotation error after correction (NaN: none).",
            )
            .nullable(),
            col(
                "ratio",
                T::F64,
                None,
                "The larger of the session's mean errors over the baseline's (NaN: none).",
            )
            .nullable(),
            col(
                "flagged",
                T::Bool,
                None,
                "The ratio exceeds `stages.summarize.health.max_ratio`: recalibrate.",
            ),
        ],
        per_station_pattern: None,
    }
}

fn to_table(rows: &[HealthRow]) -> Table {
    let s = |f: &dyn Fn(&HealthRow) -> &str| ColumnData::Str(rows.iter().map(|r| f(r).to_string()).collect());
    let x = |f: &dyn Fn(&HealthRow) -> f64| ColumnData::F64(rows.iter().map(f).collect());
    Table {
        columns: vec![
            x(&|r| r.run_started_unix_s),
            s(&|r| &r.run_date),
            s(&|r| &r.variant),
            s(&|r| &r.session),
            s(&|r| &r.scope),
            ColumnData::U64(rows.iter().map(|r| r.pairs).collect()),
            x(&|r| r.distance_mean_mm),
            x(&|r| r.distance_p95_mm),
            x(&|r| r.rotation_mean_deg),
            x(&|r| r.rotation_p95_deg),
            s(&|r| &r.model_blake3),
            s(&|r| &r.baseline),
            x(&|r| r.baseline_distance_mm),
            x(&|r| r.baseline_rotation_deg),
            x(&|r| r.ratio),
            ColumnData::Bool(rows.iter().map(|r| r.flagged).collect()),
        ],
    }
}

fn from_table(t: &NamedTable) -> Result<Vec<HealthRow>, DecodeError> {
    if t.metadata.get("pipeline.table").is_some_and(|n| n != "history") {
        return Err(DecodeError::NotTable("history"));
    }
    let (started, date, variant, session, scope) = (
        t.f64s("run_started_unix_s")?,
        t.strs("run_date")?,
        t.strs("variant")?,
        t.strs("session")?,
        t.strs("scope")?,
    );
    let pairs = t.u64s("pairs")?;
    let f = |n: &str| t.f64s(n);
    let (dm, dp, rm, rp) = (
        f("distance_mean_mm")?,
        f("distance_p95_mm")?,
        f("rotation_mean_deg")?,
        f("rotation_p95_deg")?,
    );
    let (model, baseline) = (t.strs("model_blake3")?, t.strs("baseline")?);
    let (bd, bo, ratio) = (f("baseline_distance_mm")?, f("baseline_rotation_deg")?, f("ratio")?);
    let flagged = t.bools("flagged")?;
    Ok((0..started.len())
        .map(|i| HealthRow {
            run_started_unix_s: started[i],
            run_date: date[i].clone(),
            variant: variant[i].clone(),
            session: session[i].clone(),
            scope: scope[i].clone(),
            pairs: pairs[i],
            distance_mean_mm: dm[i],
            distance_p95_mm: dp[i],
            rotation_mean_deg: rm[i],
            rotation_p95_deg: rp[i],
            model_blake3: model[i].clone(),
            baseline: baseline[i].clone(),
            baseline_distance_mm: bd[i],
            baseline_rotation_deg: bo[i],
            ratio: ratio[i],
            flagged: flagged[i],
        })
        .collect())
}

/// The history's rows (none when there is no history yet).
pub fn read(out: &Path) -> Result<Vec<HealthRow>, IoError> {
    let path = layout::history(out);
    if !path.exists() {
        return Ok(Vec::new());
    }
    let t = read_table(&path)?;
    from_table(&t).map_err(|e| IoError::decode(&path, e))
}

/// The history's rows; a file that cannot be read is set aside (renamed, not deleted)
/// and the history starts again, with the warning to print.
pub fn read_or_set_aside(out: &Path, now_unix_s: u64) -> (Vec<HealthRow>, Option<String>) {
    match read(out) {
        Ok(rows) => (rows, None),
        Err(e) => {
            let path = layout::history(out);
            let aside = layout::history_set_aside(out, now_unix_s);
            let moved = crate::io::atomic::set_aside(&path, &aside);
            let what = match moved {
                Ok(()) => format!("set aside as {}", aside.display()),
                Err(m) => format!("could not be set aside ({m}); it will be replaced"),
            };
            (
                Vec::new(),
                Some(format!(
                    "warning: the calibration history could not be read ({e}): {what}; a new history starts"
                )),
            )
        }
    }
}

/// Writes `rows` (every run's, oldest first) as the history, atomically.
pub fn write(out: &Path, rows: &[HealthRow]) -> Result<(), IoError> {
    let meta = Provenance::tool().with("table", "history");
    write_table(&layout::history(out), &spec(), to_table(rows), &meta)?;
    Ok(())
}

/// Whether the latest run of the history (by start) flagged a session.
pub fn latest_flagged(rows: &[HealthRow]) -> bool {
    let Some(last) = rows.iter().map(|r| r.run_started_unix_s).max_by(f64::total_cmp) else {
        return false;
    };
    rows.iter().any(|r| r.run_started_unix_s == last && r.flagged)
}

/// The history as `pipeline status` prints it: the rows of the latest `runs` runs.
pub fn status_text(rows: &[HealthRow], runs: usize) -> String {
    use std::fmt::Write as _;
    if rows.is_empty() {
        return "\ncalibration health: no history yet (OUT/history.parquet)\n".into();
    }
    let mut starts: Vec<f64> = rows.iter().map(|r| r.run_started_unix_s).collect();
    starts.sort_by(f64::total_cmp);
    starts.dedup();
    let from = starts[starts.len().saturating_sub(runs)];
    let mut s = format!(
        "\ncalibration health (history.parquet, latest {} of {} run(s)):\n{:<20}  {:<16} {:<14} {:>7} {:>10} {:>9} {:>10} {:>9}  {:<11} {:>6}  flag\n",
        runs.min(starts.len()),
        starts.len(),
        "run (UTC)",
        "variant",
        "session",
        "pairs",
        "dist (mm)",
        "P95",
        "rot (°)",
        "P95",
        "baseline",
        "ratio"
    );
    for r in rows.iter().filter(|r| r.run_started_unix_s >= from) {
        let _ = writeln!(
            s,
            "{:<20}  {:<16} {:<14} {:>7} {:>10.2} {:>9.2} {:>10.2} {:>9.2}  {:<11} {:>6.2}  {}",
            r.run_date,
            r.variant,
            r.session,
            r.pairs,
            r.distance_mean_mm,
            r.distance_p95_mm,
            r.rotation_mean_deg,
            r.rotation_p95_deg,
            r.baseline,
            r.ratio,
            if r.flagged { "RECALIBRATE" } else { "ok" }
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(i: usize) -> HealthRow {
        HealthRow {
            run_started_unix_s: 1000.0 + i as f64,
            run_date: format!("d{i}"),
            variant: "default".into(),
            session: format!("s{i}"),
            scope: "filtered".into(),
            pairs: 10 * i as u64,
            distance_mean_mm: 0.5,
            distance_p95_mm: 1.5,
            rotation_mean_deg: 0.2,
            rotation_p95_deg: 0.6,
            model_blake3: "abc".into(),
            baseline: if i == 0 { "none".into() } else { "calibration".into() },
            baseline_distance_mm: if i == 0 { f64::NAN } else { 0.4 },
            baseline_rotation_deg: 0.1,
            ratio: 2.0,
            flagged: i == 2,
        }
    }

    fn same(a: &[HealthRow], b: &[HealthRow]) -> bool {
        // NaN baselines compare by their text
        format!("{a:?}") == format!("{b:?}")
    }

    #[test]
    fn rows_survive_a_write_and_a_read() {
        let dir = tempfile::tempdir().unwrap();
        assert!(read(dir.path()).unwrap().is_empty());
        let rows: Vec<HealthRow> = (0..3).map(row).collect();
        write(dir.path(), &rows).unwrap();
        assert!(same(&read(dir.path()).unwrap(), &rows));
    }

    #[test]
    fn only_the_latest_run_decides_the_flag() {
        let rows: Vec<HealthRow> = (0..3).map(row).collect();
        assert!(!latest_flagged(&rows[..2]));
        assert!(latest_flagged(&rows), "run 2 flagged its session");
        let text = status_text(&rows, 2);
        assert!(
            text.contains("latest 2 of 3 run(s)") && text.contains("RECALIBRATE"),
            "{text}"
        );
        assert!(!text.contains("d0"), "run 0 is older than the latest two: {text}");
        assert!(!latest_flagged(&[]));
    }

    #[test]
    fn a_corrupt_history_is_set_aside_and_a_new_one_starts() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(layout::history(dir.path()), b"PAR1 not a parquet file").unwrap();
        let (rows, warning) = read_or_set_aside(dir.path(), 42);
        assert!(rows.is_empty());
        let w = warning.expect("a warning");
        assert!(w.contains("history.corrupt-42.parquet"), "{w}");
        assert!(!layout::history(dir.path()).exists());
        assert_eq!(
            std::fs::read(layout::history_set_aside(dir.path(), 42)).unwrap(),
            b"PAR1 not a parquet file",
            "set aside, not deleted"
        );
    }
}
