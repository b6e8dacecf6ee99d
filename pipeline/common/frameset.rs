//! The frames of a session as the numerical stages use them: for each of K stations, a
//! pose per frame (`p` in mm, `q` a unit quaternion), plus the frame ids and times.
//! Decoded from a frames table read back (or built directly, in tests and the simulator);
//! stations are stored in ascending station number. Ingest writes frames in batches
//! (`ingest::frames::FrameBatch`); every later stage reads them as a `FrameSet`.

use crate::common::columns::ColumnData;
use crate::common::columns::{DecodeError, NamedTable};
use crate::common::geometry::{Quat, Vec3, quat_wxyz};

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

    /// The frames as a table of the frames contract (`frames::spec`), for these stations.
    pub fn to_table(&self, session: &str) -> crate::common::columns::Table {
        let n = self.len();
        let mut columns = vec![
            ColumnData::ConstStr(session.to_string(), n),
            ColumnData::U64(self.frame.clone()),
            ColumnData::U64(self.cycle.clone()),
            ColumnData::F64(self.time_s.clone()),
        ];
        for k in 0..self.stations.len() {
            let w: Vec<[f64; 4]> = self.q[k].iter().map(crate::common::geometry::wxyz).collect();
            columns.extend([
                ColumnData::U64(self.record[k].clone()),
                ColumnData::F64(self.record_time[k].clone()),
                ColumnData::Char(self.status[k].clone()),
                ColumnData::F64(self.p[k].iter().map(|p| p.x).collect()),
                ColumnData::F64(self.p[k].iter().map(|p| p.y).collect()),
                ColumnData::F64(self.p[k].iter().map(|p| p.z).collect()),
                ColumnData::F64(w.iter().map(|q| q[0]).collect()),
                ColumnData::F64(w.iter().map(|q| q[1]).collect()),
                ColumnData::F64(w.iter().map(|q| q[2]).collect()),
                ColumnData::F64(w.iter().map(|q| q[3]).collect()),
            ]);
        }
        crate::common::columns::Table { columns }
    }

    /// Reads a frames table back (`frames.parquet`), for the given stations.
    pub fn from_table(t: &NamedTable, stations: &[u8]) -> Result<FrameSet, DecodeError> {
        let mut fs = FrameSet::empty(stations);
        fs.frame = t.u64s("frame")?.to_vec();
        fs.cycle = t.u64s("cycle")?.to_vec();
        fs.time_s = t.f64s("time_s")?.to_vec();
        for (k, &s) in stations.iter().enumerate() {
            let c = |n: &str| format!("s{s}_{n}");
            let (x, y, z) = (t.f64s(&c("x_mm"))?, t.f64s(&c("y_mm"))?, t.f64s(&c("z_mm"))?);
            let (qw, qx, qy, qz) = (
                t.f64s(&c("qw"))?,
                t.f64s(&c("qx"))?,
                t.f64s(&c("qy"))?,
                t.f64s(&c("qz"))?,
            );
            fs.p[k] = (0..fs.frame.len()).map(|i| Vec3::new(x[i], y[i], z[i])).collect();
            fs.q[k] = (0..fs.frame.len())
                .map(|i| quat_wxyz(qw[i], qx[i], qy[i], qz[i]).unwrap_or_else(Quat::identity))
                .collect();
            if qw.iter().any(|w| w.is_nan()) || x.iter().any(|v| v.is_nan()) {
                return Err(DecodeError::NoPose { station: s });
            }
            fs.status[k] = t
                .strs(&c("status"))?
                .iter()
                .map(|s| s.bytes().next().unwrap_or(b' '))
                .collect();
            fs.record[k] = t.u64s(&c("record"))?.to_vec();
            fs.record_time[k] = t.f64s(&c("time_s"))?.to_vec();
        }
        Ok(fs)
    }
}
