//! `selection.parquet`: each frame's fate in a variant's filters (`kept`, or the filter
//! that dropped it), and its decoder.

use crate::common::columns::{ColumnData, ColumnType as T, DecodeError, NamedTable, Table, TableSpec, col};
use crate::common::frameset::FrameSet;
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

/// The fates as a table of [`spec`].
pub fn to_table(session: &str, frames: &FrameSet, fates: &[Fate]) -> Table {
    Table {
        columns: vec![
            ColumnData::ConstStr(session.to_string(), fates.len()),
            ColumnData::U64(frames.frame.clone()),
            ColumnData::Str(fates.iter().map(|f| fate_name(*f).to_string()).collect()),
        ],
    }
}

/// Reads fates back.
pub fn from_table(t: &NamedTable) -> Result<Vec<Fate>, DecodeError> {
    t.strs("status")?
        .iter()
        .map(|s| {
            if s == "kept" {
                Ok(None)
            } else {
                DropReason::ALL
                    .into_iter()
                    .find(|r| r.name() == s)
                    .map(Some)
                    .ok_or(DecodeError::Unknown {
                        column: "status",
                        value: s.clone(),
                    })
            }
        })
        .collect()
}
