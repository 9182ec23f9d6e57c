//! VAL II conventions at the controller boundary (`../shared/reference/val2.md`):
//! joint readings in degrees, transformation locations X Y Z O A T, and the print
//! resolution of the controller's listings.
//!
//! * Joint readings are the D-H angles of the model (θi = Ji, no offsets, no sign
//!   changes); the world frame is D-H frame 0.
//! * The orientation O, A, T (degrees) of a transformation is the rotation
//!   `R = Rz(O − 90°) · Ry(A + 90°) · Rz(T)`: the Z-Y-Z Euler conversion `conv` of
//!   thesis Appendix 1 applied to (O − 90°, A + 90°, T). Its inverse is
//!   `O = atan2(R23, R13) + 90°`, `A = acos(R33) − 90°`, `T = atan2(R32, −R31)`.
//! * At A = ±90° the middle rotation is 0 or 180°, the two Z rotations share an
//!   axis and only O ∓ T is defined; VAL then prints T = 0 and puts everything
//!   into O, and so does [`Location::from_pose`].
//! * Listings print Cartesian values with 2 decimals (0.01 mm) and angles, of
//!   joints and of transformations, with 3 (0.001°).

use super::robot::Joints;
use super::transform::{Pose, rot_y, rot_z, rotation_matrix, trans};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Decimals the controller prints for X, Y, Z (mm).
pub const CARTESIAN_DECIMALS: usize = 2;
/// Decimals the controller prints for O, A, T and for joint angles (degrees).
pub const ANGLE_DECIMALS: usize = 3;

/// Below this value of sin(A + 90°) the decomposition treats A as exactly ±90°.
/// Collapsing there moves the rotation by less than 1e-8 rad, and above it the
/// atan2 of O and T is still conditioned to about 1e-8 rad: both far below the
/// 0.001° (1.7e-5 rad) the controller prints.
const GIMBAL_SIN: f64 = 1e-8;

/// Normalises an angle in degrees to (−180, 180], the range VAL prints O and T in.
pub fn normalize_deg(angle: f64) -> f64 {
    let r = angle.rem_euclid(360.0);
    if r > 180.0 { r - 360.0 } else { r }
}

/// Normalises an angle in radians to (−π, π].
pub fn normalize_rad(angle: f64) -> f64 {
    use std::f64::consts::{PI, TAU};
    let r = angle.rem_euclid(TAU);
    if r > PI { r - TAU } else { r }
}

/// Joint readings in degrees (as the controller prints them) to model joints in rad.
pub fn joints_from_deg(deg: &[f64; 6]) -> Joints {
    deg.map(f64::to_radians)
}

/// Model joints in rad to joint readings in degrees.
pub fn joints_to_deg(q: &Joints) -> [f64; 6] {
    q.map(f64::to_degrees)
}

/// A precision point: six joint readings in degrees, printed at the controller's
/// resolution (3 decimals).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JointsDeg(pub [f64; 6]);

impl JointsDeg {
    pub fn from_rad(q: &Joints) -> Self {
        JointsDeg(joints_to_deg(q))
    }

    pub fn to_rad(&self) -> Joints {
        joints_from_deg(&self.0)
    }

    /// The readings rounded to the printed 0.001°.
    pub fn rounded(&self) -> Self {
        JointsDeg(self.0.map(|v| round_to(v, ANGLE_DECIMALS)))
    }
}

impl fmt::Display for JointsDeg {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, v) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str(" ")?;
            }
            write!(f, "{:.*}", ANGLE_DECIMALS, fix_negative_zero(round_to(*v, ANGLE_DECIMALS)))?;
        }
        Ok(())
    }
}

/// A VAL II transformation location: X, Y, Z in mm, O, A, T in degrees.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Location {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub o: f64,
    pub a: f64,
    pub t: f64,
}

impl Location {
    pub const fn new(x: f64, y: f64, z: f64, o: f64, a: f64, t: f64) -> Self {
        Location { x, y, z, o, a, t }
    }

    /// The frame this location names: `Trans(x, y, z) · Rz(O − 90°) · Ry(A + 90°) · Rz(T)`.
    pub fn to_pose(&self) -> Pose {
        trans(self.x, self.y, self.z) * rot_z((self.o - 90.0).to_radians()) * rot_y((self.a + 90.0).to_radians()) * rot_z(self.t.to_radians())
    }

    /// The location VAL prints for a frame. O and T come out in (−180, 180], A in
    /// [−90, 90]; at A = ±90° T is 0 and O carries the whole defined angle.
    pub fn from_pose(pose: &Pose) -> Self {
        let p = pose.translation.vector;
        let r = rotation_matrix(pose);
        // nalgebra indexes from 0: R13 is r[(0, 2)].
        let cos_b = r[(2, 2)].clamp(-1.0, 1.0);
        let sin_b = (r[(0, 2)].powi(2) + r[(1, 2)].powi(2)).sqrt();
        let (o, a, t) = if sin_b > GIMBAL_SIN {
            let phi = r[(1, 2)].atan2(r[(0, 2)]);
            let psi = r[(2, 1)].atan2(-r[(2, 0)]);
            (phi.to_degrees() + 90.0, cos_b.acos().to_degrees() - 90.0, psi.to_degrees())
        } else if cos_b > 0.0 {
            // A = −90°: R = Rz(O − 90° + T), read off the upper-left block.
            let phi = r[(1, 0)].atan2(r[(0, 0)]);
            (phi.to_degrees() + 90.0, -90.0, 0.0)
        } else {
            // A = +90°: R = Rz(O − 90° − T) · Ry(180°) = [[−c, −s, 0], [−s, c, 0], [0, 0, −1]].
            let phi = (-r[(1, 0)]).atan2(-r[(0, 0)]);
            (phi.to_degrees() + 90.0, 90.0, 0.0)
        };
        Location { x: p.x, y: p.y, z: p.z, o: normalize_deg(o), a, t: normalize_deg(t) }
    }

    /// The location rounded to what the controller prints: 0.01 mm and 0.001°.
    pub fn rounded(&self) -> Self {
        let c = |v| round_to(v, CARTESIAN_DECIMALS);
        let g = |v| round_to(v, ANGLE_DECIMALS);
        Location { x: c(self.x), y: c(self.y), z: c(self.z), o: g(self.o), a: g(self.a), t: g(self.t) }
    }

    pub fn values(&self) -> [f64; 6] {
        [self.x, self.y, self.z, self.o, self.a, self.t]
    }

    pub fn from_values(v: [f64; 6]) -> Self {
        Location { x: v[0], y: v[1], z: v[2], o: v[3], a: v[4], t: v[5] }
    }
}

impl fmt::Display for Location {
    /// `X Y Z O A T` at the print resolution, separated by single spaces.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let r = self.rounded();
        write!(
            f,
            "{:.c$} {:.c$} {:.c$} {:.g$} {:.g$} {:.g$}",
            fix_negative_zero(r.x),
            fix_negative_zero(r.y),
            fix_negative_zero(r.z),
            fix_negative_zero(r.o),
            fix_negative_zero(r.a),
            fix_negative_zero(r.t),
            c = CARTESIAN_DECIMALS,
            g = ANGLE_DECIMALS
        )
    }
}

/// Rounds half away from zero to `decimals`, as a printed listing does.
pub fn round_to(v: f64, decimals: usize) -> f64 {
    let s = 10f64.powi(decimals as i32);
    (v * s).round() / s
}

/// "-0.000" reads as a sign error on a listing; print it as 0.
fn fix_negative_zero(v: f64) -> f64 {
    if v == 0.0 { 0.0 } else { v }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn rotation_gap(a: &Pose, b: &Pose) -> f64 {
        a.rotation.angle_to(&b.rotation)
    }

    /// O, A, T → R → O, A, T returns the same angles away from A = ±90°, over a grid
    /// that covers every quadrant of O and T and both signs of A.
    #[test]
    fn oat_round_trips_through_r() {
        for o in [-179.5, -120.0, -45.0, 0.0, 10.0, 90.0, 135.0, 180.0] {
            for a in [-89.0, -60.0, -1.0, 0.0, 30.0, 75.0, 89.5] {
                for t in [-170.0, -90.0, 0.0, 33.3, 120.0, 180.0] {
                    let loc = Location::new(12.0, -3.5, 700.0, o, a, t);
                    let back = Location::from_pose(&loc.to_pose());
                    let d = [back.o - o, back.a - a, back.t - t];
                    assert!(d.iter().all(|d| d.abs() < 1e-9), "{loc:?} came back as {back:?}");
                    assert!((back.x - 12.0).abs() + (back.y + 3.5).abs() + (back.z - 700.0).abs() < 1e-12);
                }
            }
        }
    }

    /// The reference page: "A = 90 points the tool straight down". The approach
    /// vector (the tool's z axis, column 3 of R) is then −z of the world.
    #[test]
    fn a_90_points_the_tool_down() {
        for o in [-150.0, 0.0, 90.0] {
            let r = Location::new(0.0, 0.0, 0.0, o, 90.0, 0.0).to_pose();
            assert!((r.rotation * Vector3::z() + Vector3::z()).norm() < 1e-15);
        }
        // And A = −90 points it straight up (the approach of READY, see the
        // inverse tests): the two ends of A's range.
        let up = Location::new(0.0, 0.0, 0.0, 20.0, -90.0, 0.0).to_pose();
        assert!((up.rotation * Vector3::z() - Vector3::z()).norm() < 1e-15);
    }

    /// At A = ±90° only O ∓ T is defined: VAL prints T = 0 and folds T into O, and
    /// the folded location names the same rotation.
    #[test]
    fn gimbal_lock_folds_t_into_o() {
        for (a, sign) in [(90.0, -1.0), (-90.0, 1.0)] {
            for (o, t) in [(30.0, 40.0), (-170.0, 25.0), (100.0, -120.0)] {
                let loc = Location::new(1.0, 2.0, 3.0, o, a, t);
                let back = Location::from_pose(&loc.to_pose());
                assert_eq!(back.t, 0.0, "{back:?}");
                assert_eq!(back.a, a);
                // O ∓ T is what survives: at A = 90 the product is Rz(O − T − 90)·Ry(180).
                let expected = normalize_deg(o + sign * t);
                assert!((normalize_deg(back.o - expected)).abs() < 1e-9, "{loc:?} → {back:?}, expected O = {expected}");
                assert!(rotation_gap(&back.to_pose(), &loc.to_pose()) < 1e-12);
            }
        }
    }

    /// O and T are printed in (−180, 180]: 180 stays 180, −180 becomes 180.
    #[test]
    fn angles_are_normalised() {
        assert_eq!(normalize_deg(-180.0), 180.0);
        assert_eq!(normalize_deg(180.0), 180.0);
        assert_eq!(normalize_deg(540.0), 180.0);
        assert!((normalize_deg(-190.0) - 170.0).abs() < 1e-12);
        let back = Location::from_pose(&Location::new(0.0, 0.0, 0.0, 450.0, 10.0, -200.0).to_pose());
        assert!((back.o - 90.0).abs() < 1e-9 && (back.t - 160.0).abs() < 1e-9, "{back:?}");
    }

    /// Print resolution: 2 decimals for X Y Z, 3 for angles; no "-0.000".
    #[test]
    fn prints_at_controller_resolution() {
        let loc = Location::new(604.1874, -56.1525, 0.0004, 42.99149, -0.0001, 51.2613);
        assert_eq!(loc.to_string(), "604.19 -56.15 0.00 42.991 0.000 51.261");
        let j = JointsDeg([0.0, -74.1454, 143.4651, 53.879, 54.867, -0.0004]);
        assert_eq!(j.to_string(), "0.000 -74.145 143.465 53.879 54.867 0.000");
        let q = j.to_rad();
        assert!((q[1] - (-74.1454f64).to_radians()).abs() < 1e-15);
        assert_eq!(JointsDeg::from_rad(&q).0[2], 143.4651f64.to_radians().to_degrees());
    }
}
