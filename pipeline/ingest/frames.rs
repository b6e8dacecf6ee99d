//! Frames (METHOD.md section 2): one tracker cycle in which every active station has
//! exactly one record, laid out side by side.
//!
//! Records arrive in stream order and are grouped by their cycle. A cycle with a station
//! missing or repeated is not a frame; it becomes an `incomplete_cycle` diagnostic that
//! says which stations it had, and is counted by kind — never merged with a neighbour.
//! The assembler is streaming: it keeps only the cycle in progress between batches.
//!
//! A frame's `time_s` is the mean of its records' times (for FASTRAK, the middle of the
//! cycle); each station's own time is kept too, since the stations are sampled 1/120 s
//! apart (the skew that station alignment removes).

use crate::common::columns::{
    ColumnData, ColumnSpec, ColumnType as T, PoseColumns, PoseComponent, Table, TableSpec, col, pose_columns,
};
use crate::formats::diagnostics::{Diagnostic, Reason};
use crate::formats::records::{Record, RecordBuf};

/// Per-station columns of a frame buffer.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StationColumns {
    pub record: Vec<u64>,
    pub time_s: Vec<f64>,
    pub status: Vec<u8>,
    pub pose: PoseColumns,
}

/// Columnar frames.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameBatch {
    pub stations: Vec<u8>,
    pub frame: Vec<u64>,
    pub cycle: Vec<u64>,
    pub time_s: Vec<f64>,
    pub per_station: Vec<StationColumns>,
}

impl FrameBatch {
    pub fn new(stations: &[u8]) -> FrameBatch {
        FrameBatch {
            stations: stations.to_vec(),
            per_station: vec![StationColumns::default(); stations.len()],
            ..Default::default()
        }
    }
    pub fn len(&self) -> usize {
        self.frame.len()
    }
    pub fn is_empty(&self) -> bool {
        self.frame.is_empty()
    }

    /// Moves the rows out as a [`Table`] matching [`spec`] for the same stations; the
    /// buffer is left empty.
    pub fn take_table(&mut self, session: &str) -> Table {
        let n = self.len();
        let t = std::mem::replace(self, FrameBatch::new(&self.stations));
        let mut columns = vec![
            ColumnData::ConstStr(session.to_string(), n),
            ColumnData::U64(t.frame),
            ColumnData::U64(t.cycle),
            ColumnData::F64(t.time_s),
        ];
        for s in t.per_station {
            columns.extend([
                ColumnData::U64(s.record),
                ColumnData::F64(s.time_s),
                ColumnData::Char(s.status),
            ]);
            columns.extend(s.pose.into_data());
        }
        Table { columns }
    }
}

/// The contract of `frames.parquet` for the given stations.
pub fn spec(stations: &[u8]) -> TableSpec {
    let mut columns = vec![
        col("session", T::Utf8, None, "Session id from the study."),
        col("frame", T::U64, None, "Index of the frame in the session, from 0."),
        col("cycle", T::U64, None, "Tracker cycle of the frame."),
        col("time_s", T::F64, Some("s"), "Mean of the stations' record times."),
    ];
    for s in stations {
        let p = format!("s{s}_");
        columns.extend([
            col(
                format!("{p}record"),
                T::U64,
                None,
                format!("Station {s}: index of its record in records.parquet."),
            ),
            col(
                format!("{p}time_s"),
                T::F64,
                Some("s"),
                format!("Station {s}: time of its record."),
            ),
            col(
                format!("{p}status"),
                T::Utf8,
                None,
                format!("Station {s}: tracker status byte."),
            ),
        ]);
        columns.extend(
            pose_columns(&p, |c| match c {
                PoseComponent::Position(a) => format!("Station {s}: position {a}."),
                PoseComponent::Orientation('w') => format!("Station {s}: quaternion w (w >= 0)."),
                PoseComponent::Orientation(a) => format!("Station {s}: quaternion {a}."),
            })
            .into_iter()
            .map(ColumnSpec::nullable),
        );
    }
    TableSpec {
        name: "frames",
        version: 1,
        description: "One row per complete tracker cycle: every active station's record side by side.",
        columns,
        per_station_pattern: Some("s{station}_{record,time_s,status,x_mm,y_mm,z_mm,qw,qx,qy,qz}"),
    }
}

/// Counts of cycles by outcome.
#[derive(Clone, Debug, Default, PartialEq, Eq, serde::Serialize)]
pub struct FrameCounts {
    pub frames: u64,
    /// Cycles lacking at least one station.
    pub missing_station: u64,
    /// Cycles where a station appears more than once.
    pub repeated_station: u64,
}

/// Groups records into frames, streaming.
pub struct FrameAssembler {
    stations: Vec<u8>,
    slot: [Option<usize>; 10],
    open: Vec<(u64, Record)>,
    next_frame: u64,
    pub counts: FrameCounts,
}

impl FrameAssembler {
    pub fn new(stations: &[u8]) -> FrameAssembler {
        let mut slot = [None; 10];
        for (k, &s) in stations.iter().enumerate() {
            slot[s as usize] = Some(k);
        }
        FrameAssembler {
            stations: stations.to_vec(),
            slot,
            open: Vec::new(),
            next_frame: 0,
            counts: FrameCounts::default(),
        }
    }

    /// Consumes a batch of records numbered from `first_record`.
    pub fn push(&mut self, recs: &RecordBuf, first_record: u64, out: &mut FrameBatch, diags: &mut Vec<Diagnostic>) {
        for i in 0..recs.len() {
            let r = recs.get(i);
            if self.open.first().is_some_and(|(_, o)| o.cycle != r.cycle) {
                self.close(out, diags);
            }
            self.open.push((first_record + i as u64, r));
        }
    }

    /// Closes the last cycle.
    pub fn finish(&mut self, out: &mut FrameBatch, diags: &mut Vec<Diagnostic>) {
        if !self.open.is_empty() {
            self.close(out, diags);
        }
    }

    fn close(&mut self, out: &mut FrameBatch, diags: &mut Vec<Diagnostic>) {
        let group = std::mem::take(&mut self.open);
        let mut seen: Vec<Option<usize>> = vec![None; self.stations.len()];
        let mut repeated = Vec::new();
        for (gi, (_, r)) in group.iter().enumerate() {
            let k = self.slot[r.station as usize].expect("readers emit active stations only");
            if seen[k].is_some() {
                repeated.push(r.station);
            } else {
                seen[k] = Some(gi);
            }
        }
        let missing: Vec<u8> = self
            .stations
            .iter()
            .zip(&seen)
            .filter(|(_, s)| s.is_none())
            .map(|(st, _)| *st)
            .collect();
        let first = group[0].1;
        if !missing.is_empty() || !repeated.is_empty() {
            let present: Vec<String> = group.iter().map(|(_, r)| r.station.to_string()).collect();
            let mut detail = format!("cycle {}: records of stations {}", first.cycle, present.join(","));
            if !missing.is_empty() {
                self.counts.missing_station += 1;
                let m: Vec<String> = missing.iter().map(u8::to_string).collect();
                detail.push_str(&format!("; missing {}", m.join(",")));
            }
            if !repeated.is_empty() {
                self.counts.repeated_station += 1;
                let m: Vec<String> = repeated.iter().map(u8::to_string).collect();
                detail.push_str(&format!("; repeated {}", m.join(",")));
            }
            diags.push(Diagnostic {
                line: first.line,
                byte_offset: first.byte_offset,
                station: None,
                reason: Reason::IncompleteCycle,
                detail,
                excerpt: String::new(),
            });
            return;
        }
        let mut t_sum = 0.0;
        for (k, idx) in seen.iter().enumerate() {
            let (rec_index, r) = group[idx.expect("complete")];
            let s = &mut out.per_station[k];
            s.record.push(rec_index);
            s.time_s.push(r.time_s);
            s.status.push(r.status);
            s.pose.push(&r.p, &r.q);
            t_sum += r.time_s;
        }
        out.frame.push(self.next_frame);
        out.cycle.push(first.cycle);
        out.time_s.push(t_sum / self.stations.len() as f64);
        self.next_frame += 1;
        self.counts.frames += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rec(station: u8, cycle: u64) -> Record {
        Record {
            line: cycle * 10 + u64::from(station),
            byte_offset: 0,
            station,
            status: b' ',
            cycle,
            time_s: (cycle * 2 + u64::from(station) - 1) as f64 / 120.0,
            p: [f64::from(station), 0.0, 0.0],
            q: [1.0, 0.0, 0.0, 0.0],
        }
    }

    #[test]
    fn complete_and_incomplete_cycles_across_batches() {
        let seq = [(1, 0), (2, 0), (1, 1), (1, 2), (2, 2), (2, 3), (2, 3), (1, 4), (2, 4)];
        let mut a = FrameAssembler::new(&[1, 2]);
        let mut out = FrameBatch::new(&[1, 2]);
        let mut d = Vec::new();
        // fed in two batches, split inside cycle 2
        let mut b1 = RecordBuf::default();
        for &(s, c) in &seq[..4] {
            b1.push(&rec(s, c));
        }
        let mut b2 = RecordBuf::default();
        for &(s, c) in &seq[4..] {
            b2.push(&rec(s, c));
        }
        a.push(&b1, 0, &mut out, &mut d);
        a.push(&b2, 4, &mut out, &mut d);
        a.finish(&mut out, &mut d);
        assert_eq!(out.cycle, vec![0, 2, 4]);
        assert_eq!(out.frame, vec![0, 1, 2]);
        assert_eq!(out.per_station[1].record, vec![1, 4, 8]);
        assert!((out.time_s[0] - 0.5 / 120.0).abs() < 1e-15);
        assert_eq!(
            a.counts,
            FrameCounts {
                frames: 3,
                missing_station: 2,
                repeated_station: 1
            }
        );
        let details: Vec<&str> = d.iter().map(|d| d.detail.as_str()).collect();
        assert_eq!(
            details,
            vec![
                "cycle 1: records of stations 1; missing 2",
                "cycle 3: records of stations 2,2; missing 1; repeated 2"
            ]
        );
    }
}
