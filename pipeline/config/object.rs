//! The `object` block validated: each station's pose on the calibration object.

use std::collections::BTreeSet;

use crate::common::geometry::{quat_from_fastrak_euler_deg, quat_wxyz};
use crate::common::object::{Object, StationPose};
use crate::config::problem::{Findings, Problem, YamlPath};
use crate::config::raw::RawObject;

/// `object` validated against the active `stations`.
pub fn validate_object(o: &RawObject, stations: &[u8], f: &mut Findings) -> Option<Object> {
    let at = YamlPath::root().key("object").key("stations");
    let before = f.errors.len();
    if o.stations.len() < 2 {
        f.errors.push(
            Problem::error(at.clone(), "the calibration object needs at least 2 stations")
                .found(format!("{} station(s)", o.stations.len())),
        );
    }
    let mut out = Vec::new();
    let mut seen = BTreeSet::new();
    for (i, s) in o.stations.iter().enumerate() {
        let p = at.index(i);
        if !seen.insert(s.station) {
            f.errors.push(Problem::error(
                p.key("station"),
                format!("station {} is on the object twice", s.station),
            ));
        }
        if !stations.is_empty() && !stations.contains(&s.station) {
            f.errors.push(
                Problem::error(p.key("station"), "the object's station is not active")
                    .found(s.station.to_string())
                    .expected(format!("one of tracker.stations {stations:?}")),
            );
        }
        let r = match (s.quaternion_wxyz, s.euler_deg) {
            (Some(q), None) => {
                let n = q.iter().map(|c| c * c).sum::<f64>().sqrt();
                if (n - 1.0).abs() > 1e-3 {
                    f.errors.push(
                        Problem::error(p.key("quaternion_wxyz"), "not a unit quaternion")
                            .found(format!("{q:?} (norm {n:.4})"))
                            .expected("a quaternion [w, x, y, z] of norm 1"),
                    );
                    None
                } else {
                    quat_wxyz(q[0], q[1], q[2], q[3])
                }
            }
            (None, Some(e)) => Some(quat_from_fastrak_euler_deg(e[0], e[1], e[2])),
            (None, None) => {
                f.errors.push(
                    Problem::error(p.clone(), "the station's orientation on the object is missing")
                        .expected("quaternion_wxyz: [w, x, y, z] or euler_deg: [azimuth, elevation, roll]"),
                );
                None
            }
            (Some(_), Some(_)) => {
                f.errors.push(Problem::error(
                    p.key("euler_deg"),
                    "give quaternion_wxyz or euler_deg, not both",
                ));
                None
            }
        };
        let t = crate::common::geometry::Vec3::from(s.position_mm);
        if let Some(r) = r {
            out.push(StationPose {
                station: s.station,
                t,
                r,
            });
        }
    }
    out.sort_by_key(|s| s.station);
    for w in 0..out.len() {
        for v in w + 1..out.len() {
            if (out[w].t - out[v].t).norm() < 1.0 {
                f.errors.push(Problem::error(
                    at.clone(),
                    format!(
                        "stations {} and {} are less than 1 mm apart on the object",
                        out[w].station, out[v].station
                    ),
                ));
            }
        }
    }
    for s in stations {
        if !seen.contains(s) {
            f.warnings.push(Problem::warning(
                YamlPath::root().key("tracker").key("stations"),
                format!("station {s} is active but not on the calibration object: it is ingested but never paired"),
            ));
        }
    }
    (f.errors.len() == before).then(|| Object {
        name: o.name.clone(),
        stations: out,
    })
}
