//! `probecal check-listing FILE`: compares a VAL II location listing with the
//! probe model (thesis Table 5.1). Every `name` / `#name` pair was recorded at one
//! posture; the model's location for the pair's joints is compared with the
//! listed location, per pair and in summary (RMS and max, mm and degrees).
//! `--tool` sets the controller's TOOL translation; `--fit-tool` estimates it
//! from the listing by linear least squares and reports its uncertainty.

use super::model::{bad_input, parse_tool};
use super::{CliError, Exit};
use crate::kinematics::listing::{ListingCheck, ToolFit, Unpaired, check, fit_tool_translation};
use crate::kinematics::presets::puma560_probe;
use crate::kinematics::{Listing, Tool};
use serde::Serialize;
use std::io::Write as _;
use std::path::PathBuf;

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The listing: `name X Y Z O A T` and `#name J1 … J6` lines.
    pub file: PathBuf,
    /// The controller's TOOL translation in frame-6 axes (mm); Table 5.1's (5, 0, 302.34) if not given.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_tool, allow_hyphen_values = true)]
    pub tool: Option<Tool>,
    /// Estimate the TOOL translation from the listing and check against it.
    #[arg(long)]
    pub fit_tool: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// What `--json` prints.
#[derive(Debug, Serialize)]
struct Summary<'a> {
    file: String,
    pairs: usize,
    unpaired: &'a [Unpaired],
    /// The TOOL translation the discrepancies are computed with (mm).
    tool_mm: [f64; 3],
    fitted_tool: Option<&'a ToolFit>,
    #[serde(flatten)]
    check: &'a ListingCheck,
}

pub fn run(args: Args) -> anyhow::Result<Exit> {
    // Written through io::Write so that a closed pipe (`| head`) is an error the
    // report treats as success, not a panic.
    let mut out = std::io::stdout().lock();
    let path = args.file.display().to_string();
    let text = std::fs::read_to_string(&args.file).map_err(|e| bad_input(format!("cannot read listing {path}"), e))?;
    let listing = Listing::parse(&text).map_err(|e| bad_input(format!("bad listing {path}"), e))?;
    let pairing = listing.pairs();
    if pairing.pairs.is_empty() {
        let why = CliError::bad_input(anyhow::anyhow!("no location `name` has a precision point `#name` ({} entries)", listing.entries.len()))
            .with_hint("record each location both ways, e.g. HERE loc[1] and HERE #loc[1]");
        return Err(anyhow::Error::new(why).context(format!("nothing to check in listing {path}")));
    }
    let mut robot = puma560_probe();
    if let Some(t) = args.tool {
        robot = robot.with_tool(t);
    }
    let fit = if args.fit_tool {
        let fit = fit_tool_translation(&robot, &pairing.pairs).map_err(|e| bad_input(format!("cannot fit the TOOL to {path}"), e))?;
        robot = robot.with_tool(fit.tool());
        Some(fit)
    } else {
        None
    };
    let result = check(&robot, &pairing.pairs);
    let tool_mm = [robot.tool.x, robot.tool.y, robot.tool.z];
    if args.json {
        let summary = Summary { file: path, pairs: pairing.pairs.len(), unpaired: &pairing.unpaired, tool_mm, fitted_tool: fit.as_ref(), check: &result };
        writeln!(out, "{}", super::json_document("check-listing", &summary)?)?;
        return Ok(Exit::Success);
    }
    writeln!(out, "listing {path}: {} pairs, {} unpaired", pairing.pairs.len(), pairing.unpaired.len())?;
    for u in &pairing.unpaired {
        writeln!(out, "  unpaired: {} (line {}): {}", u.name, u.line, u.missing)?;
    }
    if let Some(f) = &fit {
        writeln!(
            out,
            "fitted TOOL: X = {:.4} ± {:.4}, Y = {:.4} ± {:.4}, Z = {:.4} ± {:.4} mm (1σ, {} pairs, residual RMS {:.4} mm)",
            f.translation_mm[0], f.std_mm[0], f.translation_mm[1], f.std_mm[1], f.translation_mm[2], f.std_mm[2], f.pairs, f.residual_rms_mm
        )?;
    }
    writeln!(out, "model: PUMA 560, Table 5.1, TOOL ({:.4}, {:.4}, {:.4}) mm", tool_mm[0], tool_mm[1], tool_mm[2])?;
    let width = result.per_pair.iter().map(|d| d.name.len()).max().unwrap_or(4).max(4);
    writeln!(out, "{:width$} {:>9} {:>9} {:>9} {:>9} {:>9}", "name", "dX mm", "dY mm", "dZ mm", "|dp| mm", "rot deg")?;
    for d in &result.per_pair {
        writeln!(out, "{:width$} {:>9.3} {:>9.3} {:>9.3} {:>9.3} {:>9.4}", d.name, d.dp_mm[0], d.dp_mm[1], d.dp_mm[2], d.position_mm, d.orientation_deg)?;
    }
    writeln!(
        out,
        "summary: position RMS {:.3} mm, max {:.3} mm ({}); orientation RMS {:.4}°, max {:.4}° ({})",
        result.position_rms_mm,
        result.position_max_mm,
        result.position_max_at,
        result.orientation_rms_deg,
        result.orientation_max_deg,
        result.orientation_max_at
    )?;
    Ok(Exit::Success)
}
