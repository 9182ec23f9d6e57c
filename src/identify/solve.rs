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

use super::gauge::{self, UnseenMotion};
use super::prior::{MapSystem, augmented_svd_step, default_prior, evidence_widths, seen_basis};
pub use super::prior::{Estimator, LEFT_AT_PRIOR, LeftAtPrior, Prior, PriorWidths};
use super::rnn::{self, RnnOptions, RnnRun};
use super::IdentifyError;
use crate::kinematics::identifiability::{DEFAULT_RANK_TOLERANCE, UnseenDirection};
use crate::kinematics::{Identifiability, ParamId, ParamSet, ParamVector, Robot};
use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::storage::Owned;
use nalgebra::{DMatrix, DVector, Dyn, MatrixView, U1, U3, Vector3};
use serde::{Deserialize, Serialize};

/// The linear identification system `H Δρ + ΔX = 0` (Eq. 4.10, 5.9) at one
/// kinematic model, with the kinematics it was built from.
#[derive(Debug, Clone, Default)]
pub struct LinearSystem {
    pub h: DMatrix<f64>,
    pub dx: DVector<f64>,
    /// The tip position at each observation, as the linearisation computed it.
    pub tips: Vec<Vector3<f64>>,
    /// The position rows of each observation's special Jacobian (reused by the
    /// unseen-motion analysis): observation `l`'s 3 × n block, column by
    /// column, at `3 n l .. 3 n (l + 1)`. Read it with
    /// [`tip_jacobian`](Self::tip_jacobian), write it with
    /// [`set_tip`](Self::set_tip).
    pub tip_jacobians: Vec<f64>,
}

impl LinearSystem {
    pub fn rms(&self) -> f64 {
        if self.dx.is_empty() { 0.0 } else { self.dx.norm() / (self.dx.len() as f64).sqrt() }
    }

    /// The number of parameters (columns of `H`).
    pub fn parameters(&self) -> usize {
        self.h.ncols()
    }

    /// The position rows of observation `l`'s special Jacobian (3 × n).
    pub fn tip_jacobian(&self, l: usize) -> MatrixView<'_, f64, U3, Dyn, U1, U3> {
        let n = self.parameters();
        MatrixView::from_slice_generic(&self.tip_jacobians[3 * n * l..3 * n * (l + 1)], U3, Dyn(n))
    }

    /// Column `c` of observation `l`'s position Jacobian.
    #[inline(always)]
    pub fn tip_column(&self, l: usize, c: usize) -> Vector3<f64> {
        let k = 3 * (self.parameters() * l + c);
        Vector3::new(self.tip_jacobians[k], self.tip_jacobians[k + 1], self.tip_jacobians[k + 2])
    }

    /// Sizes the system for `equations` rows, `parameters` columns and
    /// `observations` tips, keeping the buffers' allocations where they fit
    /// (nothing is allocated or cleared when the sizes are unchanged). The
    /// contents are left for the caller to overwrite.
    pub fn reset(&mut self, equations: usize, parameters: usize, observations: usize) {
        if self.h.shape() != (equations, parameters) {
            self.h = DMatrix::zeros(equations, parameters);
        }
        if self.dx.len() != equations {
            self.dx = DVector::zeros(equations);
        }
        self.tips.resize(observations, Vector3::zeros());
        self.tip_jacobians.resize(3 * parameters * observations, 0.0);
    }

    /// Sets observation `l`'s tip and the position rows of its special
    /// Jacobian, column by column (as many as `H` has columns).
    #[inline]
    pub fn set_tip(&mut self, l: usize, tip: Vector3<f64>, columns: impl IntoIterator<Item = Vector3<f64>>) {
        self.tips[l] = tip;
        let n = self.parameters();
        let block = &mut self.tip_jacobians[3 * n * l..3 * n * (l + 1)];
        for (chunk, c) in block.chunks_exact_mut(3).zip(columns) {
            chunk.copy_from_slice(c.as_slice());
        }
    }
}

/// An error model: anything that gives `H` and `ΔX` for a kinematic model, where
/// `H` is the exact derivative of `ΔX`.
pub trait ErrorModel {
    fn parameters(&self) -> &ParamSet;
    /// `H` and `ΔX` at `robot`, with the tips and their position Jacobians
    /// ([`LinearSystem::tips`]) for the unseen-motion analysis.
    fn linearise(&self, robot: &Robot) -> LinearSystem;
    fn name(&self) -> String;
    /// Unknowns eliminated from the rows (a fit model's plane offsets): the
    /// residual's degrees of freedom are the rows less these and the estimate's.
    fn eliminated_unknowns(&self) -> usize {
        0
    }
}

impl ErrorModel for super::planes::PlaneProblem {
    fn parameters(&self) -> &ParamSet {
        &self.set
    }
    fn linearise(&self, robot: &Robot) -> LinearSystem {
        super::planes::PlaneProblem::linearise(self, robot)
    }
    fn name(&self) -> String {
        self.model.name().to_string()
    }
    fn eliminated_unknowns(&self) -> usize {
        super::planes::PlaneProblem::eliminated_unknowns(self)
    }
}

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
const EVIDENCE_STEPS: usize = 20;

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

/// The column scales, the scaled matrix and its restriction to the determined
/// directions.
pub(super) struct Scaled {
    pub(super) s: DVector<f64>,
    pub(super) hp: DMatrix<f64>,
    pub(super) gauge: Vec<DVector<f64>>,
}

fn scale_and_project(sys: &LinearSystem, motions: &[UnseenMotion]) -> Scaled {
    let n = sys.h.ncols();
    // A column that is numerically zero (a parameter the constraints cannot see)
    // must not be blown up to unit norm, or its rounding noise would look like
    // information: scales have a floor of 1e-6 of the largest.
    let largest = (0..n).map(|i| sys.h.column(i).norm()).fold(0.0, f64::max);
    let floor = if largest > 0.0 { 1e-6 * largest } else { 1.0 };
    let s = DVector::from_iterator(n, (0..n).map(|i| sys.h.column(i).norm().max(floor)));
    let mut hp = sys.h.clone();
    for (mut c, si) in hp.column_iter_mut().zip(s.iter()) {
        c /= *si;
    }
    let gauge = gauge::scaled_basis(motions, &s);
    for g in &gauge {
        let hg = &hp * g;
        hp -= hg * g.transpose();
    }
    Scaled { s, hp, gauge }
}

/// Truncated SVD of the restricted matrix: rank, singular values, basis of the
/// determined directions and of the further undetermined ones (scaled coords).
struct Decomposition {
    rank: usize,
    sigma: Vec<f64>,
    v_det: Vec<DVector<f64>>,
    u_det: Vec<DVector<f64>>,
    v_extra_null: Vec<DVector<f64>>,
}

fn decompose(sc: &Scaled, tol: f64, with_u: bool) -> Decomposition {
    let n = sc.hp.ncols();
    // The SVD of the triangular factor R of H = Q R has H's singular values and
    // right singular vectors (U_H = Q U_R), at a fraction of the tall SVD's cost.
    let (r, q) = triangular(&sc.hp, with_u);
    let mut svd = r.svd(with_u, true);
    if let (Some(q), Some(u)) = (q, svd.u.as_ref()) {
        svd.u = Some(q * u);
    }
    let vt = svd.v_t.expect("asked for V");
    let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
    order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
    let smax = order.first().map_or(0.0, |&i| svd.singular_values[i]);
    let mut rank = 0;
    let mut sigma = Vec::new();
    let (mut v_det, mut u_det, mut null) = (Vec::new(), Vec::new(), Vec::new());
    for &i in &order {
        let sv = svd.singular_values[i];
        if sv > tol * smax && smax > 0.0 {
            rank += 1;
            sigma.push(sv);
            v_det.push(vt.row(i).transpose());
            if let Some(u) = &svd.u {
                u_det.push(u.column(i).into_owned());
            }
        } else {
            null.push(vt.row(i).transpose());
        }
    }
    // Directions the SVD did not return (fewer rows than columns) are null too.
    if vt.nrows() < n {
        let rows = vt.nrows();
        let q = vt.transpose().insert_columns(rows, n - rows, 0.0).qr().q();
        null.extend((rows..n).map(|k| q.column(k).into_owned()));
    }
    // Remove the unseen motions from the null space; what is left is further
    // undetermined.
    let mut extra: Vec<DVector<f64>> = Vec::new();
    for mut v in null {
        for g in sc.gauge.iter().chain(extra.iter()) {
            let c = g.dot(&v);
            v.axpy(-c, g, 1.0);
        }
        let nrm = v.norm();
        if nrm > 1e-6 {
            extra.push(v / nrm);
        }
    }
    Decomposition { rank, sigma, v_det, u_det, v_extra_null: extra }
}

fn describe_null(v_scaled: &DVector<f64>, s: &DVector<f64>, set: &ParamSet) -> UnseenDirection {
    let physical: Vec<f64> = v_scaled.iter().zip(s.iter()).map(|(v, s)| v / s).collect();
    let lead = physical.iter().copied().fold(0.0f64, |m, x| if x.abs() > m.abs() { x } else { m });
    let largest = v_scaled.amax();
    let combination = set
        .iter()
        .zip(v_scaled.iter().zip(&physical))
        .filter(|(_, (vs, _))| vs.abs() > 1e-3 * largest)
        .map(|(id, (_, p))| (id, p / lead))
        .collect();
    UnseenDirection { relative_singular_value: 0.0, combination }
}

/// One step of the SVD solver (scaled coordinates).
fn svd_step(dec: &Decomposition, dx: &DVector<f64>, n: usize) -> DVector<f64> {
    let mut x = DVector::zeros(n);
    for k in 0..dec.rank {
        x.axpy(-dec.u_det[k].dot(dx) / dec.sigma[k], &dec.v_det[k], 1.0);
    }
    x
}

fn to_physical(x: &DVector<f64>, s: &DVector<f64>) -> DVector<f64> {
    x.component_div(s)
}

fn max_steps(set: &ParamSet, d: &DVector<f64>) -> (f64, f64) {
    let mut l = 0.0f64;
    let mut a = 0.0f64;
    for (id, v) in set.iter().zip(d.iter()) {
        if id.is_length() { l = l.max(v.abs()) } else { a = a.max(v.abs()) }
    }
    (l, a)
}

/// Typical tip distance from the base over the observations: a collapsed arm is
/// one whose tips have moved towards the base.
fn arm_size(sys: &LinearSystem) -> f64 {
    sys.tips.iter().map(|p| p.norm()).sum::<f64>() / sys.tips.len().max(1) as f64
}

fn unseen(model: &dyn ErrorModel, sys: &LinearSystem, opts: &SolveOptions) -> Vec<UnseenMotion> {
    if opts.fix_unseen_motions { gauge::unseen_motions(model.parameters(), sys) } else { Vec::new() }
}

/// Scales the physical step `d` so that no touch's tip moves by more than
/// `bound_mm`; true if it was scaled.
fn limit_step(sys: &LinearSystem, d: &mut DVector<f64>, bound_mm: f64) -> bool {
    if !(bound_mm > 0.0) || sys.tips.is_empty() {
        return false;
    }
    let largest = (0..sys.tips.len()).map(|l| (sys.tip_jacobian(l) * &*d).norm()).fold(0.0, f64::max);
    if largest > bound_mm {
        *d *= bound_mm / largest;
        true
    } else {
        false
    }
}

/// The physical step of one outer iteration of the RNN and SVD solvers, with
/// the noise variance it was made with (under a prior).
#[allow(clippy::too_many_arguments)]
fn linear_step(
    model: &dyn ErrorModel,
    sys: &LinearSystem,
    sc: &Scaled,
    set: &ParamSet,
    total: &DVector<f64>,
    opts: &SolveOptions,
    sigma2_prev: Option<f64>,
    widths: &mut Vec<f64>,
    first: bool,
    first_rnn: &mut Option<RnnRun>,
) -> (DVector<f64>, Option<f64>) {
    let n = set.len();
    let mut ro = opts.rnn;
    ro.trace_samples = if first { opts.trace_samples } else { 0 };
    // Figures 4.8 and 5.6 plot the states as parameter errors.
    let keep_run = |mut run: RnnRun, w: Option<&DMatrix<f64>>, slot: &mut Option<RnnRun>| {
        if first {
            for sample in &mut run.trace {
                let x = DVector::from_row_slice(&sample.states);
                let full = match w {
                    Some(w) => w * x,
                    None => x,
                };
                sample.states = full.iter().zip(sc.s.iter()).map(|(v, s)| v / s).collect();
            }
            *slot = Some(run);
        }
    };
    let Some(_) = &opts.prior else {
        let x = match opts.solver {
            Solver::Svd | Solver::Lm => svd_step(&decompose(sc, opts.rank_tolerance, true), &sys.dx, n),
            Solver::Rnn => {
                let run = rnn::run(&sc.hp, &sys.dx, &ro);
                let x = run.states.clone();
                keep_run(run, None, first_rnn);
                x
            }
        };
        return (to_physical(&x, &sc.s), None);
    };
    let mut sigma2_prev = sigma2_prev;
    if opts.prior_widths != PriorWidths::Given {
        let (w, s2) = evidence_widths(opts.prior_widths, sys, sc, set, &given_widths(opts, set), widths, total, model.eliminated_unknowns(), sigma2_prev, EVIDENCE_STEPS);
        *widths = w;
        sigma2_prev = Some(s2);
    }
    let ms = MapSystem::new(sys, sc, widths, total, model.eliminated_unknowns());
    let (z, sigma2) = match opts.estimator {
        Estimator::TruncatedSvd => {
            let (z, s2, _) = ms.truncated(&sys.dx);
            (z, s2)
        }
        Estimator::Map => {
            let (z, s2, _) = ms.empirical_bayes(&sys.dx, sigma2_prev);
            match opts.solver {
                Solver::Rnn => {
                    // Eq. 5.13 with αᵢ = σ²/σ_pᵢ²: the ridge and the prior's pull.
                    let ridge = &ms.pr * s2;
                    let pull = &ms.c * s2;
                    let run = rnn::run_with_prior(&ms.hr, &sys.dx, &ridge, &pull, &ro);
                    let z = run.states.clone();
                    keep_run(run, Some(&ms.w), first_rnn);
                    (z, s2)
                }
                Solver::Svd | Solver::Lm => {
                    let x0 = total.component_mul(&sc.s);
                    let _ = z;
                    (augmented_svd_step(&ms, &sys.dx, &x0, s2), s2)
                }
            }
        }
    };
    (to_physical(&(&ms.w * z), &sc.s), Some(sigma2))
}

/// The given prior's widths of `set` (empty without a prior).
fn given_widths(opts: &SolveOptions, set: &ParamSet) -> Vec<f64> {
    opts.prior.map(|p| p.widths(set)).unwrap_or_default()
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
    let needed = n - motions0.len();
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
    let sc0 = scale_and_project(&sys0, &motions0);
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
        // The trust region's radius: the stated bound at first, doubled after a
        // step that lowered the residual (up to 64 times the bound, so a start
        // far from the answer is not held to 2 mm an iteration), quartered
        // after one that raised it (down to a 64th).
        let mut radius = opts.trust_region_mm;
        let mut previous_rms = f64::INFINITY;
        for it in 0..opts.max_iterations {
            let sys = if it == 0 { sys0.clone() } else { model.linearise(&robot) };
            evaluations += 1;
            if it > 0 {
                radius = if sys.rms() < previous_rms { (2.0 * radius).min(64.0 * opts.trust_region_mm) } else { (radius / 4.0).max(opts.trust_region_mm / 64.0) };
            }
            previous_rms = sys.rms();
            // Under a prior the unseen motions are those of the nominal model,
            // held for every iteration: what becomes (nearly) invisible only as
            // the residual shrinks to the noise, like the uniform scale, the
            // prior holds, and a set that changed from one iteration to the next
            // would move the answer with it.
            let motions = if it == 0 || opts.prior.is_some() { motions0.clone() } else { unseen(model, &sys, opts) };
            let sc = scale_and_project(&sys, &motions);
            let (mut d, s2) = linear_step(model, &sys, &sc, &set, &total, opts, sigma2, &mut widths, it == 0, &mut first_rnn);
            sigma2 = s2;
            let limited = opts.prior.is_some() && limit_step(&sys, &mut d, radius);
            limited_steps += limited as usize;
            let (ml, ma) = max_steps(&set, &d);
            history.push(IterationRecord { residual_rms: sys.rms(), max_length_step_mm: ml, max_angle_step_rad: ma });
            if !(ml.is_finite() && ma.is_finite()) {
                return Err(IdentifyError::Diverged { detail: format!("iteration {} gave a non-finite step", it + 1) });
            }
            robot = robot.perturbed(&ParamVector::new(set.clone(), d.iter().copied().collect())).expect("set checked");
            total += &d;
            iterations = it + 1;
            if !limited && ml <= tol_l && ma <= tol_a {
                termination = Termination::Converged;
                last = Some((sys, motions, sc));
                break;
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
            sigma2 = Some(ms.empirical_bayes(&sys0.dx, None).1);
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
            let sc = scale_and_project(&sys, &motions0);
            let s2 = if opts.prior_widths != PriorWidths::Given {
                let (w, s2) = evidence_widths(opts.prior_widths, &sys, &sc, &set, &given_widths(opts, &set), &widths, &d, model.eliminated_unknowns(), sigma2, EVIDENCE_STEPS);
                widths = w;
                s2
            } else {
                MapSystem::new(&sys, &sc, &widths, &d, model.eliminated_unknowns()).empirical_bayes(&sys.dx, sigma2).1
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
            let sc = scale_and_project(&sys, &motions);
            (sys, motions, sc)
        }
    };
    let size0 = arm_size(&sys0);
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
                Estimator::Map => ms.empirical_bayes(&sys.dx, sigma2).1,
                Estimator::TruncatedSvd => ms.truncated(&sys.dx).1,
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
        residual_rms_initial: sys0.rms(),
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

/// The triangular factor of `h = Q R` (and Q if asked); a matrix with fewer rows
/// than columns is returned as it is.
fn triangular(h: &DMatrix<f64>, with_q: bool) -> (DMatrix<f64>, Option<DMatrix<f64>>) {
    if h.nrows() <= h.ncols() {
        return (h.clone(), with_q.then(|| DMatrix::identity(h.nrows(), h.nrows())));
    }
    let qr = h.clone().qr();
    let q = with_q.then(|| qr.q());
    (qr.r(), q)
}

/// [`Identifiability`] of a constraint matrix, with columns that are zero up to
/// rounding (below 1e-9 of the largest: a parameter the constraints cannot see,
/// like θ1 for general planes, whose column cancels only to rounding) set to
/// exactly zero first — the analysis scales every non-zero column to unit length,
/// which would turn such rounding into an apparently well-determined direction.
pub fn identifiability(h: &DMatrix<f64>, set: &ParamSet, tolerance: f64) -> Identifiability {
    let norms: Vec<f64> = h.column_iter().map(|c| c.norm()).collect();
    let largest = norms.iter().copied().fold(0.0, f64::max);
    let mut h = h.clone();
    for (k, n) in norms.iter().enumerate() {
        if *n <= 1e-9 * largest {
            h.column_mut(k).fill(0.0);
        }
    }
    // R of H = Q R has H's singular values, right singular vectors and column
    // norms: analyse the small square factor instead of the tall matrix.
    Identifiability::analyse(&triangular(&h, false).0, set, tolerance)
}

/// The nonlinear problem for Levenberg–Marquardt, over `Δρ = W z`.
struct LmProblem<'a> {
    model: &'a dyn ErrorModel,
    start: Robot,
    set: ParamSet,
    w: DMatrix<f64>,
    z: DVector<f64>,
    /// Under a prior, `σ / σ_pᵢ` per parameter: the rows `σ Δρᵢ / σ_pᵢ` appended
    /// to the residuals make the least-squares objective the MAP one.
    prior: Option<DVector<f64>>,
    sys: LinearSystem,
    evaluations: usize,
}

impl LeastSquaresProblem<f64, Dyn, Dyn> for LmProblem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, Dyn>;
    type ParameterStorage = Owned<f64, Dyn>;

    fn set_params(&mut self, z: &DVector<f64>) {
        self.z.copy_from(z);
        let d = &self.w * z;
        let robot = self.start.perturbed(&ParamVector::new(self.set.clone(), d.iter().copied().collect())).expect("set checked");
        self.sys = self.model.linearise(&robot);
        self.evaluations += 1;
    }

    fn params(&self) -> DVector<f64> {
        self.z.clone()
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        if !self.sys.dx.iter().all(|v| v.is_finite()) {
            return None;
        }
        Some(match &self.prior {
            None => self.sys.dx.clone(),
            Some(p) => {
                let d = &self.w * &self.z;
                let m = self.sys.dx.len();
                let mut r = DVector::zeros(m + p.len());
                r.rows_mut(0, m).copy_from(&self.sys.dx);
                r.rows_mut(m, p.len()).copy_from(&d.component_mul(p));
                r
            }
        })
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        let hw = &self.sys.h * &self.w;
        Some(match &self.prior {
            None => hw,
            Some(p) => {
                let (m, n, r) = (hw.nrows(), p.len(), self.w.ncols());
                let mut j = DMatrix::zeros(m + n, r);
                j.rows_mut(0, m).copy_from(&hw);
                for i in 0..n {
                    for k in 0..r {
                        j[(m + i, k)] = p[i] * self.w[(i, k)];
                    }
                }
                j
            }
        })
    }
}
