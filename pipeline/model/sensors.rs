//! `sensor_terms` of the model file (`fit.sensor_terms`): each station's receiver coil
//! error (the symmetric part `E` of `S' = (I + N) S`, `model::receiver`) as the fit
//! estimated it, and the correction it adds to every record of that station.
//!
//! A record of station `s` at measured `(p, R)` is corrected by the zone's fields plus
//! `f_p += −δp(p, R E_p Rᵀ)` and `v += −θ(p, R E_q Rᵀ)/2` (`model::receiver::pose_change`):
//! the first-order pose change of a coil error, undone. `E_q` and `E_p` are the estimates
//! of the orientation and the position stage (each stage has its own, as it has its own
//! field); the gauge is in [`FORM`].

use nalgebra::Matrix3;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::common::geometry::{Quat, Vec3};
use crate::model::receiver::{matrix, pose_change};

/// What `sensor_terms.form` says.
pub const FORM: &str = "Per station, the symmetric part E of its receiver's coil error (measured coupling S' = (I + N) S, receiver axes), components (xx, yy, zz, xy, xz, yz), dimensionless; an off-diagonal component is the value in both places. A record of that station at measured position p and orientation R is corrected by its zone's fields and then f_p += -dp(p, R E_position R^T), v += -theta(p, R E_orientation R^T) / 2, with (dp, theta) the first-order change of the firmware's free-space dipole inversion (position mm; orientation a rotation vector, transmitter frame, on the left). Gauge: a uniform gain (E = e I) leaves the orientation unchanged and scales the position, so the orientation estimate has each station's trace at 0, and the position estimate the stations' summed trace at 0 (a gain common to all sensors is a linear position field). Standard errors: grouped jackknife over the folds of `uncertainty`.";

/// The sensor terms.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SensorTerms {
    pub form: String,
    pub stations: Vec<SensorStation>,
    /// The terms' information given the field, smallest eigenvalue over largest
    /// (orientation stage, position stage; in their gauge's directions).
    pub separability: [f64; 2],
}

/// One station's coil error, as each stage estimated it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct SensorStation {
    pub station: u8,
    pub orientation: [f64; 6],
    pub orientation_se: [f64; 6],
    pub position: [f64; 6],
    pub position_se: [f64; 6],
}

impl SensorTerms {
    /// Each station once, every value finite.
    pub fn check(&self) -> Result<(), Invalid> {
        let bad = |m: String| Err(Invalid(m));
        for (i, s) in self.stations.iter().enumerate() {
            if self.stations[..i].iter().any(|o| o.station == s.station) {
                return bad(format!("station {} is listed twice", s.station));
            }
            let values = [s.orientation, s.orientation_se, s.position, s.position_se];
            if values.iter().flatten().any(|v| !v.is_finite()) {
                return bad(format!("station {} has a value that is not a finite number", s.station));
            }
        }
        Ok(())
    }

    pub fn compile(&self) -> CompiledTerms {
        let mut by_station = vec![None; 256];
        for s in &self.stations {
            by_station[usize::from(s.station)] = Some((matrix(&s.orientation), matrix(&s.position)));
        }
        CompiledTerms { by_station }
    }
}

/// `sensor_terms` that cannot be used: what is wrong.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("sensor_terms: {0}")]
pub struct Invalid(pub String);

/// The terms by station number: `(E_q, E_p)`.
#[derive(Clone, Debug, PartialEq)]
pub struct CompiledTerms {
    by_station: Vec<Option<(Matrix3<f64>, Matrix3<f64>)>>,
}

impl CompiledTerms {
    /// What the terms add to the fields `(f_p, v)` of a record of `station` measured at
    /// `(p, q)`; none for a station without terms.
    #[inline]
    pub fn at(&self, station: u8, p: &Vec3, q: &Quat) -> Option<(Vec3, Vec3)> {
        let (eq, ep) = self.by_station[usize::from(station)].as_ref()?;
        let (dp, theta) = pose_change(p, q.to_rotation_matrix().matrix(), eq, ep);
        Some((-dp, -theta / 2.0))
    }
}
