//! The simulated world as one seeded, stateful value: the true robot (the nominal
//! model plus induced parameter errors, drawn uniformly in ±mm / ±rad as thesis
//! Tables 5.2 and 5.4 do, or given), the surfaces it may touch (faces and
//! spheres), the probe, and the arm's repeatability.
//!
//! Two robots live here. The *nominal* one is all the controller knows: it turns
//! Cartesian targets into joints with the nominal inverse and reports locations
//! with the nominal forward kinematics. The *true* one decides where the probe
//! ball actually goes. The joint *reading* is what the controller's encoders say;
//! the true link angle differs from it by the repeatability noise (gear backlash
//! and compliance between motor encoder and link), drawn afresh for every motion.

use super::SimError;
use super::motion::{JointPath, ProbeState, Scene, Sweep, SweepEvent, sweep};
use super::plane::{ConstraintPlane, Flatness, LengthReference};
use super::probe::Probe;
use super::riser::{Block, RiserConfig};
use super::sphere::ConstraintSphere;
use crate::kinematics::presets::puma560_probe;
use crate::kinematics::{Joints, ParamId, ParamSet, ParamVector, Pose, Robot};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The controller's print resolution (`../shared/reference/val2.md`): joints to
/// 0.001°, Cartesian X Y Z to 0.01 mm, O A T to 0.001°.
pub const JOINT_RESOLUTION_DEG: f64 = 0.001;
pub const CARTESIAN_RESOLUTION_MM: f64 = 0.01;
pub const ANGLE_RESOLUTION_DEG: f64 = 0.001;

/// Rounds to a multiple of `resolution`, as the controller prints.
pub fn quantize(x: f64, resolution: f64) -> f64 {
    (x / resolution).round() * resolution
}

/// How the true robot's parameter errors are made.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum InducedErrors {
    /// The true robot is the nominal one.
    #[default]
    None,
    /// Uniform in ±`linear_mm` for lengths and ±`angular_rad` for angles, for
    /// the parameters of `params` (a comma list of names, or `probe_position` for
    /// the 23 of §5.5, the default).
    Uniform {
        linear_mm: f64,
        angular_rad: f64,
        #[serde(default)]
        params: Option<String>,
    },
    /// Named values, e.g. `{ a1 = 0.087, alpha1 = 0.008 }` (mm, rad).
    Given { values: BTreeMap<String, f64> },
}

impl InducedErrors {
    /// The error vector, drawn from `rng` for `Uniform`.
    pub fn draw(&self, rng: &mut ChaCha8Rng) -> Result<ParamVector, SimError> {
        match self {
            InducedErrors::None => Ok(ParamVector::zeros(ParamSet::new([]))),
            InducedErrors::Uniform { linear_mm, angular_rad, params } => {
                for (field, v) in [("errors.linear_mm", linear_mm), ("errors.angular_rad", angular_rad)] {
                    if !(v.is_finite() && *v >= 0.0) {
                        return Err(SimError::Field { field: field.into(), why: format!("must be a finite non-negative number, got {v}") });
                    }
                }
                let set = match params.as_deref() {
                    None | Some("probe_position") => ParamSet::probe_position(),
                    Some(list) => ParamSet::parse_list(list).map_err(|e| SimError::Field { field: "errors.params".into(), why: e.to_string() })?,
                };
                Ok(ParamVector::uniform(set, *linear_mm, *angular_rad, rng))
            }
            InducedErrors::Given { values } => {
                let mut ids = Vec::new();
                let mut vals = Vec::new();
                for (name, v) in values {
                    let id: ParamId = name.parse().map_err(|e: crate::kinematics::params::UnknownParam| SimError::Field {
                        field: format!("errors.values.{name}"),
                        why: e.to_string(),
                    })?;
                    if matches!(id, ParamId::Link { link: 0, .. }) {
                        return Err(SimError::Field { field: format!("errors.values.{name}"), why: "the probe model has no base link 0".into() });
                    }
                    if !v.is_finite() {
                        return Err(SimError::Field { field: format!("errors.values.{name}"), why: "not a finite number".into() });
                    }
                    ids.push(id);
                    vals.push(*v);
                }
                Ok(ParamVector::new(ParamSet::new(ids), vals))
            }
        }
    }
}

/// A face as a scenario states it. Lengths in mm, in the robot's world frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneConfig {
    pub name: String,
    /// The face's centre.
    pub point: [f64; 3],
    /// Its normal, toward the side the probe comes from.
    pub normal: [f64; 3],
    /// The direction of its first side; any vector not along the normal.
    #[serde(default)]
    pub u: Option<[f64; 3]>,
    /// Its size along u and along v, mm.
    pub size_mm: [f64; 2],
    /// ± deviation from flat, mm.
    #[serde(default)]
    pub flatness_mm: f64,
    #[serde(default = "default_thickness")]
    pub thickness_mm: f64,
}

fn default_thickness() -> f64 {
    25.0
}

/// A step plate as a scenario states it: two faces side by side along u, the
/// second `step_mm` higher along the normal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepPlateConfig {
    pub name: String,
    /// The step's midpoint on the lower face's level.
    pub point: [f64; 3],
    pub normal: [f64; 3],
    #[serde(default)]
    pub u: Option<[f64; 3]>,
    /// Size of each face, mm.
    pub face_mm: [f64; 2],
    /// The calibrated separation of the faces, mm.
    pub step_mm: f64,
    #[serde(default)]
    pub flatness_mm: f64,
}

/// A calibration sphere as a scenario states it, mm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SphereConfig {
    pub name: String,
    pub centre: [f64; 3],
    pub radius_mm: f64,
}

/// The arm's repeatability: the true link angle differs from the joint reading by
/// a normal deviation of this standard deviation, drawn per joint per motion.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Repeatability {
    pub joint_sigma_deg: f64,
}

/// Everything that defines a world. `seed` makes every random draw repeatable.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WorldConfig {
    #[serde(default)]
    pub errors: InducedErrors,
    #[serde(default)]
    pub planes: Vec<PlaneConfig>,
    #[serde(default)]
    pub step_plates: Vec<StepPlateConfig>,
    #[serde(default)]
    pub spheres: Vec<SphereConfig>,
    /// Riser blocks standing on a face: a length reference of the block's
    /// height, and a solid the probe's body must keep out of.
    #[serde(default)]
    pub risers: Vec<RiserConfig>,
    #[serde(default)]
    pub probe: Probe,
    #[serde(default)]
    pub repeatability: Repeatability,
}

impl WorldConfig {
    /// The true robot of this world drawn from `seed` around `nominal`, with its
    /// induced errors. [`World::with_nominal`] makes its truth with this, so a
    /// host that knows a scenario's world and seed (`probecal run --sim`, to
    /// measure the volumetric accuracy) gets the very robot the mock simulates.
    pub fn true_robot(&self, nominal: &Robot, seed: u64) -> Result<(Robot, ParamVector), SimError> {
        // The errors have a stream of their own, seeded by `seed` alone.
        let mut err_rng = ChaCha8Rng::seed_from_u64(seed);
        let errors = self.errors.draw(&mut err_rng)?;
        let truth = nominal.perturbed(&errors).ok_or_else(|| SimError::Field { field: "errors".into(), why: "names a parameter the model lacks".into() })?;
        Ok((truth, errors))
    }
}

fn vec3(v: [f64; 3]) -> Vector3<f64> {
    Vector3::new(v[0], v[1], v[2])
}

/// Any vector not parallel to `n`, for a face whose u was not given.
fn default_u(n: &Vector3<f64>) -> Vector3<f64> {
    if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() }
}

/// A probe trigger as the world recorded it: the TRUE contact, for checks of the
/// physics against what the controller reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrueTouch {
    /// The surface touched (a face's or a sphere's name).
    pub plane: String,
    /// The true ball centre and the true surface point under it at the trigger.
    pub centre: [f64; 3],
    pub contact: [f64; 3],
    /// The joint readings (rad) at the trigger instant.
    pub reading: Joints,
}

/// The outcome of one motion.
#[derive(Debug, Clone)]
pub struct MotionReport {
    pub sweep: Sweep,
    /// The fraction of the path completed (1 unless the motion was cut short).
    pub completed: f64,
    /// Triggers of this motion, in order.
    pub touches: Vec<TrueTouch>,
    /// True if the stylus over-travelled during this motion.
    pub damaged_now: bool,
}

/// The world.
#[derive(Debug, Clone)]
pub struct World {
    pub nominal: Robot,
    pub truth: Robot,
    pub errors: ParamVector,
    pub planes: Vec<ConstraintPlane>,
    pub references: Vec<LengthReference>,
    pub spheres: Vec<ConstraintSphere>,
    /// Solids the probe's body must not enter (risers): a motion that would
    /// take it into one stops where it meets it ([`World::collision_along`]).
    pub blocks: Vec<Block>,
    pub probe: Probe,
    pub repeatability: Repeatability,
    reading: Joints,
    offset: Joints,
    state: ProbeState,
    touches: Vec<TrueTouch>,
    rng: ChaCha8Rng,
}

impl World {
    /// Builds the world of `config` around the nominal `puma560_probe()` model
    /// (Table 5.1), with the arm at `reading` (rad).
    pub fn new(config: &WorldConfig, seed: u64, reading: Joints) -> Result<World, SimError> {
        Self::with_nominal(puma560_probe(), config, seed, reading)
    }

    /// As [`World::new`] with another nominal model.
    pub fn with_nominal(nominal: Robot, config: &WorldConfig, seed: u64, reading: Joints) -> Result<World, SimError> {
        // Separate streams, so that adding a plane does not change the errors drawn.
        let mut shape_rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(0x9e37_79b9_7f4a_7c15));
        let rng = ChaCha8Rng::seed_from_u64(seed.wrapping_add(0x3c6e_f372_fe94_f82b));
        let (truth, errors) = config.true_robot(&nominal, seed)?;
        let p = &config.probe;
        for (field, v, positive) in [
            ("probe.ball_radius_mm", p.ball_radius_mm, false),
            ("probe.stylus_length_mm", p.stylus_length_mm, true),
            ("probe.repeatability_mm", p.repeatability_mm, false),
            ("probe.overtravel_xy_deg", p.overtravel_xy_deg, true),
            ("probe.overtravel_z_mm", p.overtravel_z_mm, true),
            ("probe.pretravel_mm", p.pretravel_mm, false),
            ("repeatability.joint_sigma_deg", config.repeatability.joint_sigma_deg, false),
        ] {
            if !(v.is_finite() && v >= 0.0 && (!positive || v > 0.0)) {
                return Err(SimError::Field { field: field.into(), why: format!("must be a finite {} number, got {v}", if positive { "positive" } else { "non-negative" }) });
            }
        }
        let mut planes = Vec::new();
        for (i, pc) in config.planes.iter().enumerate() {
            let field = |f: &str| format!("planes[{i}].{f}");
            if !(pc.flatness_mm.is_finite() && pc.flatness_mm >= 0.0) {
                return Err(SimError::Field { field: field("flatness_mm"), why: "must be finite and non-negative".into() });
            }
            if !(pc.thickness_mm.is_finite() && pc.thickness_mm > 0.0) {
                return Err(SimError::Field { field: field("thickness_mm"), why: "must be finite and positive".into() });
            }
            let n = vec3(pc.normal);
            let u = pc.u.map(vec3).unwrap_or_else(|| default_u(&n));
            let mut plane = ConstraintPlane::new(&pc.name, vec3(pc.point), n, u, [pc.size_mm[0] / 2.0, pc.size_mm[1] / 2.0])
                .map_err(|e| SimError::Field { field: format!("planes[{i}]"), why: e.to_string() })?;
            plane.thickness_mm = pc.thickness_mm;
            let flat = Flatness::random(pc.flatness_mm, pc.size_mm[0].max(pc.size_mm[1]), &mut shape_rng);
            planes.push(plane.with_flatness(flat));
        }
        let mut references = Vec::new();
        for (i, sc) in config.step_plates.iter().enumerate() {
            let n = vec3(sc.normal);
            let u = sc.u.map(vec3).unwrap_or_else(|| default_u(&n));
            let faces = LengthReference::step_plate(&sc.name, vec3(sc.point), n, u, [sc.face_mm[0] / 2.0, sc.face_mm[1] / 2.0], sc.step_mm)
                .map_err(|e| SimError::Field { field: format!("step_plates[{i}]"), why: e.to_string() })?;
            let first = planes.len();
            for f in faces {
                let flat = Flatness::random(sc.flatness_mm, sc.face_mm[0].max(sc.face_mm[1]), &mut shape_rng);
                planes.push(f.with_flatness(flat));
            }
            references.push(LengthReference { name: sc.name.clone(), faces: [first, first + 1], separation_mm: sc.step_mm });
        }
        let mut blocks = Vec::new();
        for (i, rc) in config.risers.iter().enumerate() {
            let field = |f: &str| format!("risers[{i}].{f}");
            let Some(on) = planes.iter().position(|p| p.name == rc.on) else {
                return Err(SimError::Field { field: field("on"), why: format!("names face {:?}, which the world does not declare (a [[world.planes]] name)", rc.on) });
            };
            if !(rc.flatness_mm.is_finite() && rc.flatness_mm >= 0.0) {
                return Err(SimError::Field { field: field("flatness_mm"), why: "must be finite and non-negative".into() });
            }
            let table = &planes[on];
            // The block's foot on the face's ideal plane, under the stated point.
            let p = vec3(rc.point);
            let base = p - table.normal.into_inner() * table.normal.dot(&(p - table.origin));
            let u = rc.u.map(vec3).unwrap_or_else(|| default_u(&table.normal));
            let block = Block::new(&rc.name, base, table.normal.into_inner(), u, rc.top_mm, rc.height_mm).map_err(|e| SimError::Field { field: format!("risers[{i}]"), why: e.to_string() })?;
            let flat = Flatness::random(rc.flatness_mm, rc.top_mm[0].max(rc.top_mm[1]), &mut shape_rng);
            let top = planes.len();
            planes.push(block.top().with_flatness(flat));
            planes.extend(block.walls());
            references.push(LengthReference { name: rc.name.clone(), faces: [on, top], separation_mm: rc.height_mm });
            blocks.push(block);
        }
        let mut spheres = Vec::new();
        for (i, sc) in config.spheres.iter().enumerate() {
            let sphere = ConstraintSphere::new(&sc.name, vec3(sc.centre), sc.radius_mm).map_err(|e| SimError::Field { field: format!("spheres[{i}]"), why: e.to_string() })?;
            spheres.push(sphere);
        }
        let mut names: Vec<&str> = planes.iter().map(|p| p.name.as_str()).chain(spheres.iter().map(|s| s.name.as_str())).collect();
        names.sort_unstable();
        if let Some(w) = names.windows(2).find(|w| w[0] == w[1]) {
            return Err(SimError::Field { field: "planes".into(), why: format!("two surfaces are named {:?}", w[0]) });
        }
        let mut world = World {
            nominal,
            truth,
            errors,
            planes,
            references,
            spheres,
            blocks,
            probe: config.probe,
            repeatability: config.repeatability,
            reading,
            offset: [0.0; 6],
            state: ProbeState { on: false, threshold_mm: 0.0, damaged: false },
            touches: Vec::new(),
            rng,
        };
        world.state.threshold_mm = world.probe.draw_threshold(&mut world.rng);
        world.offset = world.draw_offset();
        // The arm may start pressed into a face; settle the signal without motion.
        let here = world.reading;
        world.execute(&JointPath::Line { from: here, to: here }, None);
        world.touches.clear();
        Ok(world)
    }

    fn draw_offset(&mut self) -> Joints {
        let sigma = self.repeatability.joint_sigma_deg.to_radians();
        match Normal::new(0.0, sigma) {
            Ok(n) if sigma > 0.0 => std::array::from_fn(|_| n.sample(&mut self.rng)),
            _ => [0.0; 6],
        }
    }

    /// The joint reading (rad): what the controller's encoders say.
    pub fn reading(&self) -> Joints {
        self.reading
    }

    /// The true link angles (rad).
    pub fn true_joints(&self) -> Joints {
        std::array::from_fn(|i| self.reading[i] + self.offset[i])
    }

    /// The true TOOL frame (the ball centre) in the world frame.
    pub fn true_tool(&self) -> Pose {
        self.truth.fk(&self.true_joints())
    }

    /// The probe signal: ON while the ball is pressed into a face (and the probe
    /// is not damaged: a broken stylus switches nothing).
    pub fn signal(&self) -> bool {
        self.state.on && !self.state.damaged
    }

    pub fn probe_state(&self) -> ProbeState {
        self.state
    }

    pub fn damaged(&self) -> bool {
        self.state.damaged
    }

    /// Every trigger so far, in order.
    pub fn touches(&self) -> &[TrueTouch] {
        &self.touches
    }

    /// The scene a motion interacts with.
    pub fn scene(&self) -> Scene<'_> {
        Scene { truth: &self.truth, planes: &self.planes, spheres: &self.spheres, probe: &self.probe }
    }

    /// The index of a face by name.
    pub fn plane_index(&self, name: &str) -> Option<usize> {
        self.planes.iter().position(|p| p.name == name)
    }

    /// Moves the arm along a path of joint readings, to its end or — if `stop_at`
    /// is given (power lost, an abort) — to that fraction of it. The true joints
    /// carry the repeatability noise, blended from the old deviation to a new one
    /// along the path. The probe deflects and triggers as the physics says; the
    /// motion does not stop for it.
    pub fn execute(&mut self, path: &JointPath, stop_at: Option<f64>) -> MotionReport {
        let completed = stop_at.unwrap_or(1.0).clamp(0.0, 1.0);
        let old = self.offset;
        let new = if completed > 0.0 { self.draw_offset() } else { old };
        // The arm's deviation turns from the old draw to the new one along the
        // motion with weights cos and sin of a quarter turn times the fraction
        // made: old and new are independent draws of the same σ, so the
        // deviation has σ everywhere on the path and is the new draw at its
        // end. A linear blend (1 − s, s) would leave a motion stopped half-way
        // (a reaction's stop, an edge search's step) with 0.71 σ, and every
        // reading taken after a stop less noisy than the arm is.
        let blend = move |s: f64| -> Joints {
            let (w_new, w_old) = (std::f64::consts::FRAC_PI_2 * s).sin_cos();
            std::array::from_fn(|i| old[i] * w_old + new[i] * w_new)
        };
        let q = |s: f64| {
            let r = path.at(s);
            let d = blend(s);
            std::array::from_fn(|i| r[i] + d[i])
        };
        let mut state = self.state;
        let was_damaged = state.damaged;
        let mut rng = self.rng.clone();
        let result = sweep(&self.scene(), &q, completed, &mut state, &mut rng);
        self.rng = rng;
        self.state = state;
        // A stop part-way leaves the deviation where the blend had it, with
        // the arm's full repeatability.
        self.offset = blend(completed);
        self.reading = path.at(completed);
        let mut touches = Vec::new();
        for e in &result.events {
            if let SweepEvent::Trigger { s, surface, centre, contact, .. } = e {
                let t = TrueTouch { plane: self.scene().surface(*surface).name().to_string(), centre: (*centre).into(), contact: (*contact).into(), reading: path.at(*s) };
                touches.push(t);
            }
        }
        self.touches.extend(touches.iter().cloned());
        MotionReport { damaged_now: !was_damaged && state.damaged, sweep: result, completed, touches }
    }

    /// Where along a path of joint readings the probe's body (flange to the
    /// ball's top: [`Block::body_inside`]) first enters a block, as a
    /// fraction of the path; `None` if it stays out. The true joints are the
    /// readings plus the arm's current deviation (the next motion's is drawn
    /// only as it runs; 0.002° a joint moves the body by well under the
    /// millimetre this is found to). The ball's own contact with a block's
    /// faces is the probe's, not a collision ([`World::execute`]).
    pub fn collision_along(&self, path: &JointPath) -> Option<f64> {
        if self.blocks.is_empty() {
            return None;
        }
        let offset = self.offset;
        let body = |s: f64| {
            let r = path.at(s);
            let q: Joints = std::array::from_fn(|i| r[i] + offset[i]);
            (self.truth.flange(&q).translation.vector, self.truth.fk(&q).translation.vector)
        };
        let r = self.probe.ball_radius_mm;
        let inside = |s: f64| {
            let (flange, tip) = body(s);
            self.blocks.iter().any(|b| b.body_inside(&flange, &tip, r))
        };
        // Steps that move the flange and the tip (so every point of the body
        // between them, a rigid segment) by 1 mm at most, from a coarse look at
        // the path's length.
        let coarse = 32;
        let mut length: f64 = 0.0;
        let mut prev = body(0.0);
        for k in 1..=coarse {
            let here = body(k as f64 / coarse as f64);
            length = length.max((here.0 - prev.0).norm()).max((here.1 - prev.1).norm());
            prev = here;
        }
        let n = ((length * coarse as f64).ceil() as usize).clamp(coarse, 200_000);
        if inside(0.0) {
            return Some(0.0);
        }
        let mut a = 0.0;
        for k in 1..=n {
            let b = k as f64 / n as f64;
            if inside(b) {
                // Bisect to a hundredth of a step.
                let (mut lo, mut hi) = (a, b);
                for _ in 0..7 {
                    let m = 0.5 * (lo + hi);
                    if inside(m) { hi = m } else { lo = m }
                }
                return Some(hi);
            }
            a = b;
        }
        None
    }

    /// Replaces the probe after damage (a technician's job; scenarios and tests use it).
    pub fn repair_probe(&mut self) {
        self.state.damaged = false;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn uniform_errors_stay_in_their_bounds_and_follow_the_seed() {
        let cfg = WorldConfig { errors: InducedErrors::Uniform { linear_mm: 0.15, angular_rad: 0.015, params: None }, ..Default::default() };
        let a = World::new(&cfg, 11, [0.0; 6]).unwrap();
        let b = World::new(&cfg, 11, [0.0; 6]).unwrap();
        let c = World::new(&cfg, 12, [0.0; 6]).unwrap();
        assert_eq!(a.errors, b.errors);
        assert_ne!(a.errors, c.errors);
        assert_eq!(a.errors.values.len(), 23, "the probe set of §5.5");
        for (id, v) in a.errors.iter() {
            assert!(v.abs() <= if id.is_length() { 0.15 } else { 0.015 }, "{id} = {v}");
        }
    }

    #[test]
    fn bad_config_names_its_field() {
        let mut values = BTreeMap::new();
        values.insert("gamma2".to_string(), 0.1);
        let cfg = WorldConfig { errors: InducedErrors::Given { values }, ..Default::default() };
        let e = World::new(&cfg, 1, [0.0; 6]).unwrap_err().to_string();
        assert!(e.contains("errors.values.gamma2"), "{e}");
        let cfg = WorldConfig { probe: Probe { stylus_length_mm: 0.0, ..Probe::default() }, ..Default::default() };
        let e = World::new(&cfg, 1, [0.0; 6]).unwrap_err().to_string();
        assert!(e.contains("probe.stylus_length_mm"), "{e}");
    }

    /// The riser of scenario realistic-gauge: its top is the table's plane
    /// 300 mm higher (a length reference of the two), its walls are faces,
    /// and it is the world's one solid; a riser on a face the world lacks is
    /// a named error.
    #[test]
    fn a_riser_is_a_reference_of_its_height_over_the_face_it_stands_on() {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("mocks/scenarios/realistic-gauge.toml");
        let s = super::super::ScenarioWorld::load(&path).unwrap();
        let w = World::new(&s.world, s.seed, [0.0; 6]).unwrap();
        let (table, top) = (w.plane_index("z").unwrap(), w.plane_index("riser.top").unwrap());
        let r = w.references.iter().find(|r| r.name == "riser").unwrap();
        assert_eq!((r.faces, r.separation_mm), ([table, top], 300.0));
        let t = &w.planes[top];
        assert!((w.planes[table].local(&t.origin).2 - 300.0).abs() < 1e-9, "300 mm above the table's plane");
        assert!((t.origin - Vector3::new(-450.0, 0.0, -170.558)).norm() < 1e-9);
        for tag in ["+u", "-u", "+v", "-v"] {
            assert!(w.plane_index(&format!("riser.wall.{tag}")).is_some(), "{tag}");
        }
        assert_eq!(w.blocks.len(), 1);
        let mut bad = s.world.clone();
        bad.risers[0].on = "table".into();
        let e = World::new(&bad, 1, [0.0; 6]).unwrap_err().to_string();
        assert!(e.contains("risers[0].on") && e.contains("\"table\""), "{e}");
    }

    #[test]
    fn print_resolution() {
        assert!((quantize(12.34567, JOINT_RESOLUTION_DEG) - 12.346).abs() < 1e-12);
        assert!((quantize(-0.004, CARTESIAN_RESOLUTION_MM) - 0.0).abs() < 1e-12);
    }
}
