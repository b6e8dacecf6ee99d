//! A receiver's own coil errors to first order (issue 14, point 3: the physics of
//! `stages.fit.sensor_terms`, derived here; the fit's terms are `fit::refine::sensors`,
//! the model file's `model::sensors`).
//!
//! **Measurement model.** An AC tracker measures the 3×3 coupling `S = Rᵀ G(p)` between
//! its transmitter's coils (columns) and the receiver's coils (rows, in the receiver's
//! axes `R`), and its firmware inverts the free-space dipole model
//! `G₀(p) = (3 uuᵀ − I)/r³` (`r = |p|`, `u = p/r`; constants dropped). A receiver whose
//! coils have gain and orthogonality errors measures `S' = (I + N) S` instead, `N` a small
//! 3×3 matrix of its own (`crate::simulate::field` simulates exactly this, with the
//! firmware below).
//!
//! * `N`'s **antisymmetric part** `[ω]×` only turns the receiver's axes:
//!   `(I + [ω]×) Rᵀ = (R (I − [ω]×))ᵀ`, a constant rotation in the sensor's frame —
//!   exactly a mounting rotation of its station, which `fit.refine_object` estimates.
//! * Its **symmetric part** `E` (three gains, three non-orthogonalities) is what no pose
//!   of the receiver can explain. Write `E_T = R E Rᵀ`, the error in transmitter axes: it
//!   depends on the receiver's orientation.
//!
//! **Position.** The firmware takes the position from `SᵀS = GᵀG`, which does not depend
//! on the receiver's orientation, by least squares on the free-space Gram matrix
//! `Γ(p) = G₀ᵀG₀ = (I + 3uuᵀ)/r⁶`. With the error, `S'ᵀS' = Gᵀ R (I + 2E) Rᵀ G + O(E²) =
//! Γ + 2 G₀ E_T G₀` (to first order, at the free-space coupling), so the reported
//! position moves by the least-squares `δp` of `Σ_a δp_a ∂_aΓ(p) = 2 G₀ E_T G₀`
//! (Frobenius norm, as the firmware's residual), with
//! `∂_aΓ = −6 p_a r⁻⁸ I − 24 p_a r⁻¹⁰ ppᵀ + 3 r⁻⁸ (e_a pᵀ + p e_aᵀ)`.
//! Everything is homogeneous in `r`: `δp = r · δp(u)`, so a coil error of 0.3 % moves a
//! sensor 60 cm from the transmitter by about a millimetre, in a direction that depends
//! on `u` and on `E_T`, i.e. on the sensor's position *and* orientation.
//!
//! **Orientation.** The firmware takes `R̂ = polar(G₀(p̂) S'ᵀ)`. With
//! `S'ᵀ = G₀ R (I + E) = G₀ (I + E_T) R` and `G₀(p̂) = G₀ + δG`,
//! `δG = Σ_a ∂_aG₀ δp_a`, `∂_aG₀ = −15 p_a r⁻⁷ ppᵀ + 3 r⁻⁵ (e_a pᵀ + p e_aᵀ) + 3 p_a r⁻⁵ I`:
//! `G₀(p̂) S'ᵀ = (H + Δ) R`, `H = G₀²`, `Δ = δG G₀ + H E_T`. The polar factor of `H + Δ`
//! (`H` symmetric positive definite) is `I + [θ]×` to first order, with
//! `[θ]× H + H [θ]× = Δ − Δᵀ`, i.e. `(tr H · I − H) θ = vee(Δ − Δᵀ)`. So
//! `R̂ = (I + [θ]×) R`: an orientation error on the left, in the transmitter frame —
//! the same frame as the field's, but a function of the sensor's orientation.
//!
//! **What a fit can estimate.** Both errors are linear in `E`'s six components, with
//! coefficients known from the measured pose alone ([`response`]): per station, six
//! numbers (one `E` a receiver, fixed for its life) explain errors that vary with every
//! pose. Far from the transmitter the distortion makes the true coupling differ from
//! `G₀`; the products of the two errors are of second order and are left to the field.
//! `tests` checks the first-order response against the simulator's firmware.

use nalgebra::Matrix3;

use crate::common::geometry::Vec3;

/// The six symmetric unit matrices of `E`'s components, in the order `xx, yy, zz, xy, xz,
/// yz` (receiver axes; an off-diagonal one has 1 in both places).
pub fn component(k: usize) -> Matrix3<f64> {
    let mut m = Matrix3::zeros();
    let (i, j) = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)][k];
    m[(i, j)] = 1.0;
    m[(j, i)] = 1.0;
    m
}

/// What the first-order response needs of a reported position: the free-space coupling
/// and the normal equations of the firmware's two inversions there (at unit distance).
struct Inversion {
    range: f64,
    g0: Matrix3<f64>,
    h: Matrix3<f64>,
    d_gram: [Matrix3<f64>; 3],
    d_g0: [Matrix3<f64>; 3],
    jtj_inv: Matrix3<f64>,
    sylvester: Matrix3<f64>,
}

impl Inversion {
    fn at(p: &Vec3) -> Inversion {
        let range = p.norm();
        // at unit distance: δp scales with r, θ does not
        let u = p / range;
        let g0 = 3.0 * u * u.transpose() - Matrix3::identity();
        let h = g0 * g0;
        let outer = u * u.transpose();
        let e = |a: usize| {
            let mut v = Vec3::zeros();
            v[a] = 1.0;
            v
        };
        let d_gram: [Matrix3<f64>; 3] = std::array::from_fn(|a| {
            -6.0 * u[a] * Matrix3::identity() - 24.0 * u[a] * outer
                + 3.0 * (e(a) * u.transpose() + u * e(a).transpose())
        });
        let d_g0: [Matrix3<f64>; 3] = std::array::from_fn(|a| {
            -15.0 * u[a] * outer
                + 3.0 * (e(a) * u.transpose() + u * e(a).transpose())
                + 3.0 * u[a] * Matrix3::identity()
        });
        // the normal equations of the position's least squares (Frobenius products)
        let jtj = Matrix3::from_fn(|a, b| d_gram[a].dot(&d_gram[b]));
        Inversion {
            range,
            g0,
            h,
            d_gram,
            d_g0,
            jtj_inv: jtj.try_inverse().unwrap_or_else(Matrix3::zeros),
            sylvester: (Matrix3::identity() * h.trace() - h)
                .try_inverse()
                .unwrap_or_else(Matrix3::zeros),
        }
    }

    /// The position's (mm) and the orientation's (rotation vector, radians, transmitter
    /// frame, on the left) first-order change for the coil error `et` in transmitter axes.
    fn of(&self, et: &Matrix3<f64>) -> (Vec3, Vec3) {
        let (g0, h) = (&self.g0, &self.h);
        let dgram = 2.0 * g0 * et * g0;
        let step = self.jtj_inv * Vec3::from_fn(|a, _| self.d_gram[a].dot(&dgram));
        let dg = self.d_g0[0] * step[0] + self.d_g0[1] * step[1] + self.d_g0[2] * step[2];
        let delta = dg * g0 + h * et;
        let skew = delta - delta.transpose();
        let vee = Vec3::new(skew[(2, 1)], skew[(0, 2)], skew[(1, 0)]);
        (step * self.range, self.sylvester * vee)
    }
}

/// The first-order change of a receiver's reported pose per unit of each component of its
/// coil error `E` ([`component`]), at its reported position `p` (mm, transmitter frame) and
/// orientation `r` (the receiver's axes in the transmitter frame): the position's (mm) and
/// the orientation's (a rotation vector in radians, transmitter frame, on the left).
pub fn response(p: &Vec3, r: &Matrix3<f64>) -> ([Vec3; 6], [Vec3; 6]) {
    let inv = Inversion::at(p);
    let mut dp = [Vec3::zeros(); 6];
    let mut theta = [Vec3::zeros(); 6];
    for k in 0..6 {
        (dp[k], theta[k]) = inv.of(&(r * component(k) * r.transpose()));
    }
    (dp, theta)
}

/// The first-order change of the reported pose for the coil error `e` (receiver axes), as
/// [`response`] (linear in `e`: the same as `Σ_k e_k response_k`, in one evaluation).
pub fn response_to(p: &Vec3, r: &Matrix3<f64>, e: &Matrix3<f64>) -> (Vec3, Vec3) {
    Inversion::at(p).of(&(r * e * r.transpose()))
}

/// The position's change for the coil error `e_position` and the orientation's for
/// `e_orientation`, at one pose (one evaluation of the inversion for both).
pub fn pose_change(
    p: &Vec3,
    r: &Matrix3<f64>,
    e_orientation: &Matrix3<f64>,
    e_position: &Matrix3<f64>,
) -> (Vec3, Vec3) {
    let inv = Inversion::at(p);
    (
        inv.of(&(r * e_position * r.transpose())).0,
        inv.of(&(r * e_orientation * r.transpose())).1,
    )
}

/// The symmetric matrix of the components `(xx, yy, zz, xy, xz, yz)` ([`component`]).
pub fn matrix(e: &[f64; 6]) -> Matrix3<f64> {
    (0..6).map(|k| component(k) * e[k]).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::geometry::{Quat, quat_from_fastrak_euler_deg};
    use crate::simulate::field::{Field, Receiver};
    use nalgebra::UnitQuaternion;

    /// The simulator's firmware, for a receiver of coil error `n`, against the first-order
    /// response: the differences are of second order in `n`.
    #[test]
    fn the_first_order_response_matches_the_firmware() {
        let f = Field::none();
        let poses = [
            (Vec3::new(100.0, 300.0, -50.0), [10.0, 20.0, 30.0]),
            (Vec3::new(-400.0, 200.0, 350.0), [-150.0, -60.0, 170.0]),
            (Vec3::new(250.0, 600.0, 150.0), [45.0, -30.0, 60.0]),
        ];
        for (p, euler) in poses {
            let q: Quat = quat_from_fastrak_euler_deg(euler[0], euler[1], euler[2]);
            let (p0, q0) = f.measure(&p, &q, None);
            let (dp, theta) = response(&p0, q0.to_rotation_matrix().matrix());
            for k in 0..6 {
                for scale in [1e-3, 2e-3] {
                    let n = component(k) * scale;
                    let (p1, q1) = f.measure(&p, &q, Some(&Receiver { n }));
                    let got_p = p1 - p0;
                    let got_t = (q1 * q0.inverse()).scaled_axis();
                    let (want_p, want_t) = (dp[k] * scale, theta[k] * scale);
                    // second order: a relative error of the order of the coil error
                    let tol_p = 5.0 * scale * want_p.norm().max(1e-3 * p.norm() * scale);
                    let tol_t = 5.0 * scale * want_t.norm().max(1e-3 * scale);
                    assert!(
                        (got_p - want_p).norm() <= tol_p,
                        "component {k} at {p}: firmware {got_p}, first order {want_p}"
                    );
                    assert!(
                        (got_t - want_t).norm() <= tol_t,
                        "component {k} at {p}: firmware {got_t}, first order {want_t}"
                    );
                }
            }
        }
    }

    /// One evaluation for a whole coil error is the sum of the components' responses.
    #[test]
    fn the_response_to_a_coil_error_is_the_sum_of_its_components() {
        let p = Vec3::new(-300.0, 250.0, 400.0);
        let r = *quat_from_fastrak_euler_deg(40.0, -20.0, 75.0)
            .to_rotation_matrix()
            .matrix();
        let e = [2e-3, -1e-3, 0.5e-3, 0.7e-3, -0.3e-3, 1.1e-3];
        let (dp, theta) = response(&p, &r);
        let (want_p, want_t) = (0..6).fold((Vec3::zeros(), Vec3::zeros()), |(a, b), k| {
            (a + dp[k] * e[k], b + theta[k] * e[k])
        });
        let (got_p, got_t) = response_to(&p, &r, &matrix(&e));
        assert!(
            (got_p - want_p).norm() < 1e-12 * want_p.norm().max(1.0),
            "{got_p} {want_p}"
        );
        assert!((got_t - want_t).norm() < 1e-12, "{got_t} {want_t}");
        // a uniform gain moves the position along itself by a third, and not the orientation
        let (gp, gt) = response_to(&p, &r, &Matrix3::identity());
        assert!((gp + p / 3.0).norm() < 1e-9, "{gp}");
        assert!(gt.norm() < 1e-12, "{gt}");
    }

    /// The antisymmetric part of a coil error turns the reported orientation by a constant
    /// rotation in the sensor's frame and leaves the position: a mounting rotation.
    #[test]
    fn an_antisymmetric_coil_error_is_a_rotation_of_the_sensor_frame() {
        let f = Field::none();
        let p = Vec3::new(-200.0, 450.0, 100.0);
        let q = quat_from_fastrak_euler_deg(30.0, 10.0, -40.0);
        let w = Vec3::new(1e-3, -2e-3, 0.5e-3);
        // a rotation of the receiver's coils, `I + N = exp([ω]×)`
        let n = UnitQuaternion::from_scaled_axis(w).to_rotation_matrix().into_inner() - Matrix3::identity();
        let (p1, q1) = f.measure(&p, &q, Some(&Receiver { n }));
        assert!((p1 - p).norm() < 1e-6, "{p1} {p}");
        // R̂ = R exp(−[ω]×): the rotation exp(−ω) on the right
        let want = q * UnitQuaternion::from_scaled_axis(-w);
        let off = (q1 * want.inverse()).angle();
        assert!(off < 1e-5, "{off}");
    }
}
