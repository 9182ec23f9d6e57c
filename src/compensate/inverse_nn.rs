//! Non-parametric inverse compensation with Pi-sigma networks (thesis §7.2.2,
//! Eq. 7.3, Figures 7.2–7.5): the optimisation compensation of one pose and the
//! on-line compensator the networks make. The study that trains and evaluates
//! them on the CMM grid (Table 7.1) lives above this module, in the `study`
//! module's `inverse_compensation`.
//!
//! **Optimisation compensation (Eq. 7.3).** For each pose,
//! `min_q (x_l − f(k,q))ᵀ Q (x_l − f(k,q))` from `q = q_l`; the correction is
//! `Δq_l = q* − q_l`. Six joints against six pose components: away from a
//! singularity the minimum is a zero residual, whatever the (positive definite)
//! Q, so the minimiser is the root of `f(k, q) = x_l`, found by the existing
//! Newton–Raphson iteration ([`newton_raphson`], Eq. 7.8–7.12) with the
//! calibrated model's own Jacobian, run to a tight tolerance instead of the two
//! on-line iterations of §7.3.
//!
//! **The networks (Figure 7.3).** One Pi-sigma network per joint correction
//! ([`PiSigma`], Eq. 6.4–6.11): `K = 6` summing units over the inputs
//! `(1, sin q_1 … sin q_6)` of the nominal joints, a product output without
//! activation — a sixth-order polynomial in the sines, 6·(6·(6+1)) = 252 weights
//! in all, as §7.2.2 counts them. The targets are scaled: joint j's network
//! learns `Δq_j / s_j` with `s_j` the largest `|Δq_j|` over the training poses,
//! so every network fits values in [−1, 1] where its initial weights (each unit
//! ≈ 1, see [`PiSigma::new`]) start near, and one learning rate suits all six.
//! Compensation is then constant-time: `q = q_l + s ⊙ NN(sin q_l)` (Figure 7.2b,
//! [`InverseCompensator`]).

pub use super::pisigma::Encoding;
use super::pisigma::PiSigma;
use super::{Stop, Task, newton_raphson};
use crate::kinematics::{Joints, Pose, Robot};

/// The six trained networks and their target scales: the on-line compensator of
/// Figure 7.2b.
#[derive(Debug, Clone, PartialEq)]
pub struct InverseCompensator {
    pub networks: Vec<PiSigma>,
    pub encoding: Encoding,
    /// `s_j` (rad): network j's output times `s_j` is the correction of joint j.
    pub scale_rad: [f64; 6],
}

impl InverseCompensator {
    /// `Δq = s ⊙ NN(sin q_l)` (rad): Eq. 6.4–6.5 evaluated in place, without
    /// the allocations of [`PiSigma::output`], since this is the on-line path
    /// whose cost §7.2.2 counts (one sine per joint, then multiply-adds).
    pub fn correction(&self, q_nominal: &Joints) -> [f64; 6] {
        let mut x = [0.0; 12];
        let n = self.encoding.inputs();
        for (i, q) in q_nominal.iter().enumerate() {
            let (sin, cos) = q.sin_cos();
            x[i] = sin;
            if n == 12 {
                x[6 + i] = cos;
            }
        }
        std::array::from_fn(|j| {
            let y: f64 = self.networks[j].weights.iter().map(|w| w[0] + w[1..].iter().zip(&x[..n]).map(|(a, b)| a * b).sum::<f64>()).product();
            self.scale_rad[j] * y
        })
    }

    /// `q = q_l + Δq`.
    pub fn compensate(&self, q_nominal: &Joints) -> Joints {
        let dq = self.correction(q_nominal);
        std::array::from_fn(|i| q_nominal[i] + dq[i])
    }
}

/// A network of `order` units that starts as the least-squares first-order fit
/// of the targets: unit 1 is that fit, the others the constant 1 (bias 1,
/// weights 0), so the product is the linear fit and the LMS rule (Eq. 6.10–6.11)
/// grows the higher-order terms from there instead of first spending epochs on
/// the first-order part from [`PiSigma::new`]'s arbitrary start. (Measured on
/// seed 1 with the sine inputs and 20 000 epochs, the two starts end alike:
/// 2.41 mm from `PiSigma::new`, 2.42 mm from this one, after NN compensation;
/// the fit is a principled start, not
/// a cure for what limits the wrist joints, see the CLI's report.)
pub fn linear_start(xs: &[Vec<f64>], ts: &[f64], order: usize) -> PiSigma {
    let n = xs.first().map_or(0, Vec::len);
    let a = nalgebra::DMatrix::from_fn(xs.len(), n + 1, |r, c| if c == 0 { 1.0 } else { xs[r][c - 1] });
    let b = nalgebra::DVector::from_column_slice(ts);
    // SVD: a joint the poses do not vary leaves a column of constants; its
    // least-norm solution is still well defined.
    let fit = a.svd(true, true).solve(&b, 1e-12).map(|v| v.iter().copied().collect::<Vec<f64>>()).unwrap_or_else(|_| vec![0.0; n + 1]);
    let mut weights = vec![fit];
    weights.extend((1..order).map(|_| std::iter::once(1.0).chain(std::iter::repeat_n(0.0, n)).collect()));
    PiSigma { weights }
}

/// Eq. 7.3 for one pose: Newton–Raphson on the calibrated model from `q_l`.
pub fn optimise(calibrated: &Robot, target: &Pose, q_nominal: &Joints, stop: &Stop) -> super::CompensationReport {
    newton_raphson(&Task { nominal: calibrated, calibrated, target, q_nominal }, stop)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A first-order target is represented exactly by the start: the product
    /// of the fitted unit and five constant units is the least-squares fit, here
    /// an exact one (`t = 0.3 + 0.5 sin q1 − 0.2 sin q6`, a derivation, no data).
    #[test]
    fn linear_start_is_the_least_squares_fit() {
        let qs: Vec<Joints> = (0..40).map(|k| std::array::from_fn(|i| 0.05 * (k * (i + 1)) as f64 - 0.9)).collect();
        let xs: Vec<Vec<f64>> = qs.iter().map(|q| Encoding::Sin.encode(q)).collect();
        let ts: Vec<f64> = xs.iter().map(|x| 0.3 + 0.5 * x[0] - 0.2 * x[5]).collect();
        let net = linear_start(&xs, &ts, 6);
        assert_eq!(net.weights.len(), 6);
        for (x, t) in xs.iter().zip(&ts) {
            assert!((net.output(x) - t).abs() < 1e-12, "{} vs {t}", net.output(x));
        }
    }

    /// The sine folds q onto π − q; sine and cosine together tell them apart.
    #[test]
    fn sin_cos_encoding_separates_what_the_sine_folds() {
        let a = [-20f64.to_radians(), 0.1, 0.2, 0.3, 0.4, 0.5];
        let mut b = a;
        b[0] = -160f64.to_radians();
        assert!(Encoding::Sin.encode(&a).iter().zip(Encoding::Sin.encode(&b)).all(|(x, y)| (x - y).abs() < 1e-15));
        assert!((Encoding::SinCos.encode(&a)[6] - Encoding::SinCos.encode(&b)[6]).abs() > 1.8);
        assert_eq!(Encoding::SinCos.encode(&a).len(), Encoding::SinCos.inputs());
    }

    /// The in-place inference is the network's Eq. 6.4–6.5 output, scaled.
    #[test]
    fn compensator_correction_is_the_scaled_network_output() {
        let q = [0.3, -0.8, 1.1, 0.4, 0.9, -0.2];
        for encoding in [Encoding::Sin, Encoding::SinCos] {
            let networks: Vec<PiSigma> = (0..6).map(|j| PiSigma { weights: (0..6).map(|u| (0..=encoding.inputs()).map(|k| 1.0 + 0.01 * (j + 2 * u + 3 * k) as f64).collect()).collect() }).collect();
            let nn = InverseCompensator { networks, encoding, scale_rad: [0.01, 0.02, 0.03, 0.04, 0.05, 0.06] };
            let x = encoding.encode(&q);
            let dq = nn.correction(&q);
            for j in 0..6 {
                let want = nn.scale_rad[j] * nn.networks[j].output(&x);
                assert!((dq[j] - want).abs() < 1e-15 * want.abs().max(1.0), "{encoding:?} joint {j}: {} vs {want}", dq[j]);
            }
            assert_eq!(nn.compensate(&q)[2], q[2] + dq[2]);
        }
    }
}
