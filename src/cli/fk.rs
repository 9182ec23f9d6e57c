//! `probecal fk J1 … J6`: the location of the TOOL for one set of joint readings,
//! in the controller's units (joints in degrees in; X Y Z in mm and O A T in
//! degrees out, at the controller's print resolution).

use super::Exit;
use super::model::{ModelArgs, bad_input, finite};
use crate::kinematics::Location;
use crate::kinematics::val2::joints_from_deg;
use std::io::Write as _;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Joint readings J1 … J6 (degrees).
    #[arg(num_args = 6, value_names = ["J1", "J2", "J3", "J4", "J5", "J6"], allow_negative_numbers = true, required = true)]
    pub joints: Vec<f64>,
    #[command(flatten)]
    pub model: ModelArgs,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    // Written through io::Write so that a closed pipe (`| head`) is an error the
    // report treats as success, not a panic.
    let mut out = std::io::stdout().lock();
    let deg = finite(&args.joints, ["J1", "J2", "J3", "J4", "J5", "J6"]).map_err(|e| bad_input("bad joint readings", e))?;
    let robot = args.model.robot();
    let location = Location::from_pose(&robot.fk(&joints_from_deg(&deg)));
    writeln!(out, "{}", location_table(&location))?;
    Ok(Exit::Success)
}

/// A header and the values, like the controller's `WHERE`.
pub fn location_table(l: &Location) -> String {
    let values: Vec<String> = l.to_string().split(' ').map(|v| format!("{v:>10}")).collect();
    let header: Vec<String> = ["X", "Y", "Z", "O", "A", "T"].iter().map(|h| format!("{h:>10}")).collect();
    format!("{}\n{}", header.join(""), values.join(""))
}
