//! The simulation study of thesis §5.5.1 (Figure 5.3, Tables 5.2–5.5).
//!
//! Three constraint planes perpendicular to the base axes, x = −550, y = 300 and
//! z = −450 mm (planes of probe-ball centres), 60 random configurations per plane
//! (the first 40 for calibration, the last 20 for test). The "actual" robot is the
//! nominal one with errors drawn uniformly in ±linear / ±angular. Each touch is
//! generated as the thesis does it: a random Cartesian pose on the plane, the
//! nominal closed-form inverse for its joints, then an iterative inverse-Jacobian
//! correction on the actual robot so that its true tip lies on the plane (plus the probe's trigger noise along the normal); the
//! controller reports the joints (plus joint noise) and the nominal forward
//! kinematics of them. Optionally a length reference: the two measuring faces of
//! a gauge block standing beside the y plane, each probed from outside.
//!
//! The study reports induced against identified errors on what the data
//! determine, the deviations from the planes before and after (Tables 5.3/5.5),
//! and the true volumetric accuracy ([`super::volumetric`]): over random
//! configurations in the calibration volume, the distance between the model's
//! and the actual tip, raw, after the best rigid alignment of the base and
//! after the best similarity alignment.

use super::volumetric::{Volumetric, calibration_volume, volumetric};
use crate::identify::planes::axis_vector;
use crate::identify::{IdentifyError, IdentifyReport, PlaneModel, PlaneOptions, SolveOptions, Solver, identify_touches};
use crate::kinematics::presets::puma560_probe;
use crate::kinematics::val2::Location;
use crate::kinematics::{Configuration, Joints, JointLimits, ParamSet, ParamVector, Pose, Robot, inverse, refine_position};
use crate::touch::{Axis, Facing, PlaneKind, PlaneSpec, ReferenceSpec, Touch, TouchSet};
use nalgebra::{DMatrix, Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

/// One plane of the study: a plane of ball centres `n·p = offset`, approached
/// along `approach` (the direction the probe moves when it touches), touched
/// around `centre`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StudyPlane {
    pub axis: Axis,
    pub offset: f64,
    pub approach: [f64; 3],
    /// The touch points are drawn from a square of this half-width (mm) around
    /// `centre` (a point of the plane).
    pub centre: [f64; 3],
    pub half_width: f64,
}

/// Study settings. `Default` is Table 5.4's protocol.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyConfig {
    pub seed: u64,
    pub linear_error_mm: f64,
    pub angular_error_rad: f64,
    pub model: PlaneModel,
    pub solver: Solver,
    pub per_plane: usize,
    pub calibration_per_plane: usize,
    /// Probe trigger repeatability, 1σ along the normal, mm.
    pub probe_noise_mm: f64,
    /// Joint reading noise, 1σ, degrees.
    pub joint_noise_deg: f64,
    /// Gauge-block length for a length reference on the y plane, mm.
    pub length_reference_mm: Option<f64>,
    pub ball_radius_mm: f64,
    /// Configurations for the volumetric accuracy.
    pub volume_points: usize,
    pub solve: SolveOptions,
}

impl Default for StudyConfig {
    fn default() -> Self {
        StudyConfig::table_5_4(1)
    }
}

impl StudyConfig {
    /// Tables 5.4–5.5: aligned model, errors ±2 mm / ±0.02 rad.
    pub fn table_5_4(seed: u64) -> Self {
        StudyConfig {
            seed,
            linear_error_mm: 2.0,
            angular_error_rad: 0.02,
            model: PlaneModel::Difference,
            solver: Solver::Rnn,
            per_plane: 60,
            calibration_per_plane: 40,
            probe_noise_mm: 0.0,
            joint_noise_deg: 0.0,
            length_reference_mm: None,
            ball_radius_mm: 3.0,
            volume_points: 200,
            solve: SolveOptions::default(),
        }
    }

    /// Tables 5.2–5.3: general model, errors ±0.15 mm / ±0.015 rad.
    pub fn table_5_2(seed: u64) -> Self {
        StudyConfig { linear_error_mm: 0.15, angular_error_rad: 0.015, model: PlaneModel::General, ..StudyConfig::table_5_4(seed) }
    }

    /// The three planes of §5.5.1, and the gauge block's far face if asked for.
    pub fn planes(&self) -> Vec<(String, StudyPlane)> {
        let w = PLANE_HALF_WIDTH_MM;
        let mut p = vec![
            ("x".to_string(), StudyPlane { axis: Axis::X, offset: -550.0, approach: [-1.0, 0.0, 0.0], centre: [-550.0, 0.0, 0.0], half_width: w }),
            ("y".to_string(), StudyPlane { axis: Axis::Y, offset: 300.0, approach: [0.0, 1.0, 0.0], centre: [0.0, 300.0, 0.0], half_width: w }),
            ("z".to_string(), StudyPlane { axis: Axis::Z, offset: -450.0, approach: [0.0, 0.0, -1.0], centre: [0.0, 0.0, -450.0], half_width: w }),
        ];
        if let Some(d) = self.length_reference_mm {
            // A gauge block of length D standing on the table beside the y plane,
            // its measuring faces perpendicular to x at x = ±D/2, each probed
            // from outside: the planes of ball centres lie at ±(D/2 + r).
            let half = Facing::Outward.centre_separation(d, self.ball_radius_mm) / 2.0;
            let (y, z) = (GAUGE_Y_MM, GAUGE_Z_MM);
            p.push(("gauge_minus".to_string(), StudyPlane { axis: Axis::X, offset: -half, approach: [1.0, 0.0, 0.0], centre: [-half, y, z], half_width: GAUGE_HALF_WIDTH_MM }));
            p.push(("gauge_plus".to_string(), StudyPlane { axis: Axis::X, offset: half, approach: [-1.0, 0.0, 0.0], centre: [half, y, z], half_width: GAUGE_HALF_WIDTH_MM }));
        }
        p
    }
}

/// Generated data with the truth behind it.
#[derive(Debug, Clone)]
pub struct StudyData {
    pub nominal: Robot,
    pub actual: Robot,
    pub set: ParamSet,
    pub induced: ParamVector,
    pub planes: Vec<(String, StudyPlane)>,
    pub calibration: TouchSet,
    pub test: TouchSet,
    /// Configurations for the volumetric accuracy.
    pub volume: Vec<Joints>,
}

fn normal_of(axis: Axis) -> Vector3<f64> {
    axis_vector(axis)
}

/// Half-width of the square on each plane the random touch points are drawn
/// from, mm, and the largest tilt of the stylus from the plane's normal.
const PLANE_HALF_WIDTH_MM: f64 = 350.0;
/// Where the gauge block stands (its centre's y and z, mm) and the half-width of
/// the patch of each face the touches are drawn from.
const GAUGE_Y_MM: f64 = 550.0;
const GAUGE_Z_MM: f64 = -300.0;
const GAUGE_HALF_WIDTH_MM: f64 = 30.0;
const MAX_TILT_DEG: f64 = 30.0;

/// A random Cartesian pose on the plane: a point in the square around the
/// plane's point nearest the base, the stylus (tool z) pointing along the
/// approach direction tilted by up to 30°, spun at random about itself.
fn random_pose_on(plane: &StudyPlane, rng: &mut impl Rng) -> Pose {
    let n = normal_of(plane.axis);
    let approach = Vector3::from(plane.approach);
    let reference = if plane.axis == Axis::Z { Vector3::x() } else { Vector3::z() };
    let u = n.cross(&reference).normalize();
    let v = n.cross(&u);
    let w = plane.half_width;
    let p = Vector3::from(plane.centre) + u * rng.random_range(-w..w) + v * rng.random_range(-w..w);
    let tilt = rng.random_range(0.0..MAX_TILT_DEG).to_radians();
    let dir = rng.random_range(0.0..std::f64::consts::TAU);
    let z = (approach * tilt.cos() + (u * dir.cos() + v * dir.sin()) * tilt.sin()).normalize();
    let helper = if z.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let x0 = (helper - z * z.dot(&helper)).normalize();
    let spin = rng.random_range(0.0..std::f64::consts::TAU);
    let x = x0 * spin.cos() + z.cross(&x0) * spin.sin();
    let y = z.cross(&x);
    let r = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
    Pose::from_parts(nalgebra::Translation3::from(p), nalgebra::UnitQuaternion::from_rotation_matrix(&r))
}

/// Generates the study's touches.
pub fn generate(config: &StudyConfig) -> Result<StudyData, IdentifyError> {
    if config.calibration_per_plane >= config.per_plane || config.calibration_per_plane < 4 {
        return Err(IdentifyError::Declaration { what: format!("study: {} calibration touches of {} per plane; need at least 4 and fewer than the total", config.calibration_per_plane, config.per_plane) });
    }
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    let nominal = puma560_probe();
    let set = ParamSet::probe_position();
    let induced = ParamVector::uniform(set.clone(), config.linear_error_mm, config.angular_error_rad, &mut rng);
    let actual = nominal.perturbed(&induced).expect("probe set on the probe robot");
    let probe = Normal::new(0.0, config.probe_noise_mm.max(0.0)).expect("σ ≥ 0");
    let joint = Normal::new(0.0, config.joint_noise_deg.max(0.0)).expect("σ ≥ 0");
    let planes = config.planes();
    let mut calibration = TouchSet::default();
    let mut test = TouchSet::default();
    let mut index = 0u64;
    for (name, plane) in &planes {
        let spec = PlaneSpec { name: name.clone(), kind: PlaneKind::Aligned { axis: plane.axis } };
        calibration.planes.push(spec.clone());
        test.planes.push(spec);
        let n = normal_of(plane.axis);
        let mut made = 0;
        let mut tries = 0;
        while made < config.per_plane {
            tries += 1;
            if tries > 2_000_000 {
                return Err(IdentifyError::Declaration { what: format!("study: could not find configurations touching plane {name}") });
            }
            // The thesis's procedure (§5.5.1): a random Cartesian pose on the plane,
            // the nominal inverse for its joints (a random one of the eight
            // branches), then the iterative inverse-Jacobian correction on the
            // actual robot so that its true tip lies on the plane, off it only by
            // the probe's trigger noise.
            let mut target = random_pose_on(plane, &mut rng);
            let branch = Configuration::ALL[rng.random_range(0..8)];
            let Ok(q0) = inverse(&nominal, &target, branch, &JointLimits::PUMA560) else { continue };
            target.translation.vector += n * probe.sample(&mut rng);
            let Ok((q, _)) = refine_position(&actual, target.translation.vector, &q0, 1e-10, 50) else { continue };
            if JointLimits::PUMA560.check(&q).is_err() {
                continue;
            }
            let reported: Joints = std::array::from_fn(|k| (q[k].to_degrees() + joint.sample(&mut rng)).to_radians());
            let joints_deg = reported.map(f64::to_degrees);
            let location = Location::from_pose(&nominal.fk(&reported)).values();
            let touch = Touch { index, plane: name.clone(), joints_deg, location };
            index += 1;
            if made < config.calibration_per_plane { calibration.touches.push(touch) } else { test.touches.push(touch) }
            made += 1;
        }
    }
    if let Some(d) = config.length_reference_mm {
        // The gauge block's two outer faces, each probed from outside.
        let r = ReferenceSpec { planes: ["gauge_minus".to_string(), "gauge_plus".to_string()], separation_mm: d, facing: Facing::Outward };
        calibration.references.push(r.clone());
        test.references.push(r);
    }
    let tips: Vec<Vector3<f64>> = calibration.touches.iter().chain(&test.touches).map(|t| actual.fk(&t.joints_rad()).translation.vector).collect();
    let volume = calibration_volume(&actual, &tips, config.volume_points, &mut rng).configurations;
    Ok(StudyData { nominal, actual, set, induced, planes, calibration, test, volume })
}

/// Deviation statistics of touches from one plane (Tables 5.3/5.5).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Deviation {
    /// Mean signed deviation from the true plane, mm.
    pub avg: f64,
    pub stdev: f64,
    /// Largest |deviation| from the true plane, mm.
    pub max: f64,
    /// Largest |deviation − avg|: the deviation once the plane's parallel offset
    /// is removed, mm.
    pub max_offset_removed: f64,
    /// RMS of the deviation once the parallel offset is removed, mm.
    pub rms_offset_removed: f64,
    /// Largest distance from the best-fit plane of these touches (offset and
    /// orientation removed), mm.
    pub max_from_fitted_plane: f64,
    pub rms_from_fitted_plane: f64,
}

/// Deviations of `touches` on plane `name` computed with `model`.
pub fn deviation(model: &Robot, touches: &TouchSet, name: &str, plane: &StudyPlane) -> Deviation {
    let n = normal_of(plane.axis);
    let pts: Vec<Vector3<f64>> = touches.on_plane(name).map(|t| model.fk(&t.joints_rad()).translation.vector).collect();
    let dev: Vec<f64> = pts.iter().map(|p| n.dot(p) - plane.offset).collect();
    let m = dev.len() as f64;
    let avg = dev.iter().sum::<f64>() / m;
    let stdev = (dev.iter().map(|d| (d - avg).powi(2)).sum::<f64>() / (m - 1.0).max(1.0)).sqrt();
    let max = dev.iter().fold(0.0f64, |a, d| a.max(d.abs()));
    let max_offset_removed = dev.iter().fold(0.0f64, |a, d| a.max((d - avg).abs()));
    let rms_offset_removed = (dev.iter().map(|d| (d - avg).powi(2)).sum::<f64>() / m).sqrt();
    let c = pts.iter().sum::<Vector3<f64>>() / m;
    let mut s = Matrix3::zeros();
    for p in &pts {
        s += (p - c) * (p - c).transpose();
    }
    let eig = s.symmetric_eigen();
    let k = eig.eigenvalues.imin();
    let nf: Vector3<f64> = eig.eigenvectors.column(k).into_owned();
    let fitted: Vec<f64> = pts.iter().map(|p| nf.dot(&(p - c))).collect();
    Deviation {
        avg,
        stdev,
        max,
        max_offset_removed,
        rms_offset_removed,
        max_from_fitted_plane: fitted.iter().fold(0.0f64, |a, d| a.max(d.abs())),
        rms_from_fitted_plane: (fitted.iter().map(|d| d * d).sum::<f64>() / m).sqrt(),
    }
}

/// Per-plane deviations before and after.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaneRow {
    pub plane: String,
    pub before: Deviation,
    pub after: Deviation,
}

/// The study's outcome.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudyResult {
    pub config: StudyConfig,
    pub report: IdentifyReport,
    pub induced: ParamVector,
    /// The induced errors plus the unseen motions that best match the identified
    /// ones: the induced errors on what the data determine.
    pub induced_determined: ParamVector,
    pub calibration: Vec<PlaneRow>,
    pub test: Vec<PlaneRow>,
    /// Test residual of the actual robot on the same noisy data (the noise alone).
    pub test_noise_floor: Vec<PlaneRow>,
    pub volumetric_before: Volumetric,
    pub volumetric_after: Volumetric,
}

impl StudyResult {
    /// RMS over all test touches of the deviation from their plane, with the
    /// parallel offset removed (aligned models) or the best-fit plane (general
    /// models): the calibrated model's and the noise floor's.
    pub fn test_residual(&self) -> (f64, f64) {
        let general = matches!(self.config.model, PlaneModel::General | PlaneModel::FitGeneral);
        let pick = |d: &Deviation| if general { d.rms_from_fitted_plane } else { d.rms_offset_removed };
        let rms = |rows: &[PlaneRow], after: bool| {
            let v: Vec<f64> = rows.iter().map(|r| pick(if after { &r.after } else { &r.before })).collect();
            (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
        };
        (rms(&self.test, true), rms(&self.test_noise_floor, true))
    }
}

/// Runs the study: generate, identify, evaluate.
pub fn run(config: &StudyConfig) -> Result<StudyResult, IdentifyError> {
    let data = generate(config)?;
    let planes = PlaneOptions { model: config.model, ball_radius_mm: config.ball_radius_mm };
    let solve = SolveOptions { solver: config.solver, ..config.solve.clone() };
    let report = identify_touches(&data.nominal, &data.set, &data.calibration, &planes, &solve)?;
    evaluate(config, &data, report)
}

/// Evaluates an identification against the truth.
pub fn evaluate(config: &StudyConfig, data: &StudyData, report: IdentifyReport) -> Result<StudyResult, IdentifyError> {
    let identified = data.nominal.perturbed(&report.errors).expect("same set");
    let rows = |touches: &TouchSet, before: &Robot, after: &Robot| -> Vec<PlaneRow> {
        data.planes
            .iter()
            .map(|(name, p)| PlaneRow { plane: name.clone(), before: deviation(before, touches, name, p), after: deviation(after, touches, name, p) })
            .collect()
    };
    let induced_determined = match_unseen(&data.induced, &report);
    Ok(StudyResult {
        config: config.clone(),
        induced: data.induced.clone(),
        induced_determined,
        calibration: rows(&data.calibration, &data.nominal, &identified),
        test: rows(&data.test, &data.nominal, &identified),
        test_noise_floor: rows(&data.test, &data.nominal, &data.actual),
        volumetric_before: volumetric(&data.nominal, &data.actual, &data.volume),
        volumetric_after: volumetric(&identified, &data.actual, &data.volume),
        report,
    })
}

/// `induced + Σ c_k v_k` with the unseen motions `v_k` fitted so that it comes
/// closest to the identified errors (lengths in mm, angles in mrad: a milliradian
/// moves a point a metre away by a millimetre).
fn match_unseen(induced: &ParamVector, report: &IdentifyReport) -> ParamVector {
    let w: Vec<f64> = induced.set.iter().map(|id| if id.is_length() { 1.0 } else { 1000.0 }).collect();
    let k = report.unseen_motions.len();
    if k == 0 {
        return induced.clone();
    }
    let n = w.len();
    let a = DMatrix::from_fn(n, k, |i, j| report.unseen_motions[j].direction.values[i] * w[i]);
    let b = nalgebra::DVector::from_fn(n, |i, _| (report.errors.values[i] - induced.values[i]) * w[i]);
    let c = a.clone().svd(true, true).solve(&b, 1e-12).unwrap_or_else(|_| nalgebra::DVector::zeros(k));
    let values = (0..n).map(|i| induced.values[i] + (0..k).map(|j| c[j] * report.unseen_motions[j].direction.values[i]).sum::<f64>()).collect();
    ParamVector::new(induced.set.clone(), values)
}
