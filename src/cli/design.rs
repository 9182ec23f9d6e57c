//! `probecal design PLAN -o DESIGNED.toml`: choose the plan's touch locations
//! before the arm moves ([`crate::design`]), write them into a copy of the
//! plan, and print the 3-D accuracy they are predicted to give, beside the
//! plan's random draws'.

use super::{CliError, Exit};
use crate::agent::plan::Plan;
use crate::design::{Criterion, Design, DesignOptions, design, pilot_widths, taught_points, to_toml};
use crate::identify::Prior;
use crate::identify::predict::PredictedAccuracy;
use anyhow::Context;
use clap::{Args, ValueEnum};
use std::io::Write;
use std::path::PathBuf;

/// Candidate locations drawn on each plate unless `--candidates` says.
pub const DEFAULT_CANDIDATES: usize = 1500;
/// Roll about the probe axis either side of each start's unless `--roll-deg` says, degrees.
pub const DEFAULT_ROLL_DEG: f64 = 150.0;

#[derive(Debug, Clone, Copy, PartialEq, ValueEnum)]
pub enum CriterionArg {
    /// Both, keeping the one predicted better near the plates.
    Best,
    /// Maximise the determinant of the identification's information matrix.
    DOptimal,
    /// Minimise the predicted RMS 3-D error near the plates.
    Accuracy,
}

#[derive(Debug, Args)]
pub struct DesignArgs {
    /// The plan whose plates, starts and ranges the design works in.
    pub plan: PathBuf,
    /// The designed plan to write (TOML; never overwritten).
    #[arg(short, long)]
    pub out: PathBuf,
    /// The controller's taught precision points, where the plan's via points
    /// put the arm (a TOML file with a `[controller.precision_points]` table:
    /// a puma-mock scenario, or the same table written from the controller's
    /// listing). Default for the plans beside the realistic scenario: the
    /// scenario `run --sim` simulates, mocks/scenarios/realistic-two-arms.toml
    /// (the realistic set-up's clear points and the LEFT arm's in front of the
    /// x plate).
    #[arg(long, value_name = "FILE")]
    pub points: Option<PathBuf>,
    /// Touches in all (default: the plan's).
    #[arg(long)]
    pub touches: Option<usize>,
    /// Seed of the candidate draws (default: the plan's seed).
    #[arg(long)]
    pub seed: Option<u64>,
    /// The criterion the touches are chosen by.
    #[arg(long, value_enum, default_value_t = CriterionArg::Best)]
    pub criterion: CriterionArg,
    /// Candidate locations drawn on each plate.
    #[arg(long, default_value_t = DEFAULT_CANDIDATES)]
    pub candidates: usize,
    /// Roll about the probe axis, degrees either side of each start's.
    #[arg(long, default_value_t = DEFAULT_ROLL_DEG)]
    pub roll_deg: f64,
    /// Every joint at least this far inside the PUMA 560's limits over every
    /// motion of every touch's probe cycle, degrees (default: the margin the
    /// collection's preflight checks with).
    #[arg(long, default_value_t = crate::agent::preflight::LIMIT_MARGIN_DEG)]
    pub margin_deg: f64,
    /// The touch noise along the plate normal the prediction assumes, mm
    /// (default: the pilot's σ̂, or without one 0.011 mm, where the default
    /// simulated run's held-out touches lie from their planes).
    #[arg(long)]
    pub noise_mm: Option<f64>,
    /// A pilot log (a short collection on the same cell, e.g. `run --sim` of
    /// the random plan): the prior widths and the touch noise its
    /// identification estimates, as the run's will (`--prior-widths
    /// evidence`), are what the design chooses and predicts under. Without
    /// one: thesis Table 5.6's RMS, 0.444 mm and 0.0064 rad.
    #[arg(long, value_name = "LOG")]
    pub pilot: Option<PathBuf>,
    /// Prior widths given outright, mm and rad (both, instead of a pilot or
    /// Table 5.6's; `--prior-mm 1 --prior-rad 0.01` is the identifier's
    /// given prior).
    #[arg(long, requires = "prior_rad", conflicts_with = "pilot")]
    pub prior_mm: Option<f64>,
    /// The angle width with `--prior-mm`, rad.
    #[arg(long, requires = "prior_mm")]
    pub prior_rad: Option<f64>,
    /// Also predict the accuracy with each plate, each length reference
    /// (when there are several) and all of them left out (what each
    /// contributes to the fixture).
    #[arg(long)]
    pub advice: bool,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The command that designs the same plan again, for the designed plan's
/// header: every option that shapes the design and differs from its default
/// (a default is left out, so the header reads as it was typed; the default
/// `--points` is `run --sim`'s scenario, named by its path in the source
/// tree). `--advice` and `--json` change what is printed, not the plan.
fn reproducing_command(args: &DesignArgs, touches: usize, seed: u64) -> String {
    let mut c = format!("probecal design {} -o {} --touches {touches} --seed {seed}", args.plan.display(), args.out.display());
    if let Some(f) = &args.points {
        c.push_str(&format!(" --points {}", f.display()));
    }
    if args.criterion != CriterionArg::Best {
        c.push_str(&format!(" --criterion {}", args.criterion.to_possible_value().map_or_else(String::new, |v| v.get_name().to_string())));
    }
    if args.candidates != DEFAULT_CANDIDATES {
        c.push_str(&format!(" --candidates {}", args.candidates));
    }
    if args.roll_deg != DEFAULT_ROLL_DEG {
        c.push_str(&format!(" --roll-deg {}", args.roll_deg));
    }
    if args.margin_deg != crate::agent::preflight::LIMIT_MARGIN_DEG {
        c.push_str(&format!(" --margin-deg {}", args.margin_deg));
    }
    if let Some(v) = args.noise_mm {
        c.push_str(&format!(" --noise-mm {v}"));
    }
    if let Some(log) = &args.pilot {
        c.push_str(&format!(" --pilot {}", log.display()));
    }
    if let (Some(mm), Some(rad)) = (args.prior_mm, args.prior_rad) {
        c.push_str(&format!(" --prior-mm {mm} --prior-rad {rad}"));
    }
    c
}

fn fig(p: &[PredictedAccuracy]) -> String {
    p.iter().map(|a| format!("{} {:.3} mm", a.name, a.rms_mm)).collect::<Vec<_>>().join(", ")
}

pub fn run(args: DesignArgs) -> anyhow::Result<Exit> {
    let plan = Plan::load(&args.plan).map_err(CliError::bad_input)?;
    if args.out.exists() {
        return Err(CliError::bad_input(anyhow::anyhow!("{} exists; the design does not overwrite a plan", args.out.display())).with_hint("choose another -o").into());
    }
    for (name, v) in [("--roll-deg", Some(args.roll_deg)), ("--margin-deg", Some(args.margin_deg)), ("--noise-mm", args.noise_mm), ("--prior-mm", args.prior_mm), ("--prior-rad", args.prior_rad)] {
        let Some(v) = v else { continue };
        if !(v.is_finite() && v >= 0.0) || (matches!(name, "--noise-mm" | "--prior-mm" | "--prior-rad") && v == 0.0) {
            return Err(CliError::bad_input(anyhow::anyhow!("{name} must be a positive number, got {v}")).into());
        }
    }
    let touches = args.touches.unwrap_or(plan.total_touches() as usize);
    let mut opts = DesignOptions::new(touches, args.seed.unwrap_or(plan.seed));
    opts.candidates_per_plate = args.candidates;
    opts.roll_deg = args.roll_deg;
    opts.margin_deg = args.margin_deg;
    if let Some(log) = &args.pilot {
        let (prior, noise) = pilot_widths(log).map_err(CliError::bad_input)?;
        opts.prior = prior;
        opts.noise_mm = noise;
        opts.prior_source = format!("estimated from the pilot log {}", log.display());
    }
    if let (Some(length_mm), Some(angle_rad)) = (args.prior_mm, args.prior_rad) {
        opts.prior = Prior { length_mm, angle_rad };
        opts.prior_source = "given".to_string();
    }
    if let Some(v) = args.noise_mm {
        opts.noise_mm = v;
    }
    opts.criterion = match args.criterion {
        CriterionArg::Best => None,
        CriterionArg::DOptimal => Some(Criterion::DOptimal),
        CriterionArg::Accuracy => Some(Criterion::Accuracy),
    };
    let points_file = args.points.clone().or_else(|| plan.planes.iter().any(|p| p.via_point.is_some()).then(|| std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(super::run::DEFAULT_SIM_SCENARIO)));
    if let Some(f) = &points_file {
        opts.points = taught_points(f).map_err(CliError::bad_input)?;
        for plane in &plan.planes {
            if let Some(p) = plane.via_point.as_ref().filter(|p| !opts.points.contains_key(*p)) {
                return Err(CliError::bad_input(anyhow::anyhow!("plate {:?} is reached through #{p}, which {} does not list", plane.name, f.display())).with_hint("pass --points with the controller's precision points").into());
            }
        }
    }
    let started = std::time::Instant::now();
    let d: Design = design(&plan, &opts).map_err(CliError::bad_input)?;
    let seconds = started.elapsed().as_secs_f64();
    let command = reproducing_command(&args, touches, opts.seed);
    let text = to_toml(&d, &command, seconds).map_err(CliError::bad_input)?;
    crate::files::write_whole(&args.out, text).map_err(CliError::bad_input).with_context(|| format!("writing {}", args.out.display()))?;
    let mut advice = Vec::new();
    if args.advice {
        let single = Some(d.kept);
        for plane in &plan.planes {
            let o = DesignOptions { leave_out: vec![plane.name.clone()], criterion: single, ..opts.clone() };
            advice.push((format!("without plate {:?}", plane.name), design(&plan, &o).map(|x| x.kept_choice().predicted.clone()).map_err(|e| e.to_string())));
        }
        // Each reference left out on its own (the 25 mm step against a
        // 300 mm riser: what each length buys), when there is more than one.
        if plan.references.len() > 1 {
            let o = DesignOptions { criterion: single, ..opts.clone() };
            for (k, r) in plan.references.iter().enumerate() {
                let mut without = plan.clone();
                without.references.remove(k);
                let what = format!("without the reference {} – {} ({} mm)", r.planes[0], r.planes[1], r.separation_mm);
                advice.push((what, design(&without, &o).map(|x| x.kept_choice().predicted.clone()).map_err(|e| e.to_string())));
            }
        }
        if !plan.references.is_empty() {
            let o = DesignOptions { without_references: true, criterion: single, ..opts.clone() };
            advice.push(("without the length references".to_string(), design(&plan, &o).map(|x| x.kept_choice().predicted.clone()).map_err(|e| e.to_string())));
        }
    }
    // Through a locked stdout, so that a reader that closes early (`| head`)
    // ends the command quietly instead of panicking in `println!`.
    let mut out = std::io::stdout().lock();
    if args.json {
        let doc = serde_json::json!({
            "schema_version": 1,
            "document": "design",
            "plan": d.plan.name,
            "out": args.out,
            "seconds": seconds,
            "design": d,
            "advice": advice.iter().map(|(what, r)| match r {
                Ok(p) => serde_json::json!({"what": what, "predicted_accuracy": p}),
                Err(e) => serde_json::json!({"what": what, "error": e}),
            }).collect::<Vec<_>>(),
        });
        writeln!(out, "{}", serde_json::to_string_pretty(&doc)?)?;
    } else {
        writeln!(out, "designed {} touches on {} plates in {seconds:.1} s ({} candidates kept: {:?}), written to {}", touches, d.plan.planes.len(), d.candidates.iter().sum::<usize>(), d.candidates, args.out.display())?;
        writeln!(out, "predicted rigid-aligned RMS 3-D error after calibration (prior widths {:.3} mm / {:.4} rad, touch noise {:.4} mm: {}):", d.prior.length_mm, d.prior.angle_rad, d.noise_mm, d.prior_source)?;
        for c in &d.choices {
            writeln!(out, "  {:<10} {}  touches a plate {:?}{}", c.criterion.name(), fig(&c.predicted), c.per_plate, if c.criterion == d.kept { "  <- kept" } else { "" })?;
            if c.refused > 0 {
                writeln!(out, "             {} chosen touches whose probe cycle, made in order, the controller would refuse were replaced ({} rounds)", c.refused, c.rounds)?;
            }
        }
        writeln!(out, "  {:<10} {}  (the plan's random draws)", "random", fig(&d.random_predicted))?;
        for (what, r) in &advice {
            match r {
                Ok(p) => writeln!(out, "  {what}: {}", fig(p))?,
                Err(e) => writeln!(out, "  {what}: no design ({e})")?,
            }
        }
    }
    Ok(Exit::Success)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        design: DesignArgs,
    }

    fn parse(line: &str) -> DesignArgs {
        Cli::try_parse_from(line.split_whitespace().skip(1)).unwrap_or_else(|e| panic!("{line}: {e}")).design
    }

    /// The header's command names every option that shaped the design (a
    /// designed plan made with `--candidates 3000` said nothing of it, so it
    /// did not design the same plan again), and reads back as itself.
    #[test]
    fn the_header_command_designs_the_same_plan_again() {
        let typed = "probecal design P.toml -o D.toml --touches 220 --seed 11 --candidates 3000 --criterion accuracy --roll-deg 90 --margin-deg 2 --noise-mm 0.02 --points S.toml --advice";
        let args = parse(typed);
        let c = reproducing_command(&args, 220, 11);
        for part in ["--touches 220", "--seed 11", "--candidates 3000", "--criterion accuracy", "--roll-deg 90", "--margin-deg 2", "--noise-mm 0.02", "--points S.toml"] {
            assert!(c.contains(part), "{part} missing from {c}");
        }
        assert!(!c.contains("--advice"), "{c}: advice shapes the printout, not the plan");
        assert_eq!(reproducing_command(&parse(&c), 220, 11), c, "the header's command read back");
        let plain = reproducing_command(&parse("probecal design P.toml -o D.toml"), 220, 11);
        assert_eq!(plain, "probecal design P.toml -o D.toml --touches 220 --seed 11", "defaults are left out");
    }
}
