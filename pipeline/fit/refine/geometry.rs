//! The stations' poses during a joint fit (the gauge: the first station's pose and the
//! object's size kept), the constrained Gauss–Newton step of the stations, and what motion
//! a calibration lacks when they cannot be told from the field.

use nalgebra::{DMatrix, Matrix3, UnitQuaternion};

use crate::common::geometry::{Quat, Vec3, angle_deg};
use crate::common::object::Object;
use crate::fit::data::FitData;
use crate::fit::prepare::Prepared;

/// The stations' current poses, and the size they keep.
#[derive(Clone)]
pub(crate) struct Geometry {
    pub(crate) object: Object,
    pub(crate) size: f64,
}

impl Geometry {
    pub(crate) fn new(object: &Object) -> Geometry {
        let mut g = Geometry {
            object: object.clone(),
            size: 0.0,
        };
        g.size = g.measure();
        g
    }

    fn measure(&self) -> f64 {
        self.offsets().iter().map(|d| d.norm_squared()).sum::<f64>().sqrt()
    }

    /// `d_s = t_s − t_1` of every station after the first.
    pub(crate) fn offsets(&self) -> Vec<Vec3> {
        let st = &self.object.stations;
        st[1..].iter().map(|s| s.t - st[0].t).collect()
    }

    /// The offsets stacked: the twist's direction in the rotations, the size's in the
    /// translations.
    pub(crate) fn stacked(&self) -> Vec<f64> {
        self.offsets().iter().flat_map(|d| [d.x, d.y, d.z]).collect()
    }

    pub(crate) fn rotated(&self, da: &[f64]) -> Geometry {
        let mut g = self.clone();
        for (s, st) in g.object.stations.iter_mut().enumerate().skip(1) {
            let a = Vec3::new(da[3 * (s - 1)], da[3 * (s - 1) + 1], da[3 * (s - 1) + 2]);
            st.r = UnitQuaternion::from_scaled_axis(a) * st.r;
        }
        g
    }

    pub(crate) fn twisted(&self, alpha: f64) -> Geometry {
        let v: Vec<f64> = self.stacked().iter().map(|x| x * alpha).collect();
        self.rotated(&v)
    }

    /// Moved by `dt`, then brought back to the size.
    pub(crate) fn translated(&self, dt: &[f64]) -> Geometry {
        let mut g = self.clone();
        for (s, st) in g.object.stations.iter_mut().enumerate().skip(1) {
            st.t += Vec3::new(dt[3 * (s - 1)], dt[3 * (s - 1) + 1], dt[3 * (s - 1) + 2]);
        }
        let scale = self.size / g.measure();
        let t0 = g.object.stations[0].t;
        for st in g.object.stations.iter_mut().skip(1) {
            st.t = t0 + (st.t - t0) * scale;
        }
        g
    }

    /// The largest move of a station from `other` (mm; a rotation at the object's size).
    pub(crate) fn distance(&self, other: &Geometry) -> f64 {
        self.object
            .stations
            .iter()
            .zip(&other.object.stations)
            .map(|(a, b)| {
                (a.t - b.t)
                    .norm()
                    .max(angle_deg(&(a.r * b.r.inverse())).to_radians() * self.size)
            })
            .fold(0.0, f64::max)
    }
}

/// An orthonormal basis (columns, `m × (m − 1)`) of the directions orthogonal to `c`.
pub(crate) fn complement(c: &[f64]) -> DMatrix<f64> {
    let m = c.len();
    let n = c.iter().map(|x| x * x).sum::<f64>().sqrt();
    let mut u: Vec<f64> = c.iter().map(|x| x / n).collect();
    // the Householder reflection taking e_0 to ±c: its other columns span c's complement
    let sign = if u[0] >= 0.0 { 1.0 } else { -1.0 };
    u[0] += sign;
    let un = u.iter().map(|x| x * x).sum::<f64>();
    let h = DMatrix::from_fn(m, m, |a, b| f64::from(u8::from(a == b)) - 2.0 * u[a] * u[b] / un);
    h.columns(1, m - 1).into_owned()
}

/// The step `N z` of `(NᵀSN) z = Nᵀg`, and the smallest eigenvalue of `NᵀSN` over the
/// largest (over its first `checked` directions, when fewer).
pub(crate) fn constrained_step(s: &DMatrix<f64>, g: &[f64], n: &DMatrix<f64>) -> (Vec<f64>, DMatrix<f64>, f64) {
    let h = n.transpose() * s * n;
    let gr = n.transpose() * nalgebra::DVector::from_column_slice(g);
    let eig = h.clone().symmetric_eigen();
    let (lo, hi) = eig
        .eigenvalues
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(lo, hi), &l| (lo.min(l), hi.max(l)));
    let mut z = nalgebra::DVector::zeros(gr.len());
    for (i, &l) in eig.eigenvalues.iter().enumerate() {
        if l > 1e-14 * hi {
            let v = eig.eigenvectors.column(i);
            z += v * (v.dot(&gr) / l);
        }
    }
    ((n * z).iter().copied().collect(), h, lo / hi.max(1e-300))
}

/// What motion the calibration lacks: how far the object turned about its least-turned
/// axis (RMS of the frames' rotation vectors from the mean orientation, by principal axis).
pub(crate) fn orientation_spread(prep: &Prepared, data: &FitData) -> String {
    let k = prep.k;
    let n = data.frames();
    if n == 0 {
        return "no frames".into();
    }
    // the first station's object orientation, frame by frame
    let w: Vec<Quat> = (0..n).map(|f| prep.q_obj(data, f * k)).collect();
    let mut mean = w[0];
    for _ in 0..5 {
        let mut acc = Vec3::zeros();
        for q in &w {
            acc += (mean.inverse() * q).scaled_axis();
        }
        mean *= UnitQuaternion::from_scaled_axis(acc / n as f64);
    }
    let mut c = Matrix3::zeros();
    for q in &w {
        let v = (q * mean.inverse()).scaled_axis();
        c += v * v.transpose();
    }
    let eig = (c / n as f64).symmetric_eigen();
    let (mut lo, mut hi) = (0, 0);
    for i in 0..3 {
        if eig.eigenvalues[i] < eig.eigenvalues[lo] {
            lo = i;
        }
        if eig.eigenvalues[i] > eig.eigenvalues[hi] {
            hi = i;
        }
    }
    let axis = eig.eigenvectors.column(lo);
    format!(
        "the object turned by {:.2}° RMS about its least-turned axis ({:.2}, {:.2}, {:.2}) in the transmitter frame, {:.2}° about its most-turned one",
        eig.eigenvalues[lo].max(0.0).sqrt().to_degrees(),
        axis[0],
        axis[1],
        axis[2],
        eig.eigenvalues[hi].max(0.0).sqrt().to_degrees()
    )
}
