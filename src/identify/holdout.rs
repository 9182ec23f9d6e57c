//! The held-out check of a calibration, without external truth: each held-out
//! touch's signed distance from its plane as the calibration touches place it,
//! by the nominal and by the identified model (thesis Table 5.7; every touch's
//! for Figures 5.4, 5.7 and 5.8), and the verdict on them against the robot's
//! repeatability and the user's pass threshold. The identifier computes these;
//! the report lays them out.

use super::PlaneModel;
use super::planes::holdout_deviations;
use super::table::Stats;
use crate::kinematics::Robot;
use crate::touch::TouchSet;
use serde::{Deserialize, Serialize};
use std::collections::HashSet;

/// One plane's held-out statistics (a column pair of Table 5.7), mm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaneRow {
    pub plane: String,
    pub before: Stats,
    pub after: Stats,
}

/// One touch with its deviation from its plane before and after (Figures 5.4,
/// 5.7, 5.8).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TouchPoint {
    pub index: u64,
    pub plane: String,
    /// Held out for testing (otherwise it calibrated).
    pub test: bool,
    /// The ball centre by the nominal model, base coordinates, mm.
    pub nominal_mm: [f64; 3],
    /// Signed distance from the plane the calibration touches place, mm,
    /// by the nominal and by the identified model.
    pub before_mm: f64,
    pub after_mm: f64,
}

/// The held-out deviations of one identification.
#[derive(Debug, Clone, PartialEq)]
pub struct HeldOut {
    /// Per plane with held-out touches, in declaration order.
    pub planes: Vec<PlaneRow>,
    /// Every held-out deviation, plane by plane: nominal model, identified model.
    pub before_mm: Vec<f64>,
    pub after_mm: Vec<f64>,
    /// Every touch, calibration and held out, plane by plane.
    pub touches: Vec<TouchPoint>,
}

impl HeldOut {
    /// The deviations of `test`'s touches (and, for the figures, of every
    /// touch) from the planes `calibration`'s touches place under `nominal` and
    /// under `identified`, with the plane treatment of `model`.
    pub fn measure(nominal: &Robot, identified: &Robot, calibration: &TouchSet, test: &TouchSet, model: PlaneModel) -> HeldOut {
        let before = holdout_deviations(nominal, calibration, test, model);
        let after = holdout_deviations(identified, calibration, test, model);
        let planes = before.iter().zip(&after).map(|((n, b), (_, a))| PlaneRow { plane: n.clone(), before: Stats::of(b), after: Stats::of(a) }).collect();
        let before_mm = before.iter().flat_map(|(_, v)| v.iter().copied()).collect();
        let after_mm = after.iter().flat_map(|(_, v)| v.iter().copied()).collect();
        HeldOut { planes, before_mm, after_mm, touches: touch_points(nominal, identified, calibration, test, model) }
    }

    /// The verdict: the largest held-out deviation after calibration against
    /// `pass_mm`, with a converged solve.
    pub fn verdict(&self, converged: bool, repeatability_mm: f64, pass_mm: f64) -> Verdict {
        verdict(&self.before_mm, &self.after_mm, converged, repeatability_mm, pass_mm)
    }
}

fn touch_points(nominal: &Robot, identified: &Robot, calibration: &TouchSet, test: &TouchSet, model: PlaneModel) -> Vec<TouchPoint> {
    let all = calibration.with_touches(calibration.touches.iter().chain(&test.touches).cloned().collect());
    let test_index: HashSet<u64> = test.touches.iter().map(|t| t.index).collect();
    let before = holdout_deviations(nominal, calibration, &all, model);
    let after = holdout_deviations(identified, calibration, &all, model);
    let mut out = Vec::new();
    for ((plane, b), (_, a)) in before.iter().zip(&after) {
        for ((t, db), da) in all.on_plane(plane).zip(b).zip(a) {
            let p = nominal.fk(&t.joints_rad()).translation.vector;
            out.push(TouchPoint { index: t.index, plane: plane.clone(), test: test_index.contains(&t.index), nominal_mm: [p.x, p.y, p.z], before_mm: *db, after_mm: *da });
        }
    }
    out
}

/// Held-out accuracy before and after against the robot's repeatability and
/// the user's threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub repeatability_mm: f64,
    pub pass_mm: f64,
    /// Held-out touches the accuracy is measured on.
    pub held_out: usize,
    /// Largest |deviation| and RMS deviation of the held-out touches from their
    /// planes (placed by the calibration touches), nominal model; `None` without
    /// held-out touches.
    pub before_max_mm: Option<f64>,
    pub before_rms_mm: Option<f64>,
    /// The same with the identified model.
    pub after_max_mm: Option<f64>,
    pub after_rms_mm: Option<f64>,
    /// The solver converged.
    pub converged: bool,
    /// Converged and the largest held-out deviation after is within `pass_mm`.
    pub passed: bool,
    /// The verdict in a sentence.
    pub statement: String,
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

fn verdict(before: &[f64], after: &[f64], converged: bool, repeatability_mm: f64, pass_mm: f64) -> Verdict {
    let some = |f: fn(&[f64]) -> f64, v: &[f64]| if v.is_empty() { None } else { Some(f(v)) };
    let (before_max_mm, after_max_mm) = (some(max_abs, before), some(max_abs, after));
    let within = after_max_mm.is_some_and(|a| a <= pass_mm);
    let passed = converged && within;
    let statement = match (after_max_mm, before_max_mm) {
        (None, _) | (_, None) => "no touches were held out: the accuracy cannot be judged (lower --holdout only with another test)".to_string(),
        (Some(a), Some(b)) => {
            let vs_rep = if a <= repeatability_mm { "within" } else { "beyond" };
            let pass = if within { "within" } else { "beyond" };
            let conv = if converged { "" } else { "; the solver did not converge" };
            format!(
                "held-out accuracy {b:.4} mm before, {a:.4} mm after calibration (largest deviation over {} touches): {vs_rep} the robot's repeatability of {repeatability_mm} mm, {pass} the pass threshold of {pass_mm} mm{conv}",
                after.len()
            )
        }
    };
    Verdict { repeatability_mm, pass_mm, held_out: after.len(), before_max_mm, before_rms_mm: some(rms, before), after_max_mm, after_rms_mm: some(rms, after), converged, passed, statement }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn verdict_fails_beyond_the_threshold_or_without_convergence() {
        let v = verdict(&[1.0, -2.0], &[0.05, -0.2], true, 0.1, 0.1);
        assert!(!v.passed);
        assert_eq!(v.after_max_mm, Some(0.2));
        let v = verdict(&[1.0, -2.0], &[0.05, -0.08], true, 0.1, 0.1);
        assert!(v.passed, "{}", v.statement);
        assert!(!verdict(&[1.0], &[0.01], false, 0.1, 0.1).passed);
        let v = verdict(&[], &[], true, 0.1, 0.1);
        assert!(!v.passed && v.after_max_mm.is_none());
    }
}
