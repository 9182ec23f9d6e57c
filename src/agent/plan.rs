//! The collection plan: what the agent touches, where, how, and what it does
//! when a touch fails. A TOML file (documented in `scripts/plans/README.md`,
//! examples beside it), checked as a whole before the robot moves.
//!
//! The random locations follow Appendix 5's `random` program: the start
//! location of a plane plus offsets in x, y, z, O, A, T drawn uniformly from
//! the plan's ranges. The probing step, the retract factor and the retract
//! height are the thesis's (§5.4: steps under 1 mm, back off by a tenth,
//! retract 50 mm); the probe limits are the Renishaw's (12.5° XY, 6.5 mm Z).

use crate::touch::{Axis, LengthReference, PlaneKind, PlaneSpec};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// How a touch is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    /// Appendix 5 as written: move to the start, move to a random location,
    /// step toward the plane until the trigger is on, step back by a tenth of
    /// the step until it is off, record, retract — with the program's delays.
    Thesis,
    /// A fast approach in steps the probe's over-travel can absorb, then a
    /// bisection of the trigger edge to the plan's resolution along the
    /// plane's normal; no return to the start between touches.
    EdgeSearch,
    /// Guarded moves that stop on the trigger (VAL II's `REACTI`), each
    /// slower than the last with a back-off between them, the last slow
    /// enough that it stops within `reaction.reading_error_mm` past the
    /// trigger edge, where the readings are taken.
    Guarded,
}

/// What to do when a touch fails (no contact within the travel, an unreachable
/// random location).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OnFailedTouch {
    /// Record the failure and go on with the next touch.
    Skip,
    /// Draw a new random location for the same touch, up to `max_retries` times,
    /// then skip.
    Retry,
    /// Stop the collection (the log keeps every touch so far).
    Abort,
}

/// Ranges of the random offsets around a plane's start location
/// (Appendix 5: `xmin..xmax` and so on), mm and degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RandomRanges {
    #[serde(default)]
    pub x: [f64; 2],
    #[serde(default)]
    pub y: [f64; 2],
    #[serde(default)]
    pub z: [f64; 2],
    #[serde(default)]
    pub o: [f64; 2],
    #[serde(default)]
    pub a: [f64; 2],
    #[serde(default)]
    pub t: [f64; 2],
}

impl RandomRanges {
    pub fn as_array(&self) -> [[f64; 2]; 6] {
        [self.x, self.y, self.z, self.o, self.a, self.t]
    }
}

/// A constraint plane as the plan declares it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlanePlan {
    pub name: String,
    /// Outward normal, pointing to the side the probe comes from (base axes).
    pub normal: [f64; 3],
    /// A point approximately on the plane's surface, mm.
    pub point: [f64; 3],
    /// The plane is perpendicular to a base axis: the identifier may use the
    /// aligned model (Eq. 5.10–5.12). The normal must then be ±x, ±y or ±z.
    #[serde(default)]
    pub aligned: bool,
    /// The start location above the plane, X Y Z (mm) O A T (deg).
    pub start: [f64; 6],
    pub random: RandomRanges,
    /// Overrides the plan's `touches_per_plane` for this plane.
    #[serde(default)]
    pub touches: Option<u32>,
    /// Locations the arm passes through, joint-interpolated, when it arrives at
    /// this plane from elsewhere (a technician's taught clear path). Default:
    /// the start lifted `motion.via_height_mm` along the normal. From there every
    /// motion near the plate is a straight line above it.
    #[serde(default)]
    pub via: Option<Vec<[f64; 6]>>,
    /// A precision point taught on the controller (its name, without `#`) that
    /// the arm goes to, joint-interpolated, before `via`: the way to reach a
    /// plate that needs another arm configuration (VAL keeps the current one
    /// for a motion to a transformation).
    #[serde(default)]
    pub via_point: Option<String>,
    /// Every touch's location, in touch order, X Y Z O A T (mm, deg) on the
    /// plate as declared (thesis §5.4, footnote 5: "off-line planning"; what
    /// `probecal design` writes). When present the plane's touches go there
    /// instead of to random draws, one location a touch (a failed touch is
    /// not redrawn). Each must lie within the `random` x, y, z ranges, which
    /// keep saying where the plate is (the swept-path check's plate).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub locations: Option<Vec<[f64; 6]>>,
}

impl PlanePlan {
    /// The clear path to this plane: the declared `via` locations, or — unless
    /// the plane has a `via_point` — the start lifted `height` along the normal.
    pub fn via_path(&self, height: f64) -> Vec<[f64; 6]> {
        match &self.via {
            Some(v) => v.clone(),
            None if self.via_point.is_some() => Vec::new(),
            None => {
                let n = self.unit_normal() * height;
                let mut v = self.start;
                v[0] += n.x;
                v[1] += n.y;
                v[2] += n.z;
                vec![v]
            }
        }
    }

    /// The unit outward normal.
    pub fn unit_normal(&self) -> nalgebra::Vector3<f64> {
        nalgebra::Vector3::from(self.normal).normalize()
    }

    /// The base axis the plane is perpendicular to, if its normal is one.
    pub fn axis(&self) -> Option<Axis> {
        let n = self.unit_normal();
        [Axis::X, Axis::Y, Axis::Z].into_iter().find(|a| n[a.index()].abs() > 1.0 - 1e-9)
    }

    /// What the identifier is told about the plane.
    pub fn spec(&self) -> PlaneSpec {
        let kind = match (self.aligned, self.axis()) {
            (true, Some(axis)) => PlaneKind::Aligned { axis },
            _ => PlaneKind::General { normal: self.unit_normal().into() },
        };
        PlaneSpec { name: self.name.clone(), kind }
    }
}

/// Speeds and distances of the probe cycle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motion {
    /// SPEED for moves between locations (percent of the monitor speed).
    pub speed: f64,
    /// SPEED while probing.
    pub probe_speed: f64,
    /// Step toward the plane, mm (§5.4: "normally set less than 1 mm").
    pub probe_step_mm: f64,
    /// The back-off step as a fraction of the probe step (§5.4: one tenth).
    pub retract_factor: f64,
    /// Edge-search: the fast approach step, mm.
    pub fast_step_mm: f64,
    /// Edge-search: the width the trigger edge is bisected down to, mm.
    pub edge_resolution_mm: f64,
    /// A touch fails when there is no contact within this travel from the
    /// approach point, mm.
    pub max_probe_travel_mm: f64,
    /// The approach point is at least this far above the plane's declared
    /// position (surface to ball), mm.
    pub approach_clearance_mm: f64,
    /// Retract along the normal after each touch, mm (Appendix 5: 50).
    pub retract_height_mm: f64,
    /// Thesis strategy: the program's settling delays, s (Appendix 5: 0.5).
    pub settle_delay_s: f64,
    /// Height of the default clear location above a plane's start, mm.
    #[serde(default = "default_via_height")]
    pub via_height_mm: f64,
    /// Locating a plate: the search starts this high above it, mm.
    #[serde(default = "default_search_height")]
    pub search_height_mm: f64,
    /// Locating a plate: how far the search goes, mm.
    #[serde(default = "default_search_travel")]
    pub search_travel_mm: f64,
    /// How far the arm may perceive a plate beyond where the plan declares it
    /// (its model errors: Table 5.3), mm. The first search of a plate goes no
    /// further past the declared plate than this plus half the probe's
    /// over-travel, and later touches no further than this plus that half
    /// past the deepest the plate has been found. With 0 (the default) a
    /// probe whose signal never comes stops within half its over-travel of
    /// the plate and the touch fails "no contact"; a tolerance beyond the
    /// other half lets such a probe be driven past its over-travel, which
    /// [`Plan::dead_probe_warning`] says before the arm moves.
    #[serde(default)]
    pub plate_tolerance_mm: f64,
}

fn default_search_height() -> f64 {
    30.0
}

fn default_search_travel() -> f64 {
    60.0
}

fn default_via_height() -> f64 {
    150.0
}

impl Default for Motion {
    fn default() -> Self {
        Motion {
            speed: 50.0,
            probe_speed: 50.0,
            probe_step_mm: 0.5,
            retract_factor: 0.1,
            fast_step_mm: 3.0,
            edge_resolution_mm: 0.005,
            max_probe_travel_mm: 30.0,
            approach_clearance_mm: 5.0,
            retract_height_mm: 50.0,
            settle_delay_s: 0.5,
            via_height_mm: default_via_height(),
            search_height_mm: default_search_height(),
            search_travel_mm: default_search_travel(),
            plate_tolerance_mm: 0.0,
        }
    }
}

/// The probe mounted on the robot.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ProbeSpec {
    /// Ball radius, mm: the recorded TOOL point is the ball's centre.
    pub ball_radius_mm: f64,
    /// Over-travel along the stylus, mm (Renishaw: 6.5).
    pub overtravel_z_mm: f64,
    /// Over-travel sideways, degrees of stylus tilt (Renishaw: 12.5).
    pub overtravel_xy_deg: f64,
    /// Stylus length, mm (turns the tilt limit into a distance).
    pub stylus_length_mm: f64,
}

impl Default for ProbeSpec {
    fn default() -> Self {
        ProbeSpec { ball_radius_mm: 3.0, overtravel_z_mm: 6.5, overtravel_xy_deg: 12.5, stylus_length_mm: 100.0 }
    }
}

impl ProbeSpec {
    /// The smallest deflection the probe survives in any direction, mm: the
    /// limit a single step must stay well inside.
    pub fn min_overtravel_mm(&self) -> f64 {
        let xy = self.stylus_length_mm * self.overtravel_xy_deg.to_radians().tan();
        self.overtravel_z_mm.min(xy)
    }

    /// The deepest the probe may be pressed past the trigger point by any
    /// motion toward a plate, mm: [`STEP_OVERTRAVEL_FRACTION`] of the
    /// smallest over-travel (a step that starts at the trigger still ends
    /// inside it).
    pub fn max_deflection_mm(&self) -> f64 {
        STEP_OVERTRAVEL_FRACTION * self.min_overtravel_mm()
    }
}

/// The last pass is chosen to stop within this fraction of the reading
/// error: over a pass of a few tenths of a millimetre the servo's settling
/// moves the true ball by up to the arm's repeatability, so it can run faster
/// than commanded and stop further on (measured on the realistic worlds,
/// `cargo bench --bench strategies`, ten seeds: 0.0116 mm past the edge at a
/// speed chosen to stop within 0.0099 mm, 0.0103 within 0.0070 mm: up to
/// 1.5 times the commanded stop; 0.0084 within the 0.0060 this gives).
pub const DRIFT_ALLOWANCE: f64 = 0.6;

/// The most stops a guarded touch may be read at (`reaction.readings`): past
/// a few the servo's share is below the rest of a touch's error, and each
/// costs a slow pass and a `WHERE`.
pub const MAX_EDGE_READINGS: u32 = 8;

/// How the controller stops a motion on the probe's trigger (`DO REACTI`,
/// spec §3.1), as the guarded strategy must know it to choose its speeds: the
/// arm comes to rest past the trigger point by what it travels during the
/// controller's latency and then while braking, v·t + v²/2a. The defaults are
/// the simulated controller's (spec §7.1), PUMA-like; on a robot they are
/// measured, as Renishaw asks a probe to be calibrated at its measuring speed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Reaction {
    /// The longest time from the trigger to the arm starting to stop, s: one
    /// VAL II trajectory cycle (28 ms), as the controller looks at its inputs
    /// once a cycle.
    pub latency_s: f64,
    /// Straight-line tool speed at SPEED 100, mm/s.
    pub full_speed_mm_s: f64,
    /// The deceleration of the stop, mm/s².
    pub decel_mm_s2: f64,
    /// The furthest past the trigger edge a guarded touch's readings may be
    /// taken, mm: the last pass's speed is chosen for it.
    pub reading_error_mm: f64,
    /// At how many stops on the trigger edge a guarded touch is read, the
    /// readings averaged: every stop settles with its own servo deviation
    /// (the arm's repeatability, 0.002° a joint on the realistic worlds),
    /// which a reading taken where the true ball is at the edge carries
    /// whole, so the mean of `n` carries 1/√n of it. After the first, each
    /// is a step away that runs to its end (the arm settles afresh: a stop
    /// part-way keeps most of the deviation it started with), then a guarded
    /// pass at the last pass's speed toward the plate. 1: read once.
    pub readings: u32,
}

impl Default for Reaction {
    fn default() -> Self {
        Reaction { latency_s: 0.028, full_speed_mm_s: 500.0, decel_mm_s2: 1000.0, reading_error_mm: 0.01, readings: 1 }
    }
}

impl Reaction {
    /// The tool speed at SPEED `percent`, mm/s.
    pub fn speed_mm_s(&self, percent: f64) -> f64 {
        self.full_speed_mm_s * percent / 100.0
    }

    /// The furthest a guarded move at SPEED `percent` stops past the trigger, mm.
    pub fn overshoot_mm(&self, percent: f64) -> f64 {
        let v = self.speed_mm_s(percent);
        v * self.latency_s + v * v / (2.0 * self.decel_mm_s2)
    }

    /// The fastest SPEED (percent, to the 0.01 the controller prints) whose
    /// stop comes within `mm` past the trigger; 0 when none does.
    pub fn fastest_within(&self, mm: f64) -> f64 {
        let (a, t) = (self.decel_mm_s2, self.latency_s);
        // v·t + v²/2a = mm, for v.
        let v = a * (-t + (t * t + 2.0 * mm / a).sqrt());
        let mut p = (100.0 * v / self.full_speed_mm_s * 100.0).floor() / 100.0;
        while p > 0.0 && self.overshoot_mm(p) > mm {
            p -= 0.01;
        }
        p.clamp(0.0, 100.0)
    }
}

/// Never command a probing step larger than this fraction of the probe's
/// smallest over-travel: the trigger may come on at the very start of a step,
/// and the arm still completes it.
pub const STEP_OVERTRAVEL_FRACTION: f64 = 0.5;

/// A whole collection plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    pub name: String,
    /// Seed of the random locations: the same plan and seed touch the same places.
    pub seed: u64,
    pub strategy: Strategy,
    pub touches_per_plane: u32,
    pub on_failed_touch: OnFailedTouch,
    #[serde(default = "default_retries")]
    pub max_retries: u32,
    #[serde(default)]
    pub motion: Motion,
    #[serde(default)]
    pub probe: ProbeSpec,
    /// How the controller stops a motion on the trigger (the guarded strategy).
    #[serde(default)]
    pub reaction: Reaction,
    /// The controller's TOOL offset (mm, frame-6 axes) to set before collecting;
    /// when absent the controller's current TOOL is used.
    #[serde(default)]
    pub tool: Option<[f64; 3]>,
    /// The fraction of each plane's touches held out to verify the calibration.
    #[serde(default = "default_holdout")]
    pub holdout_fraction: f64,
    pub planes: Vec<PlanePlan>,
    #[serde(default)]
    pub references: Vec<LengthReference>,
    /// Solids beside the plates that the probe must keep clear of (a riser
    /// block's side walls): the swept-path check (`agent::sweep`) and the
    /// design's candidates see them.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub obstacles: Vec<Obstacle>,
    /// What `probecal design` predicted for the listed locations, when it
    /// wrote them (the report shows it beside what the run measured).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub design: Option<DesignNote>,
}

/// A block standing on a face, as a plan declares it (`[[obstacles]]`): its
/// foot centred at `base`, its sides along `u` and `up × u`, `size_mm` =
/// [along u, along v, height along up], mm in the robot's world frame. Its
/// top may be a plate of the plan (a riser's); its four side walls are what
/// the probe's shaft must keep clear of.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Obstacle {
    pub name: String,
    pub base: [f64; 3],
    #[serde(default = "default_up")]
    pub up: [f64; 3],
    #[serde(default = "default_obstacle_u")]
    pub u: [f64; 3],
    pub size_mm: [f64; 3],
}

fn default_up() -> [f64; 3] {
    [0.0, 0.0, 1.0]
}

fn default_obstacle_u() -> [f64; 3] {
    [1.0, 0.0, 0.0]
}

impl Obstacle {
    /// The block as the simulated world's geometry (its walls are faces).
    pub fn block(&self) -> Result<crate::sim::Block, crate::sim::SimError> {
        let v = |a: [f64; 3]| nalgebra::Vector3::new(a[0], a[1], a[2]);
        crate::sim::Block::new(&self.name, v(self.base), v(self.up), v(self.u), [self.size_mm[0], self.size_mm[1]], self.size_mm[2])
    }
}

/// The prediction a designed plan states (`probecal design`,
/// [`crate::design`]): the rigid-aligned RMS 3-D error after calibration it
/// expects near the plates and over the touches' box, and the prior widths
/// and touch noise it expected them under.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DesignNote {
    pub criterion: String,
    pub predicted_plates_rms_mm: f64,
    #[serde(default)]
    pub predicted_box_rms_mm: Option<f64>,
    pub prior_length_mm: f64,
    pub prior_angle_rad: f64,
    pub noise_mm: f64,
}

fn default_retries() -> u32 {
    2
}

fn default_holdout() -> f64 {
    // §5.5.1: 40 of 60 touches for calibration, 20 for test.
    1.0 / 3.0
}

/// A plan that cannot be used, with the field that is wrong.
#[derive(Debug, thiserror::Error)]
pub enum PlanError {
    #[error("cannot read plan {path}: {source}")]
    Read { path: String, source: std::io::Error },
    #[error("plan {path}: {message}")]
    Syntax { path: String, message: String },
    #[error("plan {path}: field `{field}`: {message}")]
    Field { path: String, field: String, message: String },
}

impl Plan {
    pub fn load(path: &Path) -> Result<Plan, PlanError> {
        let text = std::fs::read_to_string(path).map_err(|source| PlanError::Read { path: path.display().to_string(), source })?;
        Plan::parse(&text, &path.display().to_string())
    }

    /// What a probe whose signal never comes (a shorted circuit: a Renishaw
    /// probe's broken wire reads as triggered, which the cycle refuses) would
    /// meet under this plan, when its plate tolerance lets a search go past
    /// the probe's over-travel: said before a collection, since nothing the
    /// agent reads can tell such a probe from a plate further away.
    pub fn dead_probe_warning(&self) -> Option<String> {
        let past = self.probe.max_deflection_mm();
        let over = self.probe.min_overtravel_mm();
        let depth = self.motion.plate_tolerance_mm + past;
        (depth > over).then(|| {
            format!(
                "motion.plate_tolerance_mm = {} lets a search go {depth:.2} mm past where a plate is declared or was last found (the tolerance and half the probe's {over:.2} mm over-travel): a probe whose signal never comes would be pressed {:.2} mm beyond its over-travel and break; with the starts taught on the plates, a tolerance of {:.2} mm or less keeps such a probe within it",
                self.motion.plate_tolerance_mm,
                depth - over,
                over - past
            )
        })
    }

    /// Parses and validates a plan; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Plan, PlanError> {
        // toml's error message names the missing or mistyped field and its line.
        let plan: Plan = toml::from_str(text).map_err(|e| PlanError::Syntax { path: origin.to_string(), message: e.to_string() })?;
        plan.validate(origin)?;
        Ok(plan)
    }

    /// The checks that need more than types: every number possible, every
    /// plane reachable in principle, every step safe for the probe.
    pub fn validate(&self, origin: &str) -> Result<(), PlanError> {
        let field = |field: &str, message: String| PlanError::Field { path: origin.to_string(), field: field.to_string(), message };
        let m = &self.motion;
        let positive = [
            ("motion.speed", m.speed),
            ("motion.probe_speed", m.probe_speed),
            ("motion.probe_step_mm", m.probe_step_mm),
            ("motion.retract_factor", m.retract_factor),
            ("motion.fast_step_mm", m.fast_step_mm),
            ("motion.edge_resolution_mm", m.edge_resolution_mm),
            ("motion.max_probe_travel_mm", m.max_probe_travel_mm),
            ("motion.retract_height_mm", m.retract_height_mm),
            ("motion.via_height_mm", m.via_height_mm),
            ("motion.search_height_mm", m.search_height_mm),
            ("motion.search_travel_mm", m.search_travel_mm),
            ("probe.overtravel_z_mm", self.probe.overtravel_z_mm),
            ("probe.overtravel_xy_deg", self.probe.overtravel_xy_deg),
            ("probe.stylus_length_mm", self.probe.stylus_length_mm),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(field(name, format!("must be a positive number, got {v}")));
            }
        }
        for (name, v) in [("motion.approach_clearance_mm", m.approach_clearance_mm), ("motion.settle_delay_s", m.settle_delay_s), ("motion.plate_tolerance_mm", m.plate_tolerance_mm), ("probe.ball_radius_mm", self.probe.ball_radius_mm)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(field(name, format!("must be zero or positive, got {v}")));
            }
        }
        for (name, v) in [("motion.speed", m.speed), ("motion.probe_speed", m.probe_speed)] {
            if v > 100.0 {
                return Err(field(name, format!("is a percentage of the monitor speed, at most 100, got {v}")));
            }
        }
        if m.retract_factor >= 1.0 {
            return Err(field("motion.retract_factor", format!("the back-off step must be a fraction of the probing step (thesis: 0.1), got {}", m.retract_factor)));
        }
        let safe = self.probe.max_deflection_mm();
        for (name, v) in [("motion.probe_step_mm", m.probe_step_mm), ("motion.fast_step_mm", m.fast_step_mm)] {
            if v > safe {
                return Err(field(name, format!("{v} mm exceeds half the probe's smallest over-travel ({:.2} mm): a step that starts at the trigger point would damage the probe", self.probe.min_overtravel_mm())));
            }
        }
        if m.edge_resolution_mm >= m.fast_step_mm {
            return Err(field("motion.edge_resolution_mm", format!("must be finer than motion.fast_step_mm ({} mm), got {}", m.fast_step_mm, m.edge_resolution_mm)));
        }
        if m.max_probe_travel_mm <= m.approach_clearance_mm {
            return Err(field("motion.max_probe_travel_mm", format!("must exceed motion.approach_clearance_mm ({} mm) or no touch can reach the plane, got {}", m.approach_clearance_mm, m.max_probe_travel_mm)));
        }
        if m.search_travel_mm <= m.search_height_mm {
            return Err(field("motion.search_travel_mm", format!("must exceed motion.search_height_mm ({} mm), or the search cannot reach the plate, got {}", m.search_height_mm, m.search_travel_mm)));
        }
        let r = &self.reaction;
        for (name, v) in [("reaction.latency_s", r.latency_s), ("reaction.full_speed_mm_s", r.full_speed_mm_s), ("reaction.decel_mm_s2", r.decel_mm_s2), ("reaction.reading_error_mm", r.reading_error_mm)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(field(name, format!("must be a positive number, got {v}")));
            }
        }
        if !(1..=MAX_EDGE_READINGS).contains(&r.readings) {
            return Err(field("reaction.readings", format!("must be 1 to {MAX_EDGE_READINGS} (stops read on the trigger edge), got {}", r.readings)));
        }
        if self.strategy == Strategy::Guarded && r.fastest_within(DRIFT_ALLOWANCE * r.reading_error_mm) <= 0.0 {
            return Err(field("reaction.reading_error_mm", format!("{} mm: no SPEED of 0.01 or more stops that close to the trigger with the reaction's latency and deceleration", r.reading_error_mm)));
        }
        if self.touches_per_plane == 0 {
            return Err(field("touches_per_plane", "must be at least 1".into()));
        }
        if !(self.holdout_fraction >= 0.0 && self.holdout_fraction < 1.0) {
            return Err(field("holdout_fraction", format!("must be in [0, 1), got {}", self.holdout_fraction)));
        }
        if self.planes.is_empty() {
            return Err(field("planes", "the plan names no plane to touch".into()));
        }
        for (i, p) in self.planes.iter().enumerate() {
            let at = |f: &str| format!("planes[{i}].{f}");
            if p.name.trim().is_empty() {
                return Err(field(&at("name"), "must not be empty".into()));
            }
            if self.planes[..i].iter().any(|q| q.name == p.name) {
                return Err(field(&at("name"), format!("plane {:?} is declared twice", p.name)));
            }
            let n = nalgebra::Vector3::from(p.normal);
            if !(n.iter().all(|v| v.is_finite()) && n.norm() > 1e-9) {
                return Err(field(&at("normal"), format!("must be a non-zero direction, got {:?}", p.normal)));
            }
            if p.aligned && p.axis().is_none() {
                return Err(field(&at("aligned"), format!("an aligned plane needs a normal along a base axis, got {:?}", p.normal)));
            }
            if p.point.iter().chain(&p.start).any(|v| !v.is_finite()) {
                return Err(field(&at("start"), "point and start must be finite numbers".into()));
            }
            for (axis, r) in ["x", "y", "z", "o", "a", "t"].iter().zip(p.random.as_array()) {
                if !(r[0].is_finite() && r[1].is_finite() && r[0] <= r[1]) {
                    return Err(field(&at(&format!("random.{axis}")), format!("must be [min, max] with min ≤ max, got {r:?}")));
                }
            }
            if let Some(name) = &p.via_point
                && (name.is_empty() || !name.chars().all(|c| c.is_ascii_alphanumeric() || "._[]".contains(c)))
            {
                return Err(field(&at("via_point"), format!("{name:?} is not a location name (letters, digits, '.', '_', '[', ']')")));
            }
            if p.touches == Some(0) {
                return Err(field(&at("touches"), "must be at least 1".into()));
            }
            if let Some(list) = &p.locations {
                let touches = p.touches.unwrap_or(self.touches_per_plane) as usize;
                if list.len() != touches {
                    return Err(field(&at("locations"), format!("lists {} locations for the plane's {touches} touches: one a touch", list.len())));
                }
                let r = p.random.as_array();
                for (k, loc) in list.iter().enumerate() {
                    if let Some(v) = loc.iter().find(|v| !v.is_finite()) {
                        return Err(field(&at(&format!("locations[{k}]")), format!("{v} is not a finite number")));
                    }
                    // Within the x, y, z ranges, which say where the plate is.
                    for (axis, c) in ["x", "y", "z"].iter().enumerate() {
                        let off = loc[axis] - p.start[axis];
                        if off < r[axis][0] - 1e-6 || off > r[axis][1] + 1e-6 {
                            return Err(field(
                                &at(&format!("locations[{k}]")),
                                format!("{c} = {} lies {off:.3} mm from the start, outside random.{c} = {:?}: the random ranges say where the plate is", loc[axis], r[axis]),
                            ));
                        }
                    }
                }
            }
            // The start must be above the plane, on the side the normal points to.
            let height = n.normalize().dot(&(nalgebra::Vector3::new(p.start[0], p.start[1], p.start[2]) - nalgebra::Vector3::from(p.point)));
            if height <= self.probe.ball_radius_mm {
                return Err(field(&at("start"), format!("the start location is {height:.1} mm from the plane along its normal: it must be above it, on the side the normal points to")));
            }
        }
        for (i, o) in self.obstacles.iter().enumerate() {
            if let Err(e) = o.block() {
                let why = match e {
                    crate::sim::SimError::InvalidPlane { why, .. } => why,
                    other => other.to_string(),
                };
                return Err(field(&format!("obstacles[{i}]"), format!("obstacle {:?}: {why}", o.name)));
            }
            if self.planes.iter().any(|p| p.name == o.name) {
                return Err(field(&format!("obstacles[{i}].name"), format!("{:?} is also a plane's name", o.name)));
            }
        }
        for (i, r) in self.references.iter().enumerate() {
            let at = |f: &str| format!("references[{i}].{f}");
            for name in &r.planes {
                if !self.planes.iter().any(|p| &p.name == name) {
                    return Err(field(&at("planes"), format!("names plane {name:?}, which the plan does not declare")));
                }
            }
            if r.planes[0] == r.planes[1] {
                return Err(field(&at("planes"), "a length reference needs two different faces".into()));
            }
            // 0 is one plate touched as two planes (e.g. in both arm
            // configurations): their offsets are tied, not left free.
            if !(r.separation_mm.is_finite() && r.separation_mm >= 0.0) {
                return Err(field(&at("separation_mm"), format!("must be a distance of zero or more, got {}", r.separation_mm)));
            }
            let [a, b] = [&r.planes[0], &r.planes[1]].map(|n| self.planes.iter().find(|p| &p.name == n).unwrap().unit_normal());
            if a.dot(&b) < 1.0 - 1e-6 {
                return Err(field(&at("planes"), "the two faces of a length reference must be parallel and face the same way (a step plate)".into()));
            }
        }
        Ok(())
    }

    /// How many touches plane `i` gets.
    pub fn touches_on(&self, i: usize) -> u32 {
        self.planes[i].touches.unwrap_or(self.touches_per_plane)
    }

    /// The total number of touches of the plan.
    pub fn total_touches(&self) -> u64 {
        (0..self.planes.len()).map(|i| u64::from(self.touches_on(i))).sum()
    }

    /// The index of plane `i`'s first touch.
    pub fn first_index(&self, i: usize) -> u64 {
        (0..i).map(|k| u64::from(self.touches_on(k))).sum()
    }

    /// The plane a touch index belongs to: touches go plane by plane, as the
    /// thesis ran one program per plane.
    pub fn plane_of(&self, index: u64) -> Option<usize> {
        let mut first = 0u64;
        for i in 0..self.planes.len() {
            let n = u64::from(self.touches_on(i));
            if index < first + n {
                return Some(i);
            }
            first += n;
        }
        None
    }

    /// What the identifier is told about the planes.
    pub fn plane_specs(&self) -> Vec<PlaneSpec> {
        self.planes.iter().map(PlanePlan::spec).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn example(name: &str) -> String {
        std::fs::read_to_string(format!("{}/scripts/plans/{name}", env!("CARGO_MANIFEST_DIR"))).unwrap()
    }

    #[test]
    fn realistic_plan_is_valid() {
        let plan = Plan::parse(&example("realistic-step-plate.toml"), "realistic").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(plan.total_touches(), 3 * 60 + 2 * 20);
        assert_eq!(plan.references.len(), 1);
        let thorough = Plan::parse(&example("realistic-thorough.toml"), "thorough").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(thorough.total_touches(), 2 * plan.total_touches(), "twice the touches of realistic-step-plate");
        // The thorough plan is a copy that differs only in its name and touch
        // counts: halve them back and it must be the realistic plan, so a change
        // to one (a taught point, a range) cannot be forgotten in the other.
        let mut halved = thorough.clone();
        halved.name = plan.name.clone();
        halved.touches_per_plane /= 2;
        for p in &mut halved.planes {
            p.touches = p.touches.map(|n| n / 2);
        }
        assert_eq!(halved, plan, "realistic-thorough.toml must be realistic-step-plate.toml with twice the touches");
    }

    /// A plate tolerance beyond half the over-travel is said before the arm
    /// moves: a probe that never triggers was driven 28 mm past the declared
    /// plate (thesis-small, edge-search-three-planes.toml) and broke, while
    /// the doc promised a "no contact". The realistic plans' 0 mm keeps it
    /// within the over-travel and says nothing.
    #[test]
    fn a_plate_tolerance_past_the_over_travel_is_warned_of() {
        for name in ["thesis-three-planes.toml", "edge-search-three-planes.toml", "faulty-one-plate.toml"] {
            let plan = Plan::parse(&example(name), name).unwrap();
            let w = plan.dead_probe_warning().unwrap_or_else(|| panic!("{name}: no warning"));
            let over = plan.probe.min_overtravel_mm();
            let expected = format!("pressed {:.2} mm beyond its over-travel", plan.motion.plate_tolerance_mm + 0.5 * over - over);
            assert!(w.contains(&expected), "{name}: {w}");
        }
        for name in ["realistic-two-arms-designed.toml", "realistic-step-plate.toml", "realistic-gauge-designed.toml"] {
            let plan = Plan::parse(&example(name), name).unwrap();
            assert_eq!(plan.dead_probe_warning(), None, "{name}");
        }
    }

    #[test]
    fn example_plans_are_valid() {
        for name in ["thesis-three-planes.toml", "edge-search-three-planes.toml"] {
            let plan = Plan::parse(&example(name), name).unwrap_or_else(|e| panic!("{e}"));
            assert_eq!(plan.total_touches(), 180, "{name}");
            assert_eq!(plan.plane_of(59), Some(0));
            assert_eq!(plan.plane_of(60), Some(1));
            assert_eq!(plan.plane_of(180), None);
            assert_eq!((plan.first_index(0), plan.first_index(1), plan.first_index(2)), (0, 60, 120));
        }
    }

    /// The gauge plan is the two-arm plan with the riser added (its top as a
    /// plate, the 300 mm reference to the table, the block as an obstacle),
    /// nothing else changed, its strategy the same edge search; a bad
    /// obstacle is named.
    #[test]
    fn gauge_plan_is_the_two_arm_plan_with_a_riser() {
        let two = Plan::parse(&example("realistic-two-arms.toml"), "two-arms").unwrap_or_else(|e| panic!("{e}"));
        let gauge = Plan::parse(&example("realistic-gauge.toml"), "gauge").unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(gauge.obstacles.len(), 1);
        assert_eq!(gauge.obstacles[0].size_mm, [150.0, 100.0, 300.0]);
        let r = gauge.references.iter().find(|r| r.planes.iter().any(|p| p == "riser.top")).unwrap();
        assert_eq!((r.planes[0].as_str(), r.separation_mm), ("z", 300.0));
        let mut back = gauge.clone();
        assert_eq!(gauge.strategy, Strategy::EdgeSearch);
        back.name = two.name.clone();
        back.planes.retain(|p| p.name != "riser.top");
        back.references.retain(|r| !r.planes.iter().any(|p| p == "riser.top"));
        back.obstacles.clear();
        assert_eq!(back, two, "realistic-gauge.toml must be realistic-two-arms.toml with the riser");
        let text = example("realistic-gauge.toml");
        for (from, to, field) in [("size_mm = [150.0, 100.0, 300.0]", "size_mm = [150.0, 100.0, 0.0]", "obstacles[0]"), ("name = \"riser\"\nbase", "name = \"z\"\nbase", "obstacles[0].name")] {
            assert!(text.contains(from), "{from}");
            let err = Plan::parse(&text.replacen(from, to, 1), "p.toml").unwrap_err().to_string();
            assert!(err.contains(field), "changing {from:?} → {to:?}: {err}");
        }
    }

    /// A bad plan is rejected with the field that is wrong.
    #[test]
    fn bad_fields_are_named() {
        let good = example("thesis-three-planes.toml");
        let cases = [
            ("probe_step_mm = 0.5", "probe_step_mm = 5.0", "motion.probe_step_mm"),
            ("speed = 100\n", "speed = 150\n", "motion.speed"),
            ("touches_per_plane = 60", "touches_per_plane = 0", "touches_per_plane"),
            ("normal = [0, 0, 1]", "normal = [0, 0, 0]", "planes[2].normal"),
            ("normal = [0, 0, 1]", "normal = [0, 0.6, 0.8]", "planes[2].aligned"),
            ("start = [-450.0, -250.0, -437.0", "start = [-450.0, -250.0, -460.0", "planes[2].start"),
            ("random = { x = [-100, 100], y = [-80, 80], z = [0, 2]", "random = { x = [100, -100], y = [-80, 80], z = [0, 2]", "planes[2].random.x"),
        ];
        for (from, to, field) in cases {
            assert!(good.contains(from), "{from}");
            let text = good.replacen(from, to, 1);
            let err = Plan::parse(&text, "p.toml").unwrap_err().to_string();
            assert!(err.contains(field), "changing {from:?} → {to:?}: {err}");
        }
        // A missing field is named by the TOML reader.
        let err = Plan::parse(&good.replace("seed = 1\n", ""), "p.toml").unwrap_err().to_string();
        assert!(err.contains("seed"), "{err}");
        let err = Plan::parse(&good.replace("strategy = \"thesis\"", "strategy = \"fastest\""), "p.toml").unwrap_err().to_string();
        assert!(err.contains("strategy") || err.contains("fastest"), "{err}");
        // No stop read on the edge, or more than the cycle allows.
        for n in [0, MAX_EDGE_READINGS + 1] {
            let err = Plan::parse(&format!("{good}\n[reaction]\nreadings = {n}\n"), "p.toml").unwrap_err().to_string();
            assert!(err.contains("reaction.readings"), "readings = {n}: {err}");
        }
        assert_eq!(Plan::parse(&format!("{good}\n[reaction]\nreadings = 2\n"), "p.toml").unwrap().reaction.readings, 2);
    }
}
