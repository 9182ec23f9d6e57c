//! The identifier: touches in, kinematic parameter errors out (thesis Chapters
//! 4–5).
//!
//! * [`planes`]: the plane-constraint error models of thesis §5.2 (Eq. 5.1–5.12),
//!   a per-touch plane fit beside them, and the length reference.
//! * [`fullpose`]: the full-pose model of §4.3 (Eq. 4.3, 4.10).
//! * [`cmm`]: CMM sessions of §4.4 (touch points and joints); [`cube`]: the
//!   measuring cube's pose from its touch points (Eq. 4.26–4.32).
//! * [`holdout`]: the held-out check of a calibration and its verdict (Table
//!   5.7 without external truth, as the consistency check of the prediction).
//! * [`predict`]: the predicted 3-D accuracy, from the identified errors'
//!   covariance propagated to tip positions after rigid alignment.
//! * [`gauge`]: the motions plane data cannot see (shift along z0, uniform scale,
//!   rotation about z0), found from the data.
//! * [`rnn`]: the Hopfield network of §4.2–4.3 and §5.3 (Eq. 4.7–4.18,
//!   5.13–5.17).
//! * [`solve`]: the outer iteration, the SVD and Levenberg–Marquardt comparators
//!   and the report.
//! * [`prior`]: the prior, the MAP system of one linearisation (empirical-Bayes
//!   noise, truncated SVD, the augmented system) and the posterior covariance.
//!
//! The estimation rule (all solvers, all models): MAP under a physical prior on
//! each error (zero mean, σ 1 mm for lengths and 0.01 rad for angles by
//! default, [`Prior`]), with the noise variance estimated from the residuals by
//! empirical Bayes, `σ² = RSS / (m − tr hat)`, at each linearisation. The ridge
//! weight of each parameter, `αᵢ = σ²/σ_pᵢ²`, is the α of Eq. 5.13 given a
//! meaning: a direction the touches see well is estimated from them, one they
//! barely see stays near nominal, and the report names the parameters left so
//! (posterior σ above 0.7 of the prior's) with their effect on the tips. The
//! motions no plane data can see ([`gauge`]) are held at nominal as before. A
//! step that would move any tip by more than 2 mm is scaled down (a trust
//! region), and the posterior covariance `(HᵀH/σ² + Λ)⁻¹` goes in the report.
//! Truncated SVD at the noise-derived threshold is kept as the comparator
//! ([`Estimator::TruncatedSvd`]); on ten simulated runs MAP was 2.5–3× better.
//!
//! The thesis's simulation studies that exercise it live above it, in the
//! `study` module.
//!
//! The identifier takes touches, not a transport: [`identify_touches`] gives the
//! same answer on a live run's [`TouchSet`], a log file or a replayed session.

// `!(x > 0.0)` is meant: it is also true for NaN, which must be refused too.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod cmm;
pub mod cube;
pub mod fullpose;
pub mod gauge;
pub mod holdout;
mod linear;
mod lm;
pub mod options;
pub mod planes;
pub mod predict;
pub mod prior;
pub mod rnn;
pub mod solve;
pub mod system;
pub mod table;

pub use fullpose::FullPoseProblem;
pub use gauge::{Motion, UnseenMotion};
pub use planes::{PlaneModel, PlaneOptions, PlaneProblem};
pub use rnn::RnnOptions;
pub use solve::{ErrorModel, Estimator, IdentifyReport, LeftAtPrior, LinearSystem, Prior, PriorWidths, SolveOptions, Solver, Termination, solve};

use crate::kinematics::{ParamSet, Robot};
use crate::touch::TouchSet;

/// Why an identification could not be done. Preconditions only: a solve that
/// ran returns a report, whatever its outcome.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IdentifyError {
    #[error("bad parameter set: {reason}")]
    ParameterSet { reason: String },
    #[error("bad touch declarations: {what}")]
    Declaration { what: String },
    #[error("too few touches: {detail}; at least {more_needed} more touches needed")]
    TooFewTouches { detail: String, more_needed: usize },
    #[error("the touches cannot determine these parameter combinations: {}; fix one parameter of each (leave it out of the set) or add touches in more varied configurations", directions.join("; "))]
    Undetermined { directions: Vec<String> },
    #[error("the identification diverged: {detail}")]
    Diverged { detail: String },
    #[error("feature {feature:?} is a {kind}: {kind} features have no error model yet, so its touches cannot be identified; identify from the plane touches (leave the {kind} out of the features)")]
    NoErrorModel { feature: String, kind: String },
}

/// Identifies `set` from the touches: builds the error model of their features
/// (the plane problem; a sphere has none yet) and solves it.
pub fn identify_touches(nominal: &Robot, set: &ParamSet, touches: &TouchSet, planes: &PlaneOptions, solve_options: &SolveOptions) -> Result<IdentifyReport, IdentifyError> {
    if let Some(sphere) = touches.spheres.first() {
        return Err(IdentifyError::NoErrorModel { feature: sphere.name.clone(), kind: "sphere".into() });
    }
    let problem = PlaneProblem::new(touches, nominal, set, planes)?;
    solve(&problem, nominal, solve_options)
}
