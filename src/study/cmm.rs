//! The full-pose calibration study of thesis Chapter 4 (§4.4–4.5) on the
//! simulated CMM: Tables 4.3, 4.6 and 4.7, the residual histogram of Figure 4.9
//! and the number-of-observations study of Figure 4.10.
//!
//! * The true robot is the modified D-H model with base link 0 and BOFF of
//!   Table 4.4 (Eq. 4.47) with the errors of Table 4.5 ([`table_4_5_errors`]).
//! * The measurement grid of §4.4: 3 × 4 × 3 points in a 200 × 400 × 200 mm
//!   volume, 8 end-effector orientations at each, 288 poses
//!   ([`measurement_grid`]). Each commanded pose goes through the nominal inverse
//!   kinematics; the true robot goes to those joints (plus joint noise, if any);
//!   the CMM touches the cube three times on each of three faces (4 µm, §4.4)
//!   and the pose is rebuilt from the touches (Eq. 4.26–4.32). The joints and
//!   touches make a [`CmmSession`].
//! * 100 poses drawn at random are the test set, 120 others calibrate (§4.5).
//! * Identification (Eq. 4.10 with Q of Eq. 4.3) with the standard D-H model of
//!   Table 4.1 (24 parameters, the CMM readings moved into D-H frame 0 by the
//!   nominal BOFF, the base taken as error-free as §4.5 first does, three outer
//!   iterations as the thesis stops after: Table 4.3),
//!   and with the modified model with the base (28 parameters of Table 4.5):
//!   Q = I (Table 4.6) and Q = diag(1, 1, 1, 20, 20, 20) (Table 4.7).
//! * Residuals "in length": position `dr = ‖dp‖` (Eq. 4.44, mm) and orientation
//!   `dtr = ‖δ‖` (Eq. 4.45, degrees as the tables print it) over the test poses.

use crate::identify::cmm::{CmmPose, CmmSession, in_frame};
use crate::identify::table::Stats;
use crate::identify::{FullPoseProblem, IdentifyError, IdentifyReport, SolveOptions, Solver, solve};
use crate::kinematics::presets::{puma560_modified_with_base, puma560_standard};
use crate::kinematics::transform::{rot_x, rot_y, rot_z, trans};
use crate::kinematics::{Configuration, JointLimits, Joints, LinkParam, ParamId, ParamSet, ParamVector, Pose, Robot, inverse, pose_error};
use crate::sim::{Cmm, MeasuringCube};
use rand::seq::SliceRandom;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// Table 4.5: the kinematic errors of the PUMA in the modified D-H model with
/// the base, in the order of [`ParamSet::full_pose_with_base`] (Δβ2 in place of
/// Δd2, which the table prints as 0).
pub fn table_4_5_errors() -> ParamVector {
    use LinkParam::*;
    #[rustfmt::skip]
    let rows: [(u8, [f64; 4]); 7] = [
        (0, [0.302, -3.356, -0.003, 0.0005]),
        (1, [0.174, 1.112, -0.0011, 0.0004]),
        (2, [0.157, -0.011, -0.0031, -0.0026]),
        (3, [0.048, 1.174, 0.0045, 0.0010]),
        (4, [-0.033, -0.719, -0.0043, 0.0110]),
        (5, [-0.169, -2.447, -0.0209, 0.0046]),
        (6, [-0.031, 0.455, 0.0002, 0.0111]),
    ];
    let set = ParamSet::full_pose_with_base();
    let mut v = ParamVector::zeros(set.clone());
    for (link, [a, d_or_beta, alpha, theta]) in rows {
        let second = if link == 2 { Beta } else { D };
        for (p, x) in [(A, a), (second, d_or_beta), (Alpha, alpha), (Theta, theta)] {
            let i = set.index_of(ParamId::link(link, p)).expect("Table 4.5 parameter in the set");
            v.values[i] = x;
        }
    }
    v
}

/// Centre of the calibration volume in D-H frame 0 of the nominal robot (mm): in
/// front of the arm and below the shoulder, where the cube, tool axis down, is in
/// reach in the READY-like configuration.
pub const GRID_CENTRE_FRAME0: [f64; 3] = [550.0, 150.0, -200.0];
/// §4.4: 200 mm wide (x0), 400 mm long (y0), 200 mm high (z0).
pub const GRID_SIZE_MM: [f64; 3] = [200.0, 400.0, 200.0];
/// §4.4: three points in width and height, four in length.
pub const GRID_POINTS: [usize; 3] = [3, 4, 3];
/// Tilt of the tool axis from straight down for the eight orientations.
pub const GRID_TILT_DEG: f64 = 20.0;

/// The eight end-effector orientations at each grid point (frame-0 axes): the
/// tool axis tilted by [`GRID_TILT_DEG`] from straight down towards each of four
/// directions 90° apart, each with two spins of the cube about its axis (0° and
/// 90°): different wrist configurations at the same point.
pub fn grid_orientations() -> Vec<Pose> {
    let down = rot_x(std::f64::consts::PI);
    let tilt = GRID_TILT_DEG.to_radians();
    let mut out = Vec::with_capacity(8);
    for k in 0..4 {
        let azimuth = k as f64 * std::f64::consts::FRAC_PI_2;
        for spin in [0.0, std::f64::consts::FRAC_PI_2] {
            out.push(rot_z(azimuth) * rot_y(tilt) * rot_z(-azimuth) * down * rot_z(spin));
        }
    }
    out
}

/// The §4.4 grid: 3 × 4 × 3 points × 8 orientations = 288 commanded TOOL poses,
/// in D-H frame 0 of the nominal robot.
pub fn measurement_grid() -> Vec<Pose> {
    let orientations = grid_orientations();
    let mut out = Vec::with_capacity(288);
    let axis = |k: usize, i: usize| {
        let n = GRID_POINTS[k];
        GRID_CENTRE_FRAME0[k] - GRID_SIZE_MM[k] / 2.0 + GRID_SIZE_MM[k] * i as f64 / (n - 1) as f64
    };
    for ix in 0..GRID_POINTS[0] {
        for iy in 0..GRID_POINTS[1] {
            for iz in 0..GRID_POINTS[2] {
                let p = trans(axis(0, ix), axis(1, iy), axis(2, iz));
                for o in &orientations {
                    out.push(p * o);
                }
            }
        }
    }
    out
}

/// Study settings. `Default` is §4.4–4.5's protocol on a 4 µm CMM.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CmmStudyConfig {
    pub seed: u64,
    /// Largest error of each touch-point coordinate, mm (§4.4: 0.004).
    pub cmm_accuracy_mm: f64,
    /// Joint positioning noise of the robot, 1σ, degrees (0: none).
    pub joint_noise_deg: f64,
    pub cube_side_mm: f64,
    /// Calibration and test poses (§4.5: 120 and 100).
    pub calibration: usize,
    pub test: usize,
    pub solver: Solver,
    pub solve: SolveOptions,
    /// Outer iterations for the standard model (§4.5: "stopped after three
    /// iterations"). Iterated further, it slides along its D-H singularity: β2 is
    /// expressible in the standard model only as α2 ≈ β2 with the common normal
    /// tens of metres away (d2 ≈ −d3 ≈ ±40 m), and the solver refuses the grown
    /// arm or returns that absurd model.
    pub standard_max_iterations: usize,
    /// Numbers of observations for the study of Figure 4.10.
    pub observation_counts: Vec<usize>,
    /// Random calibration subsets per number of observations (their RMS averaged).
    pub observation_subsets: usize,
}

impl Default for CmmStudyConfig {
    fn default() -> Self {
        CmmStudyConfig::thesis(1)
    }
}

impl CmmStudyConfig {
    pub fn thesis(seed: u64) -> Self {
        CmmStudyConfig {
            seed,
            cmm_accuracy_mm: 0.004,
            joint_noise_deg: 0.0,
            cube_side_mm: 50.0,
            calibration: 120,
            test: 100,
            solver: Solver::Rnn,
            solve: SolveOptions::default(),
            standard_max_iterations: 3,
            observation_counts: vec![6, 8, 10, 15, 20, 30, 40, 60, 80, 100, 120, 150, 188],
            observation_subsets: 5,
        }
    }
}

/// One simulated pose with the truth behind it.
#[derive(Debug, Clone)]
pub struct SimulatedPose {
    /// The joint readings (rad).
    pub joints: Joints,
    /// The true TOOL frame (world).
    pub true_pose: Pose,
    /// The CMM's touches and the joints in degrees.
    pub record: CmmPose,
    /// `T_a` rebuilt from the touches (world).
    pub measured: Pose,
}

/// Generated data.
#[derive(Debug, Clone)]
pub struct CmmData {
    pub nominal: Robot,
    pub actual: Robot,
    pub induced: ParamVector,
    /// All 288 poses in grid order.
    pub poses: Vec<SimulatedPose>,
    /// Indices of the test poses, of the calibration poses, and of the rest.
    pub test: Vec<usize>,
    pub calibration: Vec<usize>,
    pub spare: Vec<usize>,
}

impl CmmData {
    /// All poses as a session file's content.
    pub fn session(&self, cube_side_mm: f64) -> CmmSession {
        CmmSession { cube_side_mm, poses: self.poses.iter().map(|p| p.record.clone()).collect() }
    }

    /// `(joints, T_a)` for the given poses (world frame).
    pub fn measurements(&self, idx: &[usize]) -> Vec<(Joints, Pose)> {
        idx.iter().map(|&i| (self.poses[i].joints, self.poses[i].measured)).collect()
    }

    /// `(joints, true pose)` for the given poses (world frame).
    pub fn truth(&self, idx: &[usize]) -> Vec<(Joints, Pose)> {
        idx.iter().map(|&i| (self.poses[i].joints, self.poses[i].true_pose)).collect()
    }
}

/// Generates the 288 poses of the grid on the robot with Table 4.5's errors.
pub fn generate(config: &CmmStudyConfig) -> Result<CmmData, IdentifyError> {
    generate_with(config, &table_4_5_errors())
}

/// As [`generate`] with other true errors (of [`ParamSet::full_pose_with_base`]
/// or a subset of it).
pub fn generate_with(config: &CmmStudyConfig, induced: &ParamVector) -> Result<CmmData, IdentifyError> {
    generate_with_joint_errors(config, induced, &|_| [0.0; 6])
}

/// As [`generate_with`], the true robot also carrying configuration-dependent
/// joint errors the kinematic model cannot represent (§6.2: transmission error,
/// compliance): `joint_errors(q)` (rad) is added to the joints the true robot
/// goes to, `q` being the nominal joints plus joint noise. It draws nothing from
/// the random stream, so the CMM noise and the split are those of
/// [`generate_with`] with the same seed.
pub fn generate_with_joint_errors(config: &CmmStudyConfig, induced: &ParamVector, joint_errors: &dyn Fn(&Joints) -> Joints) -> Result<CmmData, IdentifyError> {
    let nominal = puma560_modified_with_base();
    let actual = nominal.perturbed(induced).ok_or_else(|| IdentifyError::ParameterSet { reason: "true errors name a parameter the robot lacks".into() })?;
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let cmm = Cmm { accuracy_mm: config.cmm_accuracy_mm.max(0.0) };
    let cube = MeasuringCube { side_mm: config.cube_side_mm };
    let joint = Normal::new(0.0, config.joint_noise_deg.max(0.0)).expect("σ ≥ 0");
    let frame0 = nominal.frame0();
    let mut poses = Vec::with_capacity(288);
    for (k, target) in measurement_grid().iter().enumerate() {
        let world = frame0 * target;
        let q = std::iter::once(Configuration::READY)
            .chain(Configuration::ALL)
            .find_map(|c| inverse(&nominal, &world, c, &JointLimits::PUMA560).ok())
            .ok_or_else(|| IdentifyError::Declaration { what: format!("CMM grid pose {k} is out of the nominal robot's reach") })?;
        let moved: Joints = std::array::from_fn(|i| q[i] + joint.sample(&mut rng).to_radians());
        let offsets = joint_errors(&moved);
        let true_pose = actual.fk(&std::array::from_fn(|i| moved[i] + offsets[i]));
        let touches = cmm.touch(&cube, &true_pose, &mut rng);
        let record = CmmPose::from_touches((k + 1).to_string(), q.map(f64::to_degrees), &touches);
        let measured = record.measured_pose(cube.side_mm).map_err(|e| IdentifyError::Declaration { what: format!("pose {}: {e}", k + 1) })?;
        poses.push(SimulatedPose { joints: record.joints_rad(), true_pose, record, measured });
    }
    if config.test + config.calibration > poses.len() || config.calibration < 5 {
        return Err(IdentifyError::Declaration { what: format!("{} test and {} calibration poses of {} (at least 5 calibrate)", config.test, config.calibration, poses.len()) });
    }
    let mut order: Vec<usize> = (0..poses.len()).collect();
    order.shuffle(&mut rng);
    let test = order[..config.test].to_vec();
    let calibration = order[config.test..config.test + config.calibration].to_vec();
    let spare = order[config.test + config.calibration..].to_vec();
    Ok(CmmData { nominal, actual, induced: induced.clone(), poses, test, calibration, spare })
}

/// Which kinematic model identifies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CmmModel {
    /// Table 4.1: standard D-H, 24 parameters, base taken as error-free.
    Standard,
    /// Table 4.4: modified D-H with base link 0 and BOFF, 28 parameters.
    ModifiedWithBase,
}

impl CmmModel {
    pub fn nominal(self) -> Robot {
        match self {
            CmmModel::Standard => puma560_standard(),
            CmmModel::ModifiedWithBase => puma560_modified_with_base(),
        }
    }
    pub fn set(self) -> ParamSet {
        match self {
            CmmModel::Standard => ParamSet::full_pose_standard(),
            CmmModel::ModifiedWithBase => ParamSet::full_pose_with_base(),
        }
    }
    pub fn name(self) -> &'static str {
        match self {
            CmmModel::Standard => "standard D-H (Table 4.1)",
            CmmModel::ModifiedWithBase => "modified D-H with base (Table 4.4)",
        }
    }
    /// World-frame measurements in this model's world frame: D-H frame 0 (by the
    /// nominal BOFF) for the standard model, unchanged for the modified one.
    pub fn frame_of(self, data: &CmmData, m: &[(Joints, Pose)]) -> Vec<(Joints, Pose)> {
        match self {
            CmmModel::Standard => in_frame(m, &data.nominal.frame0()),
            CmmModel::ModifiedWithBase => m.to_vec(),
        }
    }
}

/// Position (mm, Eq. 4.44) and orientation (degrees, Eq. 4.45) error statistics.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseStats {
    pub position_mm: Stats,
    pub orientation_deg: Stats,
    pub position_rms_mm: f64,
}

/// `dr` and `dtr` (degrees) of a model against measured or true poses.
pub fn pose_errors(model: &Robot, m: &[(Joints, Pose)]) -> (Vec<f64>, Vec<f64>) {
    m.iter()
        .map(|(q, t)| {
            let e = pose_error(t, &model.fk(q));
            (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm().to_degrees())
        })
        .unzip()
}

pub fn pose_stats(model: &Robot, m: &[(Joints, Pose)]) -> PoseStats {
    let (dr, dtr) = pose_errors(model, m);
    let rms = (dr.iter().map(|v| v * v).sum::<f64>() / dr.len().max(1) as f64).sqrt();
    PoseStats { position_mm: Stats::of(&dr), orientation_deg: Stats::of(&dtr), position_rms_mm: rms }
}

/// One identification and its before/after comparison (one of Tables 4.3, 4.6,
/// 4.7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CmmCase {
    pub table: String,
    pub model: CmmModel,
    pub weights: [f64; 6],
    pub report: IdentifyReport,
    pub calibration_before: PoseStats,
    pub calibration_after: PoseStats,
    /// Against the CMM's measurements of the test poses (what the thesis tabulates).
    pub test_before: PoseStats,
    pub test_after: PoseStats,
    /// Against the true test poses (without the CMM's error).
    pub test_after_truth: PoseStats,
    /// `dr` of each test pose after calibration (Figure 4.9).
    pub test_position_after: Vec<f64>,
}

/// Identifies `model` with weights Q on the calibration poses and evaluates it.
pub fn run_case(config: &CmmStudyConfig, data: &CmmData, table: &str, model: CmmModel, weights: [f64; 6], calibration: &[usize]) -> Result<CmmCase, IdentifyError> {
    let nominal = model.nominal();
    let cal = model.frame_of(data, &data.measurements(calibration));
    let test = model.frame_of(data, &data.measurements(&data.test));
    let truth = model.frame_of(data, &data.truth(&data.test));
    let problem = FullPoseProblem::new(model.set(), cal.clone(), weights);
    let mut opts = SolveOptions { solver: config.solver, ..config.solve.clone() };
    if model == CmmModel::Standard {
        opts.max_iterations = config.standard_max_iterations.max(1);
    }
    let report = solve(&problem, &nominal, &opts)?;
    let identified = nominal.perturbed(&report.errors).expect("the model's own set");
    Ok(CmmCase {
        table: table.to_string(),
        model,
        weights,
        calibration_before: pose_stats(&nominal, &cal),
        calibration_after: pose_stats(&identified, &cal),
        test_before: pose_stats(&nominal, &test),
        test_after: pose_stats(&identified, &test),
        test_after_truth: pose_stats(&identified, &truth),
        test_position_after: pose_errors(&identified, &test).0,
        report,
    })
}

/// One point of Figure 4.10.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObservationPoint {
    pub observations: usize,
    /// RMS position error over the test poses against their measurements, mm,
    /// averaged over the subsets.
    pub rms_mm: f64,
    /// The same against the true test poses.
    pub rms_truth_mm: f64,
    /// Smallest and largest of the subsets' RMS (measured).
    pub rms_min_mm: f64,
    pub rms_max_mm: f64,
}

/// Figure 4.10: the modified model with Q = I identified from `M` poses drawn at
/// random from the 188 that are not test poses, RMS over the 100 test poses.
pub fn observation_study(config: &CmmStudyConfig, data: &CmmData) -> Result<Vec<ObservationPoint>, IdentifyError> {
    let pool: Vec<usize> = data.calibration.iter().chain(&data.spare).copied().collect();
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed ^ 0x4_10);
    let mut out = Vec::new();
    for &m in &config.observation_counts {
        if m > pool.len() {
            continue;
        }
        let subsets = if m == pool.len() { 1 } else { config.observation_subsets.max(1) };
        let mut rms = Vec::new();
        let mut rms_truth = Vec::new();
        for _ in 0..subsets {
            let mut p = pool.clone();
            p.shuffle(&mut rng);
            let c = run_case(config, data, "Figure 4.10", CmmModel::ModifiedWithBase, [1.0; 6], &p[..m])?;
            rms.push(c.test_after.position_rms_mm);
            rms_truth.push(c.test_after_truth.position_rms_mm);
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        out.push(ObservationPoint {
            observations: m,
            rms_mm: mean(&rms),
            rms_truth_mm: mean(&rms_truth),
            rms_min_mm: rms.iter().copied().fold(f64::INFINITY, f64::min),
            rms_max_mm: rms.iter().copied().fold(0.0, f64::max),
        });
    }
    Ok(out)
}

/// A histogram bin of Figure 4.9.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Bin {
    pub from_mm: f64,
    pub to_mm: f64,
    pub count: usize,
}

/// Five equal bins from 0 to the largest value rounded up to a 1-2-5 step (the
/// thesis's Figure 4.9: five bins of 0.1 mm for errors up to 0.5 mm).
pub fn histogram(values: &[f64], bins: usize) -> Vec<Bin> {
    let max = values.iter().copied().fold(0.0, f64::max);
    let raw = if max > 0.0 { max / bins as f64 } else { 1.0 };
    let decade = 10f64.powf(raw.log10().floor());
    let width = [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * decade).find(|w| w * bins as f64 >= max).unwrap_or(10.0 * decade);
    let mut out: Vec<Bin> = (0..bins).map(|k| Bin { from_mm: k as f64 * width, to_mm: (k + 1) as f64 * width, count: 0 }).collect();
    for v in values {
        let k = ((v / width).floor() as usize).min(bins - 1);
        out[k].count += 1;
    }
    out
}

/// The whole study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CmmStudyResult {
    pub config: CmmStudyConfig,
    pub induced: ParamVector,
    /// Table 4.3: standard D-H, Q = I.
    pub table_4_3: CmmCase,
    /// Table 4.6: modified D-H with base, Q = I.
    pub table_4_6: CmmCase,
    /// Table 4.7: modified D-H with base, Q = diag(1, 1, 1, 20, 20, 20).
    pub table_4_7: CmmCase,
    /// Figure 4.9: Table 4.6's test position errors.
    pub figure_4_9: Vec<Bin>,
    /// Figure 4.10.
    pub figure_4_10: Vec<ObservationPoint>,
}

/// Runs the study on generated data.
pub fn run(config: &CmmStudyConfig, data: &CmmData) -> Result<CmmStudyResult, IdentifyError> {
    let cal = data.calibration.clone();
    let table_4_3 = run_case(config, data, "4.3", CmmModel::Standard, [1.0; 6], &cal)?;
    let table_4_6 = run_case(config, data, "4.6", CmmModel::ModifiedWithBase, [1.0; 6], &cal)?;
    let table_4_7 = run_case(config, data, "4.7", CmmModel::ModifiedWithBase, FullPoseProblem::TABLE_4_7_WEIGHTS, &cal)?;
    let figure_4_9 = histogram(&table_4_6.test_position_after, 5);
    let figure_4_10 = observation_study(config, data)?;
    Ok(CmmStudyResult { config: config.clone(), induced: data.induced.clone(), table_4_3, table_4_6, table_4_7, figure_4_9, figure_4_10 })
}
