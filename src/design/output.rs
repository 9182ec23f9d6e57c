//! What a design gives: each criterion's choice and its predicted accuracy,
//! the finished design, and the designed plan written as TOML with a header
//! that says how it was chosen; the touches of each plate in the order they
//! are made (by roll, the held-out part last).

use super::options::{Candidate, Criterion, DesignError};
use crate::agent::plan::Plan;
use crate::identify::Prior;
use crate::identify::predict::PredictedAccuracy;
use serde::Serialize;

/// One criterion's choice and what it predicts.
#[derive(Debug, Clone, Serialize)]
pub struct Choice {
    pub criterion: Criterion,
    /// `predicted[0]` near the plates, `predicted[1]` the box.
    pub predicted: Vec<PredictedAccuracy>,
    /// Touches on each plate, in the plan's order.
    pub per_plate: Vec<usize>,
    /// In touch order, each at the joints the controller will touch it in.
    #[serde(skip)]
    pub chosen: Vec<Vec<Candidate>>,
    /// Chosen candidates whose probe cycle, made in order, the controller
    /// would refuse, and which were replaced (over all rounds).
    pub refused: usize,
    /// Rounds of choosing until none was refused.
    pub rounds: usize,
}

/// A finished design.
#[derive(Debug, Clone, Serialize)]
pub struct Design {
    /// The plan with every plate's `locations` (and `touches`).
    #[serde(skip)]
    pub plan: Plan,
    /// The kept choice.
    pub kept: Criterion,
    pub choices: Vec<Choice>,
    /// What the source plan's random draws predict: its split between plates
    /// scaled to the design's total, the same noise and prior.
    pub random_predicted: Vec<PredictedAccuracy>,
    /// Candidates kept on each plate.
    pub candidates: Vec<usize>,
    pub noise_mm: f64,
    pub prior: Prior,
    pub prior_source: String,
    pub margin_deg: f64,
}

impl Design {
    pub fn kept_choice(&self) -> &Choice {
        self.choices.iter().find(|c| c.criterion == self.kept).expect("the kept criterion was measured")
    }
}

/// The order a plate's chosen touches are made in: the calibration part (the
/// first chosen) by increasing roll, then the held-out part by decreasing
/// roll. From one touch to the next the arm moves in a straight line
/// (`MOVES`), whose orientation VAL interpolates the short way round: a roll
/// change of more than 180° would turn the wrist the other way, past its
/// limits (a design in choice order lost 30 of 220 touches to *Joint limit*
/// on the approach). The split is the identifier's, so which touches calibrate
/// is what the design chose.
pub(super) fn touch_order(chosen: &[Candidate], fraction: f64) -> Vec<Candidate> {
    let held = ((chosen.len() as f64) * fraction.clamp(0.0, 0.9)).floor() as usize;
    let (cal, test) = chosen.split_at(chosen.len() - held);
    let (mut cal, mut test) = (cal.to_vec(), test.to_vec());
    cal.sort_by(|a, b| a.location[5].total_cmp(&b.location[5]));
    test.sort_by(|a, b| b.location[5].total_cmp(&a.location[5]));
    cal.extend(test);
    cal
}

/// `v` to `digits` decimals, as the plan states its prediction.
pub(super) fn round_to(v: f64, digits: i32) -> f64 {
    let f = 10f64.powi(digits);
    (v * f).round() / f
}

/// Locations are written to a micrometre and a millidegree, as VAL prints
/// them (the design's figures do not move at that level).
pub(super) fn round_location(loc: [f64; 6]) -> [f64; 6] {
    loc.map(|v| (v * 1000.0).round() / 1000.0)
}

/// The designed plan as TOML, headed by what it expects.
pub fn to_toml(design: &Design, command: &str, seconds: f64) -> Result<String, DesignError> {
    let body = toml::to_string(&design.plan).map_err(|e| DesignError::Other(format!("cannot write the plan: {e}")))?;
    let mut head = String::new();
    head.push_str(&format!("# Designed by `{command}` in {seconds:.1} s.\n"));
    head.push_str(&format!(
        "# Touch locations chosen by the {} criterion on the identification Jacobian of the plane-fit model\n# (23 parameters, prior widths {:.3} mm / {:.4} rad, touch noise {:.4} mm: {}); the held-out last {:.0} %\n# of each plate are the last chosen; each part in the order of its roll. Every touch's probe cycle, in\n# that order, stays {}° inside the joint limits.\n",
        design.kept.name(),
        design.prior.length_mm,
        design.prior.angle_rad,
        design.noise_mm,
        design.prior_source,
        100.0 * design.plan.holdout_fraction,
        design.margin_deg,
    ));
    head.push_str("# Predicted rigid-aligned RMS 3-D error after calibration (identify::predict), mm:\n");
    let fig = |p: &[PredictedAccuracy]| p.iter().map(|a| format!("{} {:.3}", a.name, a.rms_mm)).collect::<Vec<_>>().join(", ");
    for c in &design.choices {
        head.push_str(&format!("#   {:<10} {}   touches a plate {:?}{}\n", c.criterion.name(), fig(&c.predicted), c.per_plate, if c.criterion == design.kept { "   <- kept" } else { "" }));
    }
    head.push_str(&format!("#   random     {}   (the source plan's draws)\n", fig(&design.random_predicted)));
    let kept = design.kept_choice();
    head.push_str(&format!("# predicted_plates_rms_mm = {:.4}\n", kept.predicted[0].rms_mm));
    if let Some(b) = kept.predicted.get(1) {
        head.push_str(&format!("# predicted_box_rms_mm = {:.4}\n", b.rms_mm));
    }
    Ok(format!("{head}\n{body}"))
}
