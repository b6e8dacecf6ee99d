//! `stages.fit.sensor_terms`: each station's receiver coil errors estimated with the
//! fields (issue 14; the physics is `model::receiver`'s, the docs' derivation is in
//! ARCHITECTURE.md, "Sensor terms").
//!
//! **Parameters.** Per station, the six components `e = (xx, yy, zz, xy, xz, yz)` of the
//! symmetric part `E` of its coil error (`model::receiver::component`); the antisymmetric
//! part is a mounting rotation (`fit.refine_object`). A receiver with error `E` reports a
//! pose moved by `Σ_k e_k (δp_k, θ_k)`, the coefficients known from the measured pose
//! ([`crate::model::receiver::response`]), so its correction adds
//! `Σ_k e_k β_k` to the sensor's field values: `β_p = −δp` (position), `β_q = −θ/2` (the
//! vector part of the correcting quaternion `exp(−θ)`, as the orientation field's). The
//! terms enter the pairs' targets exactly as the field's own columns do (the difference
//! form `β(j) − β(i)` on a pair), and are estimated with the stations' columns by the same
//! Schur complement (`fit::refine::schur`).
//!
//! **One coil error a station.** The orientation stage estimates `E`'s traceless part (it
//! cannot see the trace, below); the position stage takes it and estimates each station's
//! trace alone (one column a station, the trace direction `(β_xx + β_yy + β_zz)/√3`).
//! Letting the position stage re-estimate all six (each stage its own `E`, as each has its
//! own field) was measured first: it took up more of a degree-4 field's misfit (on the
//! unseen scene without either effect, the validation distance error +4.9 % against +3.7 %
//! with the traces alone) and cost 23 columns instead of 3.
//!
//! **Gauge.** A receiver's uniform gain (`E = ε I`) reports the same orientation and the
//! position scaled by `1 − ε/3`: the orientation stage cannot see any station's trace
//! (each station's `e_xx + e_yy + e_zz` is held at 0 there), and a gain common to all
//! stations is exactly a linear position field (the position stage holds the stations'
//! summed trace at 0: the field carries the mean gain).

use nalgebra::DMatrix;

use crate::common::geometry::Vec3;
use crate::fit::data::{FitData, SensorFit};
use crate::fit::field::Target;
use crate::model::receiver::response;
use crate::model::sensors::{FORM, SensorStation, SensorTerms};

use super::geometry::complement;

/// Components of a station's term.
pub const COMPONENTS: usize = 6;

/// Per station, a stage's six components.
pub(crate) type Terms = Vec<[f64; COMPONENTS]>;

impl SensorFit {
    /// The model file's record of the terms (`object`: the study's, for the stations'
    /// numbers).
    pub fn to_file(&self, object: &crate::common::object::Object) -> SensorTerms {
        SensorTerms {
            form: FORM.into(),
            stations: object
                .stations
                .iter()
                .enumerate()
                .map(|(s, st)| SensorStation {
                    station: st.station,
                    orientation: self.orientation[s],
                    orientation_se: self.orientation_se[s],
                    position: self.position[s],
                    position_se: self.position_se[s],
                })
                .collect(),
            separability: self.separability,
        }
    }
}

/// Every calibration sensor's columns `β_k` (frame-major sensors): orientation, position.
pub(crate) fn columns(data: &FitData) -> [Vec<[Vec3; COMPONENTS]>; 2] {
    let (mut q, mut p) = (Vec::with_capacity(data.p.len()), Vec::with_capacity(data.p.len()));
    for (pos, rot) in data.p.iter().zip(&data.q) {
        let (dp, theta) = response(pos, rot.to_rotation_matrix().matrix());
        q.push(theta.map(|t| -t / 2.0));
        p.push(dp.map(|d| -d));
    }
    [q, p]
}

/// Adds the terms `e` (per station) to the sensors' field values.
pub(crate) fn add(values: &mut [Vec3], beta: &[[Vec3; COMPONENTS]], e: &Terms) {
    let k = e.len();
    for (i, (v, b)) in values.iter_mut().zip(beta).enumerate() {
        let es = &e[i % k];
        for (ek, bk) in es.iter().zip(b) {
            *v += bk * *ek;
        }
    }
}

/// The directions the stage may move the terms in (columns, orthonormal): the complement
/// of the gauge (module docs).
pub(crate) fn basis(which: Target, k: usize) -> DMatrix<f64> {
    let trace = [1.0, 1.0, 1.0, 0.0, 0.0, 0.0];
    match which {
        Target::Orientation => {
            let each = complement(&trace);
            let mut n = DMatrix::zeros(COMPONENTS * k, (COMPONENTS - 1) * k);
            for s in 0..k {
                n.view_mut((COMPONENTS * s, (COMPONENTS - 1) * s), (COMPONENTS, COMPONENTS - 1))
                    .copy_from(&each);
            }
            n
        }
        // one column a station (its trace direction), their sum held
        Target::Position => complement(&vec![1.0; k]),
    }
}

/// The sensor-term columns of a station in a stage: the six components (orientation), the
/// trace direction alone (position: the rest is the orientation stage's).
pub(crate) fn columns_per_station(which: Target) -> usize {
    match which {
        Target::Orientation => COMPONENTS,
        Target::Position => 1,
    }
}

/// A stage's terms moved by its step `ds` (its sensor-term columns, [`columns_per_station`]).
pub(crate) fn step(which: Target, terms: &mut Terms, ds: &[f64]) {
    for (s, t) in terms.iter_mut().enumerate() {
        match which {
            Target::Orientation => {
                for (kk, v) in t.iter_mut().enumerate() {
                    *v += ds[COMPONENTS * s + kk];
                }
            }
            Target::Position => {
                for v in &mut t[..3] {
                    *v += ds[s] / 3f64.sqrt();
                }
            }
        }
    }
}

/// The position stage's terms: the orientation stage's (traceless) with the position
/// stage's own traces.
pub(crate) fn share(terms: &mut [Terms; 2]) {
    let [q, p] = terms;
    for (ps, qs) in p.iter_mut().zip(q.iter()) {
        let trace = (ps[0] + ps[1] + ps[2]) / 3.0;
        *ps = *qs;
        for v in &mut ps[..3] {
            *v += trace;
        }
    }
}

/// The block-diagonal basis of two groups of directions.
pub(crate) fn block_diagonal(a: Option<DMatrix<f64>>, b: Option<DMatrix<f64>>) -> DMatrix<f64> {
    let (ar, ac) = a.as_ref().map_or((0, 0), |m| m.shape());
    let (br, bc) = b.as_ref().map_or((0, 0), |m| m.shape());
    let mut n = DMatrix::zeros(ar + br, ac + bc);
    if let Some(a) = a {
        n.view_mut((0, 0), (ar, ac)).copy_from(&a);
    }
    if let Some(b) = b {
        n.view_mut((ar, ac), (br, bc)).copy_from(&b);
    }
    n
}
