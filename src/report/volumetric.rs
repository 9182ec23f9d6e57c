//! The true volumetric accuracy, in simulation only (issue 7): where the true
//! robot is known, the distance between the model's and the true probe-ball
//! centre over configurations of the calibration volume, for the nominal model
//! (before) and the identified one (after) — raw, after the best rigid and
//! after the best similarity alignment (`identify::study::volumetric`, as
//! `probecal simulate` reports it for the §5.5.1 study).
//!
//! Plane touches cannot see every motion of the arm (thesis §5.3; the report's
//! "what the data cannot see"): on the realistic plan a shift of every tip along
//! z0 (d1) is invisible, so the raw figure keeps whatever constant offset the
//! identification left there. The rigid-aligned figure removes a base
//! placement the plates cannot fix and is the fair measure of the calibration;
//! the similarity figure also forgives a scale error, which a length reference
//! (the step plate) is there to fix.
//!
//! Two volumes, each drawn from the plan's seed:
//! * *near the plates*: the locations the plan's random ranges give around each
//!   plate's start (`agent::locations::random_location`, on streams the touches do
//!   not use), in the configuration the arm touched that plate in — where this
//!   calibration was made and where its held-out figures hold;
//! * *the touches' box, any hand pose*: configurations uniform in the PUMA 560's
//!   joint ranges whose true tip falls in the box around every touch's true ball
//!   centre (`identify::study::calibration_volume`, the rule `probecal
//!   simulate` uses for the §5.5.1 study) — how the model carries over to hand
//!   orientations the plan never touched with.

use crate::agent::locations::random_location;
use crate::agent::log::TouchLog;
use crate::agent::plan::Plan;
use crate::agent::reach::NominalReach;
use crate::identify::study::{Volumetric, calibration_volume, volumetric};
use crate::kinematics::inverse::{JointLimits, inverse_nearest};
use crate::kinematics::val2::Location;
use crate::kinematics::{Joints, Robot};
use crate::sim::ScenarioWorld;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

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
    /// The true robot of a log `probecal run --sim` wrote: its header names the
    /// scenario and the seed the mock ran with (`controller.scenario`,
    /// `controller.scenario_seed`; an older log without the seed gets the
    /// scenario's own, the mock's default). `Ok(None)` for a real controller's
    /// log or one that names no scenario; `Err` when the scenario cannot give
    /// the robot (a sentence for the report's warnings).
    pub fn of_log(log: &TouchLog, nominal: &Robot) -> Result<Option<Truth>, String> {
        let c = &log.header.controller;
        if c.get("sim").and_then(|v| v.as_bool()) != Some(true) {
            return Ok(None);
        }
        let Some(path) = c.get("scenario").and_then(|v| v.as_str()).map(PathBuf::from) else { return Ok(None) };
        let why = |e: &dyn std::fmt::Display| format!("the volumetric accuracy is not measured: {e}");
        let world = ScenarioWorld::load(&path).map_err(|e| why(&e))?;
        let seed = c.get("scenario_seed").and_then(|v| v.as_u64()).unwrap_or(world.seed);
        let (robot, _) = world.true_robot(nominal, seed, &path).map_err(|e| why(&e))?;
        Ok(Some(Truth { robot, scenario: path, seed }))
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

impl VolumeFigures {
    /// The volume's name as the report prints it.
    pub fn label(&self) -> &str {
        match self.name.as_str() {
            "plates" => "near the plates",
            "box" => "the touches' box, any hand pose",
            other => other,
        }
    }
}

/// Configurations near the plates: for each plate of the plan, the plan's own
/// random locations (new streams of its seed), reached by the nominal inverse in
/// the configuration nearest the arm's first touch there, as the controller
/// would. Unreachable locations are skipped.
fn near_the_plates(log: &TouchLog, plan: &Plan, n: usize) -> Vec<Joints> {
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

impl VolumetricAccuracy {
    /// Measures `nominal` and `identified` against `truth` near the plates (if
    /// the log records the plan) and over the touches' box. `None` if the log
    /// has no touches.
    pub fn measure(truth: &Truth, nominal: &Robot, identified: &Robot, log: &TouchLog, volume_seed: u64) -> Option<VolumetricAccuracy> {
        let mut volumes = Vec::new();
        let figures = |name: &str, description: String, q: &[Joints]| VolumeFigures {
            name: name.into(),
            description,
            configurations: q.len(),
            before: volumetric(nominal, &truth.robot, q),
            after: volumetric(identified, &truth.robot, q),
        };
        if let Ok(plan) = serde_json::from_value::<Plan>(log.header.plan.clone()) {
            let q = near_the_plates(log, &plan, VOLUME_CONFIGURATIONS);
            if !q.is_empty() {
                volumes.push(figures("plates", format!("the plan's random locations around each plate's start, {} mm of approach clearance above it, in the arm configuration of its touches", plan.motion.approach_clearance_mm), &q));
            }
        }
        let tips: Vec<Vector3<f64>> = log.touches.iter().map(|t| truth.robot.fk(&t.joints_rad()).translation.vector).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(volume_seed);
        let volume = calibration_volume(&truth.robot, &tips, VOLUME_CONFIGURATIONS, &mut rng);
        if !volume.configurations.is_empty() {
            let (lo, hi) = (volume.min_mm, volume.max_mm);
            let description = format!(
                "joints uniform in the PUMA 560's ranges with the true tip in x {:.0}…{:.0}, y {:.0}…{:.0}, z {:.0}…{:.0} mm (as probecal simulate)",
                lo[0], hi[0], lo[1], hi[1], lo[2], hi[2]
            );
            volumes.push(figures("box", description, &volume.configurations));
        }
        if volumes.is_empty() {
            return None;
        }
        Some(VolumetricAccuracy { scenario: truth.scenario.display().to_string(), scenario_seed: truth.seed, volume_seed, volumes })
    }

    /// The terminal's table: per volume raw, rigid, similarity, before and after, mm.
    pub fn table(&self) -> String {
        let mut s = format!("True volumetric accuracy (simulation; scenario {} seed {}): model tip against true tip, mm\n", self.scenario, self.scenario_seed);
        for v in &self.volumes {
            s += &format!("{}: {} ({} configurations):\n", v.label(), v.description, v.configurations);
            s += &format!("{:<12}{:>14}{:>14}{:>14}{:>14}\n", "(mm)", "before RMS", "before max.", "after RMS", "after max.");
            for (label, pick) in [("raw", (|v: &Volumetric| v.raw) as fn(&Volumetric) -> _), ("rigid", |v| v.rigid), ("similarity", |v| v.similarity)] {
                let (b, a) = (pick(&v.before), pick(&v.after));
                s += &format!("{label:<12}{:>14.4}{:>14.4}{:>14.4}{:>14.4}\n", b.rms, b.max, a.rms, a.max);
            }
        }
        s
    }
}
