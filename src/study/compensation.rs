//! The thesis's compensation studies (§7.3.3–7.3.4) of [`crate::compensate`]:
//! the calibrated model of Table 4.2 and the near-singular posture
//! θ = [90, −90, 45, 45, θ5, 0]° with the tables at θ5 = −1° (Tables 7.3–7.5)
//! beside Newton–Raphson.

use crate::compensate::{CompensationReport, RnnCompOptions, Stop, Task, newton_raphson, rnn};
use crate::kinematics::presets::puma560_standard;
use crate::kinematics::{LinkParam, ParamId, ParamSet, ParamVector, Robot};

/// Table 4.2: the identified errors Δa, Δd (mm), Δα, Δθ (rad) of links 1–6 of the
/// standard D-H model (Table 4.1), in the order of [`ParamSet::full_pose_standard`].
pub fn table_4_2_errors() -> ParamVector {
    #[rustfmt::skip]
    let rows: [[f64; 4]; 6] = [
        [-0.478, -0.301, -0.0003,  0.0009],
        [-0.023,  0.909, -0.0068, -0.0025],
        [ 0.719,  0.909,  0.0143,  0.0004],
        [-0.222, -2.026, -0.0107,  0.0167],
        [ 0.204, -3.400, -0.0187,  0.0053],
        [ 0.064, -0.041, -0.0067,  0.0132],
    ];
    let set = ParamSet::full_pose_standard();
    let values = set
        .iter()
        .map(|id| match id {
            ParamId::Link { link, param } => {
                let col = match param {
                    LinkParam::A => 0,
                    LinkParam::D => 1,
                    LinkParam::Alpha => 2,
                    LinkParam::Theta => 3,
                    LinkParam::Beta => unreachable!("not in the standard set"),
                };
                rows[link as usize - 1][col]
            }
            ParamId::Tool(_) => unreachable!("not in the standard set"),
        })
        .collect();
    ParamVector::new(set, values)
}

/// The nominal model (Table 4.1) and the calibrated one (Table 4.1 + Table 4.2).
pub fn thesis_models() -> (Robot, Robot) {
    let nominal = puma560_standard();
    let calibrated = nominal.perturbed(&table_4_2_errors()).expect("standard set on the standard model");
    (nominal, calibrated)
}

/// The posture of §7.3.4: [90, −90, 45, 45, θ5, 0]° (rad).
pub fn singular_posture(theta5_deg: f64) -> [f64; 6] {
    [90.0, -90.0, 45.0, 45.0, theta5_deg, 0.0].map(f64::to_radians)
}

/// One point of the singular study: the target is the nominal pose at the
/// posture, the nominal joints the posture itself.
#[derive(Debug, Clone)]
pub struct SingularPoint {
    pub theta5_deg: f64,
    pub rnn: CompensationReport,
    pub newton: CompensationReport,
}

/// Compensates at `[90, −90, 45, 45, θ5, 0]°` with both algorithms, `stop` for
/// each (the thesis's figures use one iteration).
pub fn singular_point(nominal: &Robot, calibrated: &Robot, theta5_deg: f64, opts: &RnnCompOptions, stop: &Stop) -> SingularPoint {
    let q = singular_posture(theta5_deg);
    let target = nominal.fk(&q);
    let task = Task { nominal, calibrated, target: &target, q_nominal: &q };
    SingularPoint { theta5_deg, rnn: rnn(&task, opts, stop), newton: newton_raphson(&task, stop) }
}

/// The sweep of Figures 7.8–7.10: θ5 from −45° to 45° in `step_deg`.
pub fn singular_sweep(opts: &RnnCompOptions, stop: &Stop, step_deg: f64) -> Vec<SingularPoint> {
    let (nominal, calibrated) = thesis_models();
    let n = (90.0 / step_deg).round() as usize;
    (0..=n).map(|k| singular_point(&nominal, &calibrated, -45.0 + k as f64 * step_deg, opts, stop)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compensate::{Residual, Termination, network_jacobian};

    const ONE: Stop = Stop { max_iterations: 1, tol_mm: 0.0, tol_rad: 0.0, resolution_rad: 0.0 };

    fn at_minus_one(lambda: f64, mu: f64) -> SingularPoint {
        let (nominal, calibrated) = thesis_models();
        singular_point(&nominal, &calibrated, -1.0, &RnnCompOptions::scalar(lambda, mu), &ONE)
    }

    fn deg(c: &[f64; 6]) -> [f64; 6] {
        c.map(f64::to_degrees)
    }

    /// Footnote 10: "The condition number of the compensation Jacobian at this
    /// configuration is up to 1.058 × 10⁴" — true of the ordinary Jacobian in cm
    /// and rad (1.0582e4); in mm it would be 1.06e5, in m 457.
    #[test]
    fn units_match_footnote_10() {
        let (nominal, _) = thesis_models();
        let sv = network_jacobian(&nominal, &singular_posture(-1.0)).singular_values();
        let cond = sv.max() / sv.min();
        assert!((cond / 1.058e4 - 1.0).abs() < 0.005, "{cond}");
    }

    /// Tables 7.3–7.5, "Before Correction": 3.4065 mm, 2.3643°. The model here
    /// gives 3.419 mm, 2.302° (Table 4.2 is printed to 3–4 digits).
    #[test]
    fn before_correction_matches_the_tables() {
        let (nominal, calibrated) = thesis_models();
        let q = singular_posture(-1.0);
        let r = Residual::between(&nominal.fk(&q), &calibrated.fk(&q));
        assert!((r.position_mm / 3.4065 - 1.0).abs() < 0.01, "{r:?}");
        assert!((r.orientation_rad.to_degrees() / 2.3643 - 1.0).abs() < 0.03, "{r:?}");
    }

    /// Table 7.3 (η = 10): λ has no effect, the corrections are small (all
    /// below 0.25° in the table) and the position error is only about halved
    /// (3.41 → 1.82 mm): the network has not settled in the window.
    #[test]
    fn table_7_3_slow_network_small_corrections() {
        let runs: Vec<_> = [0.1, 0.01, 0.0].map(|l| at_minus_one(l, 10.0)).into();
        for p in &runs {
            let r = p.rnn.residual();
            assert!(r.position_mm > 1.0 && r.position_mm < 0.6 * p.rnn.initial().position_mm, "{r:?}");
            assert!(p.rnn.max_correction().to_degrees() < 0.3, "{:?}", deg(&p.rnn.correction));
            for (a, b) in p.rnn.correction.iter().zip(&runs[2].rnn.correction) {
                assert!((a - b).abs().to_degrees() < 1e-3);
            }
        }
    }

    /// Table 7.4 (η = 10⁶): position down to ~0.04 mm, λ has a minor effect and
    /// the corrections stay below 2° (table: ≤ 1.49°) even with λ = 0.
    #[test]
    fn table_7_4_small_corrections_without_regulation() {
        for l in [0.1, 0.01, 0.0] {
            let p = at_minus_one(l, 1e6);
            assert!(p.rnn.residual().position_mm < 0.1, "λ {l}: {:?}", p.rnn.residual());
            assert!(p.rnn.max_correction().to_degrees() < 2.0, "λ {l}: {:?}", deg(&p.rnn.correction));
        }
    }

    /// Table 7.5 (η = 10⁸): with λ = 0 joints 4 and 6 swing by tens of degrees
    /// in opposite directions (table: −64.8°, +65.8°) so that their sum, the
    /// motion about the common axis, stays small; λ = 0.01 suppresses it (table:
    /// ≤ 1.86°) and λ = 0.1 changes little more.
    #[test]
    fn table_7_5_regulation_suppresses_the_wrist_swing() {
        let free = at_minus_one(0.0, 1e8);
        let [_, _, _, d4, _, d6] = deg(&free.rnn.correction);
        assert!(d4.abs() > 30.0 && d6.abs() > 30.0 && d4.signum() != d6.signum(), "{d4} {d6}");
        assert!((d4 + d6).abs() < 2.0, "{d4} {d6}");
        let damped = at_minus_one(0.01, 1e8);
        assert!(damped.rnn.max_correction().to_degrees() < 2.0, "{:?}", deg(&damped.rnn.correction));
        let more = at_minus_one(0.1, 1e8);
        assert!(more.rnn.max_correction().to_degrees() < 2.0);
        let (a, b) = (damped.rnn.residual().position_mm, more.rnn.residual().position_mm);
        assert!(a < 0.1 && b < 0.1, "{a} {b}");
    }

    /// Figures 7.8–7.10: one iteration over θ5 ∈ [−45°, 45°]. Newton–Raphson's
    /// corrections blow up near θ5 = 0 (or it cannot invert J at 0), while away
    /// from it they stay below 10° (3.3° at ±45°), growing as 1 / sin θ5; the RNN with the path settings
    /// (μ = 10, λ = 0) stays small everywhere.
    #[test]
    fn newton_raphson_blows_up_near_the_wrist_singularity() {
        let sweep = singular_sweep(&RnnCompOptions::default(), &ONE, 1.0);
        assert_eq!(sweep.len(), 91);
        for p in &sweep {
            let nr = p.newton.max_correction().to_degrees();
            assert!(p.rnn.max_correction().to_degrees() < 0.5, "θ5 {}: {:?}", p.theta5_deg, deg(&p.rnn.correction));
            if p.theta5_deg.abs() >= 20.0 {
                assert!(nr < 10.0, "θ5 {}: N-R {nr}", p.theta5_deg);
            }
            if p.theta5_deg.abs() <= 1.0 {
                assert!(nr > 30.0 || p.newton.termination == Termination::SingularJacobian, "θ5 {}: N-R {nr}", p.theta5_deg);
            }
        }
    }

    /// Table 4.2's errors enter as ρ⁰ + Δρ (the identifier's convention). The
    /// thesis's corrections have the opposite signs to the ones found here,
    /// with the same magnitudes (λ = 0.1, η = 10⁶: 0.4468, 0.3518, −0.6458,
    /// 0.4376, 0.2013, 0.6942° in Table 7.5, whose Δθ2 Table 7.4 misprints as
    /// 0.1518): the table's errors read as ρ⁰ − Δρ reproduce them to 0.02°.
    #[test]
    fn thesis_signs_follow_from_the_opposite_error_convention() {
        let (nominal, _) = thesis_models();
        let e = table_4_2_errors();
        let flipped = nominal.perturbed(&ParamVector::new(e.set.clone(), e.values.iter().map(|v| -v).collect())).expect("standard set");
        let p = singular_point(&nominal, &flipped, -1.0, &RnnCompOptions::scalar(0.1, 1e6), &ONE);
        let thesis = [0.4468, 0.3518, -0.6458, 0.4376, 0.2013, 0.6942];
        for (got, want) in deg(&p.rnn.correction).iter().zip(thesis) {
            assert!((got - want).abs() < 0.02, "{:?}", deg(&p.rnn.correction));
        }
    }
}
