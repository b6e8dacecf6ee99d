//! `object_refined` of the model file (`fit.refine_object`): the object's station poses
//! estimated with the fields, their standard errors, and the gauge they are expressed in.
//! Apply, the optical truth's constants and the model's own noise measure the pair errors
//! after correction against this geometry when it is there.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::common::geometry::{Vec3, quat_wxyz, wxyz};
use crate::common::object::{Object, StationPose};
use crate::model::file::{Inconsistent, Model};

/// What `object_refined.gauge` says.
pub const GAUGE: &str = "Station poses in the study's object frame (position_mm: t_s, quaternion_wxyz: R_s, as in the study's `object:` block). The pairs see only relative poses and a uniformly larger object is exactly a linear position field, so the first station keeps its nominal pose and the object its nominal size (the root sum of squares of the stations' offsets from the first); a simulated truth is compared at that size. Standard errors: grouped jackknife over the folds of `uncertainty` (rotation: degrees, the object-frame rotation vector's components).";

/// The refined object.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ObjectRefined {
    pub gauge: String,
    pub stations: Vec<RefinedStation>,
    /// Alternations of the orientation and position stages until the stations settled.
    pub alternations: usize,
    /// The stations' information, smallest eigenvalue over largest (orientation stage,
    /// position stage); the fit refuses below `fit::refine::SEPARABLE`.
    pub separability: [f64; 2],
}

/// One station's refined pose.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RefinedStation {
    pub station: u8,
    pub position_mm: [f64; 3],
    pub quaternion_wxyz: [f64; 4],
    pub position_se_mm: [f64; 3],
    pub rotation_se_deg: [f64; 3],
    /// How far the refinement moved it from the nominal pose (mm, degrees).
    pub moved_mm: f64,
    pub turned_deg: f64,
}

impl ObjectRefined {
    /// The stations as an object (the nominal's name); `None` when the stations are not
    /// the nominal's or a quaternion is not a rotation.
    pub fn object(&self, nominal: &Object) -> Option<Object> {
        if self.stations.len() != nominal.stations.len()
            || self
                .stations
                .iter()
                .zip(&nominal.stations)
                .any(|(a, b)| a.station != b.station)
        {
            return None;
        }
        let stations = self
            .stations
            .iter()
            .map(|s| {
                let [w, x, y, z] = s.quaternion_wxyz;
                Some(StationPose {
                    station: s.station,
                    t: Vec3::from(s.position_mm),
                    r: quat_wxyz(w, x, y, z)?,
                })
            })
            .collect::<Option<Vec<_>>>()?;
        Some(Object {
            name: nominal.name.clone(),
            stations,
        })
    }

    /// The file's record of a refined object (`nominal`: the study's).
    pub fn of(r: &crate::fit::refine::RefinedObject, nominal: &Object) -> ObjectRefined {
        ObjectRefined {
            gauge: GAUGE.into(),
            stations: r
                .object
                .stations
                .iter()
                .zip(&nominal.stations)
                .enumerate()
                .map(|(s, (st, nom))| RefinedStation {
                    station: st.station,
                    position_mm: [st.t.x, st.t.y, st.t.z],
                    quaternion_wxyz: wxyz(&crate::common::geometry::canonical(st.r)),
                    position_se_mm: r.position_se_mm[s],
                    rotation_se_deg: r.rotation_se_deg[s],
                    moved_mm: (st.t - nom.t).norm(),
                    turned_deg: crate::common::geometry::angle_deg(&(st.r * nom.r.inverse())),
                })
                .collect(),
            alternations: r.alternations,
            separability: r.separability,
        }
    }
}

impl Model {
    /// The object the pair errors after correction are measured against: the refined one
    /// when the model has it, else the study's.
    pub fn geometry(&self, nominal: &Object) -> Result<Object, Inconsistent> {
        match &self.object_refined {
            None => Ok(nominal.clone()),
            Some(r) => r.object(nominal).ok_or_else(|| Inconsistent::RefinedObject {
                refined: r.stations.iter().map(|s| s.station).collect(),
                study: nominal.stations.iter().map(|s| s.station).collect(),
            }),
        }
    }
}
