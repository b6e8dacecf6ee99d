//! What the joint fit reports of the stations and the sensor terms: their values and
//! standard errors from the stages' fold-out changes.

use super::sensors::COMPONENTS;
use super::{Finished, Joint, RefinedObject};
use crate::fit::data::SensorFit;
use crate::fit::field::Target;

impl Joint<'_> {
    /// The refined object, its standard errors from the stages' fold-out changes.
    pub(super) fn refined(&self, o: &Finished, p: &Finished, alternations: usize) -> RefinedObject {
        let k = self.prep.k;
        let ms = 3 * (k - 1);
        let offsets = self.geo.offsets();
        let twist_var = p.var(ms) / (self.geo.size * self.geo.size);
        let mut position_se_mm = vec![[0.0; 3]];
        let mut rotation_se_deg = vec![[0.0; 3]];
        for s in 1..k {
            let i = 3 * (s - 1);
            position_se_mm.push([0, 1, 2].map(|c| p.var(i + c).sqrt()));
            rotation_se_deg.push([0, 1, 2].map(|c| {
                (o.var(i + c) + offsets[s - 1][c].powi(2) * twist_var)
                    .sqrt()
                    .to_degrees()
            }));
        }
        RefinedObject {
            object: self.geo.object.clone(),
            position_se_mm,
            rotation_se_deg,
            alternations,
            separability: [o.separability[0], p.separability[0]],
        }
    }
}

impl Joint<'_> {
    /// The sensor terms, their standard errors from the stages' fold-out changes.
    pub(super) fn sensor_fit(&self, o: &Finished, p: &Finished) -> SensorFit {
        let k = self.prep.k;
        let var = |fin: &Finished, i: usize| fin.var(i);
        let (bo, bp) = (self.base(Target::Orientation), self.base(Target::Position));
        let orientation_var: Vec<[f64; COMPONENTS]> = (0..k)
            .map(|s| std::array::from_fn(|kk| var(o, bo + COMPONENTS * s + kk)))
            .collect();
        // the position stage's terms are the orientation stage's with its own traces (a
        // unit trace direction moves each diagonal component by 1/√3): the two stages'
        // fold-out changes taken as independent
        let position_se = (0..k)
            .map(|s| {
                std::array::from_fn(|kk| {
                    let own = if kk < 3 { var(p, bp + s) / 3.0 } else { 0.0 };
                    (orientation_var[s][kk] + own).sqrt()
                })
            })
            .collect();
        SensorFit {
            orientation: self.terms[0].clone(),
            position: self.terms[1].clone(),
            orientation_se: orientation_var.iter().map(|v| v.map(f64::sqrt)).collect(),
            position_se,
            separability: [o.separability[1], p.separability[1]],
        }
    }
}
