//! Path compensation along the spiral of thesis Eq. 7.22–7.27 (§7.3.3): task
//! points every 25 ms for 0 ≤ t < 5 s, compensated one by one in one arm
//! configuration, the thesis's RIGHT, ABOVE, UP.
//!
//! **Frame and limits.** Eq. 7.26 is read in D-H frame 0 of the standard model
//! (Table 4.1, whose world frame it is; §4.5). There the thesis's spiral needs
//! J5 of 140–160° in RIGHT, ABOVE, UP, beyond the PUMA 560's ±100°, and no
//! configuration keeps the whole path inside the limits (nor with the cell
//! offset of Eq. 4.47, nor with other column orders); the thesis's study is a
//! simulation of the model and names no limits. The path is therefore solved
//! with [`JointLimits::NONE`]; it is a study of the compensator, not a program
//! for the arm.

use super::{CompensationReport, RnnCompOptions, Stop, Task, rnn};
use crate::kinematics::{Configuration, IkError, JointLimits, Joints, Pose, Robot, inverse};
use nalgebra::{Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use std::f64::consts::{FRAC_PI_4, PI};

/// The controller cycle of the path (s), §7.3.3.
pub const CYCLE_S: f64 = 0.025;
/// The path's duration (s), Eq. 7.27.
pub const DURATION_S: f64 = 5.0;

/// Eq. 7.22–7.27: the spiral's pose at time `t` (s), positions in mm (the
/// thesis prints cm). The frame's columns are n, s = o × n and o (the approach,
/// z column), as the thesis's `s = o × n` makes them right-handed.
pub fn spiral_pose(t: f64) -> Pose {
    let phi = FRAC_PI_4 * t; // Eq. 7.27
    let n = Vector3::new(-phi.sin(), phi.cos(), 0.0); // Eq. 7.23
    let c = FRAC_PI_4.cos();
    let o = Vector3::new(c * phi.cos(), c * phi.sin(), FRAC_PI_4.sin()); // Eq. 7.24
    let s = o.cross(&n); // Eq. 7.25
    let p_cm = Vector3::new(-45.0 + 20.0 * phi.sin(), 4.5 + 20.0 * phi.cos(), -26.0 + 5.0 * PI * t); // Eq. 7.26
    let r = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[n, s, o]));
    Pose::from_parts(Translation3::from(p_cm * 10.0), UnitQuaternion::from_rotation_matrix(&r))
}

/// The task times: every [`CYCLE_S`] in `[0, DURATION_S)`.
pub fn task_times() -> Vec<f64> {
    let n = (DURATION_S / CYCLE_S).round() as usize;
    (0..n).map(|k| k as f64 * CYCLE_S).collect()
}

/// The thesis's arm configuration for the path.
pub const PATH_CONFIGURATION: Configuration = Configuration::new(crate::kinematics::Arm::Right, crate::kinematics::Elbow::Above, crate::kinematics::Wrist::Up);

/// One compensated task point.
#[derive(Debug, Clone)]
pub struct PathPoint {
    pub time: f64,
    pub q_nominal: Joints,
    pub report: CompensationReport,
}

/// Compensates every task point of the spiral: nominal joints by the closed
/// form (Appendix 2) of `nominal` in [`PATH_CONFIGURATION`], then the RNN.
pub fn compensate_path(nominal: &Robot, calibrated: &Robot, opts: &RnnCompOptions, stop: &Stop) -> Result<Vec<PathPoint>, (f64, IkError)> {
    task_times()
        .into_iter()
        .map(|time| {
            let target = spiral_pose(time);
            let q_nominal = inverse(nominal, &target, PATH_CONFIGURATION, &JointLimits::NONE).map_err(|e| (time, e))?;
            let task = Task { nominal, calibrated, target: &target, q_nominal: &q_nominal };
            Ok(PathPoint { time, q_nominal, report: rnn(&task, opts, stop) })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eq. 7.25 makes n, s, o right-handed; the start point is Eq. 7.26 at t = 0.
    #[test]
    fn spiral_frame_is_a_rotation() {
        for t in [0.0, 1.3, 4.975] {
            let p = spiral_pose(t);
            let m = p.rotation.to_rotation_matrix().into_inner();
            assert!((m.transpose() * m - Matrix3::identity()).norm() < 1e-12);
            assert!((m.determinant() - 1.0).abs() < 1e-12);
        }
        assert!((spiral_pose(0.0).translation.vector - Vector3::new(-450.0, 245.0, -260.0)).norm() < 1e-9);
        assert_eq!(task_times().len(), 200);
    }
}
