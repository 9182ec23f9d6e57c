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

use super::gauge::{self, UnseenMotion};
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
    /// parameter set's entries, mm and rad (mm², mm·rad, rad²).
    pub covariance: Option<DMatrix<f64>>,
    /// The noise level estimated from the residuals, mm.
    pub noise_sigma_mm: Option<f64>,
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
struct Scaled {
    s: DVector<f64>,
    hp: DMatrix<f64>,
    gauge: Vec<DVector<f64>>,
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

/// Identifies the parameter errors of `model` starting from `nominal`.
pub fn solve(model: &dyn ErrorModel, nominal: &Robot, opts: &SolveOptions) -> Result<IdentifyReport, IdentifyError> {
    let set = model.parameters().clone();
    let n = set.len();
    if n == 0 {
        return Err(IdentifyError::ParameterSet { reason: "no parameters to identify".into() });
    }
    let sys0 = model.linearise(nominal);
    if !sys0.h.iter().chain(sys0.dx.iter()).all(|v| v.is_finite()) {
        return Err(IdentifyError::Declaration { what: "the touches give non-finite constraint values (coincident or degenerate touches)".into() });
    }
    let motions0 = unseen(model, &sys0, opts);
    let needed = n - motions0.len();
    let m = sys0.dx.len();
    if m < needed {
        return Err(IdentifyError::TooFewTouches {
            detail: format!("the {} model gives {m} equations for {needed} determinable parameters ({n} minus {} unseen motions)", model.name(), motions0.len()),
            more_needed: needed - m,
        });
    }
    let sc0 = scale_and_project(&sys0, &motions0);
    let dec0 = decompose(&sc0, opts.rank_tolerance, false);
    if opts.reject_undetermined && !dec0.v_extra_null.is_empty() {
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
    // The last linearisation with its unseen motions and scaled matrix.
    let mut last: Option<(LinearSystem, Vec<UnseenMotion>, Scaled)> = None;
    let tol_l = opts.step_tolerance_mm;
    let tol_a = opts.step_tolerance_mm / 1000.0;

    match opts.solver {
        Solver::Rnn | Solver::Svd => {
            for it in 0..opts.max_iterations {
                let sys = if it == 0 { sys0.clone() } else { model.linearise(&robot) };
                evaluations += 1;
                let motions = if it == 0 { motions0.clone() } else { unseen(model, &sys, opts) };
                let sc = scale_and_project(&sys, &motions);
                let x = match opts.solver {
                    Solver::Svd => svd_step(&decompose(&sc, opts.rank_tolerance, true), &sys.dx, n),
                    _ => {
                        let mut ro = opts.rnn;
                        ro.trace_samples = if it == 0 { opts.trace_samples } else { 0 };
                        let mut run = rnn::run(&sc.hp, &sys.dx, &ro);
                        let x = run.states.clone();
                        if it == 0 {
                            // Figures 4.8 and 5.6 plot the states as parameter errors.
                            for sample in &mut run.trace {
                                for (v, s) in sample.states.iter_mut().zip(sc.s.iter()) {
                                    *v /= s;
                                }
                            }
                            first_rnn = Some(run);
                        }
                        x
                    }
                };
                let d = to_physical(&x, &sc.s);
                let (ml, ma) = max_steps(&set, &d);
                history.push(IterationRecord { residual_rms: sys.rms(), max_length_step_mm: ml, max_angle_step_rad: ma });
                robot = robot.perturbed(&ParamVector::new(set.clone(), d.iter().copied().collect())).expect("set checked");
                total += &d;
                iterations = it + 1;
                if !(ml.is_finite() && ma.is_finite()) {
                    return Err(IdentifyError::Diverged { detail: format!("iteration {} gave a non-finite step", it + 1) });
                }
                if ml <= tol_l && ma <= tol_a {
                    termination = Termination::Converged;
                    last = Some((sys, motions, sc));
                    break;
                }
            }
        }
        Solver::Lm => {
            // Over the determined directions of the nominal linearisation.
            let r = dec0.rank;
            let mut w = DMatrix::zeros(n, r);
            for k in 0..r {
                w.set_column(k, &to_physical(&dec0.v_det[k], &sc0.s));
            }
            let problem = LmProblem { model, start: nominal.clone(), set: set.clone(), w, z: DVector::zeros(r), sys: sys0.clone(), evaluations: 0 };
            let lm = LevenbergMarquardt::new().with_patience(200).with_xtol(1e-12).with_ftol(1e-14);
            let (solved, report) = lm.minimize(problem);
            let d = &solved.w * &solved.z;
            robot = nominal.perturbed(&ParamVector::new(set.clone(), d.iter().copied().collect())).expect("set checked");
            total = d;
            evaluations = solved.evaluations;
            iterations = report.number_of_evaluations;
            history.push(IterationRecord { residual_rms: sys0.rms(), max_length_step_mm: f64::NAN, max_angle_step_rad: f64::NAN });
            termination = Termination::Lm { detail: format!("{:?}", report.termination), successful: report.termination.was_successful() };
        }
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
            let motions = unseen(model, &sys, opts);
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

    // Diagnostics at the final model.
    let dec = decompose(&sc, opts.rank_tolerance, false);
    let dof = sys.dx.len().saturating_sub(dec.rank);
    let var = if dof > 0 { sys.dx.norm_squared() / dof as f64 } else { 0.0 };
    let mut cov = DMatrix::zeros(n, n);
    for k in 0..dec.rank {
        let v = &dec.v_det[k];
        cov += v * v.transpose() * (var / (dec.sigma[k] * dec.sigma[k]));
    }
    for i in 0..n {
        for j in 0..n {
            cov[(i, j)] /= sc.s[i] * sc.s[j];
        }
    }
    let std_dev: Vec<(ParamId, f64)> = set.iter().enumerate().map(|(i, id)| (id, cov[(i, i)].max(0.0).sqrt())).collect();
    // Parameters whose scaled variance is rounding (those the unseen motions
    // consist of) have no meaningful correlation.
    let scaled_var: Vec<f64> = (0..n).map(|i| cov[(i, i)] * sc.s[i] * sc.s[i]).collect();
    let var_max = scaled_var.iter().copied().fold(0.0, f64::max);
    let meaningful = |i: usize| scaled_var[i] > 1e-12 * var_max;
    let mut correlated = Vec::new();
    for i in 0..n {
        for j in i + 1..n {
            let d = (cov[(i, i)] * cov[(j, j)]).sqrt();
            if d > 0.0 && var > 0.0 && meaningful(i) && meaningful(j) {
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
        covariance: None,
        noise_sigma_mm: None,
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
        self.sys.dx.iter().all(|v| v.is_finite()).then(|| self.sys.dx.clone())
    }

    fn jacobian(&self) -> Option<DMatrix<f64>> {
        Some(&self.sys.h * &self.w)
    }
}
