//! Model-based accuracy compensation (thesis §7.3): given a target pose `T_d`
//! and its nominal inverse solution `q_n` (Eq. 7.6), find the joint change `dq`
//! with `F_c(q_n + dq) = T_d` (Eq. 7.7), `F_c` the calibrated model.
//!
//! * [`newton_raphson`]: Eq. 7.8–7.12, `δq = J⁻¹ dx` repeated.
//! * [`pisigma`]: the Pi-sigma network of Chapter 6 (Eq. 6.4–6.11) and the
//!   1-DoF example of §6.4.
//! * [`accuracy_model`]: the generic accuracy model of §6.5 (Tables 6.1, 6.2)
//!   with the back-propagation comparator [`backprop`].
//! * [`rnn`]: the Hopfield compensator of Eq. 7.13–7.21: energy
//!   `E = ½ eᵀQe + ½ δqᵀΛδq` with `e = Δx − J δq` (Eq. 7.13), weights
//!   `T = −(JᵀQJ + Λ)` (Eq. 7.15), currents `I = JᵀQΔx` (Eq. 7.16), dynamics
//!   `dδq/dt = μ (T δq + I)` (Eq. 7.17) from `δq(0) = 0`, i.e. the state-space
//!   system `A = −μ(JᵀQJ + Λ)`, `B = μJᵀQ` of Eq. 7.20–7.21 driven by `u = Δx`.
//!
//! **Sign.** The thesis writes `dT = T_a − T_d` (Eq. 7.9) and `δq = J⁻¹dx`; a
//! step that removes the error needs `J δq = T_d − T_a`. Here `Δx` is always
//! *target minus actual* ([`pose_error`]`(T_d, T_a)`), so both algorithms step
//! towards the target.
//!
//! **Units.** `Δx = [dp; δ]` and `J` are taken in cm and rad, the units of the
//! thesis's path (Eq. 7.26); they make the condition number of `J` at the
//! singular study's posture 1.05·10⁴ with the standard model, as the thesis's
//! footnote 10 states (1.058·10⁴; the test `units_match_footnote_10` checks it).
//! `Q`, `Λ` and `μ` mean what they mean in the thesis only in those units.
//!
//! **μ and time.** The linear network is solved exactly, as the identifier's
//! ([`crate::identify::rnn`]): with `M = diag(μ)` and `H = JᵀQJ + Λ`, the
//! symmetric `S = M^½ H M^½ = V D Vᵀ` gives
//! `δq(t) = M^½ V diag((1 − e^{−d t}) / d) Vᵀ M^½ JᵀQΔx` (a mode with `d = 0`
//! grows as `t`). Its equilibrium `(JᵀQJ + Λ)⁻¹JᵀQΔx` does not depend on μ; μ
//! matters because the thesis takes the state at the end of a finite simulation
//! window (linsim's `[tstart, tfinal]`), so each mode of `H` has settled only if
//! `μ h t_f ≫ 1`. That is how Tables 7.3–7.5 can differ with μ alone: at μ = 10
//! even the stiff modes are caught half way, at μ = 10⁶ all but the near-singular
//! mode have settled, at μ = 10⁸ that one has too and with λ = 0 it carries the
//! large, opposite J4/J6 swing. The window is [`RnnCompOptions::network_time`];
//! `None` takes the equilibrium.

pub mod accuracy_model;
pub mod backprop;
pub mod inverse_nn;
pub mod path;
pub mod pisigma;

use crate::kinematics::transform::pose_error;
use crate::kinematics::{Joints, Pose, Robot};
use nalgebra::{Matrix6, Vector6};
use serde::{Deserialize, Serialize};

/// mm per length unit of the compensation network (cm; module doc).
pub const NETWORK_LENGTH_MM: f64 = 10.0;

/// Position and orientation error of a pose, in length (mm) and angle (rad).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Residual {
    pub position_mm: f64,
    pub orientation_rad: f64,
}

impl Residual {
    /// The error that remains from `actual` to `target`.
    pub fn between(target: &Pose, actual: &Pose) -> Self {
        let e = pose_error(target, actual);
        Residual { position_mm: e.fixed_rows::<3>(0).norm(), orientation_rad: e.fixed_rows::<3>(3).norm() }
    }
}

/// Why an iteration stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// Residual within the tolerances.
    Converged,
    /// The joint step fell below the encoder resolution.
    StepBelowResolution,
    /// The iteration budget ran out (the thesis's "one / two iterations").
    IterationLimit,
    /// The Jacobian could not be inverted (N-R at a singularity).
    SingularJacobian,
    /// A non-finite step.
    Diverged,
}

/// The outcome of one compensation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompensationReport {
    /// The compensated joint command `q_n + dq` (rad).
    pub joints: Joints,
    /// `dq` (rad).
    pub correction: [f64; 6],
    /// Jacobian steps taken.
    pub iterations: usize,
    /// Residual of the calibrated model at `q_n`, then after each step.
    pub history: Vec<Residual>,
    pub termination: Termination,
}

impl CompensationReport {
    /// The residual after the last step.
    pub fn residual(&self) -> Residual {
        *self.history.last().expect("history starts with the initial residual")
    }

    pub fn initial(&self) -> Residual {
        self.history[0]
    }

    /// The largest joint correction (rad).
    pub fn max_correction(&self) -> f64 {
        self.correction.iter().fold(0.0, |m, c| m.max(c.abs()))
    }
}

/// Stopping rules shared by both algorithms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Stop {
    pub max_iterations: usize,
    pub tol_mm: f64,
    pub tol_rad: f64,
    /// Joint encoder resolution (rad): a smaller step ends the iteration (§7.3.1).
    pub resolution_rad: f64,
}

impl Default for Stop {
    /// Two iterations (§7.3.3), 1 µm / 1 µrad, and a resolution of 1e-7 rad
    /// (far finer than a PUMA encoder, so that it does not stop the thesis's
    /// two iterations early).
    fn default() -> Self {
        Stop { max_iterations: 2, tol_mm: 1e-3, tol_rad: 1e-6, resolution_rad: 1e-7 }
    }
}

/// What to compensate: the nominal model (whose Jacobian is used, §7.3.2), the
/// calibrated model `F_c`, the target and its nominal joints.
#[derive(Debug, Clone, Copy)]
pub struct Task<'a> {
    pub nominal: &'a Robot,
    pub calibrated: &'a Robot,
    pub target: &'a Pose,
    pub q_nominal: &'a Joints,
}

/// `Δx` in network units (cm, rad): target minus actual.
fn inaccuracy(target: &Pose, actual: &Pose) -> Vector6<f64> {
    let mut e = pose_error(target, actual);
    for i in 0..3 {
        e[i] /= NETWORK_LENGTH_MM;
    }
    e
}

/// The ordinary Jacobian (Appendix 3) in network units (cm, rad).
pub fn network_jacobian(robot: &Robot, q: &Joints) -> Matrix6<f64> {
    let mut j = robot.jacobian(q);
    for r in 0..3 {
        for c in 0..6 {
            j[(r, c)] /= NETWORK_LENGTH_MM;
        }
    }
    j
}

/// The shared outer loop: `step(q, Δx)` returns the joint change or a termination.
fn iterate(task: &Task<'_>, stop: &Stop, mut step: impl FnMut(&Joints, &Vector6<f64>) -> Result<Vector6<f64>, Termination>) -> CompensationReport {
    let mut q = *task.q_nominal;
    let mut actual = task.calibrated.fk(&q);
    let mut history = vec![Residual::between(task.target, &actual)];
    let mut iterations = 0;
    let termination = loop {
        let r = *history.last().expect("non-empty");
        if r.position_mm <= stop.tol_mm && r.orientation_rad <= stop.tol_rad {
            break Termination::Converged;
        }
        if iterations == stop.max_iterations {
            break Termination::IterationLimit;
        }
        let dx = inaccuracy(task.target, &actual);
        let dq = match step(&q, &dx) {
            Ok(dq) => dq,
            Err(t) => break t,
        };
        if dq.iter().any(|v| !v.is_finite()) {
            break Termination::Diverged;
        }
        for i in 0..6 {
            q[i] += dq[i];
        }
        iterations += 1;
        actual = task.calibrated.fk(&q);
        history.push(Residual::between(task.target, &actual));
        if dq.amax() < stop.resolution_rad {
            break Termination::StepBelowResolution;
        }
    };
    let correction = std::array::from_fn(|i| q[i] - task.q_nominal[i]);
    CompensationReport { joints: q, correction, iterations, history, termination }
}

/// Newton–Raphson compensation (Eq. 7.8–7.12): `δq = J⁻¹ Δx` with the nominal
/// model's ordinary Jacobian at the current joints, until [`Stop`].
pub fn newton_raphson(task: &Task<'_>, stop: &Stop) -> CompensationReport {
    iterate(task, stop, |q, dx| {
        let j = network_jacobian(task.nominal, q);
        j.lu().solve(dx).ok_or(Termination::SingularJacobian)
    })
}

/// The RNN compensator's constants (Eq. 7.13–7.17), in network units (cm, rad).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RnnCompOptions {
    /// Diagonal of Q (Eq. 7.13): weights of the three position and three
    /// orientation rows.
    pub q: [f64; 6],
    /// Diagonal of Λ (Eq. 7.13), the regulation λ_i.
    pub lambda: [f64; 6],
    /// Diagonal of μ (Eq. 7.17), the learning rate η of Tables 7.3–7.5.
    pub mu: [f64; 6],
    /// The simulation window t_f (s) at whose end the states are taken; `None`:
    /// the equilibrium (t → ∞; modes with no restoring force stay at zero).
    pub network_time: Option<f64>,
}

impl RnnCompOptions {
    /// Scalar Λ = λ, μ = η, Q = I (§7.3.4) over the thesis window.
    pub fn scalar(lambda: f64, mu: f64) -> Self {
        RnnCompOptions { q: [1.0; 6], lambda: [lambda; 6], mu: [mu; 6], network_time: Some(THESIS_WINDOW_S) }
    }
}

impl Default for RnnCompOptions {
    /// The path compensation's settings (§7.3.3): Q = I, Λ = 0, μ = 10.
    fn default() -> Self {
        RnnCompOptions::scalar(0.0, 10.0)
    }
}

/// The network window t_f (s) the tables are read with. The thesis does not
/// print it. 10⁻⁴ s (a round value, not a fit) puts μ = 10 half way, as Table 7.3
/// is (3.42 → 1.64 mm here, 3.41 → 1.82 mm there), and with it μ = 10⁶ and 10⁸
/// give the pattern of Tables 7.4 and 7.5 (`study`'s tests).
pub const THESIS_WINDOW_S: f64 = 1e-4;

/// One network run: the neuron states `δq(t_f)` for `Δx` (Eq. 7.17–7.21).
pub fn network_states(j: &Matrix6<f64>, dx: &Vector6<f64>, opts: &RnnCompOptions) -> Vector6<f64> {
    let q = Matrix6::from_diagonal(&Vector6::from(opts.q));
    let jtq = j.transpose() * q;
    let h = jtq * j + Matrix6::from_diagonal(&Vector6::from(opts.lambda));
    let b = jtq * dx; // I of Eq. 7.16
    let sqrt_mu = Vector6::from(opts.mu).map(f64::sqrt);
    let m = Matrix6::from_diagonal(&sqrt_mu);
    let s = m * h * m;
    let (values, vectors) = jacobi_eigen(s);
    let c = vectors.transpose() * (m * b);
    let scale = values.map(|d| {
        let d = d.max(0.0);
        match opts.network_time {
            // (1 − e^{−d t}) / d, → t as d → 0.
            Some(t) => {
                if d * t < 1e-12 {
                    t
                } else {
                    -(-d * t).exp_m1() / d
                }
            }
            None => {
                if d > 0.0 {
                    1.0 / d
                } else {
                    0.0
                }
            }
        }
    });
    m * (vectors * c.component_mul(&scale))
}

/// Eigenvalues and eigenvectors (columns) of a symmetric 6×6 matrix by cyclic
/// Jacobi rotations: accurate to rounding relative to the matrix norm, which
/// the normal matrices here (eigenvalues spread over 10⁸ in the singular
/// study) need. (nalgebra 0.33's `SymmetricEigen` left a reconstruction error
/// of 1e-3 relative on such a matrix on the spiral path.)
pub fn jacobi_eigen(mut a: Matrix6<f64>) -> (Vector6<f64>, Matrix6<f64>) {
    let mut v = Matrix6::identity();
    let scale = a.norm();
    for _sweep in 0..50 {
        let mut off = 0.0;
        for p in 0..6 {
            for q in p + 1..6 {
                off += a[(p, q)] * a[(p, q)];
            }
        }
        if off.sqrt() <= 1e-17 * scale {
            break;
        }
        for p in 0..6 {
            for q in p + 1..6 {
                let apq = a[(p, q)];
                if apq == 0.0 {
                    continue;
                }
                let theta = (a[(q, q)] - a[(p, p)]) / (2.0 * apq);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let c = 1.0 / (t * t + 1.0).sqrt();
                let sn = t * c;
                for k in 0..6 {
                    let (akp, akq) = (a[(k, p)], a[(k, q)]);
                    a[(k, p)] = c * akp - sn * akq;
                    a[(k, q)] = sn * akp + c * akq;
                }
                for k in 0..6 {
                    let (apk, aqk) = (a[(p, k)], a[(q, k)]);
                    a[(p, k)] = c * apk - sn * aqk;
                    a[(q, k)] = sn * apk + c * aqk;
                }
                for k in 0..6 {
                    let (vkp, vkq) = (v[(k, p)], v[(k, q)]);
                    v[(k, p)] = c * vkp - sn * vkq;
                    v[(k, q)] = sn * vkp + c * vkq;
                }
            }
        }
    }
    (a.diagonal(), v)
}

/// RNN compensation (Eq. 7.13–7.21): each iteration runs the network on the
/// current inaccuracy with the nominal Jacobian at the current joints and adds
/// its states to the joints, until [`Stop`].
pub fn rnn(task: &Task<'_>, opts: &RnnCompOptions, stop: &Stop) -> CompensationReport {
    iterate(task, stop, |q, dx| Ok(network_states(&network_jacobian(task.nominal, q), dx, opts)))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::presets::puma560_standard;

    /// The exact trajectory solves Eq. 7.17: RK4 on a non-uniform μ, with Λ, at a
    /// generic posture, agrees with the closed form.
    #[test]
    fn exact_states_match_rk4() {
        let robot = puma560_standard();
        let q = [0.3, -0.8, 1.1, 0.4, 0.9, -0.2];
        let j = network_jacobian(&robot, &q);
        let dx = Vector6::new(0.1, -0.2, 0.05, 1e-3, -2e-3, 5e-4);
        let opts = RnnCompOptions { q: [1.0, 1.0, 1.0, 2.0, 2.0, 2.0], lambda: [0.01; 6], mu: [10.0, 20.0, 5.0, 10.0, 8.0, 12.0], network_time: Some(0.05) };
        let exact = network_states(&j, &dx, &opts);
        let qm = Matrix6::from_diagonal(&Vector6::from(opts.q));
        let t_mat = -(j.transpose() * qm * j + Matrix6::from_diagonal(&Vector6::from(opts.lambda)));
        let input = j.transpose() * qm * dx;
        let mu = Vector6::from(opts.mu);
        let f = |x: &Vector6<f64>| (t_mat * x + input).component_mul(&mu);
        let steps = 200_000;
        let dt = 0.05 / steps as f64;
        let mut x = Vector6::zeros();
        for _ in 0..steps {
            let k1 = f(&x);
            let k2 = f(&(x + k1 * (dt / 2.0)));
            let k3 = f(&(x + k2 * (dt / 2.0)));
            let k4 = f(&(x + k3 * dt));
            x += (k1 + k2 * 2.0 + k3 * 2.0 + k4) * (dt / 6.0);
        }
        assert!((x - exact).norm() < 1e-9 * exact.norm(), "{x} vs {exact}");
        // Equilibrium: the regularised normal equations.
        let eq = network_states(&j, &dx, &RnnCompOptions { network_time: None, ..opts });
        let want = (-t_mat).lu().solve(&input).unwrap();
        assert!((eq - want).norm() < 1e-9 * want.norm());
    }

    /// Jacobi reconstructs an ill-conditioned normal matrix (the singular study's,
    /// eigenvalues 1e-4 … 1e4) and its smallest eigenvalue to rounding.
    #[test]
    fn jacobi_eigen_reconstructs() {
        let robot = puma560_standard();
        // §7.3.4's near-singular posture [90, −90, 45, 45, −1, 0]° and another.
        for q in [[90.0, -90.0, 45.0, 45.0, -1.0, 0.0].map(f64::to_radians), [-0.15, -2.86, -0.0005, 2.64, 2.62, -1.76]] {
            let j = network_jacobian(&robot, &q);
            let h = j.transpose() * j;
            let (d, v) = jacobi_eigen(h);
            let recon = v * Matrix6::from_diagonal(&d) * v.transpose();
            assert!((recon - h).norm() < 1e-13 * h.norm(), "{}", (recon - h).norm());
            assert!((v.transpose() * v - Matrix6::identity()).norm() < 1e-13);
            // Smallest eigenvalue = σ_min² of J.
            let smin = j.singular_values().min();
            let dmin = d.min();
            assert!((dmin - smin * smin).abs() < 1e-9 * smin * smin + 1e-12 * h.norm(), "{dmin} vs {}", smin * smin);
        }
    }

    /// The network Jacobian is the ordinary one rescaled: check it against central
    /// differences of `fk` in network units.
    #[test]
    fn network_jacobian_matches_finite_differences() {
        let robot = puma560_standard();
        let q = [0.5, -1.0, 0.7, 0.3, -0.6, 1.2];
        let j = network_jacobian(&robot, &q);
        let h = 1e-6;
        for c in 0..6 {
            let (mut qp, mut qm) = (q, q);
            qp[c] += h;
            qm[c] -= h;
            let d = inaccuracy(&robot.fk(&qp), &robot.fk(&qm)) / (2.0 * h);
            assert!((d - j.column(c)).norm() < 1e-6, "column {c}: {d} vs {}", j.column(c));
        }
    }
}
