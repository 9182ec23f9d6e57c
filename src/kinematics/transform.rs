//! Homogeneous transforms in Paul's primitive form (thesis §3.2, Eq. 3.3) and the
//! differential pose error between two transforms (Eq. 4.33–4.42).
//!
//! A pose is an [`Isometry3`]: the rotation and translation of a frame relative to
//! its parent. Lengths are millimetres and angles radians everywhere inside the
//! crate; only the VAL II boundary speaks degrees.

use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6};

/// A rigid transform: rotation plus translation, in mm.
pub type Pose = Isometry3<f64>;

/// `Rot(x, angle)` of Eq. 3.3.
pub fn rot_x(angle: f64) -> Pose {
    Pose::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&Vector3::x_axis(), angle))
}

/// `Rot(y, angle)`; the β rotation of the modified link (Eq. 3.36).
pub fn rot_y(angle: f64) -> Pose {
    Pose::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&Vector3::y_axis(), angle))
}

/// `Rot(z, angle)` of Eq. 3.3.
pub fn rot_z(angle: f64) -> Pose {
    Pose::from_parts(Translation3::identity(), UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle))
}

/// `Trans(x, y, z)` of Eq. 3.3.
pub fn trans(x: f64, y: f64, z: f64) -> Pose {
    Pose::translation(x, y, z)
}

/// The rotation matrix of a pose.
pub fn rotation_matrix(pose: &Pose) -> Matrix3<f64> {
    pose.rotation.to_rotation_matrix().into_inner()
}

/// The differential pose error `[dp; δ]` that carries `nominal` onto `measured`,
/// both expressed in the base frame (thesis Eq. 4.33–4.42).
///
/// `dp` is the difference of the frame origins. `δ` is the differential rotation
/// of Paul's differential transform, `R_measured · R_nominalᵀ ≈ I + [δ]×`; the
/// thesis reads it off the skew part of that product (Eq. 4.38–4.40). Here it is
/// the exact rotation vector of the product, which agrees with the skew part to
/// first order and stays meaningful for errors that are not small.
pub fn pose_error(measured: &Pose, nominal: &Pose) -> Vector6<f64> {
    let dp = measured.translation.vector - nominal.translation.vector;
    let rel = measured.rotation * nominal.rotation.inverse();
    let delta = rel.scaled_axis();
    Vector6::new(dp.x, dp.y, dp.z, delta.x, delta.y, delta.z)
}

/// The rotation between two frames as an angle (rad): the "orientation error in
/// length" of Tables 4.3 and 4.6.
pub fn rotation_angle_between(a: &Pose, b: &Pose) -> f64 {
    a.rotation.angle_to(&b.rotation)
}

/// Builds a rotation from a matrix that is orthonormal up to rounding.
pub fn rotation_from_matrix(m: &Matrix3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(m))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn primitives_match_paul() {
        // Rot(z, 90°) sends x to y (the matrix printed under Eq. 3.3).
        let r = rot_z(FRAC_PI_2) * Vector3::x();
        assert!((r - Vector3::y()).norm() < 1e-15);
        // Rot(x, 90°) sends y to z; Rot(y, 90°) sends z to x.
        assert!((rot_x(FRAC_PI_2) * Vector3::y() - Vector3::z()).norm() < 1e-15);
        assert!((rot_y(FRAC_PI_2) * Vector3::z() - Vector3::x()).norm() < 1e-15);
    }

    #[test]
    fn pose_error_of_a_small_motion_is_the_motion() {
        let nominal = trans(100.0, -20.0, 5.0) * rot_x(0.3) * rot_z(-1.1);
        let small = Vector3::new(1e-4, -2e-4, 3e-4);
        let moved = Pose::from_parts(
            Translation3::from(nominal.translation.vector + Vector3::new(0.1, 0.2, -0.3)),
            UnitQuaternion::from_scaled_axis(small) * nominal.rotation,
        );
        let e = pose_error(&moved, &nominal);
        assert!((e.fixed_rows::<3>(0) - Vector3::new(0.1, 0.2, -0.3)).norm() < 1e-12);
        assert!((e.fixed_rows::<3>(3) - small).norm() < 1e-15);
    }
}
