//! `probecal export --params PARAMS.json --urdf OUT.urdf [--yaml OUT.yaml]`:
//! the calibrated model for ROS users ([`crate::export`]). The errors are the
//! document `probecal identify --json` prints, read as `compensate --params`
//! reads it; the nominal model is `--model` (Table 5.1's probe model unless
//! told), with `--tool` replacing its TOOL translation.

use super::{CliError, Exit};
use super::compensate::read_errors;
use super::model::{Model, ModelArgs, bad_input};
use crate::export::urdf::{UrdfOptions, to_urdf};
use crate::export::yaml::ParamsDocument;
use crate::export::calibrated;
use anyhow::Context;
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The identified errors: the JSON `probecal identify --json` prints.
    #[arg(long, value_name = "FILE")]
    pub params: PathBuf,
    /// Write the calibrated PUMA 560 as a URDF here (metres, radians).
    #[arg(long, value_name = "FILE", required_unless_present = "yaml")]
    pub urdf: Option<PathBuf>,
    /// Write the errors and the calibrated parameters as YAML here.
    #[arg(long, value_name = "FILE")]
    pub yaml: Option<PathBuf>,
    /// The URDF's robot name.
    #[arg(long, default_value = "puma560_calibrated")]
    pub robot_name: String,
    #[command(flatten)]
    pub model: ModelArgs,
}

fn describe(model: Model) -> &'static str {
    match model {
        Model::Standard => "PUMA 560, standard D-H with the measuring-cube TOOL (thesis Table 4.1)",
        Model::ModifiedBase => "PUMA 560, modified D-H with base link 0 and BOFF (thesis Table 4.4)",
        Model::Probe => "PUMA 560, modified D-H with the probe TOOL (thesis Table 5.1)",
    }
}

/// How the YAML names the URDF: by file name when both are in one directory
/// (as `robot_calibration` does), else as given.
fn urdf_reference(urdf: &Path, yaml: &Path) -> String {
    let dir = |p: &Path| p.parent().map(Path::to_path_buf).unwrap_or_default();
    match urdf.file_name() {
        Some(name) if dir(urdf) == dir(yaml) => name.to_string_lossy().into_owned(),
        _ => urdf.display().to_string(),
    }
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    let errors = read_errors(&args.params)?;
    let robot = calibrated(&args.model.robot(), &errors).map_err(|e| bad_input(format!("bad parameter file {}", args.params.display()), e))?;
    let files = ModelFiles { params: &args.params, urdf: args.urdf.as_deref(), yaml: args.yaml.as_deref(), robot_name: &args.robot_name };
    files.write(&robot, &errors, describe(args.model.model))?;
    Ok(Exit::Success)
}

/// Where the calibrated model goes: the URDF and the YAML beside the parameter
/// document they were made from (`identify --json`'s, as `params.json`).
pub struct ModelFiles<'a> {
    pub params: &'a Path,
    pub urdf: Option<&'a Path>,
    pub yaml: Option<&'a Path>,
    pub robot_name: &'a str,
}

impl ModelFiles<'_> {
    /// Writes the calibrated `robot` (nominal `description` + `errors`) as
    /// a URDF and its parameters as YAML, where asked.
    pub fn write(&self, robot: &crate::kinematics::Robot, errors: &crate::kinematics::ParamVector, description: &str) -> anyhow::Result<()> {
        // The same file named twice would be overwritten by the other (the
        // parameters by their own URDF): refused before anything is written.
        let same = |a: &Path, b: &Path| a == b || matches!((std::fs::canonicalize(a), std::fs::canonicalize(b)), (Ok(x), Ok(y)) if x == y);
        let named = [("--params", Some(self.params)), ("--urdf", self.urdf), ("--yaml", self.yaml)];
        for (i, (flag_a, a)) in named.iter().enumerate() {
            for (flag_b, b) in &named[i + 1..] {
                if let (Some(a), Some(b)) = (a, b) {
                    if same(a, b) {
                        return Err(CliError::bad_input(anyhow::anyhow!("{flag_a} and {flag_b} name the same file, {}: each output needs its own", a.display())).into());
                    }
                }
            }
        }
        let source = format!("{} identified errors from {}", errors.set.len(), self.params.display());
        if let Some(path) = self.urdf {
            let options = UrdfOptions {
                name: self.robot_name.to_string(),
                comments: vec![format!("The calibrated {description}: nominal + the {source} (probecal {}).", env!("CARGO_PKG_VERSION"))],
                ..UrdfOptions::default()
            };
            crate::files::write_whole(path, to_urdf(robot, &options)).with_context(|| format!("cannot write {}", path.display()))?;
            note!("calibrated URDF: {} ({source})", path.display());
        }
        if let Some(path) = self.yaml {
            let mut doc = ParamsDocument::new(description, errors, robot);
            doc.params = Some(self.params.display().to_string());
            doc.urdf = self.urdf.map(|u| urdf_reference(u, path));
            crate::files::write_whole(path, doc.to_yaml()).with_context(|| format!("cannot write {}", path.display()))?;
            note!("calibrated parameters: {} ({source})", path.display());
        }
        Ok(())
    }
}

/// The description of the probe model `identify` and `run` calibrate.
pub fn probe_model_description() -> &'static str {
    describe(Model::Probe)
}
