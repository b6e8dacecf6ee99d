//! The rigid calibration object (METHOD.md section 2): each station's pose `(t_k, R_k)` in
//! the object frame, and for every unordered pair `i < j` the known relative position
//! `t_ij = R_iᵀ (t_j − t_i)`, rotation `R_ij = R_iᵀ R_j` and distance `L_ij = |t_j − t_i|`.

use crate::common::geometry::{Quat, Vec3};

/// A station's pose on the object.
#[derive(Clone, Debug, PartialEq)]
pub struct StationPose {
    pub station: u8,
    /// Position in the object frame, mm.
    pub t: Vec3,
    /// Orientation in the object frame.
    pub r: Quat,
}

/// One unordered pair of stations and its known relative pose.
#[derive(Clone, Debug, PartialEq)]
pub struct Pair {
    /// Indices into [`Object::stations`], `i < j`.
    pub i: usize,
    pub j: usize,
    /// `R_iᵀ (t_j − t_i)`, mm.
    pub t_ij: Vec3,
    /// `R_iᵀ R_j`.
    pub r_ij: Quat,
    /// `|t_j − t_i|`, mm.
    pub l_ij: f64,
}

/// A station of the object that a session's frames lack.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("station {station} of the object has no frames")]
pub struct MissingStation {
    pub station: u8,
}

/// The calibration object.
#[derive(Clone, Debug, PartialEq)]
pub struct Object {
    pub name: Option<String>,
    /// Stations in ascending station number.
    pub stations: Vec<StationPose>,
}

impl Object {
    /// All pairs `i < j`, in lexicographic order.
    pub fn pairs(&self) -> Vec<Pair> {
        let mut out = Vec::new();
        for i in 0..self.stations.len() {
            for j in i + 1..self.stations.len() {
                let (a, b) = (&self.stations[i], &self.stations[j]);
                let d = b.t - a.t;
                out.push(Pair {
                    i,
                    j,
                    t_ij: a.r.inverse() * d,
                    r_ij: a.r.inverse() * b.r,
                    l_ij: d.norm(),
                });
            }
        }
        out
    }

    /// For each of the object's stations, its index in `stations` (a session's active
    /// stations, as its frames list them).
    pub fn station_map(&self, stations: &[u8]) -> Result<Vec<usize>, MissingStation> {
        self.stations
            .iter()
            .map(|s| {
                stations
                    .iter()
                    .position(|&x| x == s.station)
                    .ok_or(MissingStation { station: s.station })
            })
            .collect()
    }

    /// Station numbers, ascending.
    pub fn station_numbers(&self) -> Vec<u8> {
        self.stations.iter().map(|s| s.station).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::geometry::{angle_deg, quat_from_fastrak_euler_deg};

    #[test]
    fn known_relative_poses() {
        let o = Object {
            name: None,
            stations: vec![
                StationPose {
                    station: 1,
                    t: Vec3::zeros(),
                    r: quat_from_fastrak_euler_deg(90.0, 0.0, 0.0),
                },
                StationPose {
                    station: 2,
                    t: Vec3::new(200.0, 0.0, 0.0),
                    r: quat_from_fastrak_euler_deg(0.0, 0.0, 0.0),
                },
                StationPose {
                    station: 3,
                    t: Vec3::new(0.0, 200.0, 0.0),
                    r: quat_from_fastrak_euler_deg(90.0, 0.0, 0.0),
                },
            ],
        };
        let p = o.pairs();
        assert_eq!(
            p.iter().map(|p| (p.i, p.j)).collect::<Vec<_>>(),
            vec![(0, 1), (0, 2), (1, 2)]
        );
        // station 1 is turned +90° about z: station 2 (at +x) is seen at −y in its frame
        assert!((p[0].t_ij - Vec3::new(0.0, -200.0, 0.0)).norm() < 1e-9);
        assert!((angle_deg(&p[0].r_ij) - 90.0).abs() < 1e-9);
        assert!((p[2].l_ij - 200.0 * 2f64.sqrt()).abs() < 1e-9);
        assert!(angle_deg(&p[1].r_ij) < 1e-9);
    }
}
