//! A physically motivated electromagnetic distortion field. **This is a simulation**, not
//! a model of any real laboratory.
//!
//! An AC tracker measures, at the receiver, the 3×3 coupling `S = Rᵀ G(p)`: column `j`
//! is the field of transmitter coil `j` (a unit dipole along axis `j`) at the receiver's
//! position `p`, seen in the receiver's axes `R`. In free space
//! `G₀(p) = (3 r̂ r̂ᵀ − I) / r³` (constants dropped) and the tracker inverts it exactly.
//!
//! Metal bends the field:
//!
//! * **Metal objects** (thesis section 1.1, after Nixon et al. 1998) respond like small
//!   spheres: the transmitter's field at the object's centre `c` induces a moment
//!   `α a³ B(c)` (`α > 0` ferromagnetic, `α < 0` eddy currents in a conductor, `a` the
//!   object's size), whose dipole field adds to `G` at the receiver:
//!   `G += α a³ D(p − c) G₀(c)`. The relative error of the field is then
//!   `∝ r³ / (d_tm³ d_mr³)`, so the position error grows as `d_tr⁴ / (d_tm³ d_mr³)` —
//!   Nixon's equation 1.7 — and with the fourth power of the transmitter distance.
//! * **A treadmill-like conducting slab** below the volume (the plane `z = h`, Z pointing
//!   down as in the FASTRAK frame) acts by the image method: an image transmitter at
//!   `(0, 0, 2h)` with its normal moment reversed, scaled by a reflection coefficient
//!   `κ ≤ 1`. Near the slab the image is as close as the transmitter and the errors
//!   explode, as on a real treadmill.
//!
//! * **A uniform background coupling** `C` (distant structural steel, cable pick-up): a
//!   perturbation constant over the volume, in units of the transmitter's own field at
//!   1 m. Its relative size grows as `r³`, so the position error it causes grows with the
//!   fourth power of the transmitter distance (thesis equation 1.4).
//!
//! The simulated "firmware" then does what the tracker does: it fits the free-space model
//! to the distorted coupling. Since `SᵀS = GᵀG` does not depend on the receiver's
//! orientation, the position comes first (Gauss–Newton on `GᵀG`, started from its
//! eigen-decomposition, in the configured hemisphere), then the orientation by orthogonal
//! Procrustes, `R̂ = polar(G₀(p̂) Sᵀ)`. For an ideal receiver this makes the error a
//! function of position only, with the orientation error applied on the left in the
//! transmitter frame — METHOD.md's model class, though not a polynomial. Optional
//! receiver imperfections (coil gain and orthogonality errors, per station) add errors
//! that depend on the sensor and its orientation, which no field of position can remove.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion};

use crate::common::geometry::{Quat, Vec3, canonical, nearest_rotation};

/// A metal object, modelled as an induced dipole.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Metal {
    pub name: String,
    /// Centre in the transmitter frame, mm.
    pub centre_mm: [f64; 3],
    /// Size `a` of the equivalent sphere, mm.
    pub size_mm: f64,
    /// Response `α`: positive for ferromagnetic metal, negative for eddy currents.
    pub response: f64,
}

/// A conducting plane `z = z_mm` (below the transmitter, Z down).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Slab {
    pub z_mm: f64,
    /// Reflection coefficient κ of the image (1 = perfect conductor).
    pub reflection: f64,
}

/// Imperfections of one receiver: its measured coupling is `(I + N) S`.
#[derive(Clone, Debug, PartialEq)]
pub struct Receiver {
    pub n: Matrix3<f64>,
}

/// The distortion sources of a scene.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Field {
    pub metals: Vec<Metal>,
    pub slab: Option<Slab>,
    /// Uniform background coupling, in units of the transmitter's field at 1 m (rows:
    /// field components, columns: transmitter coils).
    #[serde(default)]
    pub background: [[f64; 3]; 3],
    /// The tracker's hemisphere (unit vector): positions are solved on its side.
    pub hemisphere: [f64; 3],
}

/// Free-space coupling of a unit dipole at displacement `d`: `(3 d̂ d̂ᵀ − I) / |d|³`.
#[inline]
pub fn dipole(d: &Vec3) -> Matrix3<f64> {
    let r2 = d.norm_squared();
    let r = r2.sqrt();
    let u = d / r;
    (3.0 * u * u.transpose() - Matrix3::identity()) / (r2 * r)
}

impl Field {
    /// A field without any distortion.
    pub fn none() -> Field {
        Field {
            metals: Vec::new(),
            slab: None,
            background: [[0.0; 3]; 3],
            hemisphere: [0.0, 1.0, 0.0],
        }
    }

    /// The coupling matrix `G(p)` (columns: the transmitter coils' fields at `p`).
    pub fn coupling(&self, p: &Vec3) -> Matrix3<f64> {
        let mut g = dipole(p);
        for m in &self.metals {
            let c = Vec3::from(m.centre_mm);
            g += m.response * m.size_mm.powi(3) * dipole(&(p - c)) * dipole(&c);
        }
        if let Some(s) = &self.slab {
            let image = Vec3::new(0.0, 0.0, 2.0 * s.z_mm);
            let mirror = Matrix3::from_diagonal(&Vec3::new(1.0, 1.0, -1.0));
            g += s.reflection * dipole(&(p - image)) * mirror;
        }
        let b = &self.background;
        if b.iter().flatten().any(|v| *v != 0.0) {
            g += Matrix3::from_fn(|i, j| b[i][j]) / 1e9;
        }
        g
    }

    /// What an ideal-model tracker reports for a receiver at `p` with orientation `q`.
    pub fn measure(&self, p: &Vec3, q: &Quat, receiver: Option<&Receiver>) -> (Vec3, Quat) {
        let r = q.to_rotation_matrix().into_inner();
        let mut s = r.transpose() * self.coupling(p);
        if let Some(rx) = receiver {
            s = (Matrix3::identity() + rx.n) * s;
        }
        let p_hat = solve_position(&(s.transpose() * s), &Vec3::from(self.hemisphere));
        // polar(c·A) = polar(A): normalise, since the entries (~1/r⁶ in mm) are far below
        // the absolute tolerances of the iterative decompositions
        let a = dipole(&p_hat) * s.transpose();
        let r_hat = nearest_rotation(&(a / a.norm())).unwrap_or_else(Rotation3::identity);
        (p_hat, canonical(UnitQuaternion::from_rotation_matrix(&r_hat)))
    }
}

/// The free-space `G₀ᵀG₀ = (I + 3 r̂ r̂ᵀ) / r⁶` at `p`.
fn model_gram(p: &Vec3) -> Matrix3<f64> {
    let r2 = p.norm_squared();
    let u = p / r2.sqrt();
    (Matrix3::identity() + 3.0 * u * u.transpose()) / (r2 * r2 * r2)
}

fn residual(m: &Matrix3<f64>, p: &Vec3, scale: f64) -> [f64; 6] {
    let d = (model_gram(p) - m) * scale;
    let s2 = std::f64::consts::SQRT_2;
    [
        d[(0, 0)],
        d[(1, 1)],
        d[(2, 2)],
        s2 * d[(0, 1)],
        s2 * d[(0, 2)],
        s2 * d[(1, 2)],
    ]
}

/// The position whose free-space Gram matrix best matches `m` (least squares), on the
/// side of `hemisphere`.
pub fn solve_position(m: &Matrix3<f64>, hemisphere: &Vec3) -> Vec3 {
    // start: eigenvector of the largest eigenvalue gives the direction, the trace the range
    // (decomposed after normalisation: the entries are ~1/r⁶ in mm)
    let eig = (m / m.norm()).symmetric_eigen();
    let k = eig.eigenvalues.imax();
    let mut u: Vec3 = eig.eigenvectors.column(k).into();
    if u.dot(hemisphere) < 0.0 {
        u = -u;
    }
    let r = (6.0 / m.trace()).powf(1.0 / 6.0);
    let mut p = u * r;
    let scale = 1.0 / m.norm();
    for _ in 0..20 {
        let f0 = residual(m, &p, scale);
        let h = 1e-6 * p.norm();
        let mut jt = [[0.0f64; 6]; 3];
        for (a, row) in jt.iter_mut().enumerate() {
            let mut dp = Vec3::zeros();
            dp[a] = h;
            let fp = residual(m, &(p + dp), scale);
            let fm = residual(m, &(p - dp), scale);
            for i in 0..6 {
                row[i] = (fp[i] - fm[i]) / (2.0 * h);
            }
        }
        let mut jtj = Matrix3::zeros();
        let mut jtf = Vec3::zeros();
        for a in 0..3 {
            for b in 0..3 {
                jtj[(a, b)] = (0..6).map(|i| jt[a][i] * jt[b][i]).sum();
            }
            jtf[a] = (0..6).map(|i| jt[a][i] * f0[i]).sum();
        }
        let Some(inv) = jtj.try_inverse() else { break };
        let step = -(inv * jtf);
        p += step;
        if step.norm() < 1e-10 * p.norm() {
            break;
        }
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::geometry::{angle_deg, quat_from_fastrak_euler_deg};

    #[test]
    fn free_space_is_inverted_exactly() {
        let f = Field::none();
        for (p, e) in [
            (Vec3::new(100.0, 300.0, -50.0), [10.0, 20.0, 30.0]),
            (Vec3::new(-400.0, 200.0, 350.0), [-150.0, -60.0, 170.0]),
            (Vec3::new(0.0, 700.0, 0.0), [0.0, 0.0, 0.0]),
        ] {
            let q = quat_from_fastrak_euler_deg(e[0], e[1], e[2]);
            let (ph, qh) = f.measure(&p, &q, None);
            assert!((ph - p).norm() < 1e-6, "{ph} vs {p}");
            assert!(angle_deg(&(qh.inverse() * q)) < 1e-6);
        }
    }

    #[test]
    fn free_space_is_inverted_exactly_everywhere() {
        let f = Field::none();
        let mut rng = crate::common::random::Rng::new(5);
        let mut worst = (0.0f64, 0.0f64);
        for _ in 0..2000 {
            let u = Vec3::from(rng.unit_vector());
            let p = Vec3::new(u.x, u.y.abs() + 0.05, u.z) * rng.range(100.0, 1500.0);
            let q = UnitQuaternion::from_scaled_axis(Vec3::from(rng.unit_vector()) * rng.range(0.0, 3.1));
            let (ph, qh) = f.measure(&p, &q, None);
            worst = (
                worst.0.max((ph - p).norm()),
                worst.1.max(angle_deg(&(qh.inverse() * q))),
            );
        }
        assert!(worst.0 < 1e-6 && worst.1 < 1e-6, "{worst:?}");
    }

    #[test]
    fn hemisphere_picks_the_side() {
        let f = Field {
            hemisphere: [0.0, -1.0, 0.0],
            ..Field::none()
        };
        let (ph, _) = f.measure(&Vec3::new(100.0, 300.0, 0.0), &Quat::identity(), None);
        assert!(
            (ph + Vec3::new(100.0, 300.0, 0.0)).norm() < 1e-6,
            "mirrored into the configured hemisphere"
        );
    }

    #[test]
    fn metal_error_scales_as_nixon() {
        // Nixon's e = k d_tr⁴ / (d_tm³ d_mr³) has total degree −2 in the distances and is
        // linear in the metal's strength: scaling the whole geometry by 2 divides the
        // error by 4, doubling α a³ doubles it (small perturbations).
        let err = |scale: f64, size: f64| {
            let f = Field {
                metals: vec![Metal {
                    name: "m".into(),
                    centre_mm: [200.0 * scale, 150.0 * scale, 0.0],
                    size_mm: size,
                    response: 1.0,
                }],
                slab: None,
                background: [[0.0; 3]; 3],
                hemisphere: [0.0, 1.0, 0.0],
            };
            let p = Vec3::new(0.0, 300.0, 100.0) * scale;
            (f.measure(&p, &Quat::identity(), None).0 - p).norm()
        };
        let (e1, e2) = (err(1.0, 10.0), err(2.0, 10.0));
        assert!((e1 / e2 - 4.0).abs() < 0.02, "{e1} {e2}");
        let e3 = err(1.0, 10.0 * 2f64.cbrt());
        assert!((e3 / e1 - 2.0).abs() < 0.01, "{e1} {e3}");
    }

    #[test]
    fn background_error_grows_with_the_fourth_power_of_distance() {
        let f = Field {
            background: [[0.004, 0.0, 0.0], [0.0, 0.004, 0.0], [0.0, 0.0, 0.004]],
            ..Field::none()
        };
        let err = |r: f64| {
            let p = Vec3::new(0.3, 0.8, -0.2).normalize() * r;
            (f.measure(&p, &Quat::identity(), None).0 - p).norm()
        };
        let ratio = err(600.0) / err(300.0);
        assert!((ratio / 16.0 - 1.0).abs() < 0.02, "{ratio}");
    }

    #[test]
    fn orientation_error_does_not_depend_on_orientation() {
        // the error rotation is on the left and a function of position only
        let field = Field {
            metals: vec![Metal {
                name: "m".into(),
                centre_mm: [300.0, 400.0, 100.0],
                size_mm: 120.0,
                response: 0.8,
            }],
            slab: Some(Slab {
                z_mm: 600.0,
                reflection: 0.3,
            }),
            background: [[0.0; 3]; 3],
            hemisphere: [0.0, 1.0, 0.0],
        };
        let p = Vec3::new(50.0, 450.0, 200.0);
        let mut errs = Vec::new();
        let mut positions = Vec::new();
        for e in [[0.0, 0.0, 0.0], [90.0, 10.0, -30.0], [-120.0, 45.0, 160.0]] {
            let q = quat_from_fastrak_euler_deg(e[0], e[1], e[2]);
            let (ph, qh) = field.measure(&p, &q, None);
            errs.push(qh * q.inverse());
            positions.push(ph);
        }
        assert!(angle_deg(&errs[0]) > 0.1, "the scene distorts");
        for k in 1..3 {
            assert!(angle_deg(&(errs[k].inverse() * errs[0])) < 1e-6);
            assert!((positions[k] - positions[0]).norm() < 1e-6);
        }
        // a receiver with coil errors breaks that
        let rx = Receiver {
            n: Matrix3::new(0.01, 0.002, 0.0, 0.0, -0.008, 0.003, 0.001, 0.0, 0.005),
        };
        let q1 = quat_from_fastrak_euler_deg(90.0, 10.0, -30.0);
        let (ph1, _) = field.measure(&p, &q1, Some(&rx));
        let (ph0, _) = field.measure(&p, &Quat::identity(), Some(&rx));
        assert!((ph1 - ph0).norm() > 0.01);
    }
}
