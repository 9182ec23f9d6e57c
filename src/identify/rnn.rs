//! The Hopfield recurrent network of thesis §4.2–4.3 and §5.3.
//!
//! Energy (Eq. 5.13): `E = ½(‖H x + ΔX‖² + α‖x‖²)`; in network form (Eq. 5.14)
//! with connection weights `T = −(HᵀH + αI)` (Eq. 5.15, with the sign of α the
//! energy needs; the thesis prints +α) and input currents `I = −HᵀΔX` (Eq. 5.16);
//! neuron dynamics `dx/dt = μ (T x + I)` (Eq. 4.16 / 5.17) from `x(0) = 0`.
//!
//! The linear network's trajectory is computed exactly: with `HᵀH = Q Λ Qᵀ`,
//! `x(t) = Σ_k q_k c_k (1 − e^{−μ(λ_k+α)t}) / (λ_k+α)`, `c = Qᵀ I`. That gives the
//! settling time and the energy and states over time of Figures 4.8 and 5.6
//! without integrating a stiff ODE. The sigmoid-neuron variant of Eq. 4.7–4.8
//! (`du/dt = μ (T g(u) + I)`, `g(u) = V tanh(u / V)`, the leakage term dropped as
//! §4.2 does for high gain) is integrated numerically by a linearly implicit
//! (Rosenbrock–Euler) integrator with step doubling, which stays stable across the
//! network's widely spread time constants.
//!
//! The neurons carry column-scaled parameters (each column of `H` of unit norm),
//! as the thesis's choice of cm and rad for Figure 5.6 balances them.
//!
//! With a physical prior on the errors ([`run_with_prior`]) the α of Eq. 5.13
//! becomes a weight per neuron, `αᵢ = σ²/σ_pᵢ²` (noise variance over the prior
//! variance of that error), written as a symmetric ridge matrix `R` once the
//! neurons are restricted to the directions the data can see; the energy is
//! `E = ½(‖H x + ΔX‖² + α‖x‖² + xᵀ R x) + pᵀ x`, where `p` is the prior's
//! gradient at a zero step (it pulls the total error of the outer iteration, not
//! only this step, towards nominal), and the network is `T = −(HᵀH + αI + R)`,
//! `I = −HᵀΔX − p`.

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use serde::{Deserialize, Serialize};

/// Network constants.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RnnOptions {
    /// Learning rate μ (Eq. 4.16); the thesis uses 10⁶.
    pub mu: f64,
    /// Regularisation α (Eq. 5.13) relative to the largest eigenvalue of `HᵀH`.
    /// The outer iteration removes its bias: a step of zero is its fixed point only
    /// where the unregularised gradient vanishes.
    pub alpha_relative: f64,
    /// `Some(V)`: sigmoid neurons saturating at ±V (scaled units), integrated
    /// numerically; `None`: linear neurons, solved exactly.
    pub sigmoid_saturation: Option<f64>,
    /// Samples of the trajectory to keep for the report.
    pub trace_samples: usize,
}

impl Default for RnnOptions {
    fn default() -> Self {
        RnnOptions { mu: 1e6, alpha_relative: 1e-10, sigmoid_saturation: None, trace_samples: 0 }
    }
}

/// One sample of the network's trajectory.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RnnSample {
    pub time: f64,
    pub energy: f64,
    /// Neuron states (scaled units from [`run`]; the identification report
    /// converts them to parameter errors).
    pub states: Vec<f64>,
}

/// The outcome of one network run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RnnRun {
    /// The neuron states at `final_time` (scaled units).
    #[serde(skip)]
    pub states: DVector<f64>,
    /// α of Eq. 5.13: the numerical floor `alpha_relative · λ_max` plus, under a
    /// prior, the mean of the per-neuron weights αᵢ.
    pub alpha: f64,
    pub mu: f64,
    /// Time for the states to come within 2 % of their final value (the control
    /// engineer's settling time).
    pub settling_time: f64,
    /// Time at which the states are taken as the answer: within 1e-10 of the
    /// final value for the linear network, or where the integrator stopped.
    pub final_time: f64,
    pub initial_energy: f64,
    pub final_energy: f64,
    /// Integrator steps (0 for the exact linear solution).
    pub steps: usize,
    pub trace: Vec<RnnSample>,
}

/// `HᵀH`: each entry is the dot product of two columns, formed as `tr_mul`
/// forms it, and the lower triangle is the upper one mirrored — the same
/// numbers for half the products.
pub fn gram(h: &DMatrix<f64>) -> DMatrix<f64> {
    let n = h.ncols();
    let mut a = DMatrix::zeros(n, n);
    for j in 0..n {
        let cj = h.column(j);
        for i in 0..=j {
            let v = h.column(i).dot(&cj);
            a[(i, j)] = v;
            a[(j, i)] = v;
        }
    }
    a
}

/// The prior's terms of the energy: the ridge matrix `R` and the linear pull `p`.
struct PriorTerms<'a> {
    ridge: Option<&'a DMatrix<f64>>,
    pull: Option<&'a DVector<f64>>,
}

fn energy(h: &DMatrix<f64>, dx: &DVector<f64>, alpha: f64, prior: &PriorTerms<'_>, x: &DVector<f64>) -> f64 {
    let ridge = prior.ridge.map_or(0.0, |r| x.dot(&(r * x)));
    let pull = prior.pull.map_or(0.0, |p| p.dot(x));
    0.5 * ((h * x + dx).norm_squared() + alpha * x.norm_squared() + ridge) + pull
}

/// Runs the network for `H x + ΔX = 0` (`h` already column-scaled).
pub fn run(h: &DMatrix<f64>, dx: &DVector<f64>, opts: &RnnOptions) -> RnnRun {
    run_inner(h, None, dx, &PriorTerms { ridge: None, pull: None }, opts)
}

/// Runs the network for `H x + ΔX = 0` under a prior: the ridge `R` (symmetric,
/// positive semi-definite, the per-neuron αᵢ of Eq. 5.13 in the neurons'
/// coordinates) and the pull `p` (the prior's gradient at a zero step), so that
/// the equilibrium is `(HᵀH + αI + R) x = −HᵀΔX − p`.
pub fn run_with_prior(h: &DMatrix<f64>, dx: &DVector<f64>, ridge: &DMatrix<f64>, pull: &DVector<f64>, opts: &RnnOptions) -> RnnRun {
    run_inner(h, None, dx, &PriorTerms { ridge: Some(ridge), pull: Some(pull) }, opts)
}

/// [`run_with_prior`] with `HᵀH` given (`gram`, as [`gram`] forms it), when the
/// caller has it already.
pub fn run_with_prior_gram(h: &DMatrix<f64>, hth: &DMatrix<f64>, dx: &DVector<f64>, ridge: &DMatrix<f64>, pull: &DVector<f64>, opts: &RnnOptions) -> RnnRun {
    run_inner(h, Some(hth), dx, &PriorTerms { ridge: Some(ridge), pull: Some(pull) }, opts)
}

fn run_inner(h: &DMatrix<f64>, hth: Option<&DMatrix<f64>>, dx: &DVector<f64>, prior: &PriorTerms<'_>, opts: &RnnOptions) -> RnnRun {
    let n = h.ncols();
    let mut a = match hth {
        Some(g) => g.clone(),
        None => gram(h),
    };
    if let Some(r) = prior.ridge {
        a += r;
    }
    let mut input = -h.tr_mul(dx); // Eq. 5.16
    if let Some(p) = prior.pull {
        input -= p;
    }
    // The sigmoid network needs T = −(HᵀH + αI) itself; the linear one only its
    // eigen-decomposition.
    let (eig, a) = match opts.sigmoid_saturation {
        None => (SymmetricEigen::new(a), None),
        Some(_) => (SymmetricEigen::new(a.clone()), Some(a)),
    };
    let lmax = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
    let alpha = opts.alpha_relative * lmax;
    let mu = opts.mu;
    let e0 = energy(h, dx, alpha, prior, &DVector::zeros(n));
    match opts.sigmoid_saturation {
        None => {
            let lam: Vec<f64> = eig.eigenvalues.iter().map(|l| l.max(0.0) + alpha).collect();
            let c = eig.eigenvectors.transpose() * &input;
            // Final state in eigen-coordinates; a mode with λ + α = 0 has no current
            // in exact arithmetic, and is left at zero.
            let xinf: Vec<f64> = (0..n).map(|k| if lam[k] > 0.0 { c[k] / lam[k] } else { 0.0 }).collect();
            // e^{−μ(λ+α)t} of each mode. Past an exponent of −746 the
            // exponential is exactly zero in double precision (e⁻⁷⁴⁶ is below
            // half the smallest subnormal), so the call is skipped there: the
            // same numbers, and most of the fast modes' exponentials the
            // bisection for the final time would otherwise evaluate.
            let decay = |k: usize, t: f64| -> f64 {
                let x = -mu * lam[k] * t;
                if x <= -746.0 { 0.0 } else { x.exp() }
            };
            let state_at = |t: f64| -> DVector<f64> {
                let y = DVector::from_iterator(n, (0..n).map(|k| xinf[k] * (1.0 - decay(k, t))));
                &eig.eigenvectors * y
            };
            let norm_inf = xinf.iter().map(|v| v * v).sum::<f64>().sqrt();
            let err_at = |t: f64| (0..n).map(|k| (xinf[k] * decay(k, t)).powi(2)).sum::<f64>().sqrt();
            // The times need three digits, not sixteen: bisect to 1e-4 relative.
            let time_to = |frac: f64| -> f64 {
                if norm_inf == 0.0 {
                    return 0.0;
                }
                let target = frac * norm_inf;
                let mut hi = 1.0 / (mu * lmax.max(1e-300));
                while err_at(hi) > target && hi < 1e300 {
                    hi *= 2.0;
                }
                let mut lo = 0.0;
                for _ in 0..200 {
                    let mid = 0.5 * (lo + hi);
                    if err_at(mid) > target { lo = mid } else { hi = mid }
                    if hi - lo <= 1e-4 * hi {
                        break;
                    }
                }
                hi
            };
            let settling_time = time_to(0.02);
            let final_time = time_to(1e-10);
            let states = state_at(final_time);
            let trace = sample_times(settling_time, final_time, opts.trace_samples)
                .into_iter()
                .map(|t| {
                    let x = state_at(t);
                    RnnSample { time: t, energy: energy(h, dx, alpha, prior, &x), states: x.iter().copied().collect() }
                })
                .collect();
            let final_energy = energy(h, dx, alpha, prior, &states);
            RnnRun { states, alpha: alpha + mean_diagonal(prior.ridge), mu, settling_time, final_time, initial_energy: e0, final_energy, steps: 0, trace }
        }
        Some(v) => {
            let mut run = sigmoid(h, dx, &a.expect("kept for the sigmoid network"), &input, alpha, prior, mu, v, lmax, e0, opts.trace_samples);
            run.alpha += mean_diagonal(prior.ridge);
            run
        }
    }
}

/// The mean per-neuron α of a ridge (0 without one), for the report.
fn mean_diagonal(r: Option<&DMatrix<f64>>) -> f64 {
    r.map_or(0.0, |r| if r.nrows() == 0 { 0.0 } else { r.trace() / r.nrows() as f64 })
}

/// Log-spaced sample times, denser around the settling time.
fn sample_times(settling: f64, end: f64, count: usize) -> Vec<f64> {
    if count == 0 || !(end > 0.0) {
        return Vec::new();
    }
    let start = (settling.max(end * 1e-12)) * 1e-3;
    let (l0, l1) = (start.ln(), end.ln());
    let mut t = vec![0.0];
    t.extend((0..count.saturating_sub(1)).map(|i| (l0 + (l1 - l0) * i as f64 / (count.saturating_sub(2).max(1)) as f64).exp()));
    t
}

/// Eq. 4.7–4.8 with sigmoid neurons, by linearly implicit Euler with step doubling.
#[allow(clippy::too_many_arguments)]
fn sigmoid(h: &DMatrix<f64>, dx: &DVector<f64>, a: &DMatrix<f64>, input: &DVector<f64>, alpha: f64, prior: &PriorTerms<'_>, mu: f64, sat: f64, lmax: f64, e0: f64, samples: usize) -> RnnRun {
    let n = a.nrows();
    let t_mat = -(a + DMatrix::identity(n, n) * alpha); // Eq. 5.15
    let g = |u: &DVector<f64>| u.map(|x| sat * (x / sat).tanh());
    let gp = |u: &DVector<f64>| u.map(|x| 1.0 / (x / sat).cosh().powi(2));
    let f = |u: &DVector<f64>| (&t_mat * g(u) + input) * mu;
    // One linearly implicit Euler step: (I − h J) k = h f(u), J = μ T diag(g'(u)).
    let step = |u: &DVector<f64>, dt: f64| -> Option<DVector<f64>> {
        let d = gp(u);
        let mut jm = &t_mat * mu;
        for (j, mut col) in jm.column_iter_mut().enumerate() {
            col *= d[j];
        }
        let m = DMatrix::identity(n, n) - jm * dt;
        let k = m.lu().solve(&(f(u) * dt))?;
        Some(u + k)
    };
    let mut u = DVector::zeros(n);
    let mut t = 0.0;
    let mut dt = 1e-3 / (mu * lmax.max(1e-300));
    let mut steps = 0;
    let mut trace = Vec::new();
    let mut settling_time = f64::NAN;
    let tol = 1e-9 * (1.0 + input.norm() / lmax.max(1e-300));
    let mut history: Vec<(f64, DVector<f64>)> = vec![(0.0, DVector::zeros(n))];
    while steps < 100_000 {
        let (Some(full), Some(half)) = (step(&u, dt), step(&u, dt / 2.0)) else { break };
        let Some(two) = step(&half, dt / 2.0) else { break };
        let err = (&two - &full).norm();
        if err <= tol || dt < 1e-300 {
            // Richardson: the two half steps and the full one give a second-order state.
            let next = &two * 2.0 - &full;
            let change = (&next - &u).norm();
            u = next;
            t += dt;
            steps += 1;
            history.push((t, g(&u)));
            if change <= 1e-13 * (1.0 + u.norm()) && f(&u).norm() * dt <= 1e-13 * (1.0 + u.norm()) {
                break;
            }
            dt *= if err < tol / 4.0 { 2.0 } else { 1.0 };
        } else {
            dt /= 2.0;
        }
    }
    let states = g(&u);
    let fin = states.norm();
    for (ti, x) in &history {
        if (x - &states).norm() <= 0.02 * fin {
            settling_time = *ti;
            break;
        }
    }
    if let Some(stride) = history.len().checked_div(samples) {
        let stride = stride.max(1);
        for (ti, x) in history.iter().step_by(stride) {
            trace.push(RnnSample { time: *ti, energy: energy(h, dx, alpha, prior, x), states: x.iter().copied().collect() });
        }
    }
    let final_energy = energy(h, dx, alpha, prior, &states);
    RnnRun { states, alpha, mu, settling_time, final_time: t, initial_energy: e0, final_energy, steps, trace }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The exact trajectory solves the ODE: compare with a fine explicit RK4
    /// integration of Eq. 5.17 on a small well-conditioned system, and the final
    /// state with the regularised normal equations.
    #[test]
    fn exact_trajectory_matches_rk4_and_normal_equations() {
        let h = DMatrix::from_row_slice(4, 3, &[1.0, 0.2, 0.0, 0.1, 0.9, 0.3, 0.0, 0.4, 1.1, 0.5, 0.0, 0.2]);
        let dx = DVector::from_row_slice(&[0.3, -0.2, 0.1, 0.05]);
        let opts = RnnOptions { mu: 1.0, alpha_relative: 1e-3, sigmoid_saturation: None, trace_samples: 20 };
        let run = run(&h, &dx, &opts);
        let a = h.transpose() * &h;
        let lmax = SymmetricEigen::new(a.clone()).eigenvalues.max();
        let alpha = 1e-3 * lmax;
        let want = -(a.clone() + DMatrix::identity(3, 3) * alpha).lu().solve(&(h.transpose() * &dx)).unwrap();
        assert!((&run.states - &want).norm() < 1e-9, "{} vs {}", run.states, want);
        // RK4 to one sample time in the trace.
        let sample = &run.trace[run.trace.len() / 2];
        let t_mat = -(a + DMatrix::identity(3, 3) * alpha);
        let i = -(h.transpose() * &dx);
        let f = |x: &DVector<f64>| &t_mat * x + &i;
        let steps = 20_000;
        let dt = sample.time / steps as f64;
        let mut x = DVector::zeros(3);
        for _ in 0..steps {
            let k1 = f(&x);
            let k2 = f(&(&x + &k1 * (dt / 2.0)));
            let k3 = f(&(&x + &k2 * (dt / 2.0)));
            let k4 = f(&(&x + &k3 * dt));
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
        }
        let exact = DVector::from_row_slice(&sample.states);
        assert!((&x - &exact).norm() < 1e-9, "{x} vs {exact}");
        // Eq. 4.17: the energy never rises along the trajectory.
        for w in run.trace.windows(2) {
            assert!(w[1].energy <= w[0].energy + 1e-15);
        }
    }

    /// Under a prior the equilibrium is the MAP step of the augmented normal
    /// equations `(HᵀH + αI + R) x = −HᵀΔX − p`, and the energy (which now
    /// includes the ridge and the pull) still never rises.
    #[test]
    fn prior_network_settles_at_the_map_step() {
        let h = DMatrix::from_row_slice(4, 3, &[1.0, 0.2, 0.0, 0.1, 0.9, 0.3, 0.0, 0.4, 1.1, 0.5, 0.0, 0.2]);
        let dx = DVector::from_row_slice(&[0.3, -0.2, 0.1, 0.05]);
        let ridge = DMatrix::from_row_slice(3, 3, &[0.5, 0.1, 0.0, 0.1, 0.2, 0.0, 0.0, 0.0, 2.0]);
        let pull = DVector::from_row_slice(&[0.05, -0.1, 0.2]);
        let opts = RnnOptions { mu: 1.0, alpha_relative: 1e-9, sigmoid_saturation: None, trace_samples: 20 };
        let run = run_with_prior(&h, &dx, &ridge, &pull, &opts);
        let a = h.transpose() * &h;
        let lmax = SymmetricEigen::new(a.clone() + &ridge).eigenvalues.max();
        let want = -(a + &ridge + DMatrix::identity(3, 3) * (1e-9 * lmax)).lu().solve(&(h.transpose() * &dx + &pull)).unwrap();
        assert!((&run.states - &want).norm() < 1e-9, "{} vs {}", run.states, want);
        // Without the prior the answer differs: the test sees the ridge.
        assert!((&run.states - &super::run(&h, &dx, &opts).states).norm() > 1e-2);
        for w in run.trace.windows(2) {
            assert!(w[1].energy <= w[0].energy + 1e-15);
        }
        let sig = run_with_prior(&h, &dx, &ridge, &pull, &RnnOptions { mu: 1e6, sigmoid_saturation: Some(10.0), ..opts });
        assert!((&sig.states - &run.states).norm() < 1e-6 * run.states.norm(), "{} vs {}", sig.states, run.states);
    }

    /// With a saturation far above the states, the sigmoid network settles where
    /// the linear one does.
    #[test]
    fn sigmoid_network_reaches_the_linear_equilibrium() {
        let h = DMatrix::from_row_slice(4, 3, &[1.0, 0.2, 0.0, 0.1, 0.9, 0.3, 0.0, 0.4, 1.1, 0.5, 0.0, 0.2]);
        let dx = DVector::from_row_slice(&[0.3, -0.2, 0.1, 0.05]);
        let lin = run(&h, &dx, &RnnOptions { mu: 1e6, alpha_relative: 1e-6, ..Default::default() });
        let sig = run(&h, &dx, &RnnOptions { mu: 1e6, alpha_relative: 1e-6, sigmoid_saturation: Some(10.0), trace_samples: 10 });
        assert!((&lin.states - &sig.states).norm() < 1e-6 * lin.states.norm(), "{} vs {}", lin.states, sig.states);
        assert!(sig.final_energy <= sig.initial_energy);
    }
}
