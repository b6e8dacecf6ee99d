//! The `apply` stage: corrects every record of a session with a model (METHOD.md section
//! 4), each sensor by the zone its measured position falls in. Records whose orientation
//! correction is undefined (`|f_q| ≥ 1`) are refused (no corrected pose) and counted, as
//! are records outside the calibration data's box of their zone. For calibration and
//! validation sessions the frames are corrected too, for the pair errors after correction.
//!
//! A model records the tracker settings of its calibration sessions; applying it to a
//! session recorded in other units or with another output list is refused unless
//! `apply.allow_other_tracker_settings` is set, since a wrong declared unit or list is the
//! commonest way to apply a correction to the wrong numbers.

use std::collections::BTreeMap;

use rayon::prelude::*;

use crate::common::columns::{
    ColumnData, ColumnSpec, ColumnType as T, PoseComponent, Storage, Table, TableSpec, col, pose_columns,
};
use crate::common::frameset::FrameSet;
use crate::common::geometry::{Quat, Vec3, quat_wxyz, wxyz};
use crate::formats::records::RecordBuf;
use crate::model::file::{CompiledModel, Model, TrackerInfo};
use crate::model::uncertainty::Sensor;
use crate::pairs::errors::PairErrorTable;

/// Counts of a correction.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct ApplyStats {
    pub records: u64,
    pub corrected: u64,
    /// Records refused because `|f_q| >= 1`.
    pub refused: u64,
    /// Records outside the calibration data's box of their zone.
    pub outside_box: u64,
    /// Records with no calibration sensor position within the extrapolation distance.
    #[serde(default)]
    pub extrapolated: u64,
    /// Records per zone.
    pub per_zone: BTreeMap<String, u64>,
}

impl ApplyStats {
    /// Adds another chunk's counts.
    pub fn add(&mut self, o: &ApplyStats) {
        self.records += o.records;
        self.corrected += o.corrected;
        self.refused += o.refused;
        self.outside_box += o.outside_box;
        self.extrapolated += o.extrapolated;
        for (z, n) in &o.per_zone {
            *self.per_zone.entry(z.clone()).or_insert(0) += n;
        }
    }

    /// Fraction of records outside the calibration box.
    pub fn outside_fraction(&self) -> f64 {
        self.outside_box as f64 / self.records.max(1) as f64
    }
}

/// The tracker settings of a session, in the model's terms.
pub fn tracker_info(t: &crate::config::study::Tracker) -> TrackerInfo {
    TrackerInfo {
        format: t.format.name().to_string(),
        units: t.units.map(|u| u.name().to_string()),
        output_lists: t.lists.iter().map(|(s, l)| (s.to_string(), l.clone())).collect(),
        rate_hz: t.rate_hz,
    }
}

/// Why a model does not fit a session's tracker settings.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Incompatibility {
    #[error("the model's calibration sessions were declared with units `{model}`, this session with `{session}`")]
    Units { model: String, session: String },
    #[error("station {station} has output list {here:?} here, {model:?} in the model's calibration sessions")]
    OutputList {
        station: String,
        here: Vec<u16>,
        model: Vec<u16>,
    },
}

/// Why a model does not fit a session's tracker settings, if it does not.
pub fn incompatibility(model: &TrackerInfo, session: &TrackerInfo) -> Option<Incompatibility> {
    let fastrak = |f: &str| f.starts_with("fastrak");
    if !(fastrak(&model.format) && fastrak(&session.format)) {
        return None;
    }
    if model.units != session.units {
        return Some(Incompatibility::Units {
            model: model.units.clone().unwrap_or_else(|| "?".into()),
            session: session.units.clone().unwrap_or_else(|| "?".into()),
        });
    }
    for (s, list) in &session.output_lists {
        if let Some(m) = model.output_lists.get(s)
            && m != list
        {
            return Some(Incompatibility::OutputList {
                station: s.clone(),
                here: list.clone(),
                model: m.clone(),
            });
        }
    }
    None
}

/// The corrected pose columns, `corrected_*`, nullable (null when refused).
fn corrected_columns() -> Vec<ColumnSpec> {
    pose_columns("corrected_", |c| match c {
        PoseComponent::Position('x') => "Corrected position x (null when refused).".into(),
        PoseComponent::Position(a) => format!("Corrected position {a}."),
        PoseComponent::Orientation('w') => "Corrected orientation w (w >= 0).".into(),
        PoseComponent::Orientation(a) => format!("Corrected orientation {a}."),
    })
    .into_iter()
    .map(|c| c.nullable().stored(Storage::Computed))
    .collect()
}

fn flag_columns() -> [ColumnSpec; 6] {
    [
        col("zone", T::U8, None, "Zone of the measured position."),
        col(
            "outside_box",
            T::Bool,
            None,
            "Outside the calibration data's box of its zone.",
        ),
        col("corrected", T::Bool, None, "False when refused (|f_q| >= 1)."),
        col(
            "position_uncertainty_mm",
            T::F64,
            Some("mm"),
            "95% bound of the correction's own position error at this pose, to 2^-10 mm (model.json uncertainty; null without one, as for a direct fit).",
        )
        .nullable()
        .stored(Storage::Smooth),
        col(
            "orientation_uncertainty_deg",
            T::F64,
            Some("deg"),
            "95% bound of the correction's own rotation error at this pose, to 2^-14 deg.",
        )
        .nullable()
        .stored(Storage::Smooth),
        col(
            "extrapolated",
            T::Bool,
            None,
            "No calibration sensor position within stages.apply.extrapolation_mm (10 mm cells).",
        ),
    ]
}

/// Corrected records: the record (join on `record` with `records.parquet` for its
/// station, time and measured pose), the corrected pose, the zone and the flags.
pub fn spec() -> TableSpec {
    TableSpec {
        name: "corrected",
        version: 3,
        description: "One row per record: the pose corrected by the model (the measured pose is in records.parquet, same `record`).",
        columns: [
            col("session", T::Utf8, None, "Session id."),
            col("record", T::U64, None, "Index of the record in records.parquet."),
        ]
        .into_iter()
        .chain(corrected_columns())
        .chain(flag_columns())
        .collect(),
        per_station_pattern: None,
    }
}

/// The CSV export of corrected records (`apply.csv`): self-contained for readers without
/// Parquet, so it repeats the record's station, time and measured pose.
pub fn csv_spec() -> TableSpec {
    TableSpec {
        name: "corrected_csv",
        version: 2,
        description: "One row per record: the measured pose and the pose corrected by the model.",
        columns: vec![
            col("session", T::Utf8, None, "Session id."),
            col("record", T::U64, None, "Index of the record in records.parquet."),
            col("station", T::U8, None, "Station number."),
            col("time_s", T::F64, Some("s"), "Record time."),
        ]
        .into_iter()
        .chain(pose_columns("", |c| match c {
            PoseComponent::Position(a) => format!("Measured position {a}."),
            PoseComponent::Orientation(a) => format!("Measured orientation {a}."),
        }))
        .chain(corrected_columns())
        .chain(flag_columns())
        .collect(),
        per_station_pattern: None,
    }
}

/// Corrected records, as tables of [`spec`] and (when asked) [`csv_spec`].
pub struct CorrectedRecords {
    pub table: Table,
    pub csv: Option<Table>,
    pub stats: ApplyStats,
}

/// Where the corrected pose's seven columns start in [`spec`]'s table, and where its
/// zone, its `corrected` flag and its two bounds are.
const POSE_AT: usize = 2;
const ZONE_AT: usize = POSE_AT + 7;
const OK_AT: usize = ZONE_AT + 2;
const BOUNDS_AT: usize = OK_AT + 1;

/// The corrected poses (`x y z w x y z`, NaN when refused), whether each record was
/// corrected, and its zone, from a table of [`spec`].
fn results(table: &Table) -> ([&[f64]; 7], &[bool], &[u8]) {
    let c = &table.columns;
    let f = |i: usize| match &c[i] {
        ColumnData::F64(v) => v.as_slice(),
        _ => unreachable!("column {i} of the corrected records is a pose component"),
    };
    let ok = match &c[OK_AT] {
        ColumnData::Bool(v) => v.as_slice(),
        _ => unreachable!("column {OK_AT} of the corrected records is `corrected`"),
    };
    let zone = match &c[ZONE_AT] {
        ColumnData::U8(v) => v.as_slice(),
        _ => unreachable!("column {ZONE_AT} of the corrected records is `zone`"),
    };
    ([0, 1, 2, 3, 4, 5, 6].map(|k| f(POSE_AT + k)), ok, zone)
}

/// Bounds of records computed elsewhere than with them: each record's index in its chunk,
/// and its position and rotation bounds ([`pair_bounds`], for [`Unbounded::bound`]).
pub type RecordBounds = Vec<(usize, (f64, f64))>;

/// Corrected records whose bounds are still to come ([`correct_records_unbounded`]): the
/// table of [`spec`], its two bound columns empty until [`Self::bound`] fills them.
pub struct Unbounded {
    pub table: Table,
    stats: ApplyStats,
    positions: Vec<Vec3>,
}

impl Unbounded {
    /// The records' bounds: those of `known` (a record's index in the chunk and its
    /// bounds, computed where its frame's pair bounds were: [`pair_bounds`]) and every
    /// other computed here, in parallel (each record alone: the same bits on any number
    /// of threads); with the CSV table too when `csv`.
    pub fn bound(
        self,
        model: &CompiledModel,
        recs: &RecordBuf,
        known: &[(usize, (f64, f64))],
        csv: bool,
    ) -> CorrectedRecords {
        let Unbounded {
            mut table,
            stats,
            positions,
        } = self;
        let n = positions.len();
        let mut bounds = vec![(f64::NAN, f64::NAN); n];
        let many = |z: &[u8], p: &[Vec3], out: &mut [(f64, f64)]| {
            out.par_chunks_mut(BOUNDS_PER_TASK)
                .zip(p.par_chunks(BOUNDS_PER_TASK))
                .zip(z.par_chunks(BOUNDS_PER_TASK))
                .for_each(|((out, p), z)| model.record_bounds_many(z, p, out));
        };
        let (_, _, zone) = results(&table);
        if known.is_empty() {
            // every record (a calibration session's, or frames not made of its records)
            many(zone, &positions, &mut bounds);
        } else {
            let mut have = vec![false; n];
            for &(i, b) in known {
                bounds[i] = b;
                have[i] = true;
            }
            let rest: Vec<usize> = (0..n).filter(|&i| !have[i]).collect();
            let z: Vec<u8> = rest.iter().map(|&i| zone[i]).collect();
            let p: Vec<Vec3> = rest.iter().map(|&i| positions[i]).collect();
            let mut got = vec![(0.0, 0.0); rest.len()];
            many(&z, &p, &mut got);
            for (&i, b) in rest.iter().zip(got) {
                bounds[i] = b;
            }
        }
        let (pos_u, rot_u): (Vec<f64>, Vec<f64>) = bounds.into_iter().unzip();
        table.columns[BOUNDS_AT] = ColumnData::F64(pos_u);
        table.columns[BOUNDS_AT + 1] = ColumnData::F64(rot_u);
        let csv = csv.then(|| {
            let c = &table.columns;
            let mut columns = c[..POSE_AT].to_vec();
            columns.extend([
                ColumnData::U8(recs.station.clone()),
                ColumnData::F64(recs.time_s.clone()),
            ]);
            columns.extend(recs.pose.clone().into_data());
            columns.extend(c[POSE_AT..].iter().cloned());
            Table { columns }
        });
        CorrectedRecords { table, csv, stats }
    }
}

/// Corrects every record of a chunk whose first record is `first` of the session, with
/// its bounds.
pub fn correct_records(
    model: &CompiledModel,
    session: &str,
    first: u64,
    recs: &RecordBuf,
    csv: bool,
) -> CorrectedRecords {
    correct_records_unbounded(model, session, first, recs).bound(model, recs, &[], csv)
}

/// [`correct_records`] but for the bounds, which [`Unbounded::bound`] adds (taking those
/// the frames' pair bounds computed on the way).
pub fn correct_records_unbounded(model: &CompiledModel, session: &str, first: u64, recs: &RecordBuf) -> Unbounded {
    let n = recs.len();
    let mut out: [Vec<f64>; 7] = Default::default();
    for v in out.iter_mut() {
        v.reserve(n);
    }
    let (mut zone, mut outside, mut ok) = (Vec::with_capacity(n), Vec::with_capacity(n), Vec::with_capacity(n));
    let mut extrapolated = Vec::with_capacity(n);
    let mut stats = ApplyStats {
        records: n as u64,
        ..Default::default()
    };
    let mut per_zone = vec![0u64; model.model.zones.len()];
    let positions: Vec<Vec3> = (0..n)
        .map(|i| Vec3::new(recs.pose.x[i], recs.pose.y[i], recs.pose.z[i]))
        .collect();
    let pose = |i: usize| (Some(recs.station[i]), positions[i], record_quat(recs, i));
    model.correct_each(n, pose, |_, c| {
        let w = wxyz(&c.q);
        let vals = if c.ok {
            [c.p.x, c.p.y, c.p.z, w[0], w[1], w[2], w[3]]
        } else {
            [f64::NAN; 7]
        };
        for (col, v) in out.iter_mut().zip(vals) {
            col.push(v);
        }
        extrapolated.push(c.extrapolated);
        zone.push(c.zone as u8);
        outside.push(c.outside_box);
        ok.push(c.ok);
        per_zone[c.zone] += 1;
        stats.corrected += u64::from(c.ok);
        stats.refused += u64::from(!c.ok);
        stats.outside_box += u64::from(c.outside_box);
        stats.extrapolated += u64::from(c.extrapolated);
    });
    stats.per_zone = per_zone.iter().enumerate().map(|(z, n)| (z.to_string(), *n)).collect();
    let mut columns = vec![
        ColumnData::ConstStr(session.to_string(), n),
        ColumnData::U64((first..first + n as u64).collect()),
    ];
    columns.extend(out.map(ColumnData::F64));
    columns.extend([
        ColumnData::U8(zone),
        ColumnData::Bool(outside),
        ColumnData::Bool(ok),
        ColumnData::F64(Vec::new()),
        ColumnData::F64(Vec::new()),
        ColumnData::Bool(extrapolated),
    ]);
    Unbounded {
        table: Table { columns },
        stats,
        positions,
    }
}

/// Corrects every pose of a frame set; per frame, whether all its poses could be.
pub fn correct_frames(model: &CompiledModel, frames: &FrameSet) -> (FrameSet, Vec<bool>) {
    correct_frames_knowing(model, frames, None)
}

/// The corrections of a chunk's records, for the frames made of them
/// ([`correct_frames_knowing`]).
pub struct KnownRecords<'a> {
    /// The session's index of the chunk's first record.
    first: u64,
    recs: &'a RecordBuf,
    /// The corrected poses and whether each record was corrected
    /// ([`CorrectedRecords::results`]).
    pose: [&'a [f64]; 7],
    ok: &'a [bool],
    zone: &'a [u8],
}

impl<'a> KnownRecords<'a> {
    /// The records of a chunk whose first is record `first` of the session, and their
    /// corrections.
    pub fn new(first: u64, recs: &'a RecordBuf, corrected: &'a Table) -> KnownRecords<'a> {
        let (pose, ok, zone) = results(corrected);
        KnownRecords {
            first,
            recs,
            pose,
            ok,
            zone,
        }
    }

    /// The chunk's index of the record `r` of the session, if it is in the chunk and its
    /// station, zone and measured position are `station`, `zone` and `p` to the bit: its
    /// bounds ([`CompiledModel::record_bounds`]) are then the same computation as a
    /// sensor's at `p` in its frame's pair bounds.
    fn same_position(&self, r: u64, station: u8, zone: usize, p: &Vec3) -> Option<usize> {
        self.at(r, station, p).filter(|&i| usize::from(self.zone[i]) == zone)
    }

    /// The chunk's index of the record `r` of the session, if it is in the chunk and its
    /// station and measured position are `station` and `p` to the bit.
    fn at(&self, r: u64, station: u8, p: &Vec3) -> Option<usize> {
        let i = usize::try_from(r.checked_sub(self.first)?).ok()?;
        let rp = &self.recs.pose;
        (i < self.recs.len()
            && self.recs.station[i] == station
            && same_bits(rp.x[i], p.x)
            && same_bits(rp.y[i], p.y)
            && same_bits(rp.z[i], p.z))
        .then_some(i)
    }

    /// The correction of the record `r` of the session, if it is in the chunk and its
    /// station, measured position and orientation (as [`correct_records`] reads it) are
    /// bit for bit `station`, `p` and `q`: a correction depends on nothing else, so it is
    /// the one [`CompiledModel::correct_station`] would give again.
    fn get(&self, r: u64, station: u8, p: &Vec3, q: &Quat) -> Option<(Vec3, Quat, bool)> {
        let i = self.at(r, station, p)?;
        let rq = record_quat(self.recs, i);
        if !wxyz(&rq).iter().zip(wxyz(q)).all(|(&a, b)| same_bits(a, b)) {
            return None;
        }
        let c = &self.pose;
        Some(match self.ok[i] {
            true => (
                Vec3::new(c[0][i], c[1][i], c[2][i]),
                Quat::new_unchecked(nalgebra::Quaternion::new(c[3][i], c[4][i], c[5][i], c[6][i])),
                true,
            ),
            false => (*p, *q, false),
        })
    }
}

/// Whether two values are the same to the bit.
fn same_bits(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits()
}

/// Record `i`'s orientation as it is corrected.
fn record_quat(recs: &RecordBuf, i: usize) -> Quat {
    let p = &recs.pose;
    quat_wxyz(p.qw[i], p.qx[i], p.qy[i], p.qz[i]).unwrap_or_else(Quat::identity)
}

/// [`correct_frames`], taking each sensor's correction from `known` where its record's
/// is the same computation (the same station, position and orientation to the bit) —
/// unaligned frames are their records, their orientations normalised once more, which
/// most often changes no bit — and computing it otherwise.
pub fn correct_frames_knowing(
    model: &CompiledModel,
    frames: &FrameSet,
    known: Option<&KnownRecords>,
) -> (FrameSet, Vec<bool>) {
    let mut out = frames.clone();
    let mut ok = vec![true; frames.len()];
    let mut phi = vec![0.0; model.basis.len()];
    for k in 0..frames.stations.len() {
        let station = frames.stations[k];
        for f in 0..frames.len() {
            let (p, q) = (&frames.p[k][f], &frames.q[k][f]);
            let (cp, cq, good) = match known.and_then(|kn| kn.get(frames.record[k][f], station, p, q)) {
                Some(c) => c,
                None => {
                    let c = model.correct_station(Some(station), p, q, &mut phi);
                    (c.p, c.q, c.ok)
                }
            };
            out.p[k][f] = cp;
            out.q[k][f] = cq;
            ok[f] &= good;
        }
    }
    (out, ok)
}

/// The 95 % prediction bounds of the errors after correction of every pair of `frames`
/// (their measured poses; pairs as in `e`, the table of their errors): `[distance mm,
/// rotation deg]`, NaN when the model has no covariance
/// ([`crate::model::uncertainty::Evaluator::pair`]).
///
/// With `known`, also the bounds of each record a sensor is to the bit (its station, zone
/// and position: [`KnownRecords`]), from the same projections and widening, as (the
/// record's index in the chunk, its bounds) for [`Unbounded::bound`]: an unaligned
/// frame's sensors are its records, whose bounds are then not computed twice.
pub fn pair_bounds(
    model: &CompiledModel,
    frames: &FrameSet,
    e: &PairErrorTable,
    known: Option<&KnownRecords>,
) -> (Vec<[f64; 2]>, RecordBounds) {
    let mut out = Vec::with_capacity(e.errors.len());
    let Some(ev) = model.uncertainty.as_ref().filter(|u| u.has_covariance()) else {
        out.resize(e.errors.len(), [f64::NAN; 2]);
        return (out, Vec::new());
    };
    let k = frames.stations.len();
    // frames in parallel (each alone, gathered in order)
    let per_frame: Vec<(Vec<[f64; 2]>, RecordBounds)> = (0..frames.len())
        .into_par_iter()
        .with_min_len(BOUNDS_PER_TASK / 4)
        .map_init(
            || {
                (
                    vec![0.0; model.basis.len()],
                    vec![Sensor::default(); k],
                    vec![[1.0; 2]; k],
                )
            },
            |(phi, white, widen), f| {
                let mut records = Vec::new();
                for (s, w) in white.iter_mut().enumerate() {
                    let p = frames.p[s][f];
                    let zone = model.zone(&p);
                    model.sensor(zone, &p, phi, w);
                    widen[s] = ev.widening_at(&p);
                    let same = known.and_then(|kn| kn.same_position(frames.record[s][f], frames.stations[s], zone, &p));
                    if let Some(i) = same {
                        records.push((i, ev.record(w, widen[s])));
                    }
                }
                let pairs = e
                    .pairs
                    .iter()
                    .enumerate()
                    .map(|(pi, pr)| {
                        let (i, j) = (e.station_index[pr.i], e.station_index[pr.j]);
                        let d = frames.p[j][f] - frames.p[i][f];
                        let dir = d / d.norm().max(1e-300);
                        let w = [0, 1].map(|c| widen[i][c].max(widen[j][c]));
                        let (bd, br) =
                            ev.pair(&white[i], &white[j], &dir, e.midpoint[f * e.pairs.len() + pi].norm(), w);
                        [bd, br]
                    })
                    .collect();
                (pairs, records)
            },
        )
        .collect();
    let mut records = Vec::new();
    for (pairs, r) in per_frame {
        out.extend(pairs);
        records.extend(r);
    }
    (out, records)
}

/// Records (or frames, four sensors each) per parallel task of the bounds.
const BOUNDS_PER_TASK: usize = 4096;

/// Applies a global rigid transform to a model's correction: the corrected poses become
/// `(Ω p' + b, q_Ω ⊗ q')` (METHOD.md 5.4: what the relative data cannot see). Used to test
/// that relative metrics do not depend on the constants.
pub fn with_global_motion(model: &Model, omega: &Quat, b: &Vec3) -> impl Fn(&Vec3, &Quat, &mut [f64]) -> (Vec3, Quat) {
    let compiled = model.compile();
    let (omega, b) = (*omega, *b);
    move |p, q, phi| {
        let c = compiled.correct(p, q, phi);
        (omega * c.p + b, omega * c.q)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Three records of stations 1–3 and the frame made of them.
    fn records_and_their_frame() -> (RecordBuf, FrameSet) {
        let mut recs = RecordBuf::default();
        let poses = [
            (
                Vec3::new(300.0, -20.0, 40.0),
                crate::common::geometry::quat_from_fastrak_euler_deg(30.0, 10.0, -5.0),
            ),
            (
                Vec3::new(250.0, 60.0, -10.0),
                crate::common::geometry::quat_from_fastrak_euler_deg(-40.0, 5.0, 15.0),
            ),
            (
                Vec3::new(280.0, 10.0, 90.0),
                crate::common::geometry::quat_from_fastrak_euler_deg(80.0, -25.0, 0.0),
            ),
        ];
        let mut fs = FrameSet::empty(&[1, 2, 3]);
        fs.frame = vec![0];
        for (k, (p, q)) in poses.iter().enumerate() {
            recs.station.push(k as u8 + 1);
            recs.pose.push(&[p.x, p.y, p.z], &wxyz(q));
            fs.p[k] = vec![*p];
            fs.q[k] = vec![record_quat(&recs, k)];
            fs.record[k] = vec![10 + k as u64];
        }
        (recs, fs)
    }

    #[test]
    fn a_frame_takes_its_records_corrections_only_where_they_are_the_same_computation() {
        let bits = |fs: &FrameSet| {
            let mut v = Vec::new();
            for k in 0..fs.stations.len() {
                v.extend([fs.p[k][0].x, fs.p[k][0].y, fs.p[k][0].z].map(f64::to_bits));
                v.extend(wxyz(&fs.q[k][0]).map(f64::to_bits));
            }
            v
        };
        // a model that corrects every pose, and one that refuses every pose (|f_q| >= 1)
        for fields in [(0.01, 0.002), (0.01, 1.5)] {
            let m = crate::model::file::tests::linear(&[fields], vec![]).compile();
            let (recs, mut frame) = records_and_their_frame();
            let corrected = correct_records(&m, "s", 10, &recs, false);
            let known = KnownRecords::new(10, &recs, &corrected.table);
            // the record's orientation normalised once more, one bit off: computed again
            let q = frame.q[1][0];
            frame.q[1][0] = Quat::new_unchecked(nalgebra::Quaternion::new(
                f64::from_bits(q.w.to_bits() + 1),
                q.i,
                q.j,
                q.k,
            ));
            let (direct, ok_direct) = correct_frames(&m, &frame);
            let (reused, ok_reused) = correct_frames_knowing(&m, &frame, Some(&known));
            assert_eq!(bits(&direct), bits(&reused));
            assert_eq!(ok_direct, ok_reused);
            assert_eq!(ok_direct[0], fields.1 < 1.0);
        }
        // the known corrections are the ones used: a doctored record shows through, but
        // not into a frame whose pose differs from its record's
        let m = crate::model::file::tests::linear(&[(0.01, 0.002)], vec![]).compile();
        let (recs, mut frame) = records_and_their_frame();
        let mut corrected = correct_records(&m, "s", 10, &recs, false);
        for k in [0, 1] {
            let ColumnData::F64(x) = &mut corrected.table.columns[POSE_AT] else {
                unreachable!()
            };
            x[k] = 12345.0;
        }
        frame.p[1][0].y += 1e-9;
        let with_first = |first: u64| {
            let known = KnownRecords::new(first, &recs, &corrected.table);
            correct_frames_knowing(&m, &frame, Some(&known)).0
        };
        let reused = with_first(10);
        assert_eq!(reused.p[0][0].x, 12345.0);
        assert_ne!(reused.p[1][0].x, 12345.0);
        // a record outside the chunk is computed
        assert_ne!(with_first(11).p[0][0].x, 12345.0);
    }

    #[test]
    fn the_corrected_pose_and_its_flag_are_where_the_results_read_them() {
        let names: Vec<String> = spec().columns.iter().map(|c| c.name.clone()).collect();
        assert_eq!(names[POSE_AT], "corrected_x_mm");
        assert_eq!(names[POSE_AT + 6], "corrected_qz");
        assert_eq!(names[OK_AT], "corrected");
    }

    #[test]
    fn compatibility_of_tracker_settings() {
        let info = |units: &str, list: &[u16]| TrackerInfo {
            format: "fastrak_ascii".into(),
            units: Some(units.into()),
            output_lists: [("1".to_string(), list.to_vec())].into(),
            rate_hz: 120.0,
        };
        assert_eq!(incompatibility(&info("in", &[2, 4, 1]), &info("in", &[2, 4, 1])), None);
        assert!(
            incompatibility(&info("in", &[2, 4, 1]), &info("cm", &[2, 4, 1]))
                .unwrap()
                .to_string()
                .contains("this session with `cm`")
        );
        assert!(
            incompatibility(&info("in", &[2, 4, 1]), &info("in", &[2, 11, 1]))
                .unwrap()
                .to_string()
                .contains("output list [2, 11, 1]")
        );
        let mut table = info("in", &[2, 4, 1]);
        table.format = "table".into();
        assert_eq!(incompatibility(&info("in", &[2, 4, 1]), &table), None);
    }
}
