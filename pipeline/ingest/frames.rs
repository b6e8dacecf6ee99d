//! Frames (METHOD.md section 2): one tracker cycle in which every active station has
//! exactly one record, laid out side by side.
//!
//! Records arrive in stream order and are grouped by their cycle. A cycle with a station
//! missing or repeated is not a frame; it becomes an `incomplete_cycle` diagnostic that
//! says which stations it had, and is counted by kind — never merged with a neighbour.
//! The assembler is streaming: it keeps only the cycle in progress between batches.
//!
//! A frame's `time_s` is the mean of its records' times (for FASTRAK, the middle of the
//! cycle); each station's own time is its record's, since the stations are sampled 1/120 s
//! apart (the skew that station alignment removes). The file holds, per frame, the record
//! of each station: the poses are read from `records.parquet` by that index.

use crate::common::columns::{ColumnData, ColumnType as T, DecodeError, NamedTable, Table, TableSpec, col};
use crate::common::frameset::FrameIndex;
use crate::formats::diagnostics::{Diagnostic, Reason};
use crate::formats::records::{Record, RecordBuf};

/// The frames as a table of [`spec`] for the same stations; the index is left empty.
pub fn take_table(index: &mut FrameIndex, session: &str) -> Table {
    let n = index.len();
    let t = std::mem::replace(index, FrameIndex::new(&index.stations));
    let mut columns = vec![
        ColumnData::ConstStr(session.to_string(), n),
        ColumnData::U64(t.frame),
        ColumnData::F64(t.time_s),
    ];
    columns.extend(t.record.into_iter().map(ColumnData::U64));
    Table { columns }
}

/// Reads a frames table back, for the given stations.
pub fn from_table(t: &NamedTable, stations: &[u8]) -> Result<FrameIndex, DecodeError> {
    let mut index = FrameIndex::new(stations);
    index.frame = t.u64s("frame")?.to_vec();
    index.time_s = t.f64s("time_s")?.to_vec();
    for (k, s) in stations.iter().enumerate() {
        index.record[k] = t.u64s(&format!("s{s}_record"))?.to_vec();
    }
    Ok(index)
}

/// The contract of `frames.parquet` for the given stations: which record each station
/// contributes to each frame (their poses, times and statuses are the records').
pub fn spec(stations: &[u8]) -> TableSpec {
    let mut columns = vec![
        col("session", T::Utf8, None, "Session id from the study."),
        col("frame", T::U64, None, "Index of the frame in the session, from 0."),
        col("time_s", T::F64, Some("s"), "Mean of the stations' record times."),
    ];
    for s in stations {
        columns.push(col(
            format!("s{s}_record"),
            T::U64,
            None,
            format!("Station {s}: index of its record in records.parquet (join on `record` for its pose)."),
        ));
    }
    TableSpec {
        name: "frames",
        version: 2,
        description: "One row per complete tracker cycle: each active station's record in it.",
        columns,
        per_station_pattern: Some("s{station}_record"),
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
    pub fn push(&mut self, recs: &RecordBuf, first_record: u64, out: &mut FrameIndex, diags: &mut Vec<Diagnostic>) {
        for i in 0..recs.len() {
            let r = recs.get(i);
            if self.open.first().is_some_and(|(_, o)| o.cycle != r.cycle) {
                self.close(out, diags);
            }
            self.open.push((first_record + i as u64, r));
        }
    }

    /// Closes the last cycle.
    pub fn finish(&mut self, out: &mut FrameIndex, diags: &mut Vec<Diagnostic>) {
        if !self.open.is_empty() {
            self.close(out, diags);
        }
    }

    fn close(&mut self, out: &mut FrameIndex, diags: &mut Vec<Diagnostic>) {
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
            out.record[k].push(rec_index);
            t_sum += r.time_s;
        }
        out.frame.push(self.next_frame);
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
        let mut out = FrameIndex::new(&[1, 2]);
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
        assert_eq!(out.frame, vec![0, 1, 2]);
        assert_eq!(out.record[0], vec![0, 3, 7]);
        assert_eq!(out.record[1], vec![1, 4, 8]);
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
