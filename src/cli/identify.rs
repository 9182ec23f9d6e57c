//! `probecal identify LOG`: identify the kinematic errors from a touch log,
//! predict the 3-D accuracy near the plates and in the touches' box
//! ([`crate::identify::predict`]), judge the prediction against `--pass-mm`
//! with the held-out touches as its consistency check, and with `--report DIR`
//! write the calibration report ([`crate::report`]).

use std::io::Write;
use super::{CliError, Exit};
use crate::agent::plan::Plan;
use crate::identify::holdout::HeldOut;
use crate::identify::planes::split_holdout;
use crate::identify::table::{self, Stats};
use crate::identify::{Estimator, IdentifyError, PlaneModel, PlaneOptions, Prior, PriorWidths, SolveOptions, Solver, identify_touches};
use crate::kinematics::presets::puma560_probe;
use crate::kinematics::{ParamId, ParamSet};
use crate::report::{CalibrationReport, Inputs, SessionRecord};
use crate::identify::predict::{PredictedAccuracy, predict};
use crate::study::volumetric::{Truth, VolumetricAccuracy, volumes};
use crate::touch::log::read_log;
use anyhow::Context;
use clap::Args;
use std::path::{Path, PathBuf};

#[derive(Debug, Args)]
pub struct IdentifyArgs {
    /// The touch log (JSON Lines, written by the agent or `probecal simulate --write-log`).
    pub log: PathBuf,
    #[command(flatten)]
    pub solve: SolveArgs,
    /// Parameters to identify, comma-separated (default: the thesis's 23, §5.5).
    #[arg(long)]
    pub params: Option<String>,
    /// Parameters to hold at nominal, comma-separated.
    #[arg(long)]
    pub fix: Option<String>,
    /// Fraction of each plane's touches (the last ones) held out for testing.
    #[arg(long, default_value_t = 1.0 / 3.0)]
    pub holdout: f64,
    /// Outer iterations at most (the thesis uses 3).
    #[arg(long, default_value_t = 20)]
    pub iterations: usize,
    /// RNN with sigmoid neurons saturating at ±V (Eq. 4.7–4.8, scaled units),
    /// integrated numerically, instead of the exact linear network.
    #[arg(long, value_name = "V")]
    pub sigmoid: Option<f64>,
    /// Identify from the touches before a damaged line instead of refusing.
    #[arg(long)]
    pub keep_partial: bool,
    /// Write the calibration report (report.html and its figures as PNG) into
    /// this directory.
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    /// Write the calibrated model into this directory: params.json (the
    /// document --json prints, which `compensate --params` and `export`
    /// read), calibrated.urdf and calibrated.yaml (for ROS users, as
    /// `probecal export` writes them).
    #[arg(long, value_name = "DIR")]
    pub write_model: Option<PathBuf>,
}

/// The default pass threshold on the predicted RMS 3-D accuracy near the
/// plates, mm: twice the PUMA 560's repeatability (see `--pass-mm`).
pub const DEFAULT_PASS_MM: f64 = 0.2;

/// The identification flags `identify` and `run` share.
#[derive(Debug, Clone, Args)]
pub struct SolveArgs {
    /// Solver: rnn (Hopfield network), svd (least squares) or lm (Levenberg–Marquardt).
    #[arg(long, default_value = "rnn")]
    pub solver: Solver,
    /// Error model: difference (thesis Eq. 5.2–5.12 per declared plane kind), general
    /// (Eq. 5.2–5.9 for every plane), fit (per-touch plane fit), fit-general.
    #[arg(long, default_value = "fit")]
    pub model: PlaneModel,
    /// Print the result as JSON (the numbers the report shows).
    #[arg(long)]
    pub json: bool,
    /// Pass threshold on the predicted 3-D accuracy near the plates after
    /// calibration (RMS, after locating the base), mm. The held-out touches'
    /// deviation from their plates is its consistency check: the run also fails
    /// if they got worse or lie far above the noise. Exit code 4 when not
    /// passed (or the solver did not converge, or no prediction can be made).
    /// The default, 0.2 mm, is twice the PUMA 560's ±0.1 mm repeatability: the
    /// level the thesis reaches after calibration (0.19–0.26 mm mean held-out
    /// deviation in Table 5.7, 0.19 mm mean 3-D error measured by CMM in §4.5) and the most a
    /// model can promise for a robot that does not return to the same point
    /// closer than 0.1 mm.
    #[arg(long, default_value_t = DEFAULT_PASS_MM, value_name = "MM")]
    pub pass_mm: f64,
    /// The robot's repeatability the accuracy is compared with, mm (the PUMA
    /// 560's specified ±0.1 mm; thesis §2.1: 0.1–1 mm for PUMA robots).
    #[arg(long, default_value_t = 0.1, value_name = "MM")]
    pub repeatability_mm: f64,
    /// The prior's standard deviation of every length error, mm: the
    /// identifier estimates under it (MAP), so what the touches cannot carry
    /// stays near nominal.
    #[arg(long, default_value_t = 1.0, value_name = "MM")]
    pub prior_mm: f64,
    /// The prior's standard deviation of every angle error, degrees (default
    /// 0.01 rad).
    #[arg(long, default_value_t = 0.01f64.to_degrees(), value_name = "DEG")]
    pub prior_deg: f64,
    /// The rule that keeps the estimate out of what the data cannot carry:
    /// map (MAP under the prior, recommended) or truncated-svd (its comparator).
    #[arg(long, default_value = "map")]
    pub estimator: Estimator,
    /// Where the prior's widths come from: given (--prior-mm and --prior-deg
    /// as they are), evidence (one width for the lengths and one for the
    /// angles, estimated from the touches with the noise by type-II maximum
    /// likelihood, starting from the given ones; recommended) or ard (one
    /// width per parameter, likewise; over-confident on the default plan).
    #[arg(long, default_value = "evidence", value_name = "RULE")]
    pub prior_widths: PriorWidths,
}

/// The narrowest prior width `--prior-mm` and `--prior-deg` take: a prior
/// narrower than a micrometre (a microdegree) holds every parameter at nominal,
/// whatever the touches say, and is a typing error rather than a belief.
const NARROWEST_PRIOR: f64 = 1e-6;

impl SolveArgs {
    /// Refuses values no identification can use, naming the flag: `run` calls
    /// it before the arm moves, so that a typing error does not cost a
    /// collection.
    // `!(v > 0.0)` also refuses NaN.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    pub fn check(&self) -> anyhow::Result<()> {
        for (flag, v, unit) in [("--pass-mm", self.pass_mm, "mm"), ("--repeatability-mm", self.repeatability_mm, "mm"), ("--prior-mm", self.prior_mm, "mm"), ("--prior-deg", self.prior_deg, "degrees")] {
            if !(v > 0.0) || !v.is_finite() {
                anyhow::bail!("{flag} must be a positive number of {unit}, got {v}");
            }
        }
        for (flag, v, unit) in [("--prior-mm", self.prior_mm, "mm"), ("--prior-deg", self.prior_deg, "degrees")] {
            if v < NARROWEST_PRIOR {
                anyhow::bail!("{flag} must be at least {NARROWEST_PRIOR} {unit} (a narrower prior holds every parameter at nominal), got {v}");
            }
        }
        Ok(())
    }
}

// `!(v > 0.0)` also refuses NaN.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn run(args: IdentifyArgs) -> anyhow::Result<Exit> {
    let mut results = super::results();
    let log = read_log::<Plan>(&args.log).map_err(CliError::bad_input)?;
    // Said once, as a note: the log line at the default level would say it
    // again with a timestamp.
    for w in &log.warnings {
        tracing::debug!("{w}");
        note!("warning: {w}");
    }
    if let Some(d) = &log.damaged {
        let msg = format!("{}: line {} is damaged ({}); {} touches before it", args.log.display(), d.line, d.message, log.touches.len());
        if !args.keep_partial {
            return Err(CliError::bad_input(anyhow::anyhow!(msg)).with_hint("repair the line, or pass --keep-partial to identify from the touches before it").into());
        }
        note!("warning: {msg}");
    }
    let mut set = match &args.params {
        Some(list) => ParamSet::parse_list(list).map_err(CliError::bad_input).context("--params")?,
        None => ParamSet::probe_position(),
    };
    if let Some(list) = &args.fix {
        let fixed: Vec<ParamId> = ParamSet::parse_list(list).map_err(CliError::bad_input).context("--fix")?.iter().collect();
        set = set.without(&fixed);
    }
    args.solve.check().map_err(CliError::bad_input)?;
    if !(0.0..0.9).contains(&args.holdout) {
        return Err(CliError::bad_input(anyhow::anyhow!("--holdout must be in [0, 0.9), got {}", args.holdout)).into());
    }
    let nominal = puma560_probe();
    let mut all = log.touch_set();
    // A log that stopped before a reference's faces were touched is still a
    // log of valid touches: identify the planes it has.
    for why in all.without_untouched_references() {
        note!("warning: {why}");
    }
    let (cal, test) = split_holdout(&all, args.holdout);
    let planes = PlaneOptions { model: args.solve.model, ball_radius_mm: log.header.ball_radius_mm };
    let mut opts = SolveOptions {
        reject_undetermined: true,
        trace_samples: 40,
        prior: Some(Prior { length_mm: args.solve.prior_mm, angle_rad: args.solve.prior_deg.to_radians() }),
        estimator: args.solve.estimator,
        prior_widths: args.solve.prior_widths,
        ..SolveOptions::default().with_solver(args.solve.solver).with_max_iterations(args.iterations)
    };
    if let Some(v) = args.sigmoid {
        if !(v > 0.0) {
            return Err(CliError::bad_input(anyhow::anyhow!("--sigmoid must be positive, got {v}")).into());
        }
        opts.rnn.sigmoid_saturation = Some(v);
    }
    let report = identify_touches(&nominal, &set, &cal, &planes, &opts).map_err(|e| {
        let hint = match &e {
            IdentifyError::TooFewTouches { .. } => Some("record more touches (spread over the planes), or lower --holdout"),
            IdentifyError::Undetermined { .. } => Some("hold a parameter of each combination at nominal with --fix"),
            _ => None,
        };
        let c = CliError::bad_input(e);
        match hint {
            Some(h) => c.with_hint(h),
            None => c,
        }
    })?;
    let identified = nominal.perturbed(&report.errors).expect("same set");
    let mut notes = Vec::new();
    let truth = Truth::of_log(&log, &nominal).unwrap_or_else(|why| {
        notes.push(why);
        None
    });
    let session = SessionRecord::read_beside(&args.log, log.touches.len()).unwrap_or_else(|why| {
        notes.push(why);
        None
    });
    for n in &notes {
        note!("warning: {n}");
    }
    // The identifier's held-out check and verdict, the study's truth: the
    // report only lays them out.
    let held_out = HeldOut::measure(&nominal, &identified, &cal, &test, args.solve.model);
    // An answer worse than nominal on its own held-out touches is judged by
    // the verdict alone (`identify::holdout`): NOT PASSED, saying what to add.
    // The predicted 3-D accuracy over the same volumes the truth is measured
    // over, drawn around the identified model's tips (there is no other
    // model outside simulation); it decides the verdict.
    let volume_seed = log.header.seed.unwrap_or(0);
    let predicted_accuracy: Vec<PredictedAccuracy> = match &report.covariance {
        Some(p) => volumes(&log, &identified, volume_seed)
            .iter()
            .filter_map(|v| {
                predict(&v.name, &identified, &report.errors.set, p, &v.configurations, volume_seed)
                    .map_err(|e| note!("warning: no predicted accuracy {}: {e}", v.name))
                    .ok()
            })
            .collect(),
        None => Vec::new(),
    };
    let verdict = held_out.verdict(report.was_successful(), args.solve.repeatability_mm, args.solve.pass_mm, &predicted_accuracy, report.noise_sigma_mm);
    let inputs = Inputs {
        log: &log,
        log_path: &args.log,
        held_out,
        verdict,
        predicted_accuracy,
        calibration_touches: cal.touches.len(),
        test_touches: test.touches.len(),
        volumetric: truth.as_ref().and_then(|t| VolumetricAccuracy::measure(t, &nominal, &identified, &log, volume_seed)),
        session: session.as_ref(),
        notes,
    };
    let summary = CalibrationReport::build(inputs, report);
    let report = &summary.report;
    // The calibration document --json prints and --write-model stores, built once.
    let document = if args.solve.json || args.write_model.is_some() { Some(super::json_document("calibration", &summary)?) } else { None };
    if let (true, Some(doc)) = (args.solve.json, &document) {
        writeln!(results, "{doc}")?;
    } else {
        writeln!(results, "{}", summary.collection.text())?;
        writeln!(results, "Identified kinematic errors (Table 5.6 layout); standard deviations in parentheses\n")?;
        let std = crate::kinematics::ParamVector::new(set.clone(), report.std_dev.iter().map(|(_, s)| *s).collect());
        write!(results, "{}", table::parameter_table(&report.errors, Some(("σ", &std))))?;
        writeln!(results)?;
        write!(results, "{}", table::diagnostics(report))?;
        writeln!(results)?;
        let rows: Vec<(String, Stats, Stats)> = summary.holdout.iter().map(|p| (p.plane.clone(), p.before, p.after)).collect();
        if rows.is_empty() {
            writeln!(results, "no touches held out (--holdout 0): no test accuracy")?;
        } else {
            write!(results, "{}", table::deviation_table(&format!("Deviation of {} held-out touches from the planes the {} calibration touches place (Table 5.7 layout)", test.touches.len(), cal.touches.len()), &rows))?;
        }
        if let Some(v) = &summary.volumetric {
            writeln!(results)?;
            write!(results, "{}", v.table())?;
        }
        writeln!(results, "\n{}", summary.verdict_text())?;
    }
    // The model first: a report that cannot be written (a full disk, a path
    // that is a file) must not cost the identified parameters.
    if let (Some(dir), Some(doc)) = (&args.write_model, &document) {
        write_model(dir, doc, &summary, &identified)?;
        if !summary.verdict.passed {
            note!("the model in {} did not pass: it is there to study, not to load into the controller", dir.display());
        }
    }
    if let Some(dir) = &args.report {
        let path = summary.write(dir).with_context(|| format!("writing the calibration report into {}", dir.display()))?;
        note!("calibration report: {}", path.display());
    }
    if !summary.verdict.passed {
        note!("not passed: {}", summary.verdict.statement);
    }
    Ok(if summary.verdict.passed { Exit::Success } else { Exit::NotPassed })
}

/// Writes `params.json` (the calibration document `document`),
/// `calibrated.urdf` and `calibrated.yaml` into `dir`.
fn write_model(dir: &Path, document: &str, summary: &CalibrationReport, identified: &crate::kinematics::Robot) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).map_err(CliError::bad_input).with_context(|| format!("creating {}", dir.display()))?;
    let params = dir.join("params.json");
    crate::files::write_whole(&params, format!("{document}\n")).with_context(|| format!("cannot write {}", params.display()))?;
    note!("identified parameters: {}", params.display());
    let files = super::export::ModelFiles {
        params: &params,
        urdf: Some(&dir.join("calibrated.urdf")),
        yaml: Some(&dir.join("calibrated.yaml")),
        robot_name: "puma560_calibrated",
    };
    files.write(identified, &summary.report.errors, super::export::probe_model_description())
}
