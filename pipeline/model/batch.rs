//! Many poses corrected at once: the fields of [`LANES`] positions of one zone evaluated
//! side by side, in the widest vector instructions the processor has (chosen at run time
//! by `pulp`, as the fit's kernels), each lane with the arithmetic of
//! [`CompiledModel::fields_at`] — the same bits as correcting the poses one by one.
//!
//! A group of [`LANES`] positions goes through the vector path when all are in the same
//! zone and none is in a blending band; any other group (a zone change, a band, the last
//! few positions) is evaluated point by point. Apply corrects a session's records this way
//! and the fit's noise model its calibration sensors: 1.7 M poses each for a four-hour
//! calibration (issue 12), where one by one the basis and its six sums were a tenth of
//! apply's time.

use crate::common::geometry::{Quat, Vec3};
use crate::model::basis::LANES;
use crate::model::file::{CompiledModel, Corrected};
use crate::model::uncertainty::Sensor;

/// Poses gathered for one vector pass (the positions and their fields stay in the level-1
/// and level-2 caches).
const BLOCK: usize = 512;

impl CompiledModel {
    /// The fields [`Self::fields_at`] gives at each of `p`, into `out` (cleared first).
    /// Returns how many groups of [`LANES`] took the vector path.
    pub fn fields_many(&self, p: &[Vec3], out: &mut Vec<(Vec3, Vec3, usize)>) -> usize {
        out.clear();
        out.reserve(p.len());
        pulp::Arch::new().dispatch(FieldsMany { model: self, p, out })
    }

    /// Corrects `n` measured poses, pose `i` being `pose(i)` = (station, position,
    /// orientation), handing `sink(i, correction)` each in order: exactly what
    /// [`Self::correct_station`] gives for it.
    pub fn correct_each(
        &self,
        n: usize,
        pose: impl Fn(usize) -> (Option<u8>, Vec3, Quat),
        mut sink: impl FnMut(usize, Corrected),
    ) {
        let mut poses = Vec::with_capacity(BLOCK.min(n));
        let mut positions = Vec::with_capacity(BLOCK.min(n));
        let mut fields = Vec::with_capacity(BLOCK.min(n));
        for start in (0..n).step_by(BLOCK) {
            let end = (start + BLOCK).min(n);
            poses.clear();
            poses.extend((start..end).map(&pose));
            positions.clear();
            positions.extend(poses.iter().map(|(_, p, _)| *p));
            let _ = self.fields_many(&positions, &mut fields);
            for (k, ((station, p, q), f)) in poses.iter().zip(&fields).enumerate() {
                sink(start + k, self.correct_with(*station, p, q, *f));
            }
        }
    }

    /// [`Self::record_bounds`] of each of `p` (`zone[i]` its zone, as corrected), into
    /// `out` (one per position): the basis evaluated [`LANES`] positions at a time where
    /// they share a zone, the bits of one by one.
    pub fn record_bounds_many(&self, zone: &[u8], p: &[Vec3], out: &mut [(f64, f64)]) {
        assert!(
            zone.len() == p.len() && out.len() == p.len(),
            "a zone and a bound per position"
        );
        pulp::Arch::new().dispatch(BoundsMany {
            model: self,
            zone,
            p,
            out,
        });
    }

    /// The zone of `p` when its fields are its zone's alone (no blending band around it).
    #[inline(always)]
    fn unblended_zone(&self, p: &Vec3) -> Option<usize> {
        let r = p.norm();
        let half = self.model.blend_mm / 2.0;
        if half > 0.0 && self.model.boundaries_mm.iter().any(|&b| (r - b).abs() < half) {
            return None;
        }
        Some(self.model.boundaries_mm.partition_point(|&b| b <= r))
    }
}

/// [`CompiledModel::fields_many`]'s kernel.
struct FieldsMany<'a> {
    model: &'a CompiledModel,
    p: &'a [Vec3],
    out: &'a mut Vec<(Vec3, Vec3, usize)>,
}

impl pulp::WithSimd for FieldsMany<'_> {
    type Output = usize;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) -> usize {
        let FieldsMany { model, p, out } = self;
        let mut vectorised = 0;
        let mut phi = vec![0.0; model.basis.len()];
        let mut lanes = Vec::with_capacity(model.basis.len());
        let n = model.basis.len();
        for group in p.chunks(LANES) {
            let zone = match group.len() == LANES {
                true => model.unblended_zone(&group[0]),
                false => None,
            };
            let Some(z) = zone.filter(|&z| group[1..].iter().all(|q| model.unblended_zone(q) == Some(z))) else {
                out.extend(group.iter().map(|q| model.fields_at(q, &mut phi)));
                continue;
            };
            vectorised += 1;
            let zm = &model.model.zones[z];
            let u: [[f64; LANES]; 3] =
                std::array::from_fn(|a| std::array::from_fn(|l| (group[l][a] - zm.centre_mm[a]) / zm.scale_mm[a]));
            let (fp, fq) = (&zm.position, &zm.orientation);
            let s = model.basis.sums_lanes(
                &u,
                [&fp.x[..n], &fp.y[..n], &fp.z[..n], &fq.x[..n], &fq.y[..n], &fq.z[..n]],
                &mut lanes,
            );
            out.extend((0..LANES).map(|l| {
                (
                    Vec3::new(s[0][l], s[1][l], s[2][l]),
                    Vec3::new(s[3][l], s[4][l], s[5][l]),
                    z,
                )
            }));
        }
        vectorised
    }
}

/// [`CompiledModel::record_bounds_many`]'s kernel.
struct BoundsMany<'a> {
    model: &'a CompiledModel,
    zone: &'a [u8],
    p: &'a [Vec3],
    out: &'a mut [(f64, f64)],
}

impl pulp::WithSimd for BoundsMany<'_> {
    type Output = ();

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _simd: S) {
        let BoundsMany { model, zone, p, out } = self;
        let n = model.basis.len();
        let (mut phi, mut lanes, mut white) = (vec![0.0; n], vec![[0.0; LANES]; n], Sensor::default());
        let ev = model.uncertainty.as_ref().filter(|e| e.has_covariance());
        for ((z, p), out) in zone.chunks(LANES).zip(p.chunks(LANES)).zip(out.chunks_mut(LANES)) {
            let Some(ev) = ev.filter(|_| z.len() == LANES && z.iter().all(|&x| x == z[0])) else {
                for ((&z, p), o) in z.iter().zip(p).zip(out) {
                    *o = model.record_bounds(usize::from(z), p, &mut phi, &mut white);
                }
                continue;
            };
            let zi = usize::from(z[0]);
            let zm = &model.model.zones[zi];
            let u: [[f64; LANES]; 3] =
                std::array::from_fn(|a| std::array::from_fn(|l| (p[l][a] - zm.centre_mm[a]) / zm.scale_mm[a]));
            model.basis.eval_lanes(&u, &mut lanes);
            for (l, o) in out.iter_mut().enumerate() {
                for (v, t) in phi.iter_mut().zip(&lanes) {
                    *v = t[l];
                }
                ev.sensor(zi, &phi, &mut white);
                *o = ev.record(&white, ev.widening_at(&p[l]));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::common::geometry::{Quat, Vec3};
    use crate::common::random::Rng;
    use crate::common::zones::{Straddling, Zones};
    use crate::model::basis::{Basis, BasisKind};
    use crate::model::file::{CompiledModel, Field3, Model, ModelZone, Shape};

    /// A degree-4 model of two zones (boundary at 500 mm), off-centre and unevenly
    /// scaled, with pseudo-random coefficients (small orientation fields, but for a
    /// constant that refuses poses far out).
    fn model(kind: BasisKind, blend_mm: f64) -> CompiledModel {
        let zones_def = Zones {
            boundaries_mm: vec![500.0],
        };
        let shape = Shape {
            basis: kind,
            degree: 4,
            zones: &zones_def,
            straddling: Straddling::Joint,
            method: "difference",
        };
        let n = Basis::new(kind, 4).len();
        let mut rng = Rng::new(11);
        let mut field = |scale: f64| {
            let mut f = Field3::zeros(n);
            for c in [&mut f.x, &mut f.y, &mut f.z] {
                for v in c.iter_mut() {
                    *v = rng.range(-scale, scale);
                }
            }
            f
        };
        let zones = (0..2)
            .map(|z| {
                let (r_min_mm, r_max_mm) = zones_def.range(z);
                ModelZone {
                    index: z,
                    r_min_mm,
                    r_max_mm,
                    centre_mm: [30.0 + 100.0 * z as f64, -20.0, 250.0],
                    scale_mm: [400.0, 350.0 + 200.0 * z as f64, 300.0],
                    box_min_mm: [-600.0; 3],
                    box_max_mm: [600.0; 3],
                    frames: 100,
                    position: field(3.0),
                    orientation: field(0.02),
                }
            })
            .collect();
        let mut m = Model::bare(&shape, zones);
        m.blend_mm = blend_mm;
        m.compile()
    }

    /// Runs of 16 poses of one kind — inside the first zone, across the boundary (some in
    /// its blending band), far out in the second — with and without a band, both bases:
    /// every field and correction to the bit as one by one, in order.
    #[test]
    fn many_at_once_are_one_by_one_to_the_bit() {
        for kind in [BasisKind::Monomial, BasisKind::Legendre] {
            for blend in [0.0, 40.0] {
                let m = model(kind, blend);
                let mut rng = Rng::new(7);
                let poses: Vec<(Option<u8>, Vec3, Quat)> = (0..1003)
                    .map(|i| {
                        let r = match (i / 16) % 3 {
                            0 => rng.range(100.0, 450.0),
                            1 => rng.range(470.0, 530.0),
                            _ => rng.range(550.0, 2500.0),
                        };
                        let d = Vec3::new(rng.range(-1.0, 1.0), rng.range(-1.0, 1.0), rng.range(-1.0, 1.0));
                        let q =
                            Quat::from_euler_angles(rng.range(-3.0, 3.0), rng.range(-1.5, 1.5), rng.range(-3.0, 3.0));
                        (Some((i % 4 + 1) as u8), d.normalize() * r, q)
                    })
                    .collect();
                let positions: Vec<Vec3> = poses.iter().map(|x| x.1).collect();
                let mut fields = Vec::new();
                let vectorised = m.fields_many(&positions, &mut fields);
                assert!(
                    vectorised > 20,
                    "{vectorised} groups of {} on the vector path",
                    super::LANES
                );
                let bits = |v: &Vec3| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
                let mut phi = vec![0.0; m.basis.len()];
                let mut seen = Vec::new();
                let mut refused = 0;
                m.correct_each(
                    poses.len(),
                    |i| poses[i],
                    |i, c| {
                        let (s, p, q) = &poses[i];
                        let (fp, fq, z) = m.fields_at(p, &mut phi);
                        let f = &fields[i];
                        assert_eq!(
                            (bits(&f.0), bits(&f.1), f.2),
                            (bits(&fp), bits(&fq), z),
                            "{kind:?} pose {i}"
                        );
                        let want = m.correct_station(*s, p, q, &mut phi);
                        assert_eq!(bits(&c.p), bits(&want.p), "{kind:?} pose {i}");
                        assert_eq!(c.q.coords.map(f64::to_bits), want.q.coords.map(f64::to_bits));
                        assert_eq!(
                            (c.zone, c.ok, c.outside_box, c.extrapolated),
                            (want.zone, want.ok, want.outside_box, want.extrapolated)
                        );
                        refused += usize::from(!c.ok);
                        seen.push(i);
                    },
                );
                assert_eq!(seen, (0..poses.len()).collect::<Vec<_>>());
                let zones: std::collections::BTreeSet<usize> = fields.iter().map(|f| f.2).collect();
                assert_eq!(zones.len(), 2, "both zones exercised");
                assert!(refused < poses.len(), "{refused} refused");
            }
        }
    }
}
