//! The frames of a session as the numerical stages use them: for each of K stations, a
//! pose per frame (`p` in mm, `q` a unit quaternion), plus the frame ids and times
//! ([`FrameSet`]); and what `frames.parquet` stores of them, each frame's record per
//! station ([`FrameIndex`]: the poses are the records').
//!
//! Stations are in ascending station number. The ingest writes the index a chunk at a
//! time; the later stages gather a chunk's frames from its records
//! (`formats::records::RecordBuf::frames`), or read the aligned poses the pairs stage
//! wrote.

use crate::common::geometry::{Quat, Vec3};

/// Which record each station contributes to each frame: the contents of
/// `frames.parquet`.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct FrameIndex {
    pub stations: Vec<u8>,
    /// Frame ids, from 0 over the session.
    pub frame: Vec<u64>,
    /// The mean of the stations' record times, s.
    pub time_s: Vec<f64>,
    /// `record[k][f]`: station `k`'s record (index in `records.parquet`) in frame `f`.
    pub record: Vec<Vec<u64>>,
}

impl FrameIndex {
    pub fn new(stations: &[u8]) -> FrameIndex {
        FrameIndex {
            stations: stations.to_vec(),
            record: vec![Vec::new(); stations.len()],
            ..FrameIndex::default()
        }
    }
    pub fn len(&self) -> usize {
        self.frame.len()
    }
    pub fn is_empty(&self) -> bool {
        self.frame.is_empty()
    }
}

/// K stations' poses over N frames.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameSet {
    pub stations: Vec<u8>,
    /// Frame ids (`frames.frame`).
    pub frame: Vec<u64>,
    /// Tracker cycle of each frame.
    pub cycle: Vec<u64>,
    /// Frame times (the mean of the stations' record times, or the common time after
    /// alignment), s.
    pub time_s: Vec<f64>,
    /// `p[k][f]`: station `k`'s position in frame `f`, mm.
    pub p: Vec<Vec<Vec3>>,
    /// `q[k][f]`: station `k`'s orientation in frame `f`.
    pub q: Vec<Vec<Quat>>,
    /// `status[k][f]`: the tracker's status byte (space when normal).
    pub status: Vec<Vec<u8>>,
    /// `record[k][f]`: index of the record in `records.parquet`.
    pub record: Vec<Vec<u64>>,
    /// `record_time[k][f]`: the record's own sampling time, s.
    pub record_time: Vec<Vec<f64>>,
}

impl FrameSet {
    pub fn empty(stations: &[u8]) -> FrameSet {
        let k = stations.len();
        FrameSet {
            stations: stations.to_vec(),
            frame: Vec::new(),
            cycle: Vec::new(),
            time_s: Vec::new(),
            p: vec![Vec::new(); k],
            q: vec![Vec::new(); k],
            status: vec![Vec::new(); k],
            record: vec![Vec::new(); k],
            record_time: vec![Vec::new(); k],
        }
    }

    pub fn len(&self) -> usize {
        self.frame.len()
    }

    pub fn is_empty(&self) -> bool {
        self.frame.is_empty()
    }

    /// Index of station number `s`.
    pub fn station_index(&self, s: u8) -> Option<usize> {
        self.stations.iter().position(|&x| x == s)
    }

    /// The frames at `idx`, in that order.
    pub fn select(&self, idx: &[usize]) -> FrameSet {
        let pick = |v: &Vec<Vec3>| idx.iter().map(|&i| v[i]).collect::<Vec<_>>();
        FrameSet {
            stations: self.stations.clone(),
            frame: idx.iter().map(|&i| self.frame[i]).collect(),
            cycle: idx.iter().map(|&i| self.cycle[i]).collect(),
            time_s: idx.iter().map(|&i| self.time_s[i]).collect(),
            p: self.p.iter().map(pick).collect(),
            q: self.q.iter().map(|v| idx.iter().map(|&i| v[i]).collect()).collect(),
            status: self
                .status
                .iter()
                .map(|v| idx.iter().map(|&i| v[i]).collect())
                .collect(),
            record: self
                .record
                .iter()
                .map(|v| idx.iter().map(|&i| v[i]).collect())
                .collect(),
            record_time: self
                .record_time
                .iter()
                .map(|v| idx.iter().map(|&i| v[i]).collect())
                .collect(),
        }
    }

    /// Appends `other`'s frames (the same stations), as when a session's chunks are put
    /// together.
    pub fn extend(&mut self, other: FrameSet) {
        debug_assert_eq!(self.stations, other.stations);
        self.frame.extend(other.frame);
        self.cycle.extend(other.cycle);
        self.time_s.extend(other.time_s);
        for (k, (p, q)) in other.p.into_iter().zip(other.q).enumerate() {
            self.p[k].extend(p);
            self.q[k].extend(q);
        }
        for (k, (s, (r, t))) in other
            .status
            .into_iter()
            .zip(other.record.into_iter().zip(other.record_time))
            .enumerate()
        {
            self.status[k].extend(s);
            self.record[k].extend(r);
            self.record_time[k].extend(t);
        }
    }
}
