//! Reading a version-1 header: its `plan` and `controller` were free JSON,
//! here turned into the typed [`LogHeader`] of version 2. The shapes are those
//! probecal wrote: `collect` and `run` (the plan as the agent's plan, the serial
//! line, and with `--sim` the scenario and its seed), `simulate --write-log`
//! (the study's name and settings, a simulated controller). Anything else is
//! kept as far as it reads, with a warning saying what was left out.

use super::feature::{FeatureSpec, ReferenceSpec};
use super::header::{LogHeader, SerialLine, Source, StudySource};
use serde::Deserialize;
use serde::de::DeserializeOwned;
use std::path::PathBuf;

/// A version-1 header as written.
#[derive(Debug, Deserialize)]
pub(super) struct HeaderV1 {
    pub version: u32,
    /// The only free JSON left: it is either the agent's plan or a study's
    /// description, and which one decides how it is read.
    #[serde(default)]
    plan: serde_json::Value,
    #[serde(default)]
    seed: Option<u64>,
    #[serde(default)]
    controller: Option<ControllerV1>,
    planes: Vec<FeatureSpec>,
    #[serde(default)]
    references: Vec<ReferenceSpec>,
    #[serde(default)]
    ball_radius_mm: f64,
}

/// Every field any version-1 writer put in `controller`.
#[derive(Debug, Default, Deserialize)]
struct ControllerV1 {
    port: Option<String>,
    baud: Option<u32>,
    power_on: Option<bool>,
    capture: Option<PathBuf>,
    sim: Option<bool>,
    scenario: Option<PathBuf>,
    scenario_seed: Option<u64>,
    /// `simulated` for a study's log.
    kind: Option<String>,
}

/// The settings of `probecal simulate` a version-1 study log recorded.
#[derive(Debug, Deserialize)]
struct StudyConfigV1 {
    seed: u64,
    linear_error_mm: f64,
    angular_error_rad: f64,
    #[serde(default)]
    probe_noise_mm: f64,
    #[serde(default)]
    joint_noise_deg: f64,
    #[serde(default)]
    length_reference_mm: Option<f64>,
    per_plane: usize,
    calibration_per_plane: usize,
}

impl HeaderV1 {
    /// The typed header, and warnings for what could not be kept.
    pub(super) fn upgrade<P: DeserializeOwned>(self) -> (LogHeader<P>, Vec<String>) {
        let mut warnings = Vec::new();
        let study = self.plan.get("study").and_then(|s| s.as_str()).map(str::to_string);
        let (plan, study_source) = match study {
            Some(name) => match self.plan.get("config").cloned().map(serde_json::from_value::<StudyConfigV1>) {
                Some(Ok(c)) => (None, Some(StudySource {
                    study: name,
                    seed: c.seed,
                    linear_error_mm: c.linear_error_mm,
                    angular_error_rad: c.angular_error_rad,
                    probe_noise_mm: c.probe_noise_mm,
                    joint_noise_deg: c.joint_noise_deg,
                    length_reference_mm: c.length_reference_mm,
                    per_plane: c.per_plane,
                    calibration_per_plane: c.calibration_per_plane,
                })),
                Some(Err(e)) => {
                    warnings.push(format!("line 1: the study's settings (`plan.config`) do not read ({e}); the source is left unrecorded"));
                    (None, None)
                }
                None => {
                    warnings.push(format!("line 1: the study {name:?} recorded no settings (`plan.config`); the source is left unrecorded"));
                    (None, None)
                }
            },
            None if self.plan.is_null() => (None, None),
            None => match serde_json::from_value::<P>(self.plan) {
                Ok(p) => (Some(p), None),
                Err(e) => {
                    warnings.push(format!("line 1: the header's plan is not one this probecal reads ({e}); the plan's name, counts and volumes are left out"));
                    (None, None)
                }
            },
        };
        let source = match (study_source, self.controller) {
            (Some(s), _) => Source::Study(s),
            (None, None) => Source::Unrecorded,
            (None, Some(c)) => match (c.port, c.sim == Some(true), c.scenario) {
                (Some(port), sim, scenario) => {
                    let line = SerialLine { port, baud: c.baud.unwrap_or(9600), power_on: c.power_on.unwrap_or(false), capture: c.capture };
                    match (sim, scenario) {
                        (true, Some(scenario)) => Source::Simulation { line, scenario, scenario_seed: c.scenario_seed },
                        (true, None) => {
                            warnings.push("line 1: a simulated controller without its scenario; the true robot is not known".into());
                            Source::Serial { line }
                        }
                        (false, _) => Source::Serial { line },
                    }
                }
                (None, ..) => {
                    if c.kind.as_deref() != Some("simulated") {
                        warnings.push("line 1: the header's controller names no serial port; the source is left unrecorded".into());
                    }
                    Source::Unrecorded
                }
            },
        };
        let header = LogHeader { version: self.version, source, plan, seed: self.seed, features: self.planes, references: self.references, ball_radius_mm: self.ball_radius_mm };
        (header, warnings)
    }
}
