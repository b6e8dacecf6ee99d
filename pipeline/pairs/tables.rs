//! The pair tables: `aligned-MODE.parquet` and `pair-errors-MODE.parquet` (the pairs
//! stage's outputs, per session and alignment mode) and `pairs.parquet` (written by apply
//! per variant and session: every frame and pair, the midpoint, the three errors before
//! and after correction, and what the filters did with the frame), with their decoders.

use crate::common::columns::{ColumnData, ColumnType as T, DecodeError, NamedTable, Table, TableSpec, col};
use crate::common::frameset::FrameSet;
use crate::common::geometry::Vec3;
use crate::common::metrics::PairErrors;
use crate::common::object::Object;
use crate::pairs::errors::PairErrorTable;

/// The contract of `aligned-MODE.parquet`: the frames contract, poses at the frame's
/// common time (or as sampled for `none`), and whether the frame could be aligned.
pub fn aligned_spec(stations: &[u8]) -> TableSpec {
    let mut s = crate::ingest::frames::spec(stations);
    s.name = "aligned";
    s.description =
        "The frames with every station's pose at the frame's common time (alignment), and whether it could be aligned.";
    s.columns.push(col(
        "aligned",
        T::Bool,
        None,
        "False for frames next to a gap (their poses are the raw ones).",
    ));
    s
}

/// The aligned frames and flags as a table of [`aligned_spec`].
pub fn aligned_table(session: &str, frames: &FrameSet, ok: &[bool]) -> Table {
    let mut t = frames.to_table(session);
    t.columns.push(ColumnData::Bool(ok.to_vec()));
    t
}

/// Reads an aligned table back.
pub fn aligned_from(t: &NamedTable, stations: &[u8]) -> Result<(FrameSet, Vec<bool>), DecodeError> {
    let fs = FrameSet::from_table(t, stations)?;
    Ok((fs, t.bools("aligned")?.to_vec()))
}

/// The contract of `pair-errors-MODE.parquet`: the pair errors before correction.
pub fn pair_errors_spec() -> TableSpec {
    let full = spec();
    let keep = [
        "session",
        "frame",
        "pair",
        "mid_x_mm",
        "mid_y_mm",
        "mid_z_mm",
        "distance_error_mm",
        "vector_error_mm",
        "rotation_error_deg",
    ];
    TableSpec {
        name: "pair_errors",
        version: 1,
        description: "One row per frame and pair: the pair errors as measured (aligned), before any filter or correction.",
        columns: full
            .columns
            .into_iter()
            .filter(|c| keep.contains(&c.name.as_str()))
            .collect(),
        per_station_pattern: None,
    }
}

/// The errors as a table of [`pair_errors_spec`].
pub fn pair_errors_table(session: &str, frames: &FrameSet, e: &PairErrorTable) -> Table {
    let n = e.errors.len();
    let np = e.pairs.len();
    let ix = &e.station_index;
    let names: Vec<String> = e
        .pairs
        .iter()
        .map(|p| format!("{}-{}", frames.stations[ix[p.i]], frames.stations[ix[p.j]]))
        .collect();
    Table {
        columns: vec![
            ColumnData::ConstStr(session.to_string(), n),
            ColumnData::U64((0..n).map(|i| frames.frame[i / np]).collect()),
            ColumnData::Str((0..n).map(|i| names[i % np].clone()).collect()),
            ColumnData::F64(e.midpoint.iter().map(|m| m.x).collect()),
            ColumnData::F64(e.midpoint.iter().map(|m| m.y).collect()),
            ColumnData::F64(e.midpoint.iter().map(|m| m.z).collect()),
            ColumnData::F64(e.errors.iter().map(|x| x.distance_mm).collect()),
            ColumnData::F64(e.errors.iter().map(|x| x.vector_mm).collect()),
            ColumnData::F64(e.errors.iter().map(|x| x.rotation_deg).collect()),
        ],
    }
}

/// Reads pair errors back, for the object and frame set they were computed from.
pub fn pair_errors_from(t: &NamedTable, object: &Object, frames: &FrameSet) -> Result<PairErrorTable, DecodeError> {
    let (x, y, z) = (t.f64s("mid_x_mm")?, t.f64s("mid_y_mm")?, t.f64s("mid_z_mm")?);
    let (d, v, r) = (
        t.f64s("distance_error_mm")?,
        t.f64s("vector_error_mm")?,
        t.f64s("rotation_error_deg")?,
    );
    let pairs = object.pairs();
    if d.len() != pairs.len() * frames.len() {
        return Err(DecodeError::PairRows {
            rows: d.len(),
            frames: frames.len(),
            pairs: pairs.len(),
        });
    }
    Ok(PairErrorTable {
        station_index: object.station_map(&frames.stations)?,
        pairs,
        n_frames: frames.len(),
        errors: (0..d.len())
            .map(|i| PairErrors {
                distance_mm: d[i],
                vector_mm: v[i],
                rotation_deg: r[i],
            })
            .collect(),
        midpoint: (0..d.len()).map(|i| Vec3::new(x[i], y[i], z[i])).collect(),
    })
}

/// The contract of `pairs.parquet`.
pub fn spec() -> TableSpec {
    TableSpec {
        name: "pairs",
        version: 1,
        description: "One row per frame and pair of the calibration object: pair errors before and after correction, and the frame's fate in the filters.",
        columns: vec![
            col("session", T::Utf8, None, "Session id."),
            col("frame", T::U64, None, "Frame id (frames.frame)."),
            col("pair", T::Utf8, None, "The pair, as `i-j` station numbers."),
            col(
                "mid_x_mm",
                T::F64,
                Some("mm"),
                "Pair midpoint x, measured (aligned if alignment is on).",
            ),
            col("mid_y_mm", T::F64, Some("mm"), "Pair midpoint y."),
            col("mid_z_mm", T::F64, Some("mm"), "Pair midpoint z."),
            col(
                "mid_r_mm",
                T::F64,
                Some("mm"),
                "Distance of the midpoint from the transmitter.",
            ),
            col(
                "zone",
                T::Utf8,
                None,
                "Zone of the pair (both stations), or `i/j` for a straddling pair.",
            ),
            col(
                "distance_error_mm",
                T::F64,
                Some("mm"),
                "| |p_j - p_i| - L_ij |, measured.",
            ),
            col(
                "vector_error_mm",
                T::F64,
                Some("mm"),
                "|R_i^T (p_j - p_i) - t_ij|, measured.",
            ),
            col(
                "rotation_error_deg",
                T::F64,
                Some("deg"),
                "angle(R_ij^T R_i^T R_j), measured.",
            ),
            col(
                "distance_error_after_mm",
                T::F64,
                Some("mm"),
                "Distance error after correction.",
            )
            .nullable(),
            col(
                "vector_error_after_mm",
                T::F64,
                Some("mm"),
                "Vector error after correction.",
            )
            .nullable(),
            col(
                "rotation_error_after_deg",
                T::F64,
                Some("deg"),
                "Rotation error after correction.",
            )
            .nullable(),
            col("status", T::Utf8, None, "`kept`, or the filter that dropped the frame."),
        ],
        per_station_pattern: None,
    }
}

/// One session's pair rows, before and (optionally) after correction.
pub struct PairRows<'a> {
    pub session: &'a str,
    pub frames: &'a FrameSet,
    pub before: &'a PairErrorTable,
    pub after: Option<&'a PairErrorTable>,
    /// Per frame: `kept` or the reason it was dropped.
    pub status: &'a [&'static str],
    /// Per frame and station index: the zone.
    pub zones: &'a [Vec<usize>],
}

/// The rows as a [`Table`] matching [`spec`].
pub fn to_table(r: &PairRows) -> Table {
    let n = r.before.errors.len();
    let np = r.before.pairs.len();
    let ix = &r.before.station_index;
    let pair_names: Vec<String> = r
        .before
        .pairs
        .iter()
        .map(|p| format!("{}-{}", r.frames.stations[ix[p.i]], r.frames.stations[ix[p.j]]))
        .collect();
    let mut zone = Vec::with_capacity(n);
    for f in 0..r.before.n_frames {
        for p in &r.before.pairs {
            let (zi, zj) = (r.zones[ix[p.i]][f], r.zones[ix[p.j]][f]);
            zone.push(if zi == zj { zi.to_string() } else { format!("{zi}/{zj}") });
        }
    }
    let after = |g: fn(&PairErrors) -> f64| match r.after {
        Some(a) => ColumnData::F64(a.errors.iter().map(g).collect()),
        None => ColumnData::F64(vec![f64::NAN; n]),
    };
    Table {
        columns: vec![
            ColumnData::ConstStr(r.session.to_string(), n),
            ColumnData::U64((0..n).map(|i| r.frames.frame[i / np]).collect()),
            ColumnData::Str((0..n).map(|i| pair_names[i % np].clone()).collect()),
            ColumnData::F64(r.before.midpoint.iter().map(|m| m.x).collect()),
            ColumnData::F64(r.before.midpoint.iter().map(|m| m.y).collect()),
            ColumnData::F64(r.before.midpoint.iter().map(|m| m.z).collect()),
            ColumnData::F64(r.before.midpoint.iter().map(|m| m.norm()).collect()),
            ColumnData::Str(zone),
            ColumnData::F64(r.before.errors.iter().map(|e| e.distance_mm).collect()),
            ColumnData::F64(r.before.errors.iter().map(|e| e.vector_mm).collect()),
            ColumnData::F64(r.before.errors.iter().map(|e| e.rotation_deg).collect()),
            after(|e| e.distance_mm),
            after(|e| e.vector_mm),
            after(|e| e.rotation_deg),
            ColumnData::Str((0..n).map(|i| r.status[i / np].to_string()).collect()),
        ],
    }
}
