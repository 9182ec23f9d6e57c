//! Arguments shared by the kinematics commands: which PUMA 560 model of the
//! thesis, and the controller's TOOL translation.

use crate::kinematics::presets::{puma560_modified_with_base, puma560_probe, puma560_standard};
use crate::kinematics::{Robot, Tool};

/// The thesis's PUMA 560 models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Model {
    /// Table 4.1: standard D-H, TOOL (0, 0, 55).
    Standard,
    /// Table 4.4: modified D-H with base link 0 and BOFF (world frame is not D-H frame 0).
    ModifiedBase,
    /// Table 5.1: modified D-H with the probe TOOL (5, 0, 302.34).
    Probe,
}

#[derive(Debug, Clone, clap::Args)]
pub struct ModelArgs {
    /// The PUMA 560 model.
    #[arg(long, value_enum, default_value_t = Model::Probe)]
    pub model: Model,
    /// The controller's TOOL translation in frame-6 axes (mm), replacing the model's tool.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_tool, allow_hyphen_values = true)]
    pub tool: Option<Tool>,
}

impl ModelArgs {
    pub fn robot(&self) -> Robot {
        let robot = match self.model {
            Model::Standard => puma560_standard(),
            Model::ModifiedBase => puma560_modified_with_base(),
            Model::Probe => puma560_probe(),
        };
        match self.tool {
            Some(t) => robot.with_tool(t),
            None => robot,
        }
    }
}

/// Parses `X,Y,Z` (mm) into a pure translation tool.
pub fn parse_tool(s: &str) -> Result<Tool, String> {
    let [x, y, z] = parse_numbers::<3>(s, ["X", "Y", "Z"])?;
    // No tool the arm carries reaches beyond a listing's plausible range.
    let limit = crate::kinematics::listing::PLAUSIBLE.cartesian_mm;
    if let Some((name, v)) = ["X", "Y", "Z"].into_iter().zip([x, y, z]).find(|(_, v)| v.abs() > limit) {
        return Err(format!("{name} is {}, beyond the ±{limit} mm a tool offset can be", crate::kinematics::listing::echo_number(v)));
    }
    Ok(Tool::offset(x, y, z))
}

/// Parses `N` comma-separated finite numbers, naming the one that is wrong.
pub fn parse_numbers<const N: usize>(s: &str, names: [&str; N]) -> Result<[f64; N], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != N {
        return Err(format!("expected {N} comma-separated numbers ({}), got {}", names.join(","), parts.len()));
    }
    let mut out = [0.0; N];
    for (i, p) in parts.iter().enumerate() {
        out[i] = p.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| format!("{} is {p:?}, not a number", names[i]))?;
    }
    Ok(out)
}

/// A bad-input error (exit 2) under a heading that says what was being read. The
/// heading is a context of its own so that the report prints the heading, then the
/// cause, each once.
pub fn bad_input(heading: impl std::fmt::Display + Send + Sync + 'static, error: impl Into<anyhow::Error>) -> anyhow::Error {
    anyhow::Error::new(super::CliError::bad_input(error)).context(heading)
}

/// Rejects NaN and infinities in positional numbers (clap parses them as f64).
pub fn finite<const N: usize>(values: &[f64], names: [&str; N]) -> anyhow::Result<[f64; N]> {
    let mut out = [0.0; N];
    for (i, v) in values.iter().enumerate().take(N) {
        if !v.is_finite() {
            anyhow::bail!("{} is {v}, not a finite number", names[i]);
        }
        out[i] = *v;
    }
    Ok(out)
}
