//! The generic accuracy model of thesis Chapter 6 (§6.2, §6.5): networks that
//! predict a pose's inaccuracy `[dp; δ]` (mm, rad) from its joints, and the
//! compensated pose `F_nominal(q)` moved by the prediction (Figure 6.5 b). The
//! study that trains and compares them on the simulated CMM (Tables 6.1 and
//! 6.2) lives above this module, in the `study` module's `accuracy_model`.
//!
//! * **Pi-sigma** (§6.5, Figure 6.6): one network per component, K = 6 summing
//!   units over the sines of the six joints plus the bias: 6·6·7 = 252 weights
//!   (Eq. 6.4–6.11, [`super::pisigma`]).
//! * **Back-propagation** (Table 6.2): two 6 × 30 × 3 networks, position and
//!   orientation ([`super::backprop`]).
//!
//! **Scaling.** The inputs are `sin θ_i` mapped linearly onto [−1, 1] over the
//! training poses' range (the grid moves some joints over a few tens of
//! degrees only, and a summing unit `wᵀx + b` absorbs any affine map of its
//! inputs, so this changes the conditioning of training, not what a network
//! can represent; Nguyen–Widrow's initialisation assumes inputs in [−1, 1]).
//! Each target component is divided by its largest magnitude over the
//! training poses, so every network learns values in [−1, 1]; the position
//! and orientation networks of the back-propagation pair scale their three
//! outputs the same way. These are fixed constants, not adjustable weights.

use super::backprop::{BackpropReport, BackpropTraining, Mlp};
use super::pisigma::{Encoding, PiSigma, TrainReport, Training, target_scale};
use crate::kinematics::{Joints, Pose};
use nalgebra::{Translation3, UnitQuaternion, Vector3, Vector6};
use serde::{Deserialize, Serialize};

/// `nominal` moved by a predicted inaccuracy `[dp; δ]` (the inverse of
/// [`pose_error`]).
pub fn corrected(nominal: &Pose, e: &Vector6<f64>) -> Pose {
    let rotation = UnitQuaternion::from_scaled_axis(Vector3::new(e[3], e[4], e[5])) * nominal.rotation;
    Pose::from_parts(Translation3::from(nominal.translation.vector + Vector3::new(e[0], e[1], e[2])), rotation)
}

/// The input layer: `sin θ_i` (§6.5), or `sin θ_i, cos θ_i` (§6.4's
/// encoding, twice the inputs), each mapped onto [−1, 1] over the training
/// range.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SineEncoding {
    pub cosine: bool,
    pub lo: Vec<f64>,
    pub hi: Vec<f64>,
}

impl SineEncoding {
    fn raw(cosine: bool, q: &Joints) -> Vec<f64> {
        Self::layer(cosine).encode(q)
    }

    fn layer(cosine: bool) -> Encoding {
        if cosine { Encoding::SinCos } else { Encoding::Sin }
    }

    pub fn fit(joints: &[Joints], cosine: bool) -> Self {
        let n = Self::layer(cosine).inputs();
        let mut lo = vec![f64::INFINITY; n];
        let mut hi = vec![f64::NEG_INFINITY; n];
        for q in joints {
            for (i, v) in Self::raw(cosine, q).into_iter().enumerate() {
                lo[i] = lo[i].min(v);
                hi[i] = hi[i].max(v);
            }
        }
        SineEncoding { cosine, lo, hi }
    }

    pub fn inputs(&self) -> usize {
        self.lo.len()
    }

    pub fn encode(&self, q: &Joints) -> Vec<f64> {
        Self::raw(self.cosine, q)
            .into_iter()
            .enumerate()
            .map(|(i, v)| {
                let span = self.hi[i] - self.lo[i];
                // A joint that does not move carries no information; 0 keeps it out.
                if span > 1e-12 { 2.0 * (v - self.lo[i]) / span - 1.0 } else { 0.0 }
            })
            .collect()
    }
}

/// The scale of each target component ([`target_scale`]).
fn target_scales(targets: &[Vector6<f64>]) -> [f64; 6] {
    std::array::from_fn(|c| target_scale(targets.iter().map(|t| t[c])))
}

/// The Pi-sigma accuracy model: six networks, one per component.
#[derive(Debug, Clone, PartialEq)]
pub struct PiSigmaAccuracyModel {
    pub encoding: SineEncoding,
    pub scales: [f64; 6],
    pub nets: Vec<PiSigma>,
}

impl PiSigmaAccuracyModel {
    /// Trains on `(q, inaccuracy)` pairs.
    pub fn train(samples: &[(Joints, Vector6<f64>)], order: usize, cosine: bool, opts: &Training) -> (Self, Vec<TrainReport>) {
        Self::train_observed(samples, order, cosine, opts, &|_| {})
    }

    /// [`PiSigmaAccuracyModel::train`], telling `advance` of every epoch of
    /// its six networks (`6 × opts.epochs` in all).
    pub fn train_observed(samples: &[(Joints, Vector6<f64>)], order: usize, cosine: bool, opts: &Training, advance: &dyn Fn(u64)) -> (Self, Vec<TrainReport>) {
        let encoding = SineEncoding::fit(&samples.iter().map(|s| s.0).collect::<Vec<_>>(), cosine);
        let scales = target_scales(&samples.iter().map(|s| s.1).collect::<Vec<_>>());
        let xs: Vec<Vec<f64>> = samples.iter().map(|s| encoding.encode(&s.0)).collect();
        let mut nets = Vec::with_capacity(6);
        let mut reports = Vec::with_capacity(6);
        for c in 0..6 {
            let ts: Vec<f64> = samples.iter().map(|s| s.1[c] / scales[c]).collect();
            let mut net = PiSigma::new(encoding.inputs(), order);
            reports.push(net.train_observed(&xs, &ts, opts, advance));
            nets.push(net);
        }
        (PiSigmaAccuracyModel { encoding, scales, nets }, reports)
    }

    pub fn weight_count(&self) -> usize {
        self.nets.iter().map(PiSigma::weight_count).sum()
    }

    /// The predicted inaccuracy at joints `q`.
    pub fn predict(&self, q: &Joints) -> Vector6<f64> {
        let x = self.encoding.encode(q);
        Vector6::from_fn(|c, _| self.nets[c].output(&x) * self.scales[c])
    }
}

/// The back-propagation accuracy model: a position and an orientation network.
#[derive(Debug, Clone, PartialEq)]
pub struct BackpropAccuracyModel {
    pub encoding: SineEncoding,
    pub scales: [f64; 6],
    pub position: Mlp,
    pub orientation: Mlp,
}

impl BackpropAccuracyModel {
    pub fn train(samples: &[(Joints, Vector6<f64>)], hidden: usize, cosine: bool, opts: &BackpropTraining, seed: u64) -> (Self, [BackpropReport; 2]) {
        Self::train_observed(samples, hidden, cosine, opts, seed, &|_| {})
    }

    /// [`BackpropAccuracyModel::train`], telling `advance` of every epoch of
    /// its two networks (`2 × opts.epochs` in all).
    pub fn train_observed(samples: &[(Joints, Vector6<f64>)], hidden: usize, cosine: bool, opts: &BackpropTraining, seed: u64, advance: &dyn Fn(u64)) -> (Self, [BackpropReport; 2]) {
        let encoding = SineEncoding::fit(&samples.iter().map(|s| s.0).collect::<Vec<_>>(), cosine);
        let scales = target_scales(&samples.iter().map(|s| s.1).collect::<Vec<_>>());
        let xs: Vec<Vec<f64>> = samples.iter().map(|s| encoding.encode(&s.0)).collect();
        let part = |from: usize| -> Vec<Vec<f64>> { samples.iter().map(|s| (from..from + 3).map(|c| s.1[c] / scales[c]).collect()).collect() };
        let n = encoding.inputs();
        let mut position = Mlp::nguyen_widrow(n, hidden, 3, seed);
        let mut orientation = Mlp::nguyen_widrow(n, hidden, 3, seed ^ 0x0_6_2);
        let rp = position.train_observed(&xs, &part(0), opts, advance);
        let ro = orientation.train_observed(&xs, &part(3), opts, advance);
        (BackpropAccuracyModel { encoding, scales, position, orientation }, [rp, ro])
    }

    pub fn weight_count(&self) -> usize {
        self.position.weight_count() + self.orientation.weight_count()
    }

    pub fn predict(&self, q: &Joints) -> Vector6<f64> {
        let x = self.encoding.encode(q);
        let (p, o) = (self.position.output(&x), self.orientation.output(&x));
        Vector6::from_fn(|c, _| if c < 3 { p[c] } else { o[c - 3] } * self.scales[c])
    }
}
