//! The measuring cube's pose from CMM touch points (thesis §4.4, Eq.
//! 4.26–4.32): the full pose of the end-effector from touch points on three
//! faces of a cube of side L carried by the robot, centred on its TOOL point
//! with faces perpendicular to the TOOL axes. The one implementation: a real
//! CMM session ([`super::cmm`]) and the simulated CMM (`sim::Cmm`) both use it.
//!
//! The face normals follow from three points each (Eq. 4.26–4.28), the centre
//! from the scalar equations `(r − p_c) · normal = L/2` in the least-squares
//! sense (Eq. 4.29–4.31), and together they give `T_a` (Eq. 4.32). The
//! measured normals are not exactly orthogonal; the rotation of `T_a` is their
//! nearest rotation (polar decomposition), which is what the orthogonality
//! condition below Eq. 4.28 asks for. [`cube_pose_from_faces`] takes three or
//! more points per face (a CMM session may hold more), the normals then fitted
//! by least squares. The pose error against a nominal pose is
//! [`crate::kinematics::pose_error`] (Eq. 4.33–4.42).

use crate::kinematics::Pose;
use crate::kinematics::transform::rotation_from_matrix;
use nalgebra::{Dyn, Matrix3, OMatrix, U3, Vector3};

/// Touch points that do not give a cube's pose.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("CMM: {why}")]
pub struct CubeFitError {
    pub why: String,
}

/// Three touch points on each of the three faces, ordered so that Eq. 4.26–4.28
/// give outward normals.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CubeTouches {
    pub n: [Vector3<f64>; 3],
    pub s: [Vector3<f64>; 3],
    pub o: [Vector3<f64>; 3],
}

/// Eq. 4.26–4.28: the unit normal of a face from three touch points.
fn face_normal(r: &[Vector3<f64>; 3]) -> Result<Vector3<f64>, CubeFitError> {
    let c = (r[2] - r[1]).cross(&(r[1] - r[0]));
    let norm = c.norm();
    if !(norm > 1e-9) {
        return Err(CubeFitError { why: "three touch points of a face are collinear".into() });
    }
    Ok(c / norm)
}

/// Eq. 4.26–4.32: the cube's pose from its touch points.
pub fn cube_pose(t: &CubeTouches, side_mm: f64) -> Result<Pose, CubeFitError> {
    cube_pose_from_faces([&t.n, &t.s, &t.o], side_mm)
}

/// The unit normal of a face from three or more touch points: Eq. 4.26–4.28 for
/// three; for more, the normal of the least-squares plane through them (the
/// singular vector of the centred points with the smallest singular value),
/// turned to agree with Eq. 4.26 on the first three, so that the order of the
/// touches still says which way is out.
fn face_normal_ls(r: &[Vector3<f64>]) -> Result<Vector3<f64>, CubeFitError> {
    if r.len() < 3 {
        return Err(CubeFitError { why: format!("a face needs at least three touch points, got {}", r.len()) });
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
pub fn cube_pose_from_faces(faces: [&[Vector3<f64>]; 3], side_mm: f64) -> Result<Pose, CubeFitError> {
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
        .map_err(|e| CubeFitError { why: format!("centre equations: {e}") })?;
    // The nearest rotation to [n s o]: U Vᵀ of its SVD (with det +1).
    let m = Matrix3::from_columns(&normals);
    let svd = m.svd(true, true);
    let (u, vt) = (svd.u.ok_or_else(|| CubeFitError { why: "SVD failed".into() })?, svd.v_t.ok_or_else(|| CubeFitError { why: "SVD failed".into() })?);
    let rot = u * vt;
    if rot.determinant() < 0.0 {
        return Err(CubeFitError { why: "face normals form a left-handed frame: touch points out of order".into() });
    }
    Ok(Pose::from_parts(Vector3::new(p[0], p[1], p[2]).into(), rotation_from_matrix(&rot)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn collinear_touches_are_an_error() {
        let p = Vector3::new(1.0, 2.0, 3.0);
        let t = CubeTouches { n: [p, p * 2.0, p * 3.0], s: [p; 3], o: [p; 3] };
        assert!(cube_pose(&t, 50.0).unwrap_err().to_string().contains("collinear"));
        let e = cube_pose_from_faces([&[p, p * 2.0], &[p; 3], &[p; 3]], 50.0).unwrap_err();
        assert_eq!(e.to_string(), "CMM: a face needs at least three touch points, got 2");
    }
}
