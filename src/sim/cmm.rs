//! The simulated CMM with a measuring cube (thesis §4.4): the CMM touches three
//! points on each of the +x (n), +y (s) and +z (o) faces of a cube of side L
//! the robot carries, centred on its TOOL point with faces perpendicular to the
//! TOOL axes, each coordinate off by up to its accuracy (§4.4: 4 µm). The pose
//! is rebuilt from the touches by the identifier's cube fit (Eq. 4.26–4.32,
//! [`crate::identify::cube`]), the one a real CMM session uses.

use super::SimError;
use crate::identify::cube::{CubeTouches, cube_pose};
use crate::kinematics::Pose;
use nalgebra::Vector3;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// The measuring cube.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MeasuringCube {
    pub side_mm: f64,
}

/// The CMM.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Cmm {
    /// Largest error of each coordinate of a touch point, mm (§4.4: 0.004).
    pub accuracy_mm: f64,
}

impl Default for Cmm {
    fn default() -> Self {
        Cmm { accuracy_mm: 0.004 }
    }
}

impl Cmm {
    /// Touches the cube at its true pose `cube` (the robot's true TOOL frame).
    pub fn touch(&self, cube: &MeasuringCube, pose: &Pose, rng: &mut impl Rng) -> CubeTouches {
        let r = pose.rotation.to_rotation_matrix().into_inner();
        let (ex, ey, ez) = (r.column(0).into_owned(), r.column(1).into_owned(), r.column(2).into_owned());
        let half = cube.side_mm / 2.0;
        let d = cube.side_mm / 3.0;
        let c = pose.translation.vector;
        let mut noise = || {
            let a = self.accuracy_mm;
            if a > 0.0 { Vector3::new(rng.random_range(-a..=a), rng.random_range(-a..=a), rng.random_range(-a..=a)) } else { Vector3::zeros() }
        };
        // With in-face axes f, g and f × g = e, the points 0, d·g, d·g + d·f give
        // (r3 − r2) × (r2 − r1) = d² e: the outward normal of Eq. 4.26.
        let mut face = |e: Vector3<f64>, f: Vector3<f64>, g: Vector3<f64>| {
            let base = c + e * half - (f + g) * (d / 2.0);
            [base + noise(), base + g * d + noise(), base + (g + f) * d + noise()]
        };
        CubeTouches { n: face(ex, ey, ez), s: face(ey, ez, ex), o: face(ez, ex, ey) }
    }

    /// Touches and reconstructs: the CMM's measurement of the cube's pose.
    pub fn measure(&self, cube: &MeasuringCube, pose: &Pose, rng: &mut impl Rng) -> Result<Pose, SimError> {
        cube_pose(&self.touch(cube, pose, rng), cube.side_mm).map_err(|e| SimError::Cmm { why: e.why })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::pose_error;
    use crate::kinematics::transform::{rot_x, rot_y, rot_z, trans};
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    /// A perfect CMM recovers the pose exactly; a 4 µm one to within the errors its
    /// touch points allow. Each point is off by at most 4√3 ≈ 6.9 µm, and a
    /// normal is made from points d = L/3 = 16.7 mm apart, so it tilts by at most
    /// about 2 · 6.9 µm / 16.7 mm ≈ 8.3e-4 rad; the centre, from nine planes, moves
    /// by at most a few of those 6.9 µm.
    #[test]
    fn cube_pose_recovers_the_true_pose() {
        let cube = MeasuringCube { side_mm: 50.0 };
        let pose = trans(-400.0, 120.0, -200.0) * rot_z(0.7) * rot_y(-1.1) * rot_x(0.3);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let exact = Cmm { accuracy_mm: 0.0 }.measure(&cube, &pose, &mut rng).unwrap();
        let e = pose_error(&exact, &pose);
        assert!(e.norm() < 1e-9, "{e}");
        let mut worst = [0.0f64; 2];
        for _ in 0..100 {
            let m = Cmm::default().measure(&cube, &pose, &mut rng).unwrap();
            let e = pose_error(&m, &pose);
            worst[0] = worst[0].max(e.fixed_rows::<3>(0).norm());
            worst[1] = worst[1].max(e.fixed_rows::<3>(3).norm());
        }
        assert!(worst[0] < 0.015 && worst[1] < 8.3e-4, "{worst:?}");
        assert!(worst[0] > 0.0 && worst[1] > 0.0);
    }
}
