//! The full-pose error model of thesis §4.3: `e(Δρ) = Δx⁰ − J Δρ` (Eq. 4.10) over
//! M measured poses, each 6-vector `[dp; δ]` weighted by `Q^{1/2}` with the
//! weight matrix Q of Eq. 4.3 (Table 4.7 uses diag(1, 1, 1, 20, 20, 20)).
//!
//! In the `H Δρ + ΔX = 0` form the solvers share: `ΔX = −Q^{1/2} Δx⁰` with
//! `Δx⁰ = pose_error(measured, model)` (Eq. 4.33–4.42) and `H = Q^{1/2} J`.

use super::solve::{ErrorModel, LinearSystem};
use crate::kinematics::{Joints, ParamSet, Pose, Robot, pose_error};

/// Measured poses with the joints they were measured at.
#[derive(Debug, Clone)]
pub struct FullPoseProblem {
    pub set: ParamSet,
    pub measurements: Vec<(Joints, Pose)>,
    /// Diagonal of Q (Eq. 4.3): three position then three orientation weights.
    pub weights: [f64; 6],
}

impl FullPoseProblem {
    /// Table 4.7's weights: orientation counted 20 times a position component.
    pub const TABLE_4_7_WEIGHTS: [f64; 6] = [1.0, 1.0, 1.0, 20.0, 20.0, 20.0];

    pub fn new(set: ParamSet, measurements: Vec<(Joints, Pose)>, weights: [f64; 6]) -> Self {
        FullPoseProblem { set, measurements, weights }
    }
}

impl ErrorModel for FullPoseProblem {
    fn parameters(&self) -> &ParamSet {
        &self.set
    }

    fn linearise(&self, robot: &Robot) -> LinearSystem {
        let n = self.set.len();
        let m = self.measurements.len();
        let chain = robot.chain();
        let columns = chain.columns(&self.set).expect("set checked against the robot");
        let mut sys = LinearSystem::default();
        sys.reset(6 * m, n, m);
        let w = self.weights.map(f64::sqrt);
        for (k, (q, measured)) in self.measurements.iter().enumerate() {
            let f = chain.frames(q);
            let e = pose_error(measured, &f.tool.to_pose());
            for r in 0..6 {
                sys.dx[6 * k + r] = -w[r] * e[r];
            }
            for (c, col) in columns.iter().enumerate() {
                let j = f.column(*col);
                for r in 0..6 {
                    sys.h[(6 * k + r, c)] = j[r] * w[r];
                }
            }
            sys.set_tip(k, f.tip(), columns.iter().map(|c| f.position_column(*c)));
        }
        sys
    }

    fn name(&self) -> String {
        "full-pose".into()
    }
}
