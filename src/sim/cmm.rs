//! The simulated CMM with a measuring cube (thesis §4.4, Eq. 4.26–4.32): the
//! full pose of the end-effector from touch points on three faces of a cube of
//! side L carried by the robot, centred on its TOOL point with faces
//! perpendicular to the TOOL axes.
//!
//! The CMM touches three points on each of the cube's +x (n), +y (s) and +z (o)
//! faces, each coordinate off by up to its accuracy (§4.4: 4 µm). The face
//! normals follow from three points each (Eq. 4.26–4.28), the centre from the
//! nine scalar equations `(r − p_c) · normal = L/2` in the least-squares sense
//! (Eq. 4.29–4.31), and together they give `T_a` (Eq. 4.32). The measured normals
//! are not exactly orthogonal; the rotation of `T_a` is their nearest rotation
//! (polar decomposition), which is what the orthogonality condition below
//! Eq. 4.28 asks for. The pose error against a nominal pose is
//! [`crate::kinematics::pose_error`] (Eq. 4.33–4.42). [`cube_pose_from_faces`]
//! takes three or more points per face (a CMM session may hold more), the
//! normals then fitted by least squares.

use super::SimError;
use crate::kinematics::Pose;
use crate::kinematics::transform::rotation_from_matrix;
use nalgebra::{Dyn, Matrix3, OMatrix, U3, Vector3};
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

/// Three touch points on each of the three faces, ordered so that Eq. 4.26–4.28
/// give outward normals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CubeTouches {
    pub n: [Vector3<f64>; 3],
    pub s: [Vector3<f64>; 3],
    pub o: [Vector3<f64>; 3],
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
        cube_pose(&self.touch(cube, pose, rng), cube.side_mm)
    }
}

/// Eq. 4.26–4.28: the unit normal of a face from three touch points.
fn face_normal(r: &[Vector3<f64>; 3]) -> Result<Vector3<f64>, SimError> {
    let c = (r[2] - r[1]).cross(&(r[1] - r[0]));
    let norm = c.norm();
    if !(norm > 1e-9) {
        return Err(SimError::Cmm { why: "three touch points of a face are collinear".into() });
    }
    Ok(c / norm)
}

/// Eq. 4.26–4.32: the cube's pose from its touch points.
pub fn cube_pose(t: &CubeTouches, side_mm: f64) -> Result<Pose, SimError> {
    cube_pose_from_faces([&t.n, &t.s, &t.o], side_mm)
}

/// The unit normal of a face from three or more touch points: Eq. 4.26–4.28 for
/// three; for more, the normal of the least-squares plane through them (the
/// singular vector of the centred points with the smallest singular value),
/// turned to agree with Eq. 4.26 on the first three, so that the order of the
/// touches still says which way is out.
fn face_normal_ls(r: &[Vector3<f64>]) -> Result<Vector3<f64>, SimError> {
    if r.len() < 3 {
        return Err(SimError::Cmm { why: format!("a face needs at least three touch points, got {}", r.len()) });
    }
    let first = face_normal(&[r[0], r[1], r[2]])?;
    if r.len() == 3 {
        return Ok(first);
    }
    let c = r.iter().sum::<Vector3<f64>>() / r.len() as f64;
    let mut scatter = Matrix3::zeros();
    for p in r {
        scatter += (p - c) * (p - c).transpose();
    }
    let eig = scatter.symmetric_eigen();
    let n: Vector3<f64> = eig.eigenvectors.column(eig.eigenvalues.imin()).into_owned();
    Ok(if n.dot(&first) < 0.0 { -n } else { n })
}

/// Eq. 4.26–4.32 with any number (three or more) of touch points on each of the
/// n, s and o faces: normals by [`face_normal_ls`], the centre from all the
/// scalar equations of Eq. 4.29–4.31 in the least-squares sense, the rotation
/// the nearest to `[n s o]`.
pub fn cube_pose_from_faces(faces: [&[Vector3<f64>]; 3], side_mm: f64) -> Result<Pose, SimError> {
    let normals = [face_normal_ls(faces[0])?, face_normal_ls(faces[1])?, face_normal_ls(faces[2])?];
    // Eq. 4.29–4.31: normal · p_c = normal · r − L/2, one row per touch point.
    let rows: usize = faces.iter().map(|f| f.len()).sum();
    let mut a = OMatrix::<f64, Dyn, U3>::zeros(rows);
    let mut b = nalgebra::DVector::zeros(rows);
    let mut row = 0;
    for (normal, pts) in normals.iter().zip(faces) {
        for r in pts {
            a.set_row(row, &normal.transpose());
            b[row] = normal.dot(r) - 0.5 * side_mm;
            row += 1;
        }
    }
    let p = a
        .svd(true, true)
        .solve(&b, 1e-12)
        .map_err(|e| SimError::Cmm { why: format!("centre equations: {e}") })?;
    // The nearest rotation to [n s o]: U Vᵀ of its SVD (with det +1).
    let m = Matrix3::from_columns(&normals);
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u.ok_or_else(|| SimError::Cmm { why: "SVD failed".into() })?, svd.v_t.ok_or_else(|| SimError::Cmm { why: "SVD failed".into() })?);
    let rot = u * vt;
    if rot.determinant() < 0.0 {
        return Err(SimError::Cmm { why: "face normals form a left-handed frame: touch points out of order".into() });
    }
    Ok(Pose::from_parts(Vector3::new(p[0], p[1], p[2]).into(), rotation_from_matrix(&rot)))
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

    #[test]
    fn collinear_touches_are_an_error() {
        let p = Vector3::new(1.0, 2.0, 3.0);
        let t = CubeTouches { n: [p, p * 2.0, p * 3.0], s: [p; 3], o: [p; 3] };
        assert!(cube_pose(&t, 50.0).unwrap_err().to_string().contains("collinear"));
    }
}
