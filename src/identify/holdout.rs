//! The held-out check of a calibration, without external truth: each held-out
//! touch's signed distance from its plane as the calibration touches place it,
//! by the nominal and by the identified model (thesis Table 5.7; every touch's
//! for Figures 5.4, 5.7 and 5.8), and the verdict: the 95 % upper bound of the
//! predicted 3-D accuracy near the plates ([`super::predict`]) against the
//! user's pass threshold, with
//! the held-out deviations as its consistency check. The identifier computes these;
//! the report lays them out.

use super::PlaneModel;
use super::planes::{PlaneDeviations, plane_deviations};
use super::predict::PredictedAccuracy;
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
        // Each touch's kinematics once per model: the held-out rows and every
        // touch's figures read the same deviations.
        let before = plane_deviations(nominal, calibration, test, model);
        let after = plane_deviations(identified, calibration, test, model);
        let held = |p: &&PlaneDeviations| !p.test.is_empty();
        let planes = before.iter().zip(&after).filter(|(b, _)| held(b)).map(|(b, a)| PlaneRow { plane: b.plane.clone(), before: Stats::of(&b.test), after: Stats::of(&a.test) }).collect();
        let before_mm = before.iter().filter(held).flat_map(|p| p.test.iter().copied()).collect();
        let after_mm = after.iter().filter(held).flat_map(|p| p.test.iter().copied()).collect();
        HeldOut { planes, before_mm, after_mm, touches: touch_points(calibration, test, &before, &after) }
    }

    /// The verdict: the bound of the predicted 3-D accuracy near the plates
    /// (`predicted`'s `plates` entry) against `pass_mm`, with a converged solve and held-out
    /// deviations consistent with the noise `noise_sigma_mm` (see [`Verdict`]).
    pub fn verdict(&self, converged: bool, repeatability_mm: f64, pass_mm: f64, predicted: &[PredictedAccuracy], noise_sigma_mm: Option<f64>) -> Verdict {
        verdict(&self.before_mm, &self.after_mm, converged, repeatability_mm, pass_mm, predicted, noise_sigma_mm)
    }
}

/// Every touch of the planes `before` and `after` (the deviations under the
/// nominal and the identified model) place, calibration touches first.
fn touch_points(calibration: &TouchSet, test: &TouchSet, before: &[PlaneDeviations], after: &[PlaneDeviations]) -> Vec<TouchPoint> {
    let test_index: HashSet<u64> = test.touches.iter().map(|t| t.index).collect();
    let mut out = Vec::new();
    for (b, a) in before.iter().zip(after) {
        let touches = calibration.on_plane(&b.plane).chain(test.on_plane(&b.plane));
        let (db, da) = (b.calibration.iter().chain(&b.test), a.calibration.iter().chain(&a.test));
        for (((t, p), db), da) in touches.zip(&b.tips).zip(db).zip(da) {
            out.push(TouchPoint { index: t.index, plane: b.plane.clone(), test: test_index.contains(&t.index), nominal_mm: [p.x, p.y, p.z], before_mm: *db, after_mm: *da });
        }
    }
    out
}

/// The verdict of a calibration. It is decided on the *predicted* 3-D accuracy
/// near the plates ([`super::predict`]), on its upper confidence bound: the
/// predicted RMS is what identifications from touches like these give on
/// average, and one identification may land well above it (on the designed
/// plan's world seed 2 the expectation was 0.198 mm and the truth 0.230: a
/// pass on the expectation was false). Passing means "with 95 % confidence
/// the RMS error near the plates is within `pass_mm`". Plane touches measure each touch's
/// error across its plate only, so a tiny held-out plane deviation says
/// nothing of the error along the plates or of the arm's scale. The held-out
/// deviations are the consistency check of that prediction: if calibration made
/// them worse, or they lie far above what the estimated noise and the predicted
/// error explain, the model does not describe the touches and its prediction
/// cannot be trusted, so the calibration does not pass either.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub repeatability_mm: f64,
    /// The pass threshold on the bound of the RMS 3-D error near the plates, mm.
    pub pass_mm: f64,
    /// The predicted RMS and 95th-percentile 3-D error near the plates after
    /// calibration (after rigid alignment), mm; `None` when no prediction
    /// could be made.
    pub predicted_rms_mm: Option<f64>,
    pub predicted_p95_mm: Option<f64>,
    /// With probability `confidence` the RMS 3-D error near the plates is at
    /// most this, mm: what the verdict compares with `pass_mm`.
    pub predicted_rms_bound_mm: Option<f64>,
    pub confidence: Option<f64>,
    /// The noise of one touch estimated from the calibration residual, mm.
    pub noise_sigma_mm: Option<f64>,
    /// Held-out touches the consistency is checked on.
    pub held_out: usize,
    /// Largest |deviation| and RMS deviation of the held-out touches from their
    /// planes (placed by the calibration touches), nominal model; `None` without
    /// held-out touches.
    pub before_max_mm: Option<f64>,
    pub before_rms_mm: Option<f64>,
    /// The same with the identified model.
    pub after_max_mm: Option<f64>,
    pub after_rms_mm: Option<f64>,
    /// The largest held-out RMS after calibration consistent with the
    /// prediction: twice `√(σ̂² + predicted_rms²)` (see [`CONSISTENCY_FACTOR`]).
    pub consistency_limit_mm: Option<f64>,
    /// The held-out deviations agree with the prediction (see the type's notes).
    pub consistent: bool,
    /// The consistency check in a sentence.
    pub consistency: String,
    /// The solver converged.
    pub converged: bool,
    /// Converged, consistent, and the bound of the RMS near the plates within
    /// `pass_mm`.
    pub passed: bool,
    /// The verdict in a sentence.
    pub statement: String,
}

/// How far above its expectation the held-out RMS may lie before it counts as
/// inconsistent. A held-out touch's deviation from its plane has a variance of
/// at most `σ̂² + r²`: its own noise, and the model's tip error at it, whose
/// component along the plate's normal is bounded by the predicted 3-D RMS `r`
/// (a rigid motion of every tip moves no touch off the plane its calibration
/// touches place, so the rigid-aligned figure is the one that counts). For 10
/// or more held-out touches the RMS of Gaussian deviations exceeds twice their
/// σ with probability below 10⁻⁴ (χ²₁₀ > 40), so a factor 2 flags a model that
/// does not describe the touches, not bad luck.
pub const CONSISTENCY_FACTOR: f64 = 2.0;

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

fn verdict(before: &[f64], after: &[f64], converged: bool, repeatability_mm: f64, pass_mm: f64, predicted: &[PredictedAccuracy], noise_sigma_mm: Option<f64>) -> Verdict {
    let some = |f: fn(&[f64]) -> f64, v: &[f64]| if v.is_empty() { None } else { Some(f(v)) };
    let (before_max_mm, after_max_mm) = (some(max_abs, before), some(max_abs, after));
    let (before_rms_mm, after_rms_mm) = (some(rms, before), some(rms, after));
    let plates = predicted.iter().find(|p| p.name == "plates");
    let consistency_limit_mm = match (noise_sigma_mm, plates) {
        (Some(s), Some(p)) => Some(CONSISTENCY_FACTOR * (s * s + p.rms_mm * p.rms_mm).sqrt()),
        _ => None,
    };
    let (consistent, consistency) = match (before_rms_mm, after_rms_mm) {
        (Some(b), Some(a)) => {
            let n = after.len();
            if a > b {
                (false, format!("the {n} held-out touches lie further from their planes after calibration ({a:.4} mm RMS) than before ({b:.4} mm): the identified model does not describe them, and the calibration touches do not carry the errors they were fitted to; add touches: more per plate, on a plate of another orientation, and with the arm in more varied configurations (elbow, wrist) on each"))
            } else {
                match consistency_limit_mm {
                    Some(limit) if a > limit => (
                        false,
                        format!("the {n} held-out touches lie {a:.4} mm RMS from their planes after calibration, more than the {limit:.4} mm the estimated noise and the predicted error explain: the identified model does not describe them, and its prediction cannot be trusted"),
                    ),
                    Some(limit) => (true, format!("the {n} held-out touches lie {a:.4} mm RMS from their planes after calibration (was {b:.4} mm), consistent with the prediction (at most {limit:.4} mm)")),
                    None => (true, format!("the {n} held-out touches lie {a:.4} mm RMS from their planes after calibration (was {b:.4} mm)")),
                }
            }
        }
        _ => (false, "no touches were held out: the prediction cannot be checked (lower --holdout only with another test)".to_string()),
    };
    let within = plates.is_some_and(|p| p.rms_bound_mm <= pass_mm);
    let passed = converged && consistent && within;
    let conv = if converged { "" } else { "; the solver did not converge" };
    let statement = match plates {
        None => format!("no 3-D accuracy could be predicted (the identification gave no covariance of its errors), so the calibration cannot be judged: not passed; {consistency}{conv}"),
        Some(p) => {
            let pass = if within { "within" } else { "beyond" };
            let vs_rep = if p.rms_bound_mm <= repeatability_mm { "within" } else { "beyond" };
            format!(
                "{:.0} % confident the 3-D error near the plates after calibration is at most {:.4} mm RMS (expected {:.4} mm; 95 % of points within {:.4} mm): {pass} the pass threshold of {pass_mm} mm, {vs_rep} the robot's repeatability of {repeatability_mm} mm; {consistency}{conv}",
                100.0 * p.confidence,
                p.rms_bound_mm,
                p.rms_mm,
                p.p95_mm
            )
        }
    };
    Verdict {
        repeatability_mm,
        pass_mm,
        predicted_rms_mm: plates.map(|p| p.rms_mm),
        predicted_p95_mm: plates.map(|p| p.p95_mm),
        predicted_rms_bound_mm: plates.map(|p| p.rms_bound_mm),
        confidence: plates.map(|p| p.confidence),
        noise_sigma_mm,
        held_out: after.len(),
        before_max_mm,
        before_rms_mm,
        after_max_mm,
        after_rms_mm,
        consistency_limit_mm,
        consistent,
        consistency,
        converged,
        passed,
        statement,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::identify::predict::CONFIDENCE;

    /// A prediction whose bound is 1.5 times its RMS (the square root of a
    /// weighted χ²'s 95 % point over its mean, 2.2, for a few degrees of freedom).
    fn plates(rms_mm: f64) -> Vec<PredictedAccuracy> {
        let entry = |name: &str, rms_mm: f64| PredictedAccuracy { name: name.into(), rms_mm, p95_mm: 2.0 * rms_mm, rms_bound_mm: 1.5 * rms_mm, confidence: CONFIDENCE };
        vec![entry("plates", rms_mm), entry("box", 10.0)]
    }

    #[test]
    fn verdict_is_the_predicted_accuracy_near_the_plates() {
        // Held-out deviations of 20–45 µm (today's default runs) with a
        // predicted 3-D error near the plates of 0.75 mm: the plane deviation
        // cannot see it, the verdict does.
        let v = verdict(&[1.0, -2.0], &[0.02, -0.045], true, 0.1, 0.2, &plates(0.75), Some(0.02));
        assert!(!v.passed && v.consistent, "{}", v.statement);
        assert!(v.statement.contains("beyond the pass threshold"), "{}", v.statement);
        // The same touches with a predicted 0.1 mm: passed; the box's large
        // figure does not decide.
        let v = verdict(&[1.0, -2.0], &[0.02, -0.045], true, 0.1, 0.2, &plates(0.1), Some(0.02));
        assert!(v.passed, "{}", v.statement);
        assert_eq!(v.predicted_rms_mm, Some(0.1));
        assert!(v.statement.contains("95 % confident the 3-D error near the plates after calibration is at most 0.1500 mm"), "{}", v.statement);
        assert!(!verdict(&[1.0], &[0.01], false, 0.1, 0.2, &plates(0.1), Some(0.02)).passed);
    }

    /// The verdict reads the bound, not the expectation: an expected 0.18 mm
    /// whose bound is 0.27 mm does not pass 0.2 mm (the designed plan's seed 2
    /// passed on its expected 0.198 mm while its truth was 0.230).
    #[test]
    fn an_expected_rms_within_the_threshold_whose_bound_is_beyond_does_not_pass() {
        let v = verdict(&[1.0, -2.0], &[0.02, -0.045], true, 0.1, 0.2, &plates(0.18), Some(0.02));
        assert!(!v.passed && v.consistent, "{}", v.statement);
        assert_eq!(v.predicted_rms_bound_mm, Some(1.5 * 0.18));
        assert_eq!(v.confidence, Some(CONFIDENCE));
        assert!(v.statement.contains("beyond the pass threshold"), "{}", v.statement);
    }

    #[test]
    fn verdict_without_a_prediction_or_a_check_does_not_pass() {
        let v = verdict(&[1.0, -2.0], &[0.001, -0.001], true, 0.1, 0.2, &[], None);
        assert!(!v.passed && v.predicted_rms_mm.is_none());
        assert!(v.statement.contains("no 3-D accuracy could be predicted"), "{}", v.statement);
        let v = verdict(&[], &[], true, 0.1, 0.2, &plates(0.01), Some(0.01));
        assert!(!v.passed && !v.consistent && v.after_max_mm.is_none());
    }

    #[test]
    fn inconsistent_held_out_touches_fail_a_good_prediction() {
        // Worse after than before.
        let v = verdict(&[0.01, -0.01], &[0.02, -0.02], true, 0.1, 0.2, &plates(0.01), Some(0.01));
        assert!(!v.passed && !v.consistent, "{}", v.consistency);
        // Far above the noise and the prediction: 0.1 mm RMS held out against
        // a limit of 2·√(0.01² + 0.01²) = 0.028 mm.
        let v = verdict(&[1.0, -1.0], &[0.1, -0.1], true, 0.1, 0.2, &plates(0.01), Some(0.01));
        assert!(!v.passed && !v.consistent, "{}", v.consistency);
        assert!((v.consistency_limit_mm.unwrap() - 2.0 * 0.0002f64.sqrt()).abs() < 1e-12);
    }
}
