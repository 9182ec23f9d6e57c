//! The true volumetric accuracy of a model against a known true robot, in
//! simulation only: the distance between the model's and the true probe-ball
//! centre over configurations of a volume — raw, after the best rigid
//! alignment (Kabsch) and after the best similarity alignment (Umeyama) of the
//! model's tips onto the true ones. The §5.5.1 study ([`super::planes`])
//! reports it over the calibration volume; a simulated run's calibration
//! report shows it over two volumes ([`VolumetricAccuracy::measure`]).
//!
//! Plane touches cannot see every motion of the arm (thesis §5.3; the report's
//! "what the data cannot see"): on the realistic plan a shift of every tip along
//! z0 (d1) is invisible, so the raw figure keeps whatever constant offset the
//! identification left there. The rigid-aligned figure removes a base
//! placement the plates cannot fix and is the fair measure of the calibration;
//! the similarity figure also forgives a scale error, which a length reference
//! (the step plate) is there to fix.
//!
//! A run's two volumes, each drawn from the plan's seed:
//! * *near the plates*: the locations the plan's random ranges give around each
//!   plate's start (`agent::locations::random_location`, on streams the touches do
//!   not use), in the configuration the arm touched that plate in — where this
//!   calibration was made and where its held-out figures hold;
//! * *the touches' box, any hand pose*: configurations uniform in the PUMA 560's
//!   joint ranges whose true tip falls in the box around every touch's true ball
//!   centre ([`calibration_volume`], the rule of the §5.5.1 study) — how the
//!   model carries over to hand orientations the plan never touched with.

use crate::agent::locations::random_location;
use crate::agent::plan::Plan;
use crate::agent::reach::NominalReach;
use crate::kinematics::inverse::{JointLimits, inverse_nearest};
use crate::kinematics::val2::Location;
use crate::kinematics::{Joints, Robot};
use crate::sim::ScenarioWorld;
use crate::touch::log::{Source, TouchLog};
use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The joint ranges (degrees) the volumetric configurations are drawn from: the
/// PUMA 560's limits, with J6 kept to one turn.
const JOINT_RANGES_DEG: [(f64, f64); 6] = [(-160.0, 160.0), (-225.0, 45.0), (-45.0, 225.0), (-110.0, 170.0), (-100.0, 100.0), (-180.0, 180.0)];

fn random_joints(rng: &mut impl Rng) -> Joints {
    let mut q = [0.0; 6];
    for (k, (lo, hi)) in JOINT_RANGES_DEG.iter().enumerate() {
        q[k] = rng.random_range(*lo..*hi).to_radians();
    }
    q
}

/// Configurations in the calibration volume, for the volumetric accuracy.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationVolume {
    /// The box (base coordinates, mm) around the true tips of the touches.
    pub min_mm: [f64; 3],
    pub max_mm: [f64; 3],
    /// Configurations uniform in the PUMA 560's joint ranges whose true tip
    /// falls in the box.
    pub configurations: Vec<Joints>,
}

/// The calibration volume of a set of touches: the box around their true tips
/// `tips`, and `n` configurations drawn uniformly in the joint ranges (the PUMA
/// 560's limits, J6 one turn) whose `actual` tip falls inside it — any pose of
/// the hand, so the volumetric accuracy also covers wrist orientations the
/// touches did not use. Fewer than `n` if five million draws do not find them.
pub fn calibration_volume(actual: &Robot, tips: &[Vector3<f64>], n: usize, rng: &mut impl Rng) -> CalibrationVolume {
    let mut lo = Vector3::repeat(f64::INFINITY);
    let mut hi = Vector3::repeat(f64::NEG_INFINITY);
    for p in tips {
        lo = lo.inf(p);
        hi = hi.sup(p);
    }
    let mut configurations = Vec::with_capacity(n);
    let mut tries = 0;
    while configurations.len() < n && tries < 5_000_000 && !tips.is_empty() {
        tries += 1;
        let q = random_joints(rng);
        let p = actual.fk(&q).translation.vector;
        if (0..3).all(|k| p[k] >= lo[k] && p[k] <= hi[k]) {
            configurations.push(q);
        }
    }
    CalibrationVolume { min_mm: lo.into(), max_mm: hi.into(), configurations }
}


/// Tip distance statistics, mm.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Accuracy {
    pub rms: f64,
    pub max: f64,
}

/// True volumetric accuracy of a model: raw, after the best rigid and after the
/// best similarity alignment of its tips onto the actual ones.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Volumetric {
    pub raw: Accuracy,
    pub rigid: Accuracy,
    pub similarity: Accuracy,
    /// The similarity's scale factor minus one.
    pub similarity_scale_minus_one: f64,
}

fn accuracy(a: &[Vector3<f64>], b: &[Vector3<f64>]) -> Accuracy {
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| (x - y).norm()).collect();
    Accuracy { rms: (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt(), max: d.iter().copied().fold(0.0, f64::max) }
}

/// The best similarity `y ≈ s R x + t` (Umeyama); with `scale = false` the best
/// rigid one (Kabsch). Returns the aligned `x` and `s`.
pub fn align(x: &[Vector3<f64>], y: &[Vector3<f64>], scale: bool) -> (Vec<Vector3<f64>>, f64) {
    let m = x.len() as f64;
    let cx = x.iter().sum::<Vector3<f64>>() / m;
    let cy = y.iter().sum::<Vector3<f64>>() / m;
    let mut cov = Matrix3::zeros();
    let mut var_x = 0.0;
    for (a, b) in x.iter().zip(y) {
        cov += (b - cy) * (a - cx).transpose();
        var_x += (a - cx).norm_squared();
    }
    cov /= m;
    var_x /= m;
    let svd = cov.svd(true, true);
    let (u, vt) = (svd.u.expect("U"), svd.v_t.expect("V"));
    let mut d = Matrix3::identity();
    if (u.determinant() * vt.determinant()) < 0.0 {
        d[(2, 2)] = -1.0;
    }
    let r = u * d * vt;
    let s = if scale { (svd.singular_values.component_mul(&d.diagonal())).sum() / var_x } else { 1.0 };
    (x.iter().map(|a| (r * (a - cx)) * s + cy).collect(), s)
}

pub fn volumetric(model: &Robot, actual: &Robot, volume: &[Joints]) -> Volumetric {
    let x: Vec<Vector3<f64>> = volume.iter().map(|q| model.fk(q).translation.vector).collect();
    let y: Vec<Vector3<f64>> = volume.iter().map(|q| actual.fk(q).translation.vector).collect();
    let (rig, _) = align(&x, &y, false);
    let (sim, s) = align(&x, &y, true);
    Volumetric { raw: accuracy(&x, &y), rigid: accuracy(&rig, &y), similarity: accuracy(&sim, &y), similarity_scale_minus_one: s - 1.0 }
}

/// Configurations drawn for each volume.
pub const VOLUME_CONFIGURATIONS: usize = 500;

/// The first random-location stream of the "near the plates" volume: far past
/// any touch index, so its locations are new ones of the same ranges.
const PLATE_STREAMS: u64 = 1 << 40;

/// The true robot of a simulated log and where it came from.
#[derive(Debug, Clone)]
pub struct Truth {
    pub robot: Robot,
    pub scenario: PathBuf,
    pub seed: u64,
}

impl Truth {
    /// The true robot of a log `probecal run --sim` wrote: its header's
    /// simulation source names the scenario and the seed the mock ran with (a
    /// version-1 log without the seed gets the scenario's own, the mock's
    /// default). `Ok(None)` for a real controller's
    /// log or one that names no scenario; `Err` when the scenario cannot give
    /// the robot (a sentence for the report's warnings).
    pub fn of_log(log: &TouchLog<Plan>, nominal: &Robot) -> Result<Option<Truth>, String> {
        let Source::Simulation { scenario, scenario_seed, .. } = &log.header.source else { return Ok(None) };
        let why = |e: &dyn std::fmt::Display| format!("the volumetric accuracy is not measured: {e}");
        let world = ScenarioWorld::load(scenario).map_err(|e| why(&e))?;
        let seed = scenario_seed.unwrap_or(world.seed);
        let (robot, _) = world.true_robot(nominal, seed, scenario).map_err(|e| why(&e))?;
        Ok(Some(Truth { robot, scenario: scenario.clone(), seed }))
    }
}

/// The report's volumetric section and its `--json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VolumetricAccuracy {
    /// The scenario and seed the true robot comes from.
    pub scenario: String,
    pub scenario_seed: u64,
    /// The seed the configurations are drawn from (the plan's).
    pub volume_seed: u64,
    pub volumes: Vec<VolumeFigures>,
}

/// One volume's figures, before (nominal model) and after (identified model)
/// against the true robot.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct VolumeFigures {
    /// `plates` or `box`.
    pub name: String,
    pub description: String,
    pub configurations: usize,
    pub before: Volumetric,
    pub after: Volumetric,
}

/// Configurations near the plates: for each plate of the plan, the plan's own
/// random locations (new streams of its seed), reached by the nominal inverse in
/// the configuration nearest the arm's first touch there, as the controller
/// would. Unreachable locations are skipped.
fn near_the_plates(log: &TouchLog<Plan>, plan: &Plan, n: usize) -> Vec<Joints> {
    // The controller's own model: what its inverse reaches the locations with.
    let robot = NominalReach::new(crate::kinematics::presets::puma560_probe(), plan.tool, None).robot;
    let plates: Vec<_> = plan.planes.iter().filter_map(|p| log.touches.iter().find(|t| t.plane == p.name).map(|t| (p, t.joints_rad()))).collect();
    let mut out = Vec::new();
    let per_plate = n.div_ceil(plates.len().max(1));
    for (k, (plane, near)) in plates.iter().enumerate() {
        let mut got = 0;
        for i in 0..(per_plate as u64 * 4) {
            if got == per_plate {
                break;
            }
            let loc = random_location(plan, plane, 0.0, PLATE_STREAMS + (k as u64) * 1_000_000 + i, 0);
            if let Ok(q) = inverse_nearest(&robot, &Location::from_values(loc).to_pose(), near, &JointLimits::PUMA560) {
                out.push(q);
                got += 1;
            }
        }
    }
    out.truncate(n);
    out
}

/// One volume of configurations a calibration is judged over: measured against
/// the truth here, predicted from the covariance by
/// [`crate::identify::predict`] — the same configurations for both.
#[derive(Debug, Clone, PartialEq)]
pub struct Volume {
    /// `plates` or `box`.
    pub name: String,
    pub description: String,
    pub configurations: Vec<Joints>,
}

/// A run's two volumes (see the module notes), `robot` giving the tips the box
/// is drawn around and the configurations are kept by: the true robot when the
/// truth is measured, the identified one when the accuracy is predicted (its
/// tips are within the calibration's error of the true ones, so the boxes agree
/// to that). Near the plates: the plan's random locations when the log records
/// the plan, otherwise the configurations the touches themselves were made in.
/// The box's configurations are drawn from `volume_seed`.
pub fn volumes(log: &TouchLog<Plan>, robot: &Robot, volume_seed: u64) -> Vec<Volume> {
    let mut out = Vec::new();
    match &log.header.plan {
        Some(plan) => {
            let q = near_the_plates(log, plan, VOLUME_CONFIGURATIONS);
            if !q.is_empty() {
                let description = format!("the plan's random locations around each plate's start, {} mm of approach clearance above it, in the arm configuration of its touches", plan.motion.approach_clearance_mm);
                out.push(Volume { name: "plates".into(), description, configurations: q });
            }
        }
        None if !log.touches.is_empty() => {
            // Every k-th touch, at most VOLUME_CONFIGURATIONS of them, in log
            // order (so every plate keeps its share): the figures are means
            // and percentiles over the volume, and a log of 46 000 touches
            // would otherwise spend most of its identification predicting
            // over them (seconds against the solve's fraction of one).
            let stride = log.touches.len().div_ceil(VOLUME_CONFIGURATIONS);
            let q: Vec<_> = log.touches.iter().step_by(stride).map(|t| t.joints_rad()).collect();
            let description = if stride == 1 {
                "the configurations of the log's touches (the log records no plan)".to_string()
            } else {
                format!("every {stride}th of the log's {} touches' configurations (the log records no plan)", log.touches.len())
            };
            out.push(Volume { name: "plates".into(), description, configurations: q });
        }
        None => {}
    }
    // The ball centres on one prepared chain (`Chain::tip` is the forward
    // kinematics' translation, the same sums, without the rotation's
    // quaternion or the per-call lookup of the robot's chain).
    let chain = robot.chain();
    let tips: Vec<Vector3<f64>> = log.touches.iter().map(|t| chain.tip(&t.joints_rad())).collect();
    let mut rng = ChaCha8Rng::seed_from_u64(volume_seed);
    let volume = calibration_volume(robot, &tips, VOLUME_CONFIGURATIONS, &mut rng);
    if !volume.configurations.is_empty() {
        let (lo, hi) = (volume.min_mm, volume.max_mm);
        let description = format!(
            "joints uniform in the PUMA 560's ranges with the tip in x {:.0}…{:.0}, y {:.0}…{:.0}, z {:.0}…{:.0} mm (as probecal simulate)",
            lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
        );
        out.push(Volume { name: "box".into(), description, configurations: volume.configurations });
    }
    out
}

impl VolumetricAccuracy {
    /// Measures `nominal` and `identified` against `truth` over the run's
    /// [`volumes`] (drawn around the true tips). `None` if the log has no
    /// touches.
    pub fn measure(truth: &Truth, nominal: &Robot, identified: &Robot, log: &TouchLog<Plan>, volume_seed: u64) -> Option<VolumetricAccuracy> {
        let volumes: Vec<VolumeFigures> = volumes(log, &truth.robot, volume_seed)
            .into_iter()
            .map(|v| VolumeFigures {
                before: volumetric(nominal, &truth.robot, &v.configurations),
                after: volumetric(identified, &truth.robot, &v.configurations),
                configurations: v.configurations.len(),
                name: v.name,
                description: v.description,
            })
            .collect();
        if volumes.is_empty() {
            return None;
        }
        Some(VolumetricAccuracy { scenario: truth.scenario.display().to_string(), scenario_seed: truth.seed, volume_seed, volumes })
    }
}
