//! `selection.parquet`: each frame's fate in a variant's filters (`kept`, or the filter
//! that dropped it), and its decoder.

use crate::common::columns::{ColumnData, ColumnType as T, DecodeError, NamedTable, Table, TableSpec, col};
use crate::filter::rules::{DropReason, Fate, fate_name};

/// The contract of `selection.parquet`: each frame's fate in a variant's filters.
pub fn spec() -> TableSpec {
    TableSpec {
        name: "selection",
        version: 1,
        description: "One row per frame: `kept`, or the filter that dropped it.",
        columns: vec![
            col("session", T::Utf8, None, "Session id."),
            col("frame", T::U64, None, "Frame id."),
            col(
                "status",
                T::Utf8,
                None,
                "kept, alignment_gap, status_flag, out_of_order, duplicate, radius, half_space, distance_error, rotation_error, statistical, straddling or subsample.",
            ),
        ],
        per_station_pattern: None,
    }
}

/// The fates of frames `first..` as a table of [`spec`] (frame ids are the frames'
/// positions in the session).
pub fn to_table(session: &str, first: u64, fates: &[Fate]) -> Table {
    let names: Vec<String> = std::iter::once(None)
        .chain(DropReason::ALL.map(Some))
        .map(|f| fate_name(f).to_string())
        .collect();
    let key = |f: &Fate| {
        f.map_or(0, |r| {
            1 + DropReason::ALL.iter().position(|x| *x == r).expect("listed") as u16
        })
    };
    Table {
        columns: vec![
            ColumnData::ConstStr(session.to_string(), fates.len()),
            ColumnData::U64((first..first + fates.len() as u64).collect()),
            ColumnData::Labels(fates.iter().map(key).collect(), names.into()),
        ],
    }
}

/// The fate a status names.
fn fate_of(s: &str) -> Result<Fate, DecodeError> {
    if s == "kept" {
        return Ok(None);
    }
    DropReason::ALL
        .into_iter()
        .find(|r| r.name() == s)
        .map(Some)
        .ok_or(DecodeError::Unknown {
            column: "status",
            value: s.to_string(),
        })
}

/// Reads fates back (the status column as strings or labels).
pub fn from_table(t: &NamedTable) -> Result<Vec<Fate>, DecodeError> {
    match t.labels("status") {
        Ok((keys, values)) => {
            let fates = values.iter().map(|v| fate_of(v)).collect::<Result<Vec<_>, _>>()?;
            Ok(keys.iter().map(|&k| fates[k as usize]).collect())
        }
        Err(_) => t.strs("status")?.iter().map(|s| fate_of(s)).collect(),
    }
}
