//! The solver's settings (thesis §4.3, §5.3): which solver runs the linear
//! step (RNN, SVD or Levenberg–Marquardt), its iteration and tolerance limits,
//! the prior and the trust region. Kept apart from the outer loop
//! ([`super::solve`], which re-exports them) so the linear step can read them
//! without importing the loop that calls it.

use super::prior::{Estimator, Prior, PriorWidths, default_prior};
use super::rnn::RnnOptions;
use crate::kinematics::identifiability::DEFAULT_RANK_TOLERANCE;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Solver {
    Rnn,
    Svd,
    Lm,
}

impl Solver {
    pub const ALL: [Solver; 3] = [Solver::Rnn, Solver::Svd, Solver::Lm];
    pub fn name(self) -> &'static str {
        match self {
            Solver::Rnn => "rnn",
            Solver::Svd => "svd",
            Solver::Lm => "lm",
        }
    }
}

impl std::fmt::Display for Solver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Solver {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Solver::ALL.into_iter().find(|m| m.name() == s).ok_or_else(|| format!("unknown solver {s:?}: expected rnn, svd or lm"))
    }
}
fn default_trust_region() -> f64 {
    DEFAULT_TRUST_REGION_MM
}

/// The trust region's default bound on any tip's move in one step, mm: twice
/// the size the prior gives a typical error, so that a step the linearisation
/// predicts well is taken whole and a slide along a barely seen direction is
/// not.
pub const DEFAULT_TRUST_REGION_MM: f64 = 2.0;

/// EM steps of the prior widths' estimate at each linearisation; the outer
/// iteration warm-starts each from the last, so they add up to convergence.
pub(super) const EVIDENCE_STEPS: usize = 20;

/// Solver settings; `Default` is the recommended configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SolveOptions {
    pub solver: Solver,
    /// Outer iterations at most (the thesis uses 3).
    pub max_iterations: usize,
    /// Converged when no length changes by more than this (mm) and no angle by
    /// more than this / 1000 mm (rad). The default, 1 nm, is a thousandth of the
    /// probe's repeatability.
    pub step_tolerance_mm: f64,
    /// Relative singular value below which a direction counts as unseen.
    pub rank_tolerance: f64,
    pub rnn: RnnOptions,
    /// Report parameter pairs whose correlation exceeds this in magnitude.
    pub correlation_threshold: f64,
    /// Leave motions the data cannot see at nominal (recommended). `false` solves
    /// in every direction the singular values allow, as a plain solver would.
    pub fix_unseen_motions: bool,
    /// Refuse (error) rather than report when the data leave further directions
    /// undetermined.
    pub reject_undetermined: bool,
    /// Samples of the first RNN run's trajectory to keep in the report.
    pub trace_samples: usize,
    /// The physical prior of the MAP estimate; `None` solves without one (the
    /// plain solvers, truncated at `rank_tolerance`).
    #[serde(default = "default_prior")]
    pub prior: Option<Prior>,
    #[serde(default)]
    pub estimator: Estimator,
    /// Whether the prior's widths are taken as given or estimated from the
    /// touches (type-II maximum likelihood, with the noise σ).
    #[serde(default)]
    pub prior_widths: PriorWidths,
    /// A step that would move any touch's tip by more than this (mm) is scaled
    /// down to it (RNN, SVD; LM has its own trust region). It is the radius the
    /// iteration starts with; the radius doubles after a step that lowered the
    /// residual and shrinks after one that raised it.
    #[serde(default = "default_trust_region")]
    pub trust_region_mm: f64,
    /// Under a prior, start the trust region where the prior puts the tips
    /// (twice the largest tip motion of a prior-sized error, at least
    /// `trust_region_mm`) and size it by the ratio of the MAP objective's actual
    /// to predicted reduction, taking back a step that raised it. Fewer outer
    /// iterations (180 touches of §5.5.1: 7 → 4), but the evidence widths are
    /// re-estimated along another path, which moves the noisy answers by up to
    /// 3e-3 mm, beyond what the recorded answers allow
    /// (tests/fixtures/identify-answers.json): off until they are recorded again.
    #[serde(default)]
    pub trust_region_from_prior: bool,
}

impl Default for SolveOptions {
    fn default() -> Self {
        SolveOptions {
            solver: Solver::Rnn,
            max_iterations: 20,
            step_tolerance_mm: 1e-6,
            rank_tolerance: DEFAULT_RANK_TOLERANCE,
            rnn: RnnOptions::default(),
            correlation_threshold: 0.95,
            fix_unseen_motions: true,
            reject_undetermined: false,
            trace_samples: 0,
            prior: default_prior(),
            estimator: Estimator::Map,
            prior_widths: PriorWidths::default(),
            trust_region_mm: DEFAULT_TRUST_REGION_MM,
            trust_region_from_prior: false,
        }
    }
}

impl SolveOptions {
    pub fn with_solver(mut self, solver: Solver) -> Self {
        self.solver = solver;
        self
    }
    pub fn with_max_iterations(mut self, n: usize) -> Self {
        self.max_iterations = n.max(1);
        self
    }
}
