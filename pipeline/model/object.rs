//! `object_refined` of the model file (`fit.refine_object`): the object's station poses
//! estimated with the fields, their standard errors, and the gauge they are expressed in.
//! Apply, the optical truth's constants and the model's own noise measure the pair errors
//! after correction against this geometry when it is there.

use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::common::geometry::{Vec3, quat_wxyz, wxyz};
use crate::common::object::{Object, StationPose};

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

/// A model's refined object that does not fit the study's.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error(
    "its object_refined has stations {refined:?}, the study's object {study:?} (or a quaternion that is not a rotation): refit, or use the study the model was fitted for"
)]
pub struct Mismatch {
    pub refined: Vec<u8>,
    pub study: Vec<u8>,
}

/// The object the pair errors after correction are measured against: a model's refined
/// one (`refined`, its `object_refined`) when it has one, else the study's.
pub fn geometry(refined: Option<&ObjectRefined>, nominal: &Object) -> Result<Object, Mismatch> {
    match refined {
        None => Ok(nominal.clone()),
        Some(r) => r.object(nominal).ok_or_else(|| Mismatch {
            refined: r.stations.iter().map(|s| s.station).collect(),
            study: nominal.stations.iter().map(|s| s.station).collect(),
        }),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_geometry_is_the_refined_object_when_it_fits_the_study_else_a_refusal() {
        let nominal = crate::simulate::session::tetrahedron(200.0);
        assert_eq!(geometry(None, &nominal).unwrap(), nominal);
        let mut moved = nominal.clone();
        moved.stations[2].t.x += 0.5;
        let r = crate::fit::refine::RefinedObject {
            object: moved.clone(),
            position_se_mm: vec![[0.0; 3]; 4],
            rotation_se_deg: vec![[0.0; 3]; 4],
            alternations: 3,
            separability: [0.2, 0.2],
        };
        let file = ObjectRefined::of(&r, &nominal);
        assert!((file.stations[2].moved_mm - 0.5).abs() < 1e-12);
        let g = geometry(Some(&file), &nominal).unwrap();
        assert!((g.stations[2].t - moved.stations[2].t).norm() < 1e-12);
        // a study whose object has other stations
        let mut other = nominal.clone();
        other.stations[3].station = 7;
        let e = geometry(Some(&file), &other).unwrap_err();
        assert_eq!(e.refined, vec![1, 2, 3, 4]);
        assert!(e.to_string().contains("refit"), "{e}");
    }
}
