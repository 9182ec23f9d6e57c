//! The Pi-sigma network of thesis Chapter 6 (Ghosh and Shin 1992), the generic
//! accuracy model: an augmented input `x = (1, x1 … xN)` (here trigonometric
//! encodings of joint variables), `K` linear summing units `h_j = w_jᵀx`
//! (Eq. 6.4), a product output without activation `y = Π h_j` (Eq. 6.5 with
//! S the identity, as §6.3.1 uses it), trained on the sum squared error
//! (Eq. 6.8) by the asynchronous batch LMS rule of Eq. 6.9–6.11 — one summing
//! unit's weights updated at a time, `Δw_l = η Σ_p (t − y) Π_{j≠l} h_j x` —
//! with an adaptive learning rate (grown after an epoch that lowers the SSE,
//! cut and the epoch undone after one that raises it, as the MATLAB toolbox the
//! thesis used does).

use crate::kinematics::Joints;
use serde::{Deserialize, Serialize};

/// How joint variables enter a network (the bias is the network's own leading
/// 1): §6.5 and §7.2.2 use the sines, §6.4 the sines and cosines.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "kebab-case")]
pub enum Encoding {
    /// §6.5, §7.2.2: `sin q_1 … sin q_6`.
    #[default]
    Sin,
    /// `sin q_i` and `cos q_i`, twelve inputs: one-to-one over a full turn, where
    /// the sine alone folds `q` onto `π − q` (the grid's poses span several arm
    /// and wrist configurations, joint 1 from −160° to −5°, so the fold matters).
    SinCos,
}

impl Encoding {
    pub fn inputs(self) -> usize {
        match self {
            Encoding::Sin => 6,
            Encoding::SinCos => 12,
        }
    }

    /// The network inputs for joints `q`.
    pub fn encode(self, q: &Joints) -> Vec<f64> {
        match self {
            Encoding::Sin => q.iter().map(|v| v.sin()).collect(),
            Encoding::SinCos => q.iter().map(|v| v.sin()).chain(q.iter().map(|v| v.cos())).collect(),
        }
    }
}

/// The scale a network's targets are divided by so that they lie in [−1, 1]:
/// their largest magnitude, or 1 where all are 0 (nothing to learn).
pub fn target_scale(targets: impl IntoIterator<Item = f64>) -> f64 {
    let m = targets.into_iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if m > 0.0 { m } else { 1.0 }
}

/// A Pi-sigma network with one output.
#[derive(Debug, Clone, PartialEq)]
pub struct PiSigma {
    /// `K` augmented weight vectors `(b_j, w_1j … w_Nj)`.
    pub weights: Vec<Vec<f64>>,
}

/// Training settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Training {
    pub epochs: usize,
    pub initial_rate: f64,
    pub increase: f64,
    pub decrease: f64,
    /// Stop when the RMS error is below this.
    pub goal_rms: f64,
}

impl Default for Training {
    fn default() -> Self {
        Training { epochs: 100_000, initial_rate: 0.01, increase: 1.05, decrease: 0.7, goal_rms: 1e-7 }
    }
}

/// What training reached.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TrainReport {
    pub epochs: usize,
    pub rms: f64,
}

impl PiSigma {
    /// `order` summing units over `inputs` inputs (plus the bias), started from
    /// small deterministic weights (unit j's bias 1, the rest 0.1·(j+1)/(k+1)).
    pub fn new(inputs: usize, order: usize) -> Self {
        let weights = (0..order).map(|j| (0..=inputs).map(|k| if k == 0 { 1.0 } else { 0.1 * (j + 1) as f64 / (k + 1) as f64 }).collect()).collect();
        PiSigma { weights }
    }

    /// The summing units' outputs for an input (without the leading 1), Eq. 6.4.
    pub fn hidden(&self, x: &[f64]) -> Vec<f64> {
        self.weights.iter().map(|w| w[0] + w[1..].iter().zip(x).map(|(a, b)| a * b).sum::<f64>()).collect()
    }

    /// Eq. 6.5 without activation.
    pub fn output(&self, x: &[f64]) -> f64 {
        self.hidden(x).iter().product()
    }

    /// Summing unit `l`'s output, Eq. 6.4 (the same sum as [`PiSigma::hidden`]).
    fn unit(&self, l: usize, x: &[f64]) -> f64 {
        let w = &self.weights[l];
        w[0] + w[1..].iter().zip(x).map(|(a, b)| a * b).sum::<f64>()
    }

    /// Number of adjustable weights, `K (N + 1)`.
    pub fn weight_count(&self) -> usize {
        self.weights.iter().map(Vec::len).sum()
    }

    /// Trains on patterns `xs` → `ts` (Eq. 6.8–6.11).
    ///
    /// The summing units' outputs of every pattern are kept between updates:
    /// updating unit `l` changes only `h_l`, so only it is recomputed (the
    /// arithmetic, and so the result, is that of recomputing all of them; it is
    /// K times less work).
    pub fn train(&mut self, xs: &[Vec<f64>], ts: &[f64], opts: &Training) -> TrainReport {
        self.train_observed(xs, ts, opts, &|_| {})
    }

    /// [`PiSigma::train`], telling `advance` of every epoch done (1 each,
    /// and the epochs left unused when the goal is reached early, so that a
    /// progress bar of `opts.epochs` ends full).
    pub fn train_observed(&mut self, xs: &[Vec<f64>], ts: &[f64], opts: &Training, advance: &dyn Fn(u64)) -> TrainReport {
        let q = xs.len() as f64;
        let mut rate = opts.initial_rate;
        let mut hs: Vec<Vec<f64>> = xs.iter().map(|x| self.hidden(x)).collect();
        let sse_of = |hs: &[Vec<f64>]| hs.iter().zip(ts).map(|(h, t)| (t - h.iter().product::<f64>()).powi(2)).sum::<f64>();
        let mut sse = sse_of(&hs);
        let mut epochs = 0;
        while epochs < opts.epochs && (sse / q).sqrt() > opts.goal_rms {
            epochs += 1;
            let before = self.weights.clone();
            // Asynchronous: each unit in turn, with the others' current weights.
            for l in 0..self.weights.len() {
                let mut dw = vec![0.0; self.weights[l].len()];
                for ((x, t), h) in xs.iter().zip(ts).zip(&hs) {
                    let y: f64 = h.iter().product();
                    let others: f64 = h.iter().enumerate().filter(|(j, _)| *j != l).map(|(_, v)| v).product();
                    let g = (t - y) * others;
                    dw[0] += g; // Eq. 6.11
                    for (d, xi) in dw[1..].iter_mut().zip(x) {
                        *d += g * xi; // Eq. 6.10
                    }
                }
                for (w, d) in self.weights[l].iter_mut().zip(&dw) {
                    *w += rate * d;
                }
                for (x, h) in xs.iter().zip(hs.iter_mut()) {
                    h[l] = self.unit(l, x);
                }
            }
            let new = sse_of(&hs);
            if new < sse {
                sse = new;
                rate *= opts.increase;
            } else {
                self.weights = before;
                for (x, h) in xs.iter().zip(hs.iter_mut()) {
                    *h = self.hidden(x);
                }
                rate *= opts.decrease;
            }
            advance(1);
        }
        advance(opts.epochs.saturating_sub(epochs) as u64);
        TrainReport { epochs, rms: (sse / q).sqrt() }
    }
}

/// §6.4's 1-DoF inaccuracy model, Eq. 6.14: `dx = 0.30 cos θ − 0.2 sin θ +
/// 0.05 sin θ cos θ` (l = 10, dl = 0.3, dθ = 0.02, p = 0.025).
pub fn eq_6_14(theta: f64) -> f64 {
    0.30 * theta.cos() - 0.2 * theta.sin() + 0.05 * theta.sin() * theta.cos()
}

/// The trigonometric encoding of §6.4: `(cos θ, sin θ)`.
pub fn encode(theta: f64) -> Vec<f64> {
    vec![theta.cos(), theta.sin()]
}

/// The expansion of a second-order network over `(cos θ, sin θ)` as Eq. 6.15
/// writes it: coefficients of 1, cos, sin, sin·cos, cos², sin².
pub fn expand_second_order(net: &PiSigma) -> [f64; 6] {
    let (u, v) = (&net.weights[0], &net.weights[1]);
    [u[0] * v[0], u[0] * v[1] + u[1] * v[0], u[0] * v[2] + u[2] * v[0], u[1] * v[2] + u[2] * v[1], u[1] * v[1], u[2] * v[2]]
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    /// §6.4: 25 patterns uniform in [−π/2, π/2], a second-order network; the
    /// thesis reaches an RMS error of order 1e-6 after about 1000 epochs. The
    /// requirement is below 1e-5, on the training patterns and on 101 others in the
    /// range, and the expansion must be Eq. 6.14 as Eq. 6.15 shows it, with
    /// cos² and sin² folded by cos² + sin² = 1 (they are one function on the
    /// range). Here: RMS 9.9e-8 after 2282 epochs; 0.3 cos − 0.2 sin +
    /// 0.05 sin cos with equal cos² and sin² coefficients (−0.0231) that cancel
    /// the constant 0.0231.
    #[test]
    fn one_dof_example_reproduces_eq_6_14() {
        let thetas: Vec<f64> = (0..25).map(|k| -FRAC_PI_2 + std::f64::consts::PI * k as f64 / 24.0).collect();
        let xs: Vec<Vec<f64>> = thetas.iter().map(|&t| encode(t)).collect();
        let ts: Vec<f64> = thetas.iter().map(|&t| eq_6_14(t)).collect();
        let mut net = PiSigma::new(2, 2);
        let r = net.train(&xs, &ts, &Training::default());
        assert!(r.rms < 1e-5, "{r:?}");
        let test_rms = ((0..101).map(|k| -FRAC_PI_2 + std::f64::consts::PI * (k as f64 + 0.5) / 101.0).map(|t| (net.output(&encode(t)) - eq_6_14(t)).powi(2)).sum::<f64>() / 101.0).sqrt();
        assert!(test_rms < 1e-5, "{test_rms}");
        let [c0, cc, cs, csc, ccc, css] = expand_second_order(&net);
        // Fold sin² = 1 − cos²: constant c0 + css, cos² coefficient ccc − css.
        let want = [(c0 + css, 0.0), (cc, 0.30), (cs, -0.2), (csc, 0.05), (ccc - css, 0.0)];
        for (got, w) in want {
            assert!((got - w).abs() < 1e-4, "{:?}", expand_second_order(&net));
        }
    }

    /// The training a progress bar watches is the training: the same weights
    /// and report, bit for bit, and it is told of every epoch — those run
    /// (2282 here, the test above) and those the goal left unused — so that a
    /// bar of `opts.epochs` ends full; with no goal, exactly the epochs run.
    #[test]
    fn observed_training_tells_every_epoch_and_changes_nothing() {
        let thetas: Vec<f64> = (0..25).map(|k| -FRAC_PI_2 + std::f64::consts::PI * k as f64 / 24.0).collect();
        let xs: Vec<Vec<f64>> = thetas.iter().map(|&t| encode(t)).collect();
        let ts: Vec<f64> = thetas.iter().map(|&t| eq_6_14(t)).collect();
        for opts in [Training { epochs: 5000, ..Training::default() }, Training { epochs: 300, goal_rms: 0.0, ..Training::default() }] {
            let (mut plain, mut watched) = (PiSigma::new(2, 2), PiSigma::new(2, 2));
            let r = plain.train(&xs, &ts, &opts);
            let told = std::cell::Cell::new(0u64);
            let calls = std::cell::Cell::new(0u64);
            let w = watched.train_observed(&xs, &ts, &opts, &|n| {
                told.set(told.get() + n);
                calls.set(calls.get() + 1);
            });
            assert_eq!((r, &plain.weights), (w, &watched.weights));
            assert_eq!(told.get(), opts.epochs as u64, "{r:?}");
            assert!(calls.get() >= r.epochs as u64, "once an epoch: {} calls for {r:?}", calls.get());
            if opts.goal_rms == 0.0 {
                assert_eq!(r.epochs, opts.epochs);
            } else {
                assert!(r.epochs < opts.epochs, "the goal is reached early: {r:?}");
            }
        }
    }
}
