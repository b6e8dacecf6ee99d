//! Rotations and poses in the conventions of METHOD.md section 1.
//!
//! * Quaternions are Hamilton, scalar first `(w, x, y, z)`, normalised with `w >= 0`.
//! * `R(q)` maps sensor-frame vectors into the transmitter frame.
//! * FASTRAK Euler angles (azimuth, elevation, roll, degrees) mean
//!   `R = Rz(azimuth) · Ry(elevation) · Rx(roll)` (intrinsic Z, Y′, X″).
//! * The rotation angle of `R` is `2·atan2(|q_vec|, |w|)`.
//!
//! nalgebra does the 3×3 and quaternion algebra; this module fixes the conventions in one
//! place so that no other module has to remember them.

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3};

/// A unit quaternion in the project's convention (Hamilton, `w >= 0`).
pub type Quat = UnitQuaternion<f64>;
/// A 3-vector (positions in millimetres unless said otherwise).
pub type Vec3 = Vector3<f64>;

/// Builds a unit quaternion from scalar-first components, normalising it and flipping
/// its sign so that `w >= 0`. Returns `None` when the norm is zero or not finite.
pub fn quat_wxyz(w: f64, x: f64, y: f64, z: f64) -> Option<Quat> {
    let q = Quaternion::new(w, x, y, z);
    let n = q.norm();
    if !n.is_finite() || n == 0.0 {
        return None;
    }
    Some(canonical(UnitQuaternion::new_unchecked(q / n)))
}

/// A quaternion as a tracker reported it, sign flipped so that `w >= 0` (exact): what
/// `records.parquet` keeps for item 11. [`quat_wxyz`] of it is the unit quaternion
/// [`quat_wxyz`] of the raw values gives, to the bit. `None` when the norm is zero or not
/// finite.
pub fn reported_wxyz(w: f64, x: f64, y: f64, z: f64) -> Option<[f64; 4]> {
    let n = Quaternion::new(w, x, y, z).norm();
    if !n.is_finite() || n == 0.0 {
        return None;
    }
    Some(if w < 0.0 { [-w, -x, -y, -z] } else { [w, x, y, z] })
}

/// The same rotation with `w >= 0` (q and −q are the same rotation).
pub fn canonical(q: Quat) -> Quat {
    if q.w < 0.0 {
        UnitQuaternion::new_unchecked(-q.into_inner())
    } else {
        q
    }
}

/// Scalar-first components `[w, x, y, z]`.
pub fn wxyz(q: &Quat) -> [f64; 4] {
    [q.w, q.i, q.j, q.k]
}

/// FASTRAK Euler angles in degrees to a quaternion: `R = Rz(az) · Ry(el) · Rx(roll)`.
pub fn quat_from_fastrak_euler_deg(azimuth: f64, elevation: f64, roll: f64) -> Quat {
    let qz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), azimuth.to_radians());
    let qy = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), elevation.to_radians());
    let qx = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll.to_radians());
    canonical(qz * qy * qx)
}

/// The inverse of [`quat_from_fastrak_euler_deg`]: `(azimuth, elevation, roll)` in degrees,
/// elevation in [−90°, 90°].
pub fn fastrak_euler_deg(q: &Quat) -> [f64; 3] {
    let (roll, elevation, azimuth) = q.euler_angles();
    [azimuth.to_degrees(), elevation.to_degrees(), roll.to_degrees()]
}

/// A rotation from the receiver's axes expressed in the transmitter frame (FASTRAK items
/// 5, 6, 7: the x, y and z axis direction cosines). These are the columns of `R`. The
/// 4-decimal ASCII values are not exactly orthonormal, so the nearest rotation (polar
/// decomposition by SVD) is returned. `None` if the axes are degenerate or left-handed.
pub fn quat_from_axes(x_axis: Vec3, y_axis: Vec3, z_axis: Vec3) -> Option<Quat> {
    let m = Matrix3::from_columns(&[x_axis, y_axis, z_axis]);
    nearest_rotation(&m).map(|r| canonical(UnitQuaternion::from_rotation_matrix(&r)))
}

/// The rotation closest to `m` in the Frobenius norm (`U Vᵀ` of its SVD), or `None` when
/// `m` is singular, not finite, or has a negative determinant (a reflection).
pub fn nearest_rotation(m: &Matrix3<f64>) -> Option<Rotation3<f64>> {
    if !m.iter().all(|v| v.is_finite()) || m.determinant() <= 0.0 {
        return None;
    }
    let svd = m.svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    if svd.singular_values.min() <= 1e-9 * svd.singular_values.max() {
        return None;
    }
    let r = u * v_t;
    Some(Rotation3::from_matrix_unchecked(r))
}

/// Rotation angle of `q` in degrees, `2·atan2(|q_vec|, |w|)`, in [0°, 180°].
pub fn angle_deg(q: &Quat) -> f64 {
    let v = Vector3::new(q.i, q.j, q.k).norm();
    (2.0 * v.atan2(q.w.abs())).to_degrees()
}

/// Spherical linear interpolation between `a` (at `s = 0`) and `b` (at `s = 1`), along the
/// shorter arc.
pub fn slerp(a: &Quat, b: &Quat, s: f64) -> Quat {
    let b = if a.coords.dot(&b.coords) < 0.0 {
        UnitQuaternion::new_unchecked(-b.into_inner())
    } else {
        *b
    };
    canonical(a.slerp(&b, s))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_reported_quaternion_normalises_to_the_bits_of_the_raw_one() {
        let raw = [
            [0.8705, 0.4752, -0.1166, 0.0524],
            [-0.5786, 0.2529, -0.4194, 0.6522],
            [-0.0, 0.6, 0.8, 0.0],
        ];
        for [w, x, y, z] in raw {
            let r = reported_wxyz(w, x, y, z).unwrap();
            assert!(r[0] >= 0.0 || r[0] == 0.0);
            let a = wxyz(&quat_wxyz(w, x, y, z).unwrap());
            let b = wxyz(&quat_wxyz(r[0], r[1], r[2], r[3]).unwrap());
            assert_eq!(a.map(f64::to_bits), b.map(f64::to_bits));
        }
        assert_eq!(reported_wxyz(0.0, 0.0, 0.0, 0.0), None);
    }

    fn rz(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    }
    fn ry(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
    }
    fn rx(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
    }

    #[test]
    fn euler_matches_explicit_matrix_product() {
        for &(az, el, ro) in &[
            (0.0, 0.0, 0.0),
            (30.0, 0.0, 0.0),
            (0.0, 45.0, 0.0),
            (0.0, 0.0, -60.0),
            (123.4, -56.7, 89.0),
            (-170.0, 80.0, 10.0),
        ] {
            let expected = rz(f64::to_radians(az)) * ry(f64::to_radians(el)) * rx(f64::to_radians(ro));
            let q = quat_from_fastrak_euler_deg(az, el, ro);
            let got = q.to_rotation_matrix().into_inner();
            assert!((got - expected).norm() < 1e-12, "{az} {el} {ro}");
            assert!(q.w >= 0.0);
            let back = fastrak_euler_deg(&q);
            let again = quat_from_fastrak_euler_deg(back[0], back[1], back[2]);
            assert!(angle_deg(&(again.inverse() * q)) < 1e-9);
        }
    }

    #[test]
    fn azimuth_90_turns_x_into_y() {
        // R maps sensor vectors to the transmitter frame: the receiver's x axis points along
        // the transmitter's +y after a +90° azimuth (rotation about +Z, which points down).
        let q = quat_from_fastrak_euler_deg(90.0, 0.0, 0.0);
        let x = q * Vec3::x();
        assert!((x - Vec3::y()).norm() < 1e-12);
    }

    #[test]
    fn axes_are_matrix_columns() {
        let q = quat_from_fastrak_euler_deg(20.0, -35.0, 75.0);
        let r = q.to_rotation_matrix().into_inner();
        let got = quat_from_axes(r.column(0).into(), r.column(1).into(), r.column(2).into()).unwrap();
        assert!(angle_deg(&(got.inverse() * q)) < 1e-9);
        // Rounded to 4 decimals like the ASCII items, still within 0.02°.
        let round = |v: Vec3| v.map(|c| (c * 1e4).round() / 1e4);
        let got = quat_from_axes(
            round(r.column(0).into()),
            round(r.column(1).into()),
            round(r.column(2).into()),
        )
        .unwrap();
        assert!(angle_deg(&(got.inverse() * q)) < 0.02);
        // A reflection is refused.
        assert!(quat_from_axes(-Vec3::x(), Vec3::y(), Vec3::z()).is_none());
    }

    #[test]
    fn canonical_sign_and_angle() {
        let q = quat_wxyz(-0.5, 0.5, 0.5, 0.5).unwrap();
        assert!(q.w > 0.0);
        assert!((angle_deg(&q) - 120.0).abs() < 1e-9);
        assert!(quat_wxyz(0.0, 0.0, 0.0, 0.0).is_none());
        assert!(quat_wxyz(f64::NAN, 0.0, 0.0, 1.0).is_none());
        let small = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.3f64.to_radians());
        assert!((angle_deg(&small) - 0.3).abs() < 1e-12);
    }

    #[test]
    fn slerp_takes_short_arc() {
        let a = quat_from_fastrak_euler_deg(10.0, 0.0, 0.0);
        let b = quat_from_fastrak_euler_deg(50.0, 0.0, 0.0);
        let b_neg = UnitQuaternion::new_unchecked(-b.into_inner());
        let mid = slerp(&a, &b_neg, 0.5);
        let expected = quat_from_fastrak_euler_deg(30.0, 0.0, 0.0);
        assert!(angle_deg(&(mid.inverse() * expected)) < 1e-9);
    }
}
