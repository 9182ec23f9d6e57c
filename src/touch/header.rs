//! The touch log's header (version 2): where the touches came from, the plan
//! that was run, the features touched and the length references — typed, so
//! that every reader (the identifier, the report, replay, resume) reads the
//! same fields and a renamed one is a compile error, not a blank report.
//!
//! The plan is a type parameter: the touch log sits below the agent, whose
//! collection plan (`agent::plan::Plan`) is what its logs record; the log
//! itself only needs to write and read it.

use super::feature::{FeatureSpec, ReferenceSpec};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

/// The version this probecal writes.
pub const LOG_VERSION: u32 = 2;

/// A serial line to a controller, as the session opened it: enough for a replay
/// to bring the controller up the same way.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SerialLine {
    pub port: String,
    pub baud: u32,
    /// Arm power was switched on (and the arm calibrated) if the controller needed it.
    pub power_on: bool,
    /// The capture of every byte on the line, if one was written.
    #[serde(default)]
    pub capture: Option<PathBuf>,
}

/// What a simulation study generated its touches with (thesis §5.5.1): the
/// induced errors' bounds, the noise, the touches per plane.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StudySource {
    /// Which study, e.g. `thesis §5.5.1`.
    pub study: String,
    /// The seed of the induced errors, the configurations and the noise.
    pub seed: u64,
    pub linear_error_mm: f64,
    pub angular_error_rad: f64,
    pub probe_noise_mm: f64,
    pub joint_noise_deg: f64,
    #[serde(default)]
    pub length_reference_mm: Option<f64>,
    pub per_plane: usize,
    pub calibration_per_plane: usize,
}

/// Where the touches came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum Source {
    /// A controller on a serial line.
    Serial { line: SerialLine },
    /// The simulated PUMA 560 (`puma-mock`) on a pseudo-terminal, driven through
    /// the same serial code: the scenario file and the seed its world was drawn
    /// with, from which the true robot can be rebuilt.
    Simulation {
        line: SerialLine,
        scenario: PathBuf,
        /// `None` only in a version-1 log written before the seed was recorded:
        /// the scenario's own seed, the mock's default.
        scenario_seed: Option<u64>,
    },
    /// Touches generated in-process by a simulation study, no controller: the
    /// reported joints and the nominal forward kinematics of them.
    Study(StudySource),
    /// A version-1 log that did not say.
    Unrecorded,
}

impl Source {
    /// The serial line the touches came over, if any.
    pub fn line(&self) -> Option<&SerialLine> {
        match self {
            Source::Serial { line } | Source::Simulation { line, .. } => Some(line),
            Source::Study(_) | Source::Unrecorded => None,
        }
    }

    /// The source in a sentence, for a report.
    pub fn describe(&self) -> String {
        match self {
            Source::Serial { line } => format!("controller on {}", line.port),
            Source::Simulation { line, scenario, scenario_seed } => {
                let seed = scenario_seed.map(|s| format!(" seed {s}")).unwrap_or_default();
                format!("simulated PUMA 560 (puma-mock), scenario {}{seed}, on {}", scenario.display(), line.port)
            }
            Source::Study(s) => format!("simulation study ({}, seed {}): no controller", s.study, s.seed),
            Source::Unrecorded => "not recorded in the log".into(),
        }
    }
}

/// The log's first line. `P` is the plan type the agent records.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(bound(serialize = "P: Serialize", deserialize = "P: Deserialize<'de>"))]
pub struct LogHeader<P> {
    pub version: u32,
    pub source: Source,
    /// The collection plan the agent ran; absent for a study's log.
    #[serde(default = "none")]
    pub plan: Option<P>,
    /// The seed of the plan's random locations (or of the study), if any.
    #[serde(default)]
    pub seed: Option<u64>,
    /// The features the touches are on.
    pub features: Vec<FeatureSpec>,
    #[serde(default)]
    pub references: Vec<ReferenceSpec>,
    /// The probe ball's radius, mm: needed only with references.
    #[serde(default)]
    pub ball_radius_mm: f64,
}

fn none<P>() -> Option<P> {
    None
}

impl<P> LogHeader<P> {
    /// A header of this version for touches from `source` on `features`.
    pub fn new(source: Source, features: Vec<FeatureSpec>) -> Self {
        LogHeader { version: LOG_VERSION, source, plan: None, seed: None, features, references: Vec::new(), ball_radius_mm: 0.0 }
    }

    pub fn feature(&self, name: &str) -> Option<&FeatureSpec> {
        self.features.iter().find(|f| f.name == name)
    }
}
