//! The pair tables: `aligned-MODE.parquet` and `pair-errors-MODE.parquet` (the pairs
//! stage's outputs, per session and alignment mode) and `pairs.parquet` (written by apply
//! per variant and session: the pair errors after correction and the pair's zone), with
//! their decoders.
//!
//! No column is stored twice across a session's files: a pair's midpoint is its stations'
//! positions (`records.parquet`, or the aligned poses), a frame's fate is in
//! `selection.parquet`, the errors before correction are in `pair-errors-MODE.parquet`;
//! readers join on `frame` (README.md, "Joining the tables"). With `align: none` the aligned
//! frames are the frames, and no aligned file is written.

use std::sync::Arc;

use crate::common::columns::{ColumnData, ColumnType as T, DecodeError, NamedTable, Storage, Table, TableSpec, col};
use crate::common::columns::{PoseComponent, pose_columns};
use crate::common::frameset::FrameSet;
use crate::common::geometry::{Quat, Vec3, quat_wxyz, wxyz};
use crate::common::metrics::PairErrors;
use crate::common::object::Object;
use crate::pairs::errors::PairErrorTable;

/// The contract of `aligned-MODE.parquet` (`interpolate`): every station's pose at the
/// frame's common time (`frames.time_s`), and whether the frame could be aligned.
pub fn aligned_spec(stations: &[u8]) -> TableSpec {
    let mut columns = vec![
        col("session", T::Utf8, None, "Session id."),
        col("frame", T::U64, None, "Frame id (frames.frame)."),
    ];
    for s in stations {
        columns.extend(
            pose_columns(&format!("s{s}_"), |c| match c {
                PoseComponent::Position(a) => {
                    format!("Station {s}: position {a} at the frame's time (null when not aligned).")
                }
                PoseComponent::Orientation(a) => format!("Station {s}: quaternion {a} at the frame's time."),
            })
            .into_iter()
            .map(|c| c.nullable().stored(Storage::Computed)),
        );
    }
    columns.push(col(
        "aligned",
        T::Bool,
        None,
        "False for frames next to a gap (their poses are the records': null here).",
    ));
    TableSpec {
        name: "aligned",
        version: 2,
        description: "The frames with every station's pose at the frame's common time (station alignment).",
        columns,
        per_station_pattern: Some("s{station}_{x_mm,y_mm,z_mm,qw,qx,qy,qz}"),
    }
}

/// Aligned frames and flags as a table of [`aligned_spec`].
pub fn aligned_table(session: &str, frames: &FrameSet, ok: &[bool]) -> Table {
    let n = frames.len();
    let mut columns = vec![
        ColumnData::ConstStr(session.to_string(), n),
        ColumnData::U64(frames.frame.clone()),
    ];
    for k in 0..frames.stations.len() {
        let w: Vec<[f64; 4]> = frames.q[k].iter().map(wxyz).collect();
        let pick = |v: &dyn Fn(usize) -> f64| -> ColumnData {
            ColumnData::F64((0..n).map(|f| if ok[f] { v(f) } else { f64::NAN }).collect())
        };
        let p = &frames.p[k];
        columns.extend([
            pick(&|f| p[f].x),
            pick(&|f| p[f].y),
            pick(&|f| p[f].z),
            pick(&|f| w[f][0]),
            pick(&|f| w[f][1]),
            pick(&|f| w[f][2]),
            pick(&|f| w[f][3]),
        ]);
    }
    columns.push(ColumnData::Bool(ok.to_vec()));
    Table { columns }
}

/// Reads a chunk of an aligned table back over the chunk's `frames` (which keep their
/// poses where a frame could not be aligned).
pub fn aligned_from(t: &NamedTable, mut frames: FrameSet) -> Result<(FrameSet, Vec<bool>), DecodeError> {
    let ok = t.bools("aligned")?.to_vec();
    if ok.len() != frames.len() {
        return Err(DecodeError::NotTable("aligned frames of these frames"));
    }
    for (k, &s) in frames.stations.clone().iter().enumerate() {
        let c = |n: &str| t.f64s(&format!("s{s}_{n}"));
        let (x, y, z) = (c("x_mm")?, c("y_mm")?, c("z_mm")?);
        let (qw, qx, qy, qz) = (c("qw")?, c("qx")?, c("qy")?, c("qz")?);
        for f in (0..ok.len()).filter(|&f| ok[f]) {
            frames.p[k][f] = Vec3::new(x[f], y[f], z[f]);
            frames.q[k][f] = quat_wxyz(qw[f], qx[f], qy[f], qz[f]).unwrap_or_else(Quat::identity);
            frames.record_time[k][f] = frames.time_s[f];
        }
    }
    Ok((frames, ok))
}

/// The pair names, `i-j` station numbers, of a table of errors over `frames`.
pub fn pair_names(frames: &FrameSet, e: &PairErrorTable) -> Arc<[String]> {
    let ix = &e.station_index;
    e.pairs
        .iter()
        .map(|p| format!("{}-{}", frames.stations[ix[p.i]], frames.stations[ix[p.j]]))
        .collect()
}

fn pair_columns(frames: &FrameSet, e: &PairErrorTable) -> [ColumnData; 2] {
    let n = e.errors.len();
    let np = e.pairs.len();
    [
        ColumnData::U64((0..n).map(|i| frames.frame[i / np]).collect()),
        ColumnData::Labels((0..n).map(|i| (i % np) as u16).collect(), pair_names(frames, e)),
    ]
}

fn error_columns(e: &PairErrorTable) -> [ColumnData; 3] {
    [
        ColumnData::F64(e.errors.iter().map(|x| x.distance_mm).collect()),
        ColumnData::F64(e.errors.iter().map(|x| x.vector_mm).collect()),
        ColumnData::F64(e.errors.iter().map(|x| x.rotation_deg).collect()),
    ]
}

/// The contract of `pair-errors-MODE.parquet`: the pair errors before correction.
pub fn pair_errors_spec() -> TableSpec {
    TableSpec {
        name: "pair_errors",
        version: 2,
        description: "One row per frame and pair: the pair errors as measured (aligned), before any filter or correction.",
        columns: vec![
            col("session", T::Utf8, None, "Session id."),
            col("frame", T::U64, None, "Frame id (frames.frame)."),
            col("pair", T::Utf8, None, "The pair, as `i-j` station numbers."),
            col(
                "distance_error_mm",
                T::F64,
                Some("mm"),
                "| |p_j - p_i| - L_ij |, measured.",
            )
            .stored(Storage::Computed),
            col(
                "vector_error_mm",
                T::F64,
                Some("mm"),
                "|R_i^T (p_j - p_i) - t_ij|, measured.",
            )
            .stored(Storage::Computed),
            col(
                "rotation_error_deg",
                T::F64,
                Some("deg"),
                "angle(R_ij^T R_i^T R_j), measured.",
            )
            .stored(Storage::Computed),
        ],
        per_station_pattern: None,
    }
}

/// The errors as a table of [`pair_errors_spec`].
pub fn pair_errors_table(session: &str, frames: &FrameSet, e: &PairErrorTable) -> Table {
    let mut columns = vec![ColumnData::ConstStr(session.to_string(), e.errors.len())];
    columns.extend(pair_columns(frames, e));
    columns.extend(error_columns(e));
    Table { columns }
}

/// Reads pair errors back, for the object and frame set they were computed from (whose
/// positions give the pairs' midpoints, as [`crate::pairs::errors::pair_table`] does).
pub fn pair_errors_from(t: &NamedTable, object: &Object, frames: &FrameSet) -> Result<PairErrorTable, DecodeError> {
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
    let map = object.station_map(&frames.stations)?;
    let m = &map;
    let pairs_ref = &pairs;
    let midpoint = (0..frames.len())
        .flat_map(|f| {
            pairs_ref
                .iter()
                .map(move |pr| (frames.p[m[pr.i]][f] + frames.p[m[pr.j]][f]) / 2.0)
        })
        .collect();
    Ok(PairErrorTable {
        station_index: map,
        pairs,
        n_frames: frames.len(),
        errors: (0..d.len())
            .map(|i| PairErrors {
                distance_mm: d[i],
                vector_mm: v[i],
                rotation_deg: r[i],
            })
            .collect(),
        midpoint,
    })
}

/// The contract of `pairs.parquet`.
pub fn spec() -> TableSpec {
    TableSpec {
        name: "pairs",
        version: 3,
        description: "One row per frame and pair of the calibration object: the pair errors after correction and the pair's zone (the errors before are in pair-errors-MODE.parquet, the frame's fate in selection.parquet).",
        columns: vec![
            col("session", T::Utf8, None, "Session id."),
            col("frame", T::U64, None, "Frame id (frames.frame)."),
            col("pair", T::Utf8, None, "The pair, as `i-j` station numbers."),
            col(
                "zone",
                T::Utf8,
                None,
                "Zone of the pair (both stations), or `i/j` for a straddling pair.",
            ),
            col(
                "distance_error_after_mm",
                T::F64,
                Some("mm"),
                "Distance error after correction (null when a pose was refused).",
            )
            .nullable()
            .stored(Storage::Computed),
            col(
                "vector_error_after_mm",
                T::F64,
                Some("mm"),
                "Vector error after correction.",
            )
            .nullable()
            .stored(Storage::Computed),
            col(
                "rotation_error_after_deg",
                T::F64,
                Some("deg"),
                "Rotation error after correction.",
            )
            .nullable()
            .stored(Storage::Computed),
            col(
                "distance_error_bound_mm",
                T::F64,
                Some("mm"),
                "95% prediction bound of the distance error after correction: the calibration's own pair noise at this distance from the transmitter and the correction's uncertainty at both sensors, to 2^-10 mm (null without a covariance, as for a direct fit).",
            )
            .nullable()
            .stored(Storage::Smooth),
            col(
                "rotation_error_bound_deg",
                T::F64,
                Some("deg"),
                "95% prediction bound of the rotation error after correction, to 2^-14 deg.",
            )
            .nullable()
            .stored(Storage::Smooth),
        ],
        per_station_pattern: None,
    }
}

/// The zone label of every pair of every frame (`zones[k][f]`: station `k`'s zone in
/// frame `f`), as an index into the returned labels.
pub fn zone_labels(e: &PairErrorTable, zones: &[Vec<usize>]) -> (Vec<u16>, Arc<[String]>) {
    let ix = &e.station_index;
    let mut labels: Vec<String> = Vec::new();
    // the (zone, zone) pairs seen, in order of appearance: a handful
    let mut seen: Vec<((usize, usize), u16)> = Vec::new();
    let mut keys = Vec::with_capacity(e.errors.len());
    for f in 0..e.n_frames {
        for p in &e.pairs {
            let z = (zones[ix[p.i]][f], zones[ix[p.j]][f]);
            let k = match seen.iter().find(|(s, _)| *s == z) {
                Some((_, k)) => *k,
                None => {
                    let label = if z.0 == z.1 {
                        z.0.to_string()
                    } else {
                        format!("{}/{}", z.0, z.1)
                    };
                    let k = match labels.iter().position(|l| *l == label) {
                        Some(k) => k,
                        None => {
                            labels.push(label);
                            labels.len() - 1
                        }
                    } as u16;
                    seen.push((z, k));
                    k
                }
            };
            keys.push(k);
        }
    }
    (keys, labels.into())
}

/// A chunk's pair rows after correction, as a [`Table`] matching [`spec`] (`bounds`: each
/// pair's distance and rotation bounds).
pub fn to_table(
    session: &str,
    frames: &FrameSet,
    after: &PairErrorTable,
    zones: &[Vec<usize>],
    bounds: &[[f64; 2]],
) -> Table {
    let (keys, labels) = zone_labels(after, zones);
    let mut columns = vec![ColumnData::ConstStr(session.to_string(), after.errors.len())];
    columns.extend(pair_columns(frames, after));
    columns.push(ColumnData::Labels(keys, labels));
    columns.extend(error_columns(after));
    columns.push(ColumnData::F64(bounds.iter().map(|b| b[0]).collect()));
    columns.push(ColumnData::F64(bounds.iter().map(|b| b[1]).collect()));
    Table { columns }
}
