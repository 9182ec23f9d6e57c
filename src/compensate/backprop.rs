//! The back-propagation comparator of thesis §6.5 (Table 6.2): a three-layer
//! feedforward network `N × H × M` with hyperbolic-tangent hidden units and
//! linear outputs, `y = W2 tanh(W1 x + b1) + b2`, trained in batch on the sum
//! squared error by gradient descent with momentum, Nguyen–Widrow initial
//! weights and an adaptive learning rate — the heuristics the thesis takes
//! from the MATLAB Neural Network Toolbox (Mathworks 1993, `traingdx`): after
//! an epoch that lowers the error the rate grows by `increase`; after one that
//! raises it by more than `max_increase` the epoch is undone, the rate cut by
//! `decrease` and the momentum dropped for the next step.
//!
//! Weights: `H (N + 1) + M (H + 1)`; for §6.5's 6 × 30 × 3, 303 per network,
//! 606 for the position and orientation pair (the thesis counts 600, leaving
//! out the three output biases of each network).

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A one-hidden-layer network.
#[derive(Debug, Clone, PartialEq)]
pub struct Mlp {
    /// Hidden weights `H × N` and biases.
    pub w1: DMatrix<f64>,
    pub b1: DVector<f64>,
    /// Output weights `M × H` and biases.
    pub w2: DMatrix<f64>,
    pub b2: DVector<f64>,
}

/// Training settings; `Default` is `traingdx`'s (lr 0.01, ×1.05, ×0.7, 1.04,
/// momentum 0.9) with §6.5's 1500 epochs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BackpropTraining {
    pub epochs: usize,
    pub initial_rate: f64,
    pub increase: f64,
    pub decrease: f64,
    /// An epoch that raises the error by more than this factor is undone.
    pub max_increase: f64,
    pub momentum: f64,
    /// Stop when the RMS error (over all outputs) is below this.
    pub goal_rms: f64,
}

impl Default for BackpropTraining {
    fn default() -> Self {
        BackpropTraining { epochs: 1500, initial_rate: 0.01, increase: 1.05, decrease: 0.7, max_increase: 1.04, momentum: 0.9, goal_rms: 0.0 }
    }
}

/// What training reached.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BackpropReport {
    pub epochs: usize,
    /// RMS over all outputs of all patterns, in the training targets' units.
    pub rms: f64,
}

impl Mlp {
    /// Nguyen–Widrow initialisation (Nguyen and Widrow 1990) for inputs in
    /// [−1, 1]: each hidden unit's weight vector random in direction with norm
    /// `β = 0.7 H^{1/N}` and its bias uniform in [−β, β], so the units' linear
    /// regions tile the input cube; output weights uniform in [−0.5, 0.5].
    pub fn nguyen_widrow(inputs: usize, hidden: usize, outputs: usize, seed: u64) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let beta = 0.7 * (hidden as f64).powf(1.0 / inputs as f64);
        let mut w1 = DMatrix::<f64>::from_fn(hidden, inputs, |_, _| rng.random_range(-1.0..1.0));
        for mut row in w1.row_iter_mut() {
            let n = row.norm().max(1e-12);
            row *= beta / n;
        }
        let b1 = DVector::from_fn(hidden, |_, _| rng.random_range(-beta..beta));
        let w2 = DMatrix::from_fn(outputs, hidden, |_, _| rng.random_range(-0.5..0.5));
        let b2 = DVector::from_fn(outputs, |_, _| rng.random_range(-0.5..0.5));
        Mlp { w1, b1, w2, b2 }
    }

    pub fn weight_count(&self) -> usize {
        self.w1.len() + self.b1.len() + self.w2.len() + self.b2.len()
    }

    /// The outputs for one input.
    pub fn output(&self, x: &[f64]) -> DVector<f64> {
        let h = (&self.w1 * DVector::from_column_slice(x) + &self.b1).map(f64::tanh);
        &self.w2 * h + &self.b2
    }

    /// Hidden activations `H × P` and outputs `M × P` of patterns as columns.
    fn forward(&self, x: &DMatrix<f64>) -> (DMatrix<f64>, DMatrix<f64>) {
        let mut a = &self.w1 * x;
        for mut c in a.column_iter_mut() {
            c += &self.b1;
        }
        let h = a.map(f64::tanh);
        let mut y = &self.w2 * &h;
        for mut c in y.column_iter_mut() {
            c += &self.b2;
        }
        (h, y)
    }

    fn sse(&self, x: &DMatrix<f64>, t: &DMatrix<f64>) -> f64 {
        (self.forward(x).1 - t).norm_squared()
    }

    /// Batch training on patterns `xs` → `ts`.
    pub fn train(&mut self, xs: &[Vec<f64>], ts: &[Vec<f64>], opts: &BackpropTraining) -> BackpropReport {
        self.train_observed(xs, ts, opts, &|_| {})
    }

    /// [`Mlp::train`], telling `advance` of every epoch done (1 each, and the
    /// epochs left unused when the goal is reached early, so that a progress
    /// bar of `opts.epochs` ends full).
    pub fn train_observed(&mut self, xs: &[Vec<f64>], ts: &[Vec<f64>], opts: &BackpropTraining, advance: &dyn Fn(u64)) -> BackpropReport {
        let p = xs.len();
        let x = DMatrix::from_fn(self.w1.ncols(), p, |i, k| xs[k][i]);
        let t = DMatrix::from_fn(self.w2.nrows(), p, |i, k| ts[k][i]);
        let count = (p * self.w2.nrows()).max(1) as f64;
        let mut rate = opts.initial_rate;
        let mut momentum = opts.momentum;
        let zero = |m: &DMatrix<f64>| DMatrix::<f64>::zeros(m.nrows(), m.ncols());
        let (mut v1, mut v2) = (zero(&self.w1), zero(&self.w2));
        let (mut vb1, mut vb2) = (DVector::zeros(self.b1.len()), DVector::zeros(self.b2.len()));
        let mut sse = self.sse(&x, &t);
        let mut epochs = 0;
        while epochs < opts.epochs && (sse / count).sqrt() > opts.goal_rms {
            epochs += 1;
            let (h, y) = self.forward(&x);
            // Gradient of ½ SSE: output delta e = y − t, hidden delta through tanh' = 1 − h².
            let e = y - &t;
            let gw2 = &e * h.transpose();
            let gb2 = e.column_sum();
            let dh = (self.w2.transpose() * &e).component_mul(&h.map(|v| 1.0 - v * v));
            let gw1 = &dh * x.transpose();
            let gb1 = dh.column_sum();
            let saved = (self.clone(), v1.clone(), v2.clone(), vb1.clone(), vb2.clone());
            v1 = &v1 * momentum - &gw1 * ((1.0 - momentum) * rate);
            vb1 = &vb1 * momentum - &gb1 * ((1.0 - momentum) * rate);
            v2 = &v2 * momentum - &gw2 * ((1.0 - momentum) * rate);
            vb2 = &vb2 * momentum - &gb2 * ((1.0 - momentum) * rate);
            self.w1 += &v1;
            self.b1 += &vb1;
            self.w2 += &v2;
            self.b2 += &vb2;
            let new = self.sse(&x, &t);
            momentum = opts.momentum;
            if new > sse * opts.max_increase {
                (*self, v1, v2, vb1, vb2) = saved;
                rate *= opts.decrease;
                momentum = 0.0;
            } else {
                if new < sse {
                    rate *= opts.increase;
                }
                sse = new;
            }
            advance(1);
        }
        advance(opts.epochs.saturating_sub(epochs) as u64);
        BackpropReport { epochs, rms: (sse / count).sqrt() }
    }

    /// The analytic gradient of ½ SSE over all weights, in the order w1 (column
    /// major), b1, w2, b2 — for checking against finite differences.
    pub fn gradient(&self, xs: &[Vec<f64>], ts: &[Vec<f64>]) -> Vec<f64> {
        let x = DMatrix::from_fn(self.w1.ncols(), xs.len(), |i, k| xs[k][i]);
        let t = DMatrix::from_fn(self.w2.nrows(), xs.len(), |i, k| ts[k][i]);
        let (h, y) = self.forward(&x);
        let e = y - &t;
        let dh = (self.w2.transpose() * &e).component_mul(&h.map(|v| 1.0 - v * v));
        let mut g: Vec<f64> = (&dh * x.transpose()).iter().copied().collect();
        g.extend(dh.column_sum().iter());
        g.extend((&e * h.transpose()).iter());
        g.extend(e.column_sum().iter());
        g
    }

    /// ½ SSE, the objective [`Mlp::gradient`] differentiates.
    pub fn half_sse(&self, xs: &[Vec<f64>], ts: &[Vec<f64>]) -> f64 {
        let x = DMatrix::from_fn(self.w1.ncols(), xs.len(), |i, k| xs[k][i]);
        let t = DMatrix::from_fn(self.w2.nrows(), xs.len(), |i, k| ts[k][i]);
        0.5 * self.sse(&x, &t)
    }

    /// The weights as one vector, in [`Mlp::gradient`]'s order, and back.
    pub fn flat(&self) -> Vec<f64> {
        self.w1.iter().chain(self.b1.iter()).chain(self.w2.iter()).chain(self.b2.iter()).copied().collect()
    }

    pub fn set_flat(&mut self, v: &[f64]) {
        let mut it = v.iter().copied();
        for w in self.w1.iter_mut().chain(self.b1.iter_mut()).chain(self.w2.iter_mut()).chain(self.b2.iter_mut()) {
            *w = it.next().expect("as many values as weights");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The training a progress bar watches is the training (the same weights
    /// and report, bit for bit), told of every epoch: with no goal, once for
    /// each of `opts.epochs`; with a goal met early, the unused epochs at the
    /// end, so a bar of `opts.epochs` ends full. The patterns: y = sin x and
    /// cos x at 20 points of [−1, 1], a 1 × 4 × 2 network.
    #[test]
    fn observed_training_tells_every_epoch_and_changes_nothing() {
        let xs: Vec<Vec<f64>> = (0..20).map(|k| vec![-1.0 + 2.0 * f64::from(k) / 19.0]).collect();
        let ts: Vec<Vec<f64>> = xs.iter().map(|x| vec![x[0].sin(), x[0].cos()]).collect();
        for opts in [BackpropTraining { epochs: 200, ..BackpropTraining::default() }, BackpropTraining { epochs: 5000, goal_rms: 0.05, ..BackpropTraining::default() }] {
            let (mut plain, mut watched) = (Mlp::nguyen_widrow(1, 4, 2, 7), Mlp::nguyen_widrow(1, 4, 2, 7));
            let r = plain.train(&xs, &ts, &opts);
            let (told, calls) = (std::cell::Cell::new(0u64), std::cell::Cell::new(0u64));
            let w = watched.train_observed(&xs, &ts, &opts, &|n| {
                told.set(told.get() + n);
                calls.set(calls.get() + 1);
            });
            assert_eq!((r, &plain), (w, &watched));
            assert_eq!(told.get(), opts.epochs as u64, "{r:?}");
            assert!(calls.get() >= r.epochs as u64, "once an epoch: {} calls for {r:?}", calls.get());
            if opts.goal_rms > 0.0 {
                assert!(r.epochs < opts.epochs, "the goal is reached early: {r:?}");
            }
        }
    }
}
