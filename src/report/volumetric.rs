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
//! The volume: the box around the true ball centres of every touch of the log,
//! and configurations uniform in the PUMA 560's joint ranges whose true tip falls
//! in it (`identify::study::calibration_volume`, the same rule as the study's),
//! drawn from a recorded seed.

use crate::agent::log::TouchLog;
use crate::identify::study::{Volumetric, calibration_volume, volumetric};
use crate::kinematics::Robot;
use crate::sim::ScenarioWorld;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// Configurations drawn for the volumetric accuracy.
pub const VOLUME_CONFIGURATIONS: usize = 500;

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
    /// The box around the touches' true tips, base coordinates, mm.
    pub box_min_mm: [f64; 3],
    pub box_max_mm: [f64; 3],
    pub configurations: usize,
    /// The seed of the configurations (the plan's).
    pub volume_seed: u64,
    /// Nominal model against the true robot.
    pub before: Volumetric,
    /// Identified model against the true robot.
    pub after: Volumetric,
}

impl VolumetricAccuracy {
    /// Measures `nominal` and `identified` against `truth` over the calibration
    /// volume of `log`'s touches, configurations drawn from `volume_seed`.
    /// `None` if the log has no touches.
    pub fn measure(truth: &Truth, nominal: &Robot, identified: &Robot, log: &TouchLog, volume_seed: u64) -> Option<VolumetricAccuracy> {
        let tips: Vec<Vector3<f64>> = log.touches.iter().map(|t| truth.robot.fk(&t.joints_rad()).translation.vector).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(volume_seed);
        let volume = calibration_volume(&truth.robot, &tips, VOLUME_CONFIGURATIONS, &mut rng);
        if volume.configurations.is_empty() {
            return None;
        }
        Some(VolumetricAccuracy {
            scenario: truth.scenario.display().to_string(),
            scenario_seed: truth.seed,
            box_min_mm: volume.min_mm,
            box_max_mm: volume.max_mm,
            configurations: volume.configurations.len(),
            volume_seed,
            before: volumetric(nominal, &truth.robot, &volume.configurations),
            after: volumetric(identified, &truth.robot, &volume.configurations),
        })
    }
}

impl VolumetricAccuracy {
    /// The terminal's table: raw, rigid, similarity, before and after, mm.
    pub fn table(&self) -> String {
        let mut s = format!(
            "True volumetric accuracy (simulation; scenario {} seed {}): model tip against true tip over {} configurations in the touches' box, mm\n",
            self.scenario, self.scenario_seed, self.configurations
        );
        s += &format!("{:<12}{:>14}{:>14}{:>14}{:>14}\n", "(mm)", "before RMS", "before max.", "after RMS", "after max.");
        for (label, pick) in [("raw", (|v: &Volumetric| v.raw) as fn(&Volumetric) -> _), ("rigid", |v| v.rigid), ("similarity", |v| v.similarity)] {
            let (b, a) = (pick(&self.before), pick(&self.after));
            s += &format!("{label:<12}{:>14.4}{:>14.4}{:>14.4}{:>14.4}\n", b.rms, b.max, a.rms, a.max);
        }
        s
    }
}
