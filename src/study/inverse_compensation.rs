//! The inverse compensation study of thesis §7.2.2 (Figures 7.2–7.5, Table
//! 7.1) for the Pi-sigma compensator of [`crate::compensate::inverse_nn`].
//!
//! **The setting.** The desired poses `x_l` are the 288 poses of the §4.4 CMM
//! grid ([`super::cmm::measurement_grid`], what the controller was asked for); the nominal
//! joints `q_l` are the controller's, the nominal closed-form inverse of each
//! (the joints [`super::cmm::generate`] records). The true robot carries the
//! errors of Table 4.5; the calibrated model `f(k, ·)` is the modified D-H model
//! with the base identified from the CMM's 120 calibration poses with Q = I (the
//! identification of Table 4.6, [`super::cmm::run_case`]). Before compensation,
//! the robot at `q_l` misses `x_l` by millimetres (thesis Table 7.1: 4.37 mm and
//! 2.58° on average).
//!
//! **Optimisation compensation (Eq. 7.3).** For each pose,
//! `min_q (x_l − f(k,q))ᵀ Q (x_l − f(k,q))` from `q = q_l`; the correction is
//! `Δq_l = q* − q_l`. Six joints against six pose components: away from a
//! singularity the minimum is a zero residual, whatever the (positive definite)
//! Q, so the minimiser is the root of `f(k, q) = x_l`, found by the existing
//! Newton–Raphson iteration ([`crate::compensate::newton_raphson`], Eq. 7.8–7.12) with the
//! calibrated model's own Jacobian, run to a tight tolerance instead of the two
//! on-line iterations of §7.3.
//!
//! **The networks (Figure 7.3).** One Pi-sigma network per joint correction
//! ([`PiSigma`](crate::compensate::pisigma::PiSigma), Eq. 6.4–6.11): `K = 6` summing units over the inputs
//! `(1, sin q_1 … sin q_6)` of the nominal joints, a product output without
//! activation — a sixth-order polynomial in the sines, 6·(6·(6+1)) = 252 weights
//! in all, as §7.2.2 counts them. Each is trained on 144 of the 288 poses
//! (Figure 7.2a). The targets are scaled: joint j's network learns
//! `Δq_j / s_j` with `s_j` the largest `|Δq_j|` over the training poses, so every
//! network fits values in [−1, 1] where its initial weights (each unit ≈ 1, see
//! `PiSigma::new`) start near, and one learning rate suits all six; the RMS is
//! reported back in degrees. Compensation is then constant-time:
//! `q = q_l + s ⊙ NN(sin q_l)` (Figure 7.2b, [`InverseCompensator`](crate::compensate::inverse_nn::InverseCompensator)).
//!
//! **Evaluation (Table 7.1).** 100 of the other 144 poses, drawn with the seed:
//! position (mm) and orientation (degrees) error in length — average, standard
//! deviation, maximum — before compensation, after optimisation compensation
//! and after NN compensation. As the thesis does, the compensated poses are
//! computed with the calibrated model (`calibrated` in [`InverseCompResult`]);
//! the true robot at the same joints is tabulated beside it (`truth`), which
//! adds the calibration's own residual (Table 4.6: ≈ 0.2 mm).

use super::cmm::{self, CmmModel, CmmStudyConfig, measurement_grid};
use crate::compensate::inverse_nn::{Encoding, InverseCompensator, linear_start, optimise};
use crate::compensate::pisigma::{TrainReport, Training, target_scale};
use crate::compensate::{Residual, Stop, Termination};
use crate::identify::IdentifyError;
use crate::identify::table::Stats;
use crate::kinematics::Joints;
use crate::kinematics::Pose;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// §7.2.2: the joint transducers' resolution, below which the thesis's final
/// training RMS of every joint lies (degrees).
pub const TRANSDUCER_RESOLUTION_DEG: f64 = 0.1;

/// Settings. `thesis(seed)` is §7.2.2's protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InverseCompConfig {
    pub seed: u64,
    /// Training poses (§7.2.2: half of the 288, 144).
    pub training_poses: usize,
    /// Test poses drawn from the rest (Table 7.1: 100).
    pub test_poses: usize,
    /// Summing units per network (§7.2.2: six).
    pub order: usize,
    pub encoding: Encoding,
    /// Training epochs at most per network.
    pub epochs: usize,
    /// Stop a network's training when its RMS (degrees) is below this.
    pub goal_rms_deg: f64,
    /// The Eq. 7.3 optimisation's stopping rule.
    pub optimisation: Stop,
    /// The CMM simulation and identification that give the calibrated model.
    pub cmm: CmmStudyConfig,
}

impl InverseCompConfig {
    pub fn thesis(seed: u64) -> Self {
        InverseCompConfig {
            seed,
            training_poses: 144,
            test_poses: 100,
            order: 6,
            encoding: Encoding::Sin,
            epochs: 20_000,
            goal_rms_deg: 1e-3,
            // 1 nm / 1 nrad: far below anything Table 7.1 prints; the grid poses
            // are far from singular, so Newton's quadratic convergence gets there
            // in three or four steps.
            optimisation: Stop { max_iterations: 20, tol_mm: 1e-6, tol_rad: 1e-9, resolution_rad: 0.0 },
            cmm: CmmStudyConfig::thesis(seed),
        }
    }

    fn training(&self, scale_rad: f64) -> Training {
        Training { epochs: self.epochs, goal_rms: self.goal_rms_deg.to_radians() / scale_rad, ..Training::default() }
    }
}

/// One pose of the grid: what was asked, what the controller commands, and the
/// optimisation's answer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CompensationPoint {
    /// Index in the 288-pose grid.
    pub pose: usize,
    /// `q_l` (rad).
    pub nominal_joints: Joints,
    /// `q*` of Eq. 7.3 (rad).
    pub optimised_joints: Joints,
    pub optimisation_iterations: usize,
    pub optimisation_termination: Termination,
}

impl CompensationPoint {
    /// `Δq_l = q* − q_l` (rad), the training target.
    pub fn correction(&self) -> [f64; 6] {
        std::array::from_fn(|i| self.optimised_joints[i] - self.nominal_joints[i])
    }
}

/// Error statistics of one column pair of Table 7.1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ErrorStats {
    pub position_mm: Stats,
    pub orientation_deg: Stats,
}

impl ErrorStats {
    pub fn of(residuals: &[Residual]) -> Self {
        let p: Vec<f64> = residuals.iter().map(|r| r.position_mm).collect();
        let o: Vec<f64> = residuals.iter().map(|r| r.orientation_rad.to_degrees()).collect();
        ErrorStats { position_mm: Stats::of(&p), orientation_deg: Stats::of(&o) }
    }
}

/// Table 7.1: before, after optimisation, after NN compensation.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Table71 {
    pub before: ErrorStats,
    pub optimisation: ErrorStats,
    pub network: ErrorStats,
}

impl Table71 {
    /// Average position error before over after NN compensation (thesis ≈ 6).
    pub fn improvement_factor(&self) -> f64 {
        self.before.position_mm.avg / self.network.position_mm.avg
    }
}

/// One network's training (Figure 7.4).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointTraining {
    /// 1 … 6.
    pub joint: usize,
    /// `s_j` (degrees).
    pub scale_deg: f64,
    /// RMS of the training corrections themselves (degrees): what a network
    /// that output zero would leave.
    pub target_rms_deg: f64,
    pub epochs: usize,
    /// Final training RMS (degrees; §7.2.2: below 0.1°).
    pub rms_deg: f64,
    /// RMS against the optimisation's corrections on the test poses (degrees).
    pub test_rms_deg: f64,
    /// The trained weights, `order` vectors `(b_j, w_1j … w_6j)` of the scaled network.
    pub weights: Vec<Vec<f64>>,
}

/// Compensation time per point, microseconds (this machine, this build).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Eq. 7.3 by Newton–Raphson from `q_l`.
    pub optimisation_us: f64,
    /// The six networks' outputs (sines included).
    pub network_us: f64,
}

/// The errors of one test pose (Figure 7.5), against the calibrated model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TestPoint {
    pub pose: usize,
    pub before: Residual,
    pub optimisation: Residual,
    pub network: Residual,
}

/// The whole study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InverseCompResult {
    pub config: InverseCompConfig,
    /// The calibrated model's identification (Table 4.6's): its test poses'
    /// average position error after calibration against the true poses (mm).
    pub identification_truth_mm: f64,
    pub identification_successful: bool,
    /// Grid indices of the training and test poses.
    pub training: Vec<usize>,
    pub test: Vec<usize>,
    /// Training poses whose optimisation did not converge (their corrections
    /// still train).
    pub training_not_converged: usize,
    /// Errors computed with the calibrated model, as Table 7.1 is.
    pub calibrated: Table71,
    /// The true robot (Table 4.5's errors) at the same joints.
    pub truth: Table71,
    pub joints: Vec<JointTraining>,
    pub timing: Timing,
    pub points: Vec<TestPoint>,
}

/// Splits the 288 poses with the seed: `training` first, then `test` of the rest.
fn split(seed: u64, n: usize, training: usize, test: usize) -> Result<(Vec<usize>, Vec<usize>), IdentifyError> {
    if training < 1 || training + test > n || test < 1 {
        return Err(IdentifyError::Declaration { what: format!("{training} training and {test} test poses of the {n} grid poses (both at least 1)") });
    }
    let mut order: Vec<usize> = (0..n).collect();
    // A stream of its own, so the split does not move with the CMM simulation's draws.
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed ^ 0x7_2_2));
    let mut rest = order.split_off(training);
    rest.truncate(test);
    Ok((order, rest))
}

/// Runs §7.2.2: simulate and identify (Chapter 4), optimise (Eq. 7.3), train
/// (Eq. 6.8–6.11), evaluate (Table 7.1).
pub fn run(config: &InverseCompConfig) -> Result<InverseCompResult, IdentifyError> {
    run_observed(config, &|_| {})
}

/// The training epochs [`run`] goes through at its most: six networks, one a joint.
pub fn training_epochs(config: &InverseCompConfig) -> u64 {
    6 * config.epochs as u64
}

/// [`run`], telling `advance` of every training epoch ([`training_epochs`]
/// in all), for a front end's progress bar.
pub fn run_observed(config: &InverseCompConfig, advance: &dyn Fn(u64)) -> Result<InverseCompResult, IdentifyError> {
    if config.order < 1 {
        return Err(IdentifyError::Declaration { what: "a Pi-sigma network needs at least one summing unit".into() });
    }
    let data = cmm::generate(&config.cmm)?;
    let case = cmm::run_case(&config.cmm, &data, "7.1", CmmModel::ModifiedWithBase, [1.0; 6], &data.calibration)?;
    let calibrated = CmmModel::ModifiedWithBase.nominal().perturbed(&case.report.errors).expect("the model's own set");
    let frame0 = data.nominal.frame0();
    let desired: Vec<Pose> = measurement_grid().iter().map(|t| frame0 * t).collect();
    let (training, test) = split(config.seed, desired.len(), config.training_poses, config.test_poses)?;

    let point = |k: usize| {
        let q = data.poses[k].joints;
        let r = optimise(&calibrated, &desired[k], &q, &config.optimisation);
        CompensationPoint { pose: k, nominal_joints: q, optimised_joints: r.joints, optimisation_iterations: r.iterations, optimisation_termination: r.termination }
    };
    let train_points: Vec<CompensationPoint> = training.iter().map(|&k| point(k)).collect();
    let test_started = Instant::now();
    let test_points: Vec<CompensationPoint> = test.iter().map(|&k| point(k)).collect();
    let optimisation_us = test_started.elapsed().as_secs_f64() * 1e6 / test.len() as f64;

    let xs: Vec<Vec<f64>> = train_points.iter().map(|p| config.encoding.encode(&p.nominal_joints)).collect();
    let test_xs: Vec<Vec<f64>> = test_points.iter().map(|p| config.encoding.encode(&p.nominal_joints)).collect();
    let mut networks = Vec::with_capacity(6);
    let mut scale_rad = [1.0; 6];
    let mut joints = Vec::with_capacity(6);
    for j in 0..6 {
        let dq: Vec<f64> = train_points.iter().map(|p| p.correction()[j]).collect();
        // A joint the optimisation never moves keeps scale 1 (its targets are 0).
        let s = target_scale(dq.iter().copied());
        scale_rad[j] = s;
        let ts: Vec<f64> = dq.iter().map(|v| v / s).collect();
        let mut net = linear_start(&xs, &ts, config.order);
        let TrainReport { epochs, rms } = net.train_observed(&xs, &ts, &config.training(s), advance);
        let rms_of = |v: &mut dyn Iterator<Item = f64>, n: usize| (v.map(|e| e * e).sum::<f64>() / n as f64).sqrt().to_degrees();
        let test_rms_deg = rms_of(&mut test_points.iter().zip(&test_xs).map(|(p, x)| p.correction()[j] - s * net.output(x)), test.len());
        let target_rms_deg = rms_of(&mut dq.iter().copied(), dq.len());
        joints.push(JointTraining { joint: j + 1, scale_deg: s.to_degrees(), target_rms_deg, epochs, rms_deg: (rms * s).to_degrees(), test_rms_deg, weights: net.weights.clone() });
        networks.push(net);
    }
    let compensator = InverseCompensator { networks, encoding: config.encoding, scale_rad };

    // Inference time: repeat the test set so the clock sees more than a few µs.
    const REPEATS: usize = 100;
    let started = Instant::now();
    let mut sink = 0.0;
    for _ in 0..REPEATS {
        for p in &test_points {
            sink += std::hint::black_box(compensator.compensate(std::hint::black_box(&p.nominal_joints)))[0];
        }
    }
    let network_us = started.elapsed().as_secs_f64() * 1e6 / (REPEATS * test.len()) as f64;
    std::hint::black_box(sink);

    let mut points = Vec::with_capacity(test.len());
    let mut truth = (Vec::new(), Vec::new(), Vec::new());
    for p in &test_points {
        let target = &desired[p.pose];
        let q_nn = compensator.compensate(&p.nominal_joints);
        points.push(TestPoint {
            pose: p.pose,
            before: Residual::between(target, &calibrated.fk(&p.nominal_joints)),
            optimisation: Residual::between(target, &calibrated.fk(&p.optimised_joints)),
            network: Residual::between(target, &calibrated.fk(&q_nn)),
        });
        truth.0.push(Residual::between(target, &data.actual.fk(&p.nominal_joints)));
        truth.1.push(Residual::between(target, &data.actual.fk(&p.optimised_joints)));
        truth.2.push(Residual::between(target, &data.actual.fk(&q_nn)));
    }
    let column = |f: fn(&TestPoint) -> Residual| ErrorStats::of(&points.iter().map(f).collect::<Vec<_>>());
    let calibrated_table = Table71 { before: column(|p| p.before), optimisation: column(|p| p.optimisation), network: column(|p| p.network) };
    let truth_table = Table71 { before: ErrorStats::of(&truth.0), optimisation: ErrorStats::of(&truth.1), network: ErrorStats::of(&truth.2) };
    Ok(InverseCompResult {
        config: config.clone(),
        identification_truth_mm: case.test_after_truth.position_mm.avg,
        identification_successful: case.report.was_successful(),
        training,
        test,
        training_not_converged: train_points.iter().filter(|p| p.optimisation_termination != Termination::Converged).count(),
        calibrated: calibrated_table,
        truth: truth_table,
        joints,
        timing: Timing { optimisation_us, network_us },
        points,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The split is seeded, disjoint, and refuses sizes the grid cannot give.
    #[test]
    fn split_is_seeded_and_disjoint() {
        let (tr, te) = split(3, 288, 144, 100).unwrap();
        assert_eq!((tr.len(), te.len()), (144, 100));
        assert!(te.iter().all(|k| !tr.contains(k)));
        assert_eq!(split(3, 288, 144, 100).unwrap(), (tr.clone(), te));
        assert_ne!(split(4, 288, 144, 100).unwrap().0, tr);
        assert!(split(3, 288, 200, 100).is_err());
    }
}
