//! Scenarios: TOML files that say what world the mock simulates, how its
//! controller starts, and which faults it injects (`mocks/scenarios/*.toml`).
//!
//! ```toml
//! name = "thesis-small"
//! description = "…"
//! seed = 1                      # default seed; `--seed` overrides
//!
//! [controller]
//! baud = 9600
//! joints_deg = [0, -90, 90, 0, 0, 0]   # where the arm is at power-up
//! power = false                 # arm power on at start
//! calibrated = false
//! tool = [5, 0, 302.34, 90, -90, 0]    # TOOL as X Y Z O A T (this is the probe, no rotation)
//! [controller.locations]        # stored transformations, X Y Z O A T
//! start = [-350, 0, -380, 0, 90, 0]
//! [controller.precision_points] # stored precision points, J1 … J6
//!
//! [world]                       # probecal::sim::WorldConfig
//! errors = { kind = "uniform", linear_mm = 0.15, angular_rad = 0.015 }
//! [[world.planes]]
//! name = "x"
//! point = [-550, 0, -150]
//! normal = [1, 0, 0]
//! size_mm = [600, 400]
//!
//! [faults]                      # all optional; see `Faults`
//! ```
//!
//! Unknown keys are errors, and every error names the file and the field.

use probecal::sim::{SimError, WorldConfig};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// A scenario that cannot be used, naming where it is wrong.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("cannot read scenario {path}: {source}")]
    Read { path: PathBuf, source: std::io::Error },
    #[error("scenario {path}: {message}")]
    Parse { path: PathBuf, message: String },
    #[error("scenario {path}: {field}: {why}")]
    Field { path: PathBuf, field: String, why: String },
}

/// How the controller starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    pub baud: u32,
    pub joints_deg: [f64; 6],
    pub power: bool,
    pub calibrated: bool,
    /// The controller's TOOL as X Y Z O A T.
    pub tool: [f64; 6],
    pub speed: f64,
    pub locations: BTreeMap<String, [f64; 6]>,
    pub precision_points: BTreeMap<String, [f64; 6]>,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            baud: 9600,
            joints_deg: probecal::kinematics::presets::READY_DEG,
            power: false,
            calibrated: false,
            // Table 5.1's probe TOOL, Trans(5, 0, 302.34) with no rotation: the
            // identity is O = 90, A = −90, T = 0 in VAL's convention.
            tool: [5.0, 0.0, 302.34, 90.0, -90.0, 0.0],
            speed: 100.0,
            locations: BTreeMap::new(),
            precision_points: BTreeMap::new(),
        }
    }
}

/// The probe's own faults.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProbeFault {
    #[default]
    None,
    /// The signal never comes on (a broken cable): the arm can drive the stylus
    /// past its over-travel without the host knowing.
    NeverTriggers,
    /// The signal is always on.
    StuckOn,
}

/// An error reply injected in place of a command's execution.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InjectedError {
    /// The command (counting every executed line from 1, empty lines included)
    /// that gets the error instead of being executed.
    pub command: u64,
    /// The text between the asterisks, e.g. "Collision".
    pub text: String,
}

/// Faults the mock injects. Rates are probabilities per byte sent to the host
/// (echo included); they are drawn from the session seed.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Faults {
    /// A byte to the host is lost.
    pub drop_rate: f64,
    /// A byte to the host is replaced by another printable byte.
    pub garble_rate: f64,
    /// A byte to the host is held back by `delay_ms` first.
    pub delay_rate: f64,
    pub delay_ms: f64,
    pub probe: ProbeFault,
    /// Faces that are not there ("no plate"): the probe never meets them.
    pub no_plate: Vec<String>,
    /// Arm power is lost during this motion (counting motions from 1), at
    /// `power_loss_fraction` of its duration.
    pub power_loss_at_motion: Option<u64>,
    pub power_loss_fraction: Option<f64>,
    /// After this many bytes from the host the line goes dead: nothing more is
    /// echoed or answered.
    pub dead_after_bytes: Option<u64>,
    pub error_replies: Vec<InjectedError>,
}

impl Faults {
    /// Checks the values, naming the field of the first bad one.
    pub fn check(&self) -> Result<(), (String, String)> {
        for (f, v) in [("faults.drop_rate", self.drop_rate), ("faults.garble_rate", self.garble_rate), ("faults.delay_rate", self.delay_rate)] {
            if !(0.0..=1.0).contains(&v) {
                return Err((f.into(), format!("a probability must be in [0, 1], got {v}")));
            }
        }
        if !(self.delay_ms.is_finite() && self.delay_ms >= 0.0) {
            return Err(("faults.delay_ms".into(), format!("must be finite and non-negative, got {}", self.delay_ms)));
        }
        if let Some(f) = self.power_loss_fraction {
            if !(0.0..=1.0).contains(&f) {
                return Err(("faults.power_loss_fraction".into(), format!("must be in [0, 1], got {f}")));
            }
        }
        Ok(())
    }

    /// Whether any byte-level fault is on.
    pub fn on_the_line(&self) -> bool {
        self.drop_rate > 0.0 || self.garble_rate > 0.0 || self.delay_rate > 0.0
    }
}

/// A whole scenario.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    pub name: String,
    #[serde(default)]
    pub description: String,
    #[serde(default)]
    pub seed: u64,
    #[serde(default)]
    pub controller: ControllerConfig,
    #[serde(default)]
    pub world: WorldConfig,
    #[serde(default)]
    pub faults: Faults,
}

impl Scenario {
    /// Reads and checks a scenario file.
    pub fn load(path: impl AsRef<Path>) -> Result<Scenario, ScenarioError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Read { path: path.into(), source })?;
        Scenario::parse(&text, path)
    }

    /// Parses and checks scenario text; `path` names it in errors.
    pub fn parse(text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
        // toml's message names the key and shows the line.
        let s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse { path: path.into(), message: e.to_string() })?;
        s.check().map_err(|(field, why)| ScenarioError::Field { path: path.into(), field, why })?;
        Ok(s)
    }

    /// The checks serde cannot make. The world's own are made when it is built;
    /// this builds it once to surface them here.
    pub fn check(&self) -> Result<(), (String, String)> {
        let c = &self.controller;
        if c.baud == 0 {
            return Err(("controller.baud".into(), "must be positive".into()));
        }
        if !(c.speed > 0.0 && c.speed <= 100.0) {
            return Err(("controller.speed".into(), format!("must be in (0, 100], got {}", c.speed)));
        }
        for (field, v) in [("controller.joints_deg", &c.joints_deg), ("controller.tool", &c.tool)] {
            if !v.iter().all(|x| x.is_finite()) {
                return Err((field.into(), "values must be finite".into()));
            }
        }
        for (kind, map) in [("locations", &c.locations), ("precision_points", &c.precision_points)] {
            for (name, v) in map {
                let field = format!("controller.{kind}.{name}");
                if probecal::link::val2::dialect::LocationName::parse(name).is_err() || name.starts_with('#') {
                    return Err((field, "not a valid location name (a letter, then letters, digits, `.` or `_`, optionally `[n]`)".into()));
                }
                if !v.iter().all(|x| x.is_finite()) {
                    return Err((field, "values must be finite".into()));
                }
            }
        }
        self.faults.check()?;
        for name in &self.faults.no_plate {
            let known = self.world.planes.iter().any(|p| &p.name == name)
                || self.world.step_plates.iter().any(|s| name == &format!("{}.low", s.name) || name == &format!("{}.high", s.name));
            if !known {
                return Err(("faults.no_plate".into(), format!("no face is named {name:?}")));
            }
        }
        let q = c.joints_deg.map(f64::to_radians);
        probecal::sim::World::new(&self.world, self.seed, q).map_err(|e| match e {
            SimError::Field { field, why } => (format!("world.{field}"), why),
            other => ("world".into(), other.to_string()),
        })?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(t: &str) -> Result<Scenario, ScenarioError> {
        Scenario::parse(t, Path::new("test.toml"))
    }

    #[test]
    fn malformed_scenarios_name_the_field() {
        let e = parse("name = \"a\"\n[controller]\nbaud = \"fast\"\n").unwrap_err().to_string();
        assert!(e.contains("test.toml") && e.contains("baud"), "{e}");
        let e = parse("name = \"a\"\n[controller]\nbaudrate = 9600\n").unwrap_err().to_string();
        assert!(e.contains("baudrate"), "{e}");
        let e = parse("name = \"a\"\n[world.probe]\nstylus_length_mm = -1\n").unwrap_err().to_string();
        assert!(e.contains("world.probe.stylus_length_mm"), "{e}");
        let e = parse("name = \"a\"\n[faults]\ndrop_rate = 2\n").unwrap_err().to_string();
        assert!(e.contains("faults.drop_rate"), "{e}");
        let e = parse("name = \"a\"\n[[world.planes]]\nname = \"x\"\npoint = [0, 0, 0]\nnormal = [0, 0, 0]\nsize_mm = [1, 1]\n").unwrap_err().to_string();
        assert!(e.contains("world.planes[0]") && e.contains("normal"), "{e}");
        let e = parse("name = \"a\"\n[world.errors]\nkind = \"given\"\nvalues = { q7 = 1.0 }\n").unwrap_err().to_string();
        assert!(e.contains("world.errors.values.q7"), "{e}");
        let e = parse("name = \"a\"\n[faults]\nno_plate = [\"nowhere\"]\n").unwrap_err().to_string();
        assert!(e.contains("faults.no_plate") && e.contains("nowhere"), "{e}");
    }

    /// Every shipped scenario loads.
    #[test]
    fn shipped_scenarios_load() {
        let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios");
        let mut n = 0;
        for entry in std::fs::read_dir(&dir).unwrap() {
            let p = entry.unwrap().path();
            if p.extension().is_some_and(|e| e == "toml") {
                Scenario::load(&p).unwrap_or_else(|e| panic!("{e}"));
                n += 1;
            }
        }
        assert!(n >= 4, "{n} scenarios in {}", dir.display());
    }
}
