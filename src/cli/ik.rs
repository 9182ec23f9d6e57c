//! `probecal ik X Y Z O A T`: the joint readings that put the TOOL at one location,
//! in the controller's units, by the closed-form PUMA inverse (thesis Appendix 2)
//! in one configuration (`--config`, RIGHT,ABOVE,DOWN by default), in all eight
//! (`--all`), or nearest a given posture (`--near`), within the PUMA 560's joint
//! limits.

use super::Exit;
use super::model::{ModelArgs, bad_input, finite, parse_numbers};
use crate::kinematics::val2::{joints_from_deg, normalize_deg};
use crate::kinematics::{Configuration, JointLimits, JointsDeg, Location, inverse, inverse_all, inverse_nearest};
use anyhow::Context;
use std::io::Write as _;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The location: X Y Z (mm) O A T (degrees).
    #[arg(num_args = 6, value_names = ["X", "Y", "Z", "O", "A", "T"], allow_negative_numbers = true, required = true)]
    pub location: Vec<f64>,
    /// The configuration: one each of RIGHT|LEFT, ABOVE|BELOW, DOWN|UP.
    #[arg(long, value_name = "ARM,ELBOW,WRIST", conflicts_with_all = ["all", "near"])]
    pub config: Option<Configuration>,
    /// Every configuration, each with its joints or why it has none.
    #[arg(long, conflicts_with = "near")]
    pub all: bool,
    /// The current joints (degrees): the solution nearest them, as a controller
    /// takes for a small step; also resolves J4 at a wrist singularity.
    #[arg(long, value_name = "J1,J2,J3,J4,J5,J6", value_parser = parse_joints, allow_hyphen_values = true)]
    pub near: Option<[f64; 6]>,
    #[command(flatten)]
    pub model: ModelArgs,
}

fn parse_joints(s: &str) -> Result<[f64; 6], String> {
    parse_numbers::<6>(s, ["J1", "J2", "J3", "J4", "J5", "J6"])
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    // Written through io::Write so that a closed pipe (`| head`) is an error the
    // report treats as success, not a panic.
    let mut out = std::io::stdout().lock();
    let v = finite(&args.location, ["X", "Y", "Z", "O", "A", "T"]).map_err(|e| bad_input("bad location", e))?;
    let location = Location::new(v[0], v[1], v[2], normalize_deg(v[3]), v[4], normalize_deg(v[5]));
    let robot = args.model.robot();
    let target = location.to_pose();
    let limits = JointLimits::PUMA560;
    if args.all {
        let mut any = false;
        for (config, result) in inverse_all(&robot, &target, &limits) {
            match result {
                Ok(q) => {
                    any = true;
                    writeln!(out, "{:<18} {}", config.to_string(), JointsDeg::from_rad(&q))?;
                }
                Err(e) => writeln!(out, "{:<18} no solution: {e}", config.to_string())?,
            }
        }
        return Ok(if any { Exit::Success } else { Exit::Failure });
    }
    let (label, q) = match args.near {
        Some(near) => {
            let q = inverse_nearest(&robot, &target, &joints_from_deg(&near), &limits).with_context(|| format!("no solution near {}", JointsDeg(near)))?;
            ("nearest".to_string(), q)
        }
        None => {
            let config = args.config.unwrap_or(Configuration::READY);
            (config.to_string(), inverse(&robot, &target, config, &limits).with_context(|| format!("no solution in configuration {config}"))?)
        }
    };
    let header: Vec<String> = ["J1", "J2", "J3", "J4", "J5", "J6"].iter().map(|h| format!("{h:>10}")).collect();
    let values: Vec<String> = JointsDeg::from_rad(&q).to_string().split(' ').map(|v| format!("{v:>10}")).collect();
    writeln!(out, "{label}\n{}\n{}", header.join(""), values.join(""))?;
    Ok(Exit::Success)
}
