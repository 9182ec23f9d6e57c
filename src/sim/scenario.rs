//! The part of a `puma-mock` scenario (`mocks/scenarios/*.toml`) that decides
//! the true robot: its `seed` and its `[world]` (a [`WorldConfig`], thesis
//! §5.5.1–5.5.2). `probecal run --sim` reads it to know the robot the mock
//! simulates, so the report can measure the true volumetric accuracy; the mock
//! builds its [`World`](super::World) from the same two values through the same
//! [`WorldConfig::true_robot`], so both see one robot.
//!
//! The mock's own parser (`puma_mock::scenario`) checks the whole file and
//! refuses unknown keys; this one reads only these two keys and leaves the rest
//! (controller, faults) to the mock.

use super::{SimError, WorldConfig};
use crate::kinematics::{ParamVector, Robot};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A scenario's world that cannot be read, naming the file and the field.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioWorldError {
    #[error("cannot read scenario {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("scenario {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("scenario {path}: world.{field}: {why}")]
    World { path: PathBuf, field: String, why: String },
}

/// A scenario's seed and world.
#[derive(Debug, Clone, PartialEq, Default, Deserialize)]
pub struct ScenarioWorld {
    /// The scenario's default seed (the mock's `--seed` overrides it).
    #[serde(default)]
    pub seed: u64,
    #[serde(default)]
    pub world: WorldConfig,
}

impl ScenarioWorld {
    pub fn load(path: impl AsRef<Path>) -> Result<ScenarioWorld, ScenarioWorldError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioWorldError::Read { path: path.into(), source })?;
        ScenarioWorld::parse(&text, path)
    }

    /// Parses scenario text; `path` names it in errors. toml's message names
    /// the key and shows the line.
    pub fn parse(text: &str, path: &Path) -> Result<ScenarioWorld, ScenarioWorldError> {
        toml::from_str(text).map_err(|e| ScenarioWorldError::Parse { path: path.into(), message: e.to_string() })
    }

    /// The true robot the mock simulates when it runs this world with `seed`
    /// around `nominal`, and its induced errors.
    pub fn true_robot(&self, nominal: &Robot, seed: u64, path: &Path) -> Result<(Robot, ParamVector), ScenarioWorldError> {
        self.world.true_robot(nominal, seed).map_err(|e| match e {
            SimError::Field { field, why } => ScenarioWorldError::World { path: path.into(), field, why },
            other => ScenarioWorldError::World { path: path.into(), field: "errors".into(), why: other.to_string() },
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::presets::puma560_probe;

    /// The shipped realistic scenario gives the mock's true robot: the one its
    /// `World` is built with (same world, same seed), and its induced errors are
    /// Table 5.6's as the file states them.
    #[test]
    fn realistic_scenario_gives_the_worlds_truth() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("mocks/scenarios/realistic.toml");
        let s = ScenarioWorld::load(&path).unwrap();
        assert_eq!(s.seed, 56, "the file's seed");
        let (truth, errors) = s.true_robot(&puma560_probe(), s.seed, &path).unwrap();
        let world = super::super::World::new(&s.world, s.seed, [0.0; 6]).unwrap();
        assert_eq!(errors, world.errors);
        let q = [0.3, -1.2, 0.4, 0.1, -0.5, 0.7];
        assert_eq!(truth.fk(&q).translation.vector, world.truth.fk(&q).translation.vector);
        // Table 5.6: a1 = 1.027 mm.
        let a1 = errors.iter().find(|(id, _)| id.to_string() == "a1").map(|(_, v)| v);
        assert_eq!(a1, Some(1.027));
    }

    #[test]
    fn a_bad_world_names_file_and_field() {
        let p = Path::new("bad.toml");
        let e = ScenarioWorld::parse("seed = \"x\"\n", p).unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains("seed"), "{e}");
        let s = ScenarioWorld::parse("[world.errors]\nkind = \"given\"\nvalues = { q7 = 1.0 }\n", p).unwrap();
        let e = s.true_robot(&puma560_probe(), 1, p).unwrap_err().to_string();
        assert!(e.contains("bad.toml") && e.contains("world.errors.values.q7"), "{e}");
    }
}
