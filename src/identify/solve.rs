//! Solvers and the outer iteration (thesis §4.3 last paragraph, §5.3), with the
//! identification report.
//!
//! Each outer iteration linearises the error model at the current kinematic model
//! (`H Δρ + ΔX = 0`, Eq. 4.10 or 5.9), finds the motions the data cannot see
//! ([`gauge`](super::gauge)), solves for a step in the remaining, determined
//! directions, updates the model by the step and recomputes from the joints,
//! until the step is below a tolerance (the thesis stops after three). Solvers:
//!
//! * [`Solver::Rnn`]: the Hopfield network of Eq. 4.11–4.18 / 5.13–5.17
//!   ([`rnn`](super::rnn)), built on the constraint matrix restricted to the
//!   determined directions (so the unseen ones get no current and stay at zero);
//!   its α keeps any further near-singular direction bounded.
//! * [`Solver::Svd`]: linear least squares (Eq. 4.6) by the SVD, truncated at the
//!   numerical rank.
//! * [`Solver::Lm`]: Levenberg–Marquardt on the nonlinear residuals (the
//!   `levenberg-marquardt` crate), over the determined directions.
//!
//! All work in column-scaled coordinates `x = S Δρ` (each column of `H` of unit
//! norm) so that millimetres and radians weigh alike.
//!
//! Under a prior ([`SolveOptions::prior`], the default) every solver minimises
//! the same MAP objective `½‖ΔX‖² + ½ σ² Σ (Δρᵢ/σ_pᵢ)²` over the directions the
//! data can see, with σ² by empirical Bayes (the MAP system of
//! [`prior`](super::prior)): the RNN with the
//! prior as its per-neuron α (Eq. 5.13), the SVD on the augmented system, LM
//! with the prior's rows appended (its damping on top). The RNN and SVD steps
//! are limited to [`DEFAULT_TRUST_REGION_MM`] of tip motion.

//!
//! The parts live beside this file: the system and the error-model trait in
//! [`system`](super::system), the scaling and the linear step in
//! [`linear`](super::linear), Levenberg–Marquardt's problem in
//! [`lm`](super::lm), the prior's MAP system in [`prior`](super::prior).

use super::gauge::UnseenMotion;
use super::linear::{decompose, describe_null, given_widths, limit_step, linear_step, max_steps, arm_size, scale_and_project, scale_and_project_reusing, to_physical, unseen};
pub use super::linear::identifiability;
pub(super) use super::system::Scaled;
use super::lm::LmProblem;
use super::prior::{MapSystem, evidence_widths, seen_basis};
pub use super::prior::{Estimator, LEFT_AT_PRIOR, LeftAtPrior, Prior, PriorWidths};
use super::rnn::RnnRun;
pub use super::system::{ErrorModel, LinearSystem};
use super::IdentifyError;
pub use super::options::{DEFAULT_TRUST_REGION_MM, SolveOptions, Solver};
pub(super) use super::options::EVIDENCE_STEPS;
use crate::kinematics::identifiability::UnseenDirection;
use crate::kinematics::{Identifiability, ParamId, ParamVector, Robot};
use levenberg_marquardt::LevenbergMarquardt;
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "reason")]
pub enum Termination {
    /// The last step was below the tolerance.
    Converged,
    /// The iteration limit was reached first.
    MaxIterations,
    /// Levenberg–Marquardt's own termination reason.
    Lm { detail: String, successful: bool },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IterationRecord {
    /// RMS of ΔX at the model the step started from.
    pub residual_rms: f64,
    /// Largest change of a length (mm) and of an angle (rad) in the step.
    pub max_length_step_mm: f64,
    pub max_angle_step_rad: f64,
}
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Correlation {
    pub a: ParamId,
    pub b: ParamId,
    pub correlation: f64,
}

/// What a solve returns.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct IdentifyReport {
    pub solver: Solver,
    pub model: String,
    pub termination: Termination,
    pub iterations: usize,
    /// The identified errors Δρ from the nominal model.
    pub errors: ParamVector,
    pub equations: usize,
    pub residual_rms_initial: f64,
    pub residual_rms_final: f64,
    pub history: Vec<IterationRecord>,
    /// Motions the data cannot see, left at nominal.
    pub unseen_motions: Vec<UnseenMotion>,
    /// Further directions the singular values show undetermined (at the nominal
    /// model, then at the final one), left at nominal by the step that met them.
    pub undetermined: Vec<UnseenDirection>,
    /// Rank of the determined part.
    pub determined_rank: usize,
    /// Singular values of the column-scaled `H` restricted to the determined
    /// directions, at the final model, largest first.
    pub singular_values: Vec<f64>,
    /// Their ratio, largest over smallest non-zero one.
    pub condition_number: f64,
    /// Identifiability of the unrestricted `H` at the final model: the unseen
    /// motions appear here as (near-)zero singular values once the residual is
    /// small.
    pub identifiability: Identifiability,
    /// Standard deviation of each parameter from the covariance
    /// `σ̂² (HᵀH)⁺` on the determined directions (σ̂² from the final residual); the
    /// rows of difference models are correlated, so read it as an estimate.
    pub std_dev: Vec<(ParamId, f64)>,
    pub correlated: Vec<Correlation>,
    /// The network of the first iteration (Figure 5.6), for the RNN solver; its
    /// trace holds the states as parameter errors (mm, rad).
    pub rnn: Option<RnnRun>,
    /// Residual and Jacobian evaluations, for LM.
    pub evaluations: usize,
    /// Posterior covariance of the identified errors, in the order of the
    /// parameter set's entries, mm and rad (mm², mm·rad, rad²): under a prior
    /// `(HᵀH/σ² + Λ)⁻¹`, which keeps the prior's variance along what the data
    /// cannot see; without one the `σ̂² (HᵀH)⁺` on the determined directions
    /// that `std_dev` is read from, zero along what was left at nominal.
    /// `None` when the residual has no degrees of freedom left to estimate σ̂
    /// from — then no accuracy can be predicted ([`super::predict`]).
    pub covariance: Option<DMatrix<f64>>,
    /// The noise level estimated from the residuals, mm: the standard deviation
    /// of one row of the model (for the fit models a touch's distance from its
    /// plane; for the difference models the difference of two touches, about
    /// √2 times a touch's); `None` without degrees of freedom.
    pub noise_sigma_mm: Option<f64>,
    /// The prior the estimate was made under.
    pub prior: Option<Prior>,
    /// The prior standard deviation of each parameter the estimate was made
    /// under, mm or rad, in the set's order: the given prior's, or those
    /// estimated from the touches ([`PriorWidths`]).
    #[serde(default)]
    pub prior_sigmas: Option<Vec<f64>>,
    /// The parameters the data left near their prior, largest tip effect first.
    pub left_at_prior: Vec<LeftAtPrior>,
    /// Steps the trust region scaled down.
    pub limited_steps: usize,
}

impl IdentifyReport {
    pub fn was_successful(&self) -> bool {
        match &self.termination {
            Termination::Converged => true,
            Termination::MaxIterations => false,
            Termination::Lm { successful, .. } => *successful,
        }
    }
}

/// A step the trust region has yet to judge: the linearisation it was made at,
/// the MAP objective `½‖ΔX‖² + ½ σ² Σ (Δρᵢ/σ_pᵢ)²` there and the reduction the
/// linearisation predicts for it, under the σ² and widths it was made with.
struct TakenStep {
    sys: LinearSystem,
    d: DVector<f64>,
    limited: bool,
    robot_before: Robot,
    /// The prior's term at the total error after the step, `½ σ² Σ (Δρᵢ/σ_pᵢ)²`.
    prior_after: f64,
    objective_before: f64,
    predicted_reduction: f64,
    /// The largest tip motion over the touches, mm.
    tip_motion: f64,
}

impl TakenStep {
    fn new(sys: LinearSystem, d: DVector<f64>, limited: bool, robot_before: Robot, total_after: &DVector<f64>, widths: &[f64], sigma2: Option<f64>) -> TakenStep {
        let s2 = sigma2.unwrap_or(0.0);
        let prior = |t: &dyn Fn(usize) -> f64| 0.5 * s2 * widths.iter().enumerate().map(|(i, w)| (t(i) / w).powi(2)).sum::<f64>();
        let prior_after = prior(&|i| total_after[i]);
        let prior_before = prior(&|i| total_after[i] - d[i]);
        let objective_before = 0.5 * sys.dx.norm_squared() + prior_before;
        let predicted = 0.5 * (&sys.dx + &sys.h * &d).norm_squared() + prior_after;
        let tip_motion = sys.largest_tip_motion(&d);
        TakenStep { sys, d, limited, robot_before, prior_after, objective_before, predicted_reduction: objective_before - predicted, tip_motion }
    }

    /// The objective at the linearisation after the step.
    fn objective_at(&self, after: &LinearSystem) -> f64 {
        0.5 * after.dx.norm_squared() + self.prior_after
    }
}

/// The tip motion a prior-sized error gives the touch it moves most, mm:
/// `max_l √(Σᵢ ‖J_l,i‖² σ_pᵢ²)` over the touches' position Jacobians.
fn prior_reach(sys: &LinearSystem, widths: &[f64]) -> f64 {
    (0..sys.tips.len()).map(|l| widths.iter().enumerate().map(|(i, w)| sys.tip_column(l, i).norm_squared() * w * w).sum::<f64>().sqrt()).fold(0.0, f64::max)
}

/// Identifies the parameter errors of `model` starting from `nominal`.
pub fn solve(model: &dyn ErrorModel, nominal: &Robot, opts: &SolveOptions) -> Result<IdentifyReport, IdentifyError> {
    let set = model.parameters().clone();
    let n = set.len();
    if n == 0 {
        return Err(IdentifyError::ParameterSet { reason: "no parameters to identify".into() });
    }
    if let Some(p) = &opts.prior {
        if !(p.length_mm > 0.0 && p.angle_rad > 0.0 && p.length_mm.is_finite() && p.angle_rad.is_finite()) {
            return Err(IdentifyError::ParameterSet { reason: format!("the prior's standard deviations must be positive and finite, got {} mm and {} rad", p.length_mm, p.angle_rad) });
        }
    }
    let sys0 = model.linearise(nominal);
    if !sys0.h.iter().chain(sys0.dx.iter()).all(|v| v.is_finite()) {
        return Err(IdentifyError::Declaration { what: "the touches give non-finite constraint values (coincident or degenerate touches)".into() });
    }
    let motions0 = unseen(model, &sys0, opts);
    // Every product after the linearisation's one QR in its compact rows
    // (`Scaled::rows`), except for the SVD solver, the comparator, which keeps
    // the touches' rows bit for bit as its answers were recorded: on the
    // compact rows two of its noise-free answers (Table 5.4's 11- and 15-touch
    // sets) moved by up to 9e-8 mm along directions their tips do not see (the
    // tips within 1e-12 mm), past the recorded answers' 1e-9.
    let compact = opts.solver != Solver::Svd;
    let needed = n - motions0.len();
    if needed == 0 {
        return Err(IdentifyError::ParameterSet {
            reason: format!("the {} model's touches see none of the {n} parameters ({}): every one is a motion they cannot see, so there is nothing to identify; add parameters the touches move", model.name(), set.ids().iter().map(|id| id.to_string()).collect::<Vec<_>>().join(", ")),
        });
    }
    let m = sys0.dx.len();
    // Every determinable parameter needs an equation, with a prior too: the
    // noise estimate needs rows to spare over what it fits.
    let needed_rows = needed;
    if m < needed_rows {
        return Err(IdentifyError::TooFewTouches {
            detail: format!("the {} model gives {m} equations for {needed} determinable parameters ({n} minus {} unseen motions)", model.name(), motions0.len()),
            more_needed: needed_rows - m,
        });
    }
    let sc0 = scale_and_project(&sys0, &motions0, compact);
    // What the report reads of the nominal linearisation, taken before the
    // outer iteration linearises into its buffers.
    let (rms0, size0) = (sys0.rms(), arm_size(&sys0));
    let dec0 = decompose(&sc0, opts.rank_tolerance, false);
    // Under a prior nothing is undetermined: the prior holds what the data do
    // not see, and the report names it.
    if opts.reject_undetermined && opts.prior.is_none() && !dec0.v_extra_null.is_empty() {
        let dirs: Vec<String> = dec0.v_extra_null.iter().map(|v| describe_null(v, &sc0.s, &set).describe()).collect();
        return Err(IdentifyError::Undetermined { directions: dirs });
    }

    let mut robot = nominal.clone();
    let mut total = DVector::zeros(n);
    let mut history = Vec::new();
    let mut termination = Termination::MaxIterations;
    let mut first_rnn = None;
    let mut iterations = 0;
    let mut evaluations = 0;
    let mut limited_steps = 0;
    let mut sigma2: Option<f64> = None;
    // The prior's widths, re-estimated at each linearisation under
    // `PriorWidths::Evidence` or `Ard` (warm-started from the last).
    let mut widths: Vec<f64> = opts.prior.map(|p| p.widths(&set)).unwrap_or_default();
    // The last linearisation with its unseen motions and scaled matrix.
    let mut last: Option<(LinearSystem, Vec<UnseenMotion>, Scaled)> = None;
    let tol_l = opts.step_tolerance_mm;
    let tol_a = opts.step_tolerance_mm / 1000.0;
    let lm = matches!(opts.solver, Solver::Lm) && !(opts.prior.is_some() && opts.estimator == Estimator::TruncatedSvd);

    if !lm {
        // The trust region (under a prior): its radius starts where the prior
        // puts the tips (twice the tip motion a prior-sized error gives the
        // touch it moves most, no less than the stated bound), and follows the
        // ratio of the MAP objective's actual to its predicted reduction over
        // the step just taken, as a trust-region method does (Nocedal & Wright,
        // Algorithm 4.1): a step that did worse than a quarter of its
        // prediction shrinks the radius to a quarter of its tip motion, one
        // that did better than three quarters at the boundary doubles it, and
        // one that raised the objective is taken back and retried shorter from
        // the same linearisation.
        //
        // That is `SolveOptions::trust_region_from_prior`; the default keeps the
        // rule the recorded answers were made with: the stated bound at first,
        // doubled after a step that lowered the residual (up to 64 times the
        // bound), quartered after one that raised it (down to a 64th).
        let gain_ratio = opts.trust_region_from_prior && opts.prior.is_some();
        let mut radius = opts.trust_region_mm;
        let mut radius_cap = f64::INFINITY;
        let mut previous_rms = f64::INFINITY;
        let mut pending: Option<TakenStep> = None;
        // The system each iteration reads, `sys0` at first, and the one every
        // later iteration linearises into (into `sys0`'s own buffers unless a
        // step kept them): one allocation of `H` and the tips' Jacobians per
        // solve.
        let mut buffer: Option<LinearSystem> = Some(sys0);
        // Likewise the scaled matrix `H_p` of the last iteration and the QR's
        // work matrix `[H_p ΔX]`, reused by the next one's scaling.
        let mut kept_scaled: Option<Scaled> = None;
        let mut qr_work = DMatrix::zeros(0, 0);
        for it in 0..opts.max_iterations {
            if it > 0 {
                model.linearise_into(&robot, buffer.get_or_insert_with(LinearSystem::default));
            }
            let sys: &LinearSystem = buffer.as_ref().expect("linearised into");
            evaluations += 1;
            if gain_ratio && it == 0 {
                radius = opts.trust_region_mm.max(2.0 * prior_reach(&sys, &widths));
                radius_cap = 64.0 * radius;
            }
            if !gain_ratio && it > 0 {
                radius = if sys.rms() < previous_rms { (2.0 * radius).min(64.0 * opts.trust_region_mm) } else { (radius / 4.0).max(opts.trust_region_mm / 64.0) };
            }
            previous_rms = sys.rms();
            if let Some(step) = pending.take() {
                let actual = step.objective_before - step.objective_at(sys);
                let rho = if step.predicted_reduction > 1e-12 * step.objective_before { actual / step.predicted_reduction } else { 1.0 };
                if rho < 0.25 {
                    radius = 0.25 * step.tip_motion;
                } else if rho > 0.75 && step.limited {
                    radius = (2.0 * radius).min(radius_cap);
                }
                if rho < 0.0 {
                    // Taken back: the same linearisation's step, shortened.
                    let TakenStep { sys, mut d, robot_before, .. } = step;
                    total -= &d;
                    limit_step(&sys, &mut d, radius);
                    limited_steps += 1;
                    let (ml, ma) = max_steps(&set, &d);
                    history.push(IterationRecord { residual_rms: sys.rms(), max_length_step_mm: ml, max_angle_step_rad: ma });
                    robot = robot_before.perturbed(&ParamVector::new(set.clone(), d.iter().copied().collect())).expect("set checked");
                    total += &d;
                    iterations = it + 1;
                    pending = Some(TakenStep::new(sys, d, true, robot_before, &total, &widths, sigma2));
                    continue;
                }
            }
            // Under a prior the unseen motions are those of the nominal model,
            // held for every iteration: what becomes (nearly) invisible only as
            // the residual shrinks to the noise, like the uniform scale, the
            // prior holds, and a set that changed from one iteration to the next
            // would move the answer with it.
            let motions = if it == 0 || opts.prior.is_some() { motions0.clone() } else { unseen(model, sys, opts) };
            // The first iteration's scaling is `sc0`, made from the same system
            // and motions before the loop.
            let fresh = (it > 0).then(|| scale_and_project_reusing(sys, &motions, compact, kept_scaled.take(), &mut qr_work));
            let sc = fresh.as_ref().unwrap_or(&sc0);
            let (mut d, s2) = linear_step(model, sys, &sc, &set, &total, opts, sigma2, &mut widths, it == 0, &mut first_rnn);
            sigma2 = s2;
            let limited = opts.prior.is_some() && limit_step(sys, &mut d, radius);
            limited_steps += limited as usize;
            let (ml, ma) = max_steps(&set, &d);
            history.push(IterationRecord { residual_rms: sys.rms(), max_length_step_mm: ml, max_angle_step_rad: ma });
            if !(ml.is_finite() && ma.is_finite()) {
                return Err(IdentifyError::Diverged { detail: format!("iteration {} gave a non-finite step", it + 1) });
            }
            let robot_before = robot.clone();
            robot = robot.perturbed(&ParamVector::new(set.clone(), d.iter().copied().collect())).expect("set checked");
            total += &d;
            iterations = it + 1;
            let own = |buffer: &mut Option<LinearSystem>| buffer.take().expect("linearised into");
            if !limited && ml <= tol_l && ma <= tol_a {
                termination = Termination::Converged;
                last = Some((own(&mut buffer), motions, fresh.unwrap_or_else(|| sc0.clone())));
                break;
            }
            kept_scaled = fresh;
            if gain_ratio {
                // The step keeps its linearisation (to be taken back from).
                pending = Some(TakenStep::new(own(&mut buffer), d, limited, robot_before, &total, &widths, sigma2));
            }
        }
    } else {
        // Over the determined directions of the nominal linearisation (without a
        // prior), or every seen direction with the prior's rows appended.
        let w = match &opts.prior {
            None => {
                let mut w = DMatrix::zeros(n, dec0.rank);
                for k in 0..dec0.rank {
                    w.set_column(k, &to_physical(&dec0.v_det[k], &sc0.s));
                }
                w
            }
            Some(_) => {
                let mut w = seen_basis(&sc0);
                for (i, mut row) in w.row_iter_mut().enumerate() {
                    row /= sc0.s[i];
                }
                w
            }
        };
        let r = w.ncols();
        let mut z = DVector::zeros(r);
        let mut report_term = None;
        // Under a prior: σ² by empirical Bayes at the start, then re-estimated at
        // the answer until it settles (the prior's weight depends on it).
        if opts.prior.is_some() {
            let ms = MapSystem::new(&sys0, &sc0, &widths, &total, model.eliminated_unknowns());
            sigma2 = Some(ms.empirical_bayes(None).1);
            if opts.prior_widths != PriorWidths::Given {
                let (w, s2) = evidence_widths(opts.prior_widths, &sys0, &sc0, &set, &given_widths(opts, &set), &widths, &total, model.eliminated_unknowns(), sigma2, EVIDENCE_STEPS);
                widths = w;
                sigma2 = Some(s2);
            }
        }
        for _pass in 0..4 {
            let weights = opts.prior.map(|_| DVector::from_iterator(n, widths.iter().map(|w| sigma2.unwrap_or(0.0).sqrt() / w)));
            let problem = LmProblem { model, start: nominal.clone(), set: set.clone(), w: w.clone(), z: z.clone(), prior: weights, sys: model.linearise(&nominal.perturbed(&ParamVector::new(set.clone(), (&w * &z).iter().copied().collect())).expect("set checked")), evaluations: 0 };
            let lm = LevenbergMarquardt::new().with_patience(200).with_xtol(1e-12).with_ftol(1e-14);
            let (solved, report) = lm.minimize(problem);
            z = solved.z.clone();
            evaluations += solved.evaluations;
            iterations += report.number_of_evaluations;
            report_term = Some(report.termination);
            if opts.prior.is_none() {
                break;
            }
            let d = &w * &z;
            let here = nominal.perturbed(&ParamVector::new(set.clone(), d.iter().copied().collect())).expect("set checked");
            let sys = model.linearise(&here);
            let sc = scale_and_project(&sys, &motions0, compact);
            let s2 = if opts.prior_widths != PriorWidths::Given {
                let (w, s2) = evidence_widths(opts.prior_widths, &sys, &sc, &set, &given_widths(opts, &set), &widths, &d, model.eliminated_unknowns(), sigma2, EVIDENCE_STEPS);
                widths = w;
                s2
            } else {
                MapSystem::new(&sys, &sc, &widths, &d, model.eliminated_unknowns()).empirical_bayes(sigma2).1
            };
            let settled = sigma2.is_some_and(|old| (s2 / old - 1.0).abs() < 0.05);
            sigma2 = Some(s2);
            if settled {
                break;
            }
        }
        let d = &w * &z;
        robot = nominal.perturbed(&ParamVector::new(set.clone(), d.iter().copied().collect())).expect("set checked");
        total = d;
        history.push(IterationRecord { residual_rms: sys0.rms(), max_length_step_mm: f64::NAN, max_angle_step_rad: f64::NAN });
        let t = report_term.expect("one pass at least");
        termination = Termination::Lm { detail: format!("{t:?}"), successful: t.was_successful() };
    }

    if !total.iter().all(|v| v.is_finite()) {
        return Err(IdentifyError::Diverged { detail: "the identified errors are not finite".into() });
    }
    // The last linearisation is at the model before the last step; a converged
    // step is below the tolerance, so it serves unless the step was large.
    let (sys, motions, sc) = match last {
        Some(l) if matches!(termination, Termination::Converged) => l,
        _ => {
            let sys = model.linearise(&robot);
            let motions = if opts.prior.is_some() { motions0.clone() } else { unseen(model, &sys, opts) };
            let sc = scale_and_project(&sys, &motions, compact);
            (sys, motions, sc)
        }
    };
    let size1 = arm_size(&sys);
    if sys.tips.is_empty() || !((size1 / size0 - 1.0).abs() < 0.05) {
        return Err(IdentifyError::Diverged {
            detail: format!("the identified arm reaches {:.1} % of its nominal size: the solve slid along a direction the data cannot see", 100.0 * size1 / size0),
        });
    }

    // The report names the motions unseen at the final model: under a prior the
    // solve held those of the nominal model, and one that becomes invisible only
    // as the residual vanishes (the uniform scale) the prior held.
    let motions = if opts.prior.is_some() { unseen(model, &sys, opts) } else { motions };
    // Diagnostics at the final model.
    let dec = decompose(&sc, opts.rank_tolerance, false);
    let dof = sys.dx.len().saturating_sub(dec.rank);
    let var = if dof > 0 { sys.dx.norm_squared() / dof as f64 } else { 0.0 };
    let mut cov = DMatrix::zeros(n, n);
    let mut noise_sigma_mm = None;
    let mut covariance = None;
    match &opts.prior {
        // The posterior P = (HᵀH/σ² + Λ)⁻¹ in scaled coordinates, σ² by
        // empirical Bayes at the answer; the unseen motions (projected out of
        // H) keep the prior's variance.
        Some(_) => {
            let ms = MapSystem::new(&sys, &sc, &widths, &total, model.eliminated_unknowns());
            let s2 = match opts.estimator {
                Estimator::Map => ms.empirical_bayes(sigma2).1,
                Estimator::TruncatedSvd => ms.truncated().1,
            };
            cov = ms.posterior_covariance(&sc, s2);
            noise_sigma_mm = Some(s2.sqrt());
            covariance = Some(cov.clone());
        }
        None => {
            for k in 0..dec.rank {
                let v = &dec.v_det[k];
                cov += v * v.transpose() * (var / (dec.sigma[k] * dec.sigma[k]));
            }
            for i in 0..n {
                for j in 0..n {
                    cov[(i, j)] /= sc.s[i] * sc.s[j];
                }
            }
        }
    }
    let std_dev: Vec<(ParamId, f64)> = set.iter().enumerate().map(|(i, id)| (id, cov[(i, i)].max(0.0).sqrt())).collect();
    let left_at_prior = match &opts.prior {
        Some(_) => super::prior::left_at_prior(&sys, &set, &widths, &std_dev),
        None => Vec::new(),
    };
    // Parameters whose scaled variance is rounding (those the unseen motions
    // consist of) have no meaningful correlation.
    let scaled_var: Vec<f64> = (0..n).map(|i| cov[(i, i)] * sc.s[i] * sc.s[i]).collect();
    let var_max = scaled_var.iter().copied().fold(0.0, f64::max);
    let meaningful = |i: usize| scaled_var[i] > 1e-12 * var_max;
    let mut correlated = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let d = (cov[(i, i)] * cov[(j, j)]).sqrt();
            if d > 0.0 && (var > 0.0 || covariance.is_some()) && meaningful(i) && meaningful(j) {
                let c = cov[(i, j)] / d;
                if c.abs() >= opts.correlation_threshold {
                    correlated.push(Correlation { a: set.ids()[i], b: set.ids()[j], correlation: c });
                }
            }
        }
    }
    let condition_number = match (dec.sigma.first(), dec.sigma.last()) {
        (Some(a), Some(b)) if *b > 0.0 => a / b,
        _ => f64::INFINITY,
    };
    // Directions undetermined at the nominal model (where the first step left them
    // at nominal), then any the final model still cannot determine.
    // Without a prior, the plain solvers' covariance (predict.rs reads it the same way).
    let (covariance, noise_sigma_mm) = match opts.prior {
        Some(_) => (covariance, noise_sigma_mm),
        None => ((dof > 0 && cov.iter().all(|v| v.is_finite())).then_some(cov), (dof > 0).then(|| var.sqrt())),
    };
    let mut undetermined: Vec<UnseenDirection> = dec0.v_extra_null.iter().map(|v| describe_null(v, &sc0.s, &set)).collect();
    undetermined.extend(dec.v_extra_null.iter().map(|v| describe_null(v, &sc.s, &set)));
    Ok(IdentifyReport {
        solver: opts.solver,
        model: model.name(),
        termination,
        iterations,
        errors: ParamVector::new(set.clone(), total.iter().copied().collect()),
        equations: sys.dx.len(),
        residual_rms_initial: rms0,
        residual_rms_final: sys.rms(),
        history,
        unseen_motions: motions,
        undetermined,
        determined_rank: dec.rank,
        singular_values: dec.sigma,
        condition_number,
        identifiability: identifiability(&sys.h, &set, opts.rank_tolerance),
        std_dev,
        correlated,
        rnn: first_rnn,
        evaluations,
        covariance,
        noise_sigma_mm,
        prior: opts.prior,
        prior_sigmas: opts.prior.map(|_| widths.clone()),
        left_at_prior,
        limited_steps,
    })
}
