//! What a design is made with and what can stop it: the criterion, the
//! options (touches, seed, candidates, margins, the prior widths of thesis
//! Table 5.6 or a pilot log's, the touch noise), one candidate touch and the
//! design's error.

use crate::agent::plan::Plan;
use crate::agent::preflight::LIMIT_MARGIN_DEG;
use crate::identify::Prior;
use crate::kinematics::presets::puma560_probe;
use crate::kinematics::{Joints, ParamSet};
use serde::Serialize;

/// The criterion a design is chosen by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Criterion {
    /// Maximise the determinant of the information matrix.
    DOptimal,
    /// Minimise the predicted RMS tip error near the plates.
    Accuracy,
}

impl Criterion {
    pub fn name(self) -> &'static str {
        match self {
            Criterion::DOptimal => "d-optimal",
            Criterion::Accuracy => "accuracy",
        }
    }
}

/// What a design is made with.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignOptions {
    /// Touches in all.
    pub touches: usize,
    /// Seed of the candidate draws and the volumes.
    pub seed: u64,
    /// Candidates drawn on each plate (those out of reach are dropped).
    pub candidates_per_plate: usize,
    /// Roll about the probe axis, degrees either side of the start's.
    pub roll_deg: f64,
    /// Every joint this far inside the PUMA 560's limits, degrees.
    pub margin_deg: f64,
    /// The touch noise σ along the plate normal, mm.
    pub noise_mm: f64,
    /// The prior widths the prediction and the choice are made under: those
    /// the run's identification will use ([`THESIS_WIDTHS`], or a pilot's).
    pub prior: Prior,
    /// Where `prior` and `noise_mm` come from, for the designed plan's header.
    pub prior_source: String,
    /// `None`: both criteria, the better kept.
    pub criterion: Option<Criterion>,
    /// Plates left out of the design (by name): the fixture advice.
    pub leave_out: Vec<String>,
    /// Leave the plan's length references out.
    pub without_references: bool,
    /// The controller's taught precision points (name without `#` → joints,
    /// degrees): where a plate's `via_point` puts the arm, and so the
    /// configuration its touches are made in.
    pub points: std::collections::BTreeMap<String, [f64; 6]>,
}

/// The prior widths the design assumes without a pilot log: the RMS of thesis
/// Table 5.6's identified errors of a real PUMA 560 over its non-zero
/// entries (the eleven lengths Δa₁…Δa₆, Δd₁, Δd₃…Δd₆: 0.444 mm; the twelve
/// angles Δα₁…Δα₅, Δθ₁…Δθ₆, Δβ₂: 0.0064 rad). The run's identification
/// estimates its two widths from the touches (`--prior-widths evidence`);
/// on the designed plan's ten simulated seeds they came out at 0.47–0.53 mm
/// and 0.0063–0.0065 rad, so the design's prediction is made under the
/// widths the run will use, not under the identifier's given 1 mm / 0.01 rad.
pub const THESIS_WIDTHS: Prior = Prior { length_mm: 0.444, angle_rad: 0.0064 };

/// The prior widths and touch noise of a pilot log: the log identified as
/// `run` identifies (its plan's hold-out, the plane-fit model, the default
/// solve: evidence widths), and the two widths and the noise σ̂ it estimated.
pub fn pilot_widths(path: &std::path::Path) -> Result<(Prior, f64), DesignError> {
    use crate::identify::planes::split_holdout;
    use crate::identify::{PlaneModel, PlaneOptions, SolveOptions, identify_touches};
    let shown = path.display();
    let log = crate::touch::log::read_log::<Plan>(path).map_err(|e| DesignError::Other(format!("pilot log {shown}: {e}")))?;
    // As `identify` without --keep-partial: a damaged line is repaired, not
    // read past (the widths would come from the touches before it, silently).
    if let Some(d) = &log.damaged {
        return Err(DesignError::Other(format!("pilot log {shown}: line {} is damaged ({}); {} touches before it: repair the line", d.line, d.message, log.touches.len())));
    }
    for w in &log.warnings {
        tracing::warn!("pilot log: {w}");
    }
    let fraction = log.header.plan.as_ref().map_or(0.0, |p| p.holdout_fraction);
    let mut all = log.touch_set();
    all.without_untouched_references();
    let (cal, _) = split_holdout(&all, fraction);
    let set = ParamSet::probe_position();
    let report = identify_touches(&puma560_probe(), &set, &cal, &PlaneOptions { model: PlaneModel::Fit, ball_radius_mm: log.header.ball_radius_mm }, &SolveOptions::default()).map_err(|e| DesignError::Other(format!("pilot log {shown}: {e}")))?;
    let widths = report.prior_sigmas.as_ref().ok_or_else(|| DesignError::Other(format!("pilot log {shown}: the identification estimated no prior widths")))?;
    let of = |length: bool| set.iter().zip(widths).find(|(id, _)| id.is_length() == length).map(|(_, w)| *w);
    let (Some(length_mm), Some(angle_rad), Some(noise)) = (of(true), of(false), report.noise_sigma_mm) else {
        return Err(DesignError::Other(format!("pilot log {shown}: too few touches to estimate the noise and the prior widths from")));
    };
    Ok((Prior { length_mm, angle_rad }, noise))
}

/// The touch noise the design assumes by default, mm: the held-out touches of
/// the default simulated run lie 0.011 mm RMS from their planes (the servo's
/// 0.002° a joint and the probe's 0.001 mm, scenario `realistic`), which is
/// the σ̂ the identifier's empirical Bayes then uses.
pub const DEFAULT_NOISE_MM: f64 = 0.011;

/// How the designed plan's header names [`THESIS_WIDTHS`] and the default noise.
pub const THESIS_SOURCE: &str = "thesis Table 5.6's RMS, touch noise of the default simulated run";

impl DesignOptions {
    pub fn new(touches: usize, seed: u64) -> Self {
        DesignOptions { touches, seed, candidates_per_plate: 1500, roll_deg: 150.0, margin_deg: LIMIT_MARGIN_DEG, noise_mm: DEFAULT_NOISE_MM, prior: THESIS_WIDTHS, prior_source: THESIS_SOURCE.to_string(), criterion: None, leave_out: Vec::new(), without_references: false, points: Default::default() }
    }
}

/// One reachable touch location.
#[derive(Debug, Clone)]
pub struct Candidate {
    pub plane: usize,
    /// On the plate as declared (what the plan lists).
    pub location: [f64; 6],
    /// The nominal inverse's joints at the placed location, rad.
    pub joints: Joints,
}

/// Why no design could be made.
#[derive(Debug, thiserror::Error)]
pub enum DesignError {
    #[error("plan {plan:?}, plate {plane:?}: {why}")]
    Plate { plan: String, plane: String, why: String },
    #[error("{0}")]
    Other(String),
}
