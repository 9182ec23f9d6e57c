//! The generic accuracy model study of thesis Chapter 6 on the simulated CMM
//! (§6.2, §6.5; Tables 6.1 and 6.2), for the networks of
//! [`crate::compensate::accuracy_model`].
//!
//! * **The true robot** (§6.2): the geometric errors of Table 4.5 plus
//!   configuration-dependent joint errors a kinematic model cannot represent
//!   ([`NonGeometricErrors`]): gear transmission errors as joint offsets that
//!   are trigonometric functions of the joint, and the gravity compliance of
//!   joints 2 and 3. The 288 poses of the §4.4 grid are measured by the CMM as
//!   in [`super::cmm`]; half train, half test, drawn with the seed (§6.5: "half
//!   of the collected 288 data points").
//! * **Target** of each pose: the pose inaccuracy `[dp; δ]` =
//!   [`pose_error`]`(T_measured, F_nominal(q))` at the nominal joints `q`, in mm
//!   and rad; the accuracy model predicts it from `q`, and the compensated pose
//!   is `F_nominal(q)` moved by the prediction (Figure 6.5 b).
//! * **Pi-sigma** (Table 6.1) and **back-propagation** (Table 6.2) as
//!   [`crate::compensate::accuracy_model`] builds them, with §6.5's `sin θ`
//!   inputs and with §6.4's `sin θ, cos θ`.
//! * **Kinematic calibration** on the same training poses, the modified model
//!   with the base (Table 4.6's identification), for comparison.

use super::cmm::{self, CmmData, CmmModel, CmmStudyConfig, PoseStats};
use crate::compensate::accuracy_model::{BackpropAccuracyModel, PiSigmaAccuracyModel, corrected};
use crate::compensate::backprop::BackpropTraining;
use crate::compensate::pisigma::Training;
use crate::identify::IdentifyError;
use crate::identify::table::Stats;
use crate::kinematics::{Joints, pose_error};
use nalgebra::Vector6;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Configuration-dependent joint errors of the true robot (§6.2, after
/// Whitney, Lozinski and Rourke 1986), added to the joints it goes to.
///
/// * Gear transmission: `δθ_i = a_i sin θ_i + b_i cos 2θ_i`, once- and
///   twice-per-revolution terms of the output gear's eccentricity and
///   run-out, `a_i`, `b_i` drawn with `seed` uniform in ±`transmission_deg`.
///   Default 0.02° (72″): the order of the PUMA's gear-train transmission
///   error and backlash at the joint, an arc-minute or so.
/// * Gravity compliance: the deflection of a joint is its gravitational
///   torque over its stiffness. With the PUMA's convention (READY, θ2 = −90°,
///   θ3 = 90°, points the arm straight up) the upper arm's lever is `cos θ2`
///   and the forearm's `sin(θ2 + θ3)`, so
///   `δθ2 = c_ua cos θ2 + c_fa sin(θ2 + θ3)` and `δθ3 = c_e sin(θ2 + θ3)`.
///   Default `c_ua` = 0.03°, the rest 0.015°: about 100 N·m on joint 2 with
///   the upper arm horizontal (PUMA 560 gravity loads, Armstrong et al. 1986)
///   over a joint stiffness of order 2·10⁵ N·m/rad is 5·10⁻⁴ rad.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NonGeometricErrors {
    pub seed: u64,
    pub transmission_deg: f64,
    pub shoulder_upper_arm_deg: f64,
    pub shoulder_forearm_deg: f64,
    pub elbow_forearm_deg: f64,
}

impl Default for NonGeometricErrors {
    fn default() -> Self {
        NonGeometricErrors { seed: 6, transmission_deg: 0.02, shoulder_upper_arm_deg: 0.03, shoulder_forearm_deg: 0.015, elbow_forearm_deg: 0.015 }
    }
}

impl NonGeometricErrors {
    /// No non-geometric error: the robot of Chapter 4.
    pub fn none() -> Self {
        NonGeometricErrors { seed: 0, transmission_deg: 0.0, shoulder_upper_arm_deg: 0.0, shoulder_forearm_deg: 0.0, elbow_forearm_deg: 0.0 }
    }

    /// Every magnitude times `factor` (the same draw of coefficients).
    pub fn scaled(&self, factor: f64) -> Self {
        NonGeometricErrors {
            seed: self.seed,
            transmission_deg: self.transmission_deg * factor,
            shoulder_upper_arm_deg: self.shoulder_upper_arm_deg * factor,
            shoulder_forearm_deg: self.shoulder_forearm_deg * factor,
            elbow_forearm_deg: self.elbow_forearm_deg * factor,
        }
    }

    /// The transmission coefficients `(a_i, b_i)` in rad.
    pub fn transmission(&self) -> [(f64, f64); 6] {
        let mut rng = ChaCha8Rng::seed_from_u64(self.seed);
        let amp = self.transmission_deg.abs().to_radians();
        std::array::from_fn(|_| {
            let a = if amp > 0.0 { rng.random_range(-amp..=amp) } else { 0.0 };
            let b = if amp > 0.0 { rng.random_range(-amp..=amp) } else { 0.0 };
            (a, b)
        })
    }

    /// The joint errors (rad) at joints `q` (rad).
    pub fn offsets(&self, q: &Joints) -> Joints {
        let tr = self.transmission();
        let mut d: Joints = std::array::from_fn(|i| tr[i].0 * q[i].sin() + tr[i].1 * (2.0 * q[i]).cos());
        let forearm = (q[1] + q[2]).sin();
        d[1] += self.shoulder_upper_arm_deg.to_radians() * q[1].cos() + self.shoulder_forearm_deg.to_radians() * forearm;
        d[2] += self.elbow_forearm_deg.to_radians() * forearm;
        d
    }
}

/// Study settings; `Default` is §6.5 on the 4 µm CMM.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AccuracyModelConfig {
    /// Seed of the CMM noise and the training/test split.
    pub seed: u64,
    pub cmm_accuracy_mm: f64,
    pub nongeometric: NonGeometricErrors,
    /// Training and test poses of the 288 (§6.5: 144 and 144).
    pub training: usize,
    pub test: usize,
    /// Summing units per Pi-sigma network (§6.5: 6).
    pub pisigma_order: usize,
    pub pisigma: Training,
    /// Hidden units of each back-propagation network (§6.5: 30).
    pub backprop_hidden: usize,
    pub backprop: BackpropTraining,
    /// Seed of the Nguyen–Widrow initial weights.
    pub backprop_seed: u64,
}

impl Default for AccuracyModelConfig {
    fn default() -> Self {
        AccuracyModelConfig::thesis(1)
    }
}

impl AccuracyModelConfig {
    pub fn thesis(seed: u64) -> Self {
        AccuracyModelConfig {
            seed,
            cmm_accuracy_mm: 0.004,
            nongeometric: NonGeometricErrors::default(),
            training: 144,
            test: 144,
            pisigma_order: 6,
            pisigma: Training { epochs: 20_000, initial_rate: 0.01, increase: 1.05, decrease: 0.7, goal_rms: 0.0 },
            backprop_hidden: 30,
            backprop: BackpropTraining::default(),
            backprop_seed: seed,
        }
    }

    /// The CMM study's settings for this data (its `calibration` poses are the
    /// training poses).
    pub fn cmm(&self) -> CmmStudyConfig {
        CmmStudyConfig { cmm_accuracy_mm: self.cmm_accuracy_mm, calibration: self.training, test: self.test, ..CmmStudyConfig::thesis(self.seed) }
    }
}

/// Generates the 288 poses on the robot with Table 4.5's errors and the
/// non-geometric ones; `calibration` holds the training poses.
pub fn generate(config: &AccuracyModelConfig) -> Result<CmmData, IdentifyError> {
    let ng = config.nongeometric.clone();
    cmm::generate_with_joint_errors(&config.cmm(), &cmm::table_4_5_errors(), &move |q| ng.offsets(q))
}

/// The pose inaccuracy `[dp; δ]` (mm, rad) of pose `i`: measured minus the
/// nominal model at the nominal joints.
pub fn inaccuracy(data: &CmmData, i: usize) -> Vector6<f64> {
    let p = &data.poses[i];
    pose_error(&p.measured, &data.nominal.fk(&p.joints))
}

/// Position (mm) and orientation (degrees) errors of the compensated poses
/// `F_nominal(q) + predict(q)` against the measured ones.
pub fn compensated_stats(data: &CmmData, idx: &[usize], predict: &dyn Fn(&Joints) -> Vector6<f64>) -> PoseStats {
    let (dr, dtr): (Vec<f64>, Vec<f64>) = idx
        .iter()
        .map(|&i| {
            let p = &data.poses[i];
            let c = corrected(&data.nominal.fk(&p.joints), &predict(&p.joints));
            let e = pose_error(&p.measured, &c);
            (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm().to_degrees())
        })
        .unzip();
    let rms = (dr.iter().map(|v| v * v).sum::<f64>() / dr.len().max(1) as f64).sqrt();
    PoseStats { position_mm: Stats::of(&dr), orientation_deg: Stats::of(&dtr), position_rms_mm: rms }
}

/// One accuracy model's figures.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ModelSummary {
    pub name: String,
    pub adjustable_parameters: usize,
    pub training: PoseStats,
    /// On the test poses against their measurements (Table 6.1 / 6.2 layout).
    pub test: PoseStats,
    /// On the test poses against the true poses (without the CMM's error).
    pub test_truth: PoseStats,
    pub training_seconds: f64,
    /// Mean time to predict one pose (µs).
    pub inference_us_per_pose: f64,
    /// Epochs and final RMS (scaled targets) of each network; empty for the
    /// kinematic model.
    pub epochs: Vec<usize>,
    pub training_rms: Vec<f64>,
}

/// The whole comparison.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AccuracyModelResult {
    pub config: AccuracyModelConfig,
    /// Transmission coefficients `(a_i, b_i)` drawn, degrees.
    pub transmission_deg: [(f64, f64); 6],
    /// Largest non-geometric joint error over the grid, each joint, degrees.
    pub largest_joint_error_deg: [f64; 6],
    /// Range of each joint over the 288 poses, degrees (why `sin θ` alone
    /// cannot tell the wrist's poses apart: joints 4 and 6 span more than 180°).
    pub joint_range_deg: [(f64, f64); 6],
    /// The nominal model on the test poses (before any compensation).
    pub uncompensated: PoseStats,
    pub kinematic: ModelSummary,
    /// §6.5's networks: inputs `sin θ_i`.
    pub pisigma: ModelSummary,
    pub backprop: ModelSummary,
    /// The same networks with inputs `sin θ_i, cos θ_i` (§6.4's encoding).
    pub pisigma_sin_cos: ModelSummary,
    pub backprop_sin_cos: ModelSummary,
}

/// Mean µs per call of `f` over the test joints, repeated to about 20 ms.
fn time_per_pose(joints: &[Joints], f: &dyn Fn(&Joints) -> Vector6<f64>) -> f64 {
    let mut sink = 0.0;
    let mut calls = 0usize;
    let start = Instant::now();
    while start.elapsed().as_secs_f64() < 0.02 || calls == 0 {
        for q in joints {
            sink += std::hint::black_box(f(q))[0];
            calls += 1;
        }
    }
    std::hint::black_box(sink);
    start.elapsed().as_secs_f64() * 1e6 / calls as f64
}

/// The training samples `(q, inaccuracy)` of the given poses.
pub fn samples(data: &CmmData, idx: &[usize]) -> Vec<(Joints, Vector6<f64>)> {
    idx.iter().map(|&i| (data.poses[i].joints, inaccuracy(data, i))).collect()
}

/// The figures of a trained network model.
fn summarise(data: &CmmData, name: String, weights: usize, seconds: f64, epochs: Vec<usize>, rms: Vec<f64>, predict: &dyn Fn(&Joints) -> Vector6<f64>) -> ModelSummary {
    let truth = CmmData { poses: data.poses.iter().map(|p| cmm::SimulatedPose { measured: p.true_pose, ..p.clone() }).collect(), ..data.clone() };
    let test_joints: Vec<Joints> = data.test.iter().map(|&i| data.poses[i].joints).collect();
    ModelSummary {
        name,
        adjustable_parameters: weights,
        training: compensated_stats(data, &data.calibration, predict),
        test: compensated_stats(data, &data.test, predict),
        test_truth: compensated_stats(&truth, &data.test, predict),
        training_seconds: seconds,
        inference_us_per_pose: time_per_pose(&test_joints, predict),
        epochs,
        training_rms: rms,
    }
}

/// Trains and evaluates the Pi-sigma model.
pub fn run_pisigma(config: &AccuracyModelConfig, data: &CmmData, cosine: bool) -> (PiSigmaAccuracyModel, ModelSummary) {
    run_pisigma_observed(config, data, cosine, &|_| {})
}

/// [`run_pisigma`], telling `advance` of every training epoch.
pub fn run_pisigma_observed(config: &AccuracyModelConfig, data: &CmmData, cosine: bool, advance: &dyn Fn(u64)) -> (PiSigmaAccuracyModel, ModelSummary) {
    let start = Instant::now();
    let (m, r) = PiSigmaAccuracyModel::train_observed(&samples(data, &data.calibration), config.pisigma_order, cosine, &config.pisigma, advance);
    let seconds = start.elapsed().as_secs_f64();
    let name = format!("Pi-sigma, 6 networks of {} summing units over {}", config.pisigma_order, if cosine { "sin θ, cos θ" } else { "sin θ (Table 6.1)" });
    let s = summarise(data, name, m.weight_count(), seconds, r.iter().map(|r| r.epochs).collect(), r.iter().map(|r| r.rms).collect(), &|q| m.predict(q));
    (m, s)
}

/// Trains and evaluates the back-propagation model.
pub fn run_backprop(config: &AccuracyModelConfig, data: &CmmData, cosine: bool) -> (BackpropAccuracyModel, ModelSummary) {
    run_backprop_observed(config, data, cosine, &|_| {})
}

/// [`run_backprop`], telling `advance` of every training epoch.
pub fn run_backprop_observed(config: &AccuracyModelConfig, data: &CmmData, cosine: bool, advance: &dyn Fn(u64)) -> (BackpropAccuracyModel, ModelSummary) {
    let start = Instant::now();
    let (m, r) = BackpropAccuracyModel::train_observed(&samples(data, &data.calibration), config.backprop_hidden, cosine, &config.backprop, config.backprop_seed, advance);
    let seconds = start.elapsed().as_secs_f64();
    let n = if cosine { 12 } else { 6 };
    let name = format!("back-propagation, 2 networks {n} × {} × 3 over {}", config.backprop_hidden, if cosine { "sin θ, cos θ" } else { "sin θ (Table 6.2)" });
    let s = summarise(data, name, m.weight_count(), seconds, r.iter().map(|r| r.epochs).collect(), r.iter().map(|r| r.rms).collect(), &|q| m.predict(q));
    (m, s)
}

/// Kinematic calibration on the training poses (Table 4.6's identification)
/// and the uncompensated figures of the test poses.
pub fn run_kinematic(config: &AccuracyModelConfig, data: &CmmData) -> Result<(ModelSummary, PoseStats), IdentifyError> {
    let start = Instant::now();
    let case = cmm::run_case(&config.cmm(), data, "4.6", CmmModel::ModifiedWithBase, [1.0; 6], &data.calibration)?;
    let seconds = start.elapsed().as_secs_f64();
    let identified = data.nominal.perturbed(&case.report.errors).expect("the model's own set");
    let test_joints: Vec<Joints> = data.test.iter().map(|&i| data.poses[i].joints).collect();
    let summary = ModelSummary {
        name: "kinematic calibration, modified D-H with base (Table 4.6)".into(),
        adjustable_parameters: case.report.errors.set.len(),
        training: case.calibration_after,
        test: case.test_after,
        test_truth: case.test_after_truth,
        training_seconds: seconds,
        // The calibrated model's forward kinematics is its "inference".
        inference_us_per_pose: time_per_pose(&test_joints, &|q| {
            let p = identified.fk(q);
            Vector6::new(p.translation.x, 0.0, 0.0, 0.0, 0.0, 0.0)
        }),
        epochs: vec![],
        training_rms: vec![],
    };
    Ok((summary, case.test_before))
}

/// Runs the comparison on generated data.
pub fn run(config: &AccuracyModelConfig, data: &CmmData) -> Result<AccuracyModelResult, IdentifyError> {
    run_observed(config, data, &|_| {})
}

/// The training epochs [`run`] goes through: each encoding's six Pi-sigma
/// networks and two back-propagation networks, at their most.
pub fn training_epochs(config: &AccuracyModelConfig) -> u64 {
    2 * (6 * config.pisigma.epochs + 2 * config.backprop.epochs) as u64
}

/// [`run`], telling `advance` of every training epoch ([`training_epochs`]
/// in all), for a front end's progress bar.
pub fn run_observed(config: &AccuracyModelConfig, data: &CmmData, advance: &dyn Fn(u64)) -> Result<AccuracyModelResult, IdentifyError> {
    let (kinematic, uncompensated) = run_kinematic(config, data)?;
    let pisigma = run_pisigma_observed(config, data, false, advance).1;
    let backprop = run_backprop_observed(config, data, false, advance).1;
    let pisigma_sin_cos = run_pisigma_observed(config, data, true, advance).1;
    let backprop_sin_cos = run_backprop_observed(config, data, true, advance).1;
    let mut largest = [0.0f64; 6];
    let mut range = [(f64::INFINITY, f64::NEG_INFINITY); 6];
    for p in &data.poses {
        for (l, d) in largest.iter_mut().zip(config.nongeometric.offsets(&p.joints)) {
            *l = l.max(d.abs().to_degrees());
        }
        for (r, q) in range.iter_mut().zip(p.joints) {
            *r = (r.0.min(q.to_degrees()), r.1.max(q.to_degrees()));
        }
    }
    Ok(AccuracyModelResult {
        config: config.clone(),
        transmission_deg: config.nongeometric.transmission().map(|(a, b)| (a.to_degrees(), b.to_degrees())),
        largest_joint_error_deg: largest,
        joint_range_deg: range,
        uncompensated,
        kinematic,
        pisigma,
        backprop,
        pisigma_sin_cos,
        backprop_sin_cos,
    })
}
