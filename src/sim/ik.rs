//! A numerical inverse for the simulation: Newton's method on the ordinary
//! Jacobian (Appendix 3), started from the current joints, so that it finds the
//! solution on the arm's current configuration nearest to where it is — which is
//! what a controller does for a small `MOVE`/`MOVES` step. It also polishes any
//! approximate solution to rounding level, for any chain (true or nominal).

use crate::kinematics::{Joints, Pose, Robot, pose_error};
use nalgebra::{Matrix6, Vector6};

/// Newton did not reach the pose: unreachable from here, or through a singularity.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("no inverse solution near the current joints: {remaining_mm:.3} mm / {remaining_rad:.2e} rad left after {iterations} iterations")]
pub struct NoSolution {
    pub remaining_mm: f64,
    pub remaining_rad: f64,
    pub iterations: usize,
}

/// Joints putting `robot`'s TOOL frame at `target`, found from `start`.
pub fn newton_inverse(robot: &Robot, target: &Pose, start: &Joints) -> Result<Joints, NoSolution> {
    let mut q = *start;
    let mut e = pose_error(target, &robot.fk(&q));
    for it in 0..100 {
        let (dp, dr) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
        if dp < 1e-9 && dr < 1e-12 {
            return Ok(q);
        }
        let j = robot.jacobian(&q);
        // Damped least squares: stays bounded near a singularity, exact away from it.
        let lambda2 = 1e-6;
        let jt = j.transpose();
        let Some(inv) = (jt * j + Matrix6::identity() * lambda2).try_inverse() else {
            return Err(NoSolution { remaining_mm: dp, remaining_rad: dr, iterations: it });
        };
        let mut step: Vector6<f64> = inv * jt * e;
        // Long steps overshoot on a curved manifold; 0.2 rad at a time is safe.
        let big = step.amax();
        if big > 0.2 {
            step *= 0.2 / big;
        }
        for i in 0..6 {
            q[i] += step[i];
        }
        e = pose_error(target, &robot.fk(&q));
    }
    Err(NoSolution { remaining_mm: e.fixed_rows::<3>(0).norm(), remaining_rad: e.fixed_rows::<3>(3).norm(), iterations: 100 })
}
