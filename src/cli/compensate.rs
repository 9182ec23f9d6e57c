//! `probecal compensate --params FILE LISTING`: the identified errors reach the
//! shop floor (thesis §7.3). Each target of a VAL II listing — a transformation
//! `name X Y Z O A T`, or a precision point `#name J1 … J6` standing for the pose
//! the nominal model gives it — gets its nominal joints (the closed form of
//! Appendix 2: nearest the listed `#name` when there is one, else in `--config`),
//! then the RNN compensator (Eq. 7.13–7.21) finds the joints that put the
//! *calibrated* robot (nominal + the identified errors) on the target. The
//! result is a listing of precision points `#name J1 … J6` the controller can
//! load, with a table of the expected error per point before and after.
//!
//! Targets that cannot be reached, whose correction exceeds
//! `--max-correction-deg` (a singularity), or whose compensated joints leave the
//! PUMA 560's limits are reported by name and left out of the listing; the exit
//! code is then 4.
//!
//! With `--json` the table is replaced by one JSON document ([`Document`]): per
//! target its nominal and compensated joints and the expected error before and
//! after, or why it was refused, and a summary. The table and the document are
//! printed from the same [`TargetReport`]s, so they say the same numbers. The
//! document goes to standard output; the listing to `--output`, or, without it,
//! into the document's `compensated_listing`.

use super::model::{ModelArgs, bad_input};
use super::{CliError, Exit};
use crate::compensate::{CompensationReport, Residual, RnnCompOptions, Stop, THESIS_WINDOW_S, Task, Termination, rnn};
use crate::kinematics::listing::{Entry, Value};
use crate::kinematics::val2::normalize_rad;
use crate::kinematics::{Configuration, JointLimits, Joints, JointsDeg, Listing, ParamId, ParamSet, ParamVector, inverse, inverse_nearest};
use anyhow::Context;
use serde::Serialize;
use std::collections::HashMap;
use std::io::Write as _;
use std::path::{Path, PathBuf};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// The identified errors: the JSON `probecal identify --json` prints (an
    /// object whose "errors" maps parameter names to values, mm and rad).
    #[arg(long, value_name = "FILE")]
    pub params: PathBuf,
    /// The targets: a VAL II location listing.
    pub listing: PathBuf,
    /// Write the compensated listing here (default: standard output, with the
    /// table on standard error).
    #[arg(short, long, value_name = "FILE")]
    pub output: Option<PathBuf>,
    /// Refuse a target whose largest joint correction exceeds this (degrees).
    #[arg(long, default_value_t = 5.0, value_name = "DEG")]
    pub max_correction_deg: f64,
    /// Configuration for transformations without a precision point of the same name.
    #[arg(long, value_name = "ARM,ELBOW,WRIST", default_value = "RIGHT,ABOVE,DOWN")]
    pub config: Configuration,
    /// RNN regulation λ (Eq. 7.13, cm and rad).
    #[arg(long, default_value_t = 0.0)]
    pub lambda: f64,
    /// RNN learning rate μ (Eq. 7.17), over the thesis window of 10⁻⁴ s.
    #[arg(long, default_value_t = 1e6)]
    pub mu: f64,
    /// RNN iterations at most.
    #[arg(long, default_value_t = 3)]
    pub iterations: usize,
    /// Print one JSON document (targets, errors, refusals, summary) instead of the table.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub model: ModelArgs,
}

/// The largest kinematic error a parameter file may hold: 100 mm for a length,
/// 0.5 rad (29°) for an angle. A PUMA 560's errors are millimetres and tenths
/// of a degree (thesis Table 5.6: at most 2 mm and 0.02 rad; the identifier's
/// prior is 1 mm and 0.01 rad); a value beyond these is another robot, or a
/// slip of units (degrees where radians belong: θ2 = 30), not an error to
/// compensate or export.
pub const PLAUSIBLE_ERROR: (f64, f64) = (100.0, 0.5);

/// Reads `{"errors": {name: value}}`.
pub fn read_errors(path: &Path) -> anyhow::Result<ParamVector> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| bad_input(format!("cannot read parameter file {shown}"), e))?;
    let json: serde_json::Value = serde_json::from_str(&text).map_err(|e| bad_input(format!("bad parameter file {shown}"), anyhow::anyhow!("line {}, column {}: {e}", e.line(), e.column())))?;
    let Some(errors) = json.get("errors").and_then(|v| v.as_object()) else {
        return Err(bad_input(format!("bad parameter file {shown}"), anyhow::anyhow!("no \"errors\" object (expected the output of `probecal identify --json`)")));
    };
    if errors.is_empty() {
        return Err(bad_input(format!("bad parameter file {shown}"), anyhow::anyhow!("its \"errors\" object is empty: no identified error to apply (expected the output of `probecal identify --json`)")));
    }
    let mut ids = Vec::new();
    let mut values = Vec::new();
    for (name, v) in errors {
        let id: ParamId = name.parse().map_err(|e| bad_input(format!("bad parameter file {shown}"), e))?;
        let value = v
            .as_f64()
            .filter(|x| x.is_finite())
            .ok_or_else(|| bad_input(format!("bad parameter file {shown}"), anyhow::anyhow!("errors.{name} is {v}, not a number")))?;
        let (limit, unit) = if id.is_length() { (PLAUSIBLE_ERROR.0, "mm") } else { (PLAUSIBLE_ERROR.1, "rad") };
        if value.abs() > limit {
            return Err(bad_input(format!("bad parameter file {shown}"), anyhow::anyhow!("errors.{name} is {} {unit}, beyond the ±{limit} {unit} a kinematic error can be (is it in the wrong unit? angles are in radians)", crate::kinematics::listing::echo_number(value))));
        }
        ids.push(id);
        values.push(value);
    }
    Ok(ParamVector::new(ParamSet::new(ids), values))
}

/// A pose error in the units the table prints: mm and degrees.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PoseErrorDeg {
    pub position_mm: f64,
    pub orientation_deg: f64,
}

impl From<Residual> for PoseErrorDeg {
    fn from(r: Residual) -> Self {
        PoseErrorDeg { position_mm: r.position_mm, orientation_deg: r.orientation_rad.to_degrees() }
    }
}

/// What became of one target: a row of the table and an entry of the JSON.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TargetReport {
    pub name: String,
    /// The listing line of the target.
    pub line: usize,
    /// The nominal inverse solution (degrees), when there is one.
    pub nominal_joints_deg: Option<[f64; 6]>,
    #[serde(flatten)]
    pub outcome: Outcome,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum Outcome {
    Compensated {
        /// The joints written to the listing (degrees, wrapped to ±180°).
        compensated_joints_deg: [f64; 6],
        /// Expected error of the calibrated model at the nominal joints.
        before: PoseErrorDeg,
        /// And at the compensated joints.
        after: PoseErrorDeg,
        max_correction_deg: f64,
        iterations: usize,
        termination: Termination,
    },
    Refused {
        reason: String,
    },
}

/// The totals of a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    pub targets: usize,
    pub compensated: usize,
    /// Names of the refused targets, in listing order.
    pub refused: Vec<String>,
    /// The largest expected errors after compensation over the compensated targets.
    pub max_after_position_mm: f64,
    pub max_after_orientation_deg: f64,
}

/// `--json`'s document.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Document {
    pub listing: String,
    pub params: String,
    pub targets: Vec<TargetReport>,
    pub summary: Summary,
    /// The compensated listing, when it is not written to `--output`.
    pub compensated_listing: Option<String>,
}

impl TargetReport {
    fn new(name: &str, line: usize, q_nominal: Option<&Joints>, outcome: Result<CompensationReport, String>) -> Self {
        let outcome = match outcome {
            Ok(rep) => Outcome::Compensated {
                compensated_joints_deg: JointsDeg::from_rad(&rep.joints.map(normalize_rad)).0,
                before: rep.initial().into(),
                after: rep.residual().into(),
                max_correction_deg: rep.max_correction().to_degrees(),
                iterations: rep.iterations,
                termination: rep.termination,
            },
            Err(reason) => Outcome::Refused { reason },
        };
        TargetReport { name: name.to_string(), line, nominal_joints_deg: q_nominal.map(|q| JointsDeg::from_rad(q).0), outcome }
    }
}

pub fn summary(rows: &[TargetReport]) -> Summary {
    let mut s = Summary { targets: rows.len(), compensated: 0, refused: Vec::new(), max_after_position_mm: 0.0, max_after_orientation_deg: 0.0 };
    for r in rows {
        match &r.outcome {
            Outcome::Compensated { after, .. } => {
                s.compensated += 1;
                s.max_after_position_mm = s.max_after_position_mm.max(after.position_mm);
                s.max_after_orientation_deg = s.max_after_orientation_deg.max(after.orientation_deg);
            }
            Outcome::Refused { .. } => s.refused.push(r.name.clone()),
        }
    }
    s
}

// `!(v > 0.0)` also refuses NaN.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
pub fn run(args: Args) -> anyhow::Result<Exit> {
    let mut results = super::results();
    if !(args.max_correction_deg > 0.0) {
        return Err(CliError::bad_input(anyhow::anyhow!("--max-correction-deg must be positive, got {}", args.max_correction_deg)).into());
    }
    if !(args.mu > 0.0 && args.mu.is_finite()) || !(args.lambda >= 0.0 && args.lambda.is_finite()) {
        return Err(CliError::bad_input(anyhow::anyhow!("--mu must be a positive number and --lambda a non-negative one, got --mu {} --lambda {}", args.mu, args.lambda)).into());
    }
    if args.iterations == 0 {
        return Err(CliError::bad_input(anyhow::anyhow!("--iterations must be at least 1: with none, no target is compensated")).into());
    }
    let errors = read_errors(&args.params)?;
    let nominal = args.model.robot();
    let calibrated = nominal
        .perturbed(&errors)
        .ok_or_else(|| bad_input(format!("bad parameter file {}", args.params.display()), anyhow::anyhow!("it names link-0 parameters, which this model has not")))?;
    let shown = args.listing.display().to_string();
    let text = std::fs::read_to_string(&args.listing).map_err(|e| bad_input(format!("cannot read listing {shown}"), e))?;
    let listing = Listing::parse(&text).map_err(|e| bad_input(format!("bad listing {shown}"), e))?;
    if listing.entries.is_empty() {
        return Err(bad_input(format!("bad listing {shown}"), anyhow::anyhow!("no locations")));
    }
    let joints_of: HashMap<&str, &Entry> = listing.entries.iter().filter(|e| matches!(e.value, Value::PrecisionPoint(_))).map(|e| (e.name.as_str(), e)).collect();
    let has_location: std::collections::HashSet<&str> = listing.entries.iter().filter(|e| matches!(e.value, Value::Transformation(_))).map(|e| e.name.as_str()).collect();
    let opts = RnnCompOptions { lambda: [args.lambda; 6], mu: [args.mu; 6], network_time: Some(THESIS_WINDOW_S), q: [1.0; 6] };
    let stop = Stop { max_iterations: args.iterations, ..Stop::default() };
    let limits = JointLimits::PUMA560;
    let mut rows = Vec::new();
    for e in &listing.entries {
        let (target, q_nominal) = match e.value {
            Value::Transformation(loc) => {
                let target = loc.to_pose();
                let q = match joints_of.get(e.name.as_str()).map(|j| j.value) {
                    Some(Value::PrecisionPoint(jd)) => inverse_nearest(&nominal, &target, &jd.to_rad(), &limits),
                    _ => inverse(&nominal, &target, args.config, &limits),
                };
                match q {
                    Ok(q) => (target, q),
                    Err(err) => {
                        rows.push(TargetReport::new(&e.name, e.line, None, Err(format!("unreachable (line {}): {err}", e.line))));
                        continue;
                    }
                }
            }
            Value::PrecisionPoint(jd) => {
                if has_location.contains(e.name.as_str()) {
                    continue; // the transformation is the target; these joints only chose its branch
                }
                let q = jd.to_rad();
                (nominal.fk(&q), q)
            }
        };
        let report = rnn(&Task { nominal: &nominal, calibrated: &calibrated, target: &target, q_nominal: &q_nominal }, &opts, &stop);
        let outcome = check(&report, args.max_correction_deg, &limits, e.line);
        rows.push(TargetReport::new(&e.name, e.line, Some(&q_nominal), outcome));
    }
    let out_listing = Listing {
        entries: rows
            .iter()
            .filter_map(|r| match r.outcome {
                Outcome::Compensated { compensated_joints_deg, .. } => Some(Entry { name: r.name.clone(), line: 0, value: Value::PrecisionPoint(JointsDeg(compensated_joints_deg)) }),
                Outcome::Refused { .. } => None,
            })
            .collect(),
    };
    let comments = vec![
        format!("compensated by probecal from {shown} with the errors of {}", args.params.display()),
        format!("RNN compensator (thesis Eq. 7.13-7.21): lambda {}, mu {:e}, {} iterations at most", args.lambda, args.mu, args.iterations),
    ];
    let listing_text = out_listing.to_text(&comments);
    if let Some(path) = &args.output {
        crate::files::write_whole(path, &listing_text).with_context(|| format!("cannot write {}", path.display()))?;
    }
    let summary = summary(&rows);
    let refused = summary.refused.len();
    if args.json {
        let doc = Document { listing: shown, params: args.params.display().to_string(), compensated_listing: args.output.is_none().then_some(listing_text), targets: rows, summary };
        writeln!(results, "{}", super::json_document("compensate", &doc)?)?;
    } else {
        let table = table(&rows, &summary);
        match &args.output {
            Some(_) => write!(results, "{table}")?,
            None => {
                write!(results, "{listing_text}")?;
                // The table beside the listing, for the person watching; lost, not
                // fatal, when nobody reads standard error.
                let _ = write!(std::io::stderr(), "{table}");
            }
        }
    }
    std::io::stdout().flush()?;
    Ok(if refused == 0 { Exit::Success } else { Exit::NotPassed })
}

fn check(report: &CompensationReport, max_deg: f64, limits: &JointLimits, line: usize) -> Result<CompensationReport, String> {
    // A target the network did not move, or moved away from, is not
    // compensated, whatever the iteration's budget: its nominal joints must
    // not go out under the listing's "compensated" comment.
    match report.termination {
        Termination::Diverged => return Err(format!("not compensated (line {line}): the compensator's step was not finite (diverged); check --mu and --lambda")),
        Termination::SingularJacobian => return Err(format!("singular (line {line}): the Jacobian cannot be inverted at this target")),
        _ => {}
    }
    let (before, after) = (report.initial(), report.residual());
    if report.termination != Termination::Converged && !(after.position_mm < before.position_mm || after.orientation_rad < before.orientation_rad) {
        return Err(format!("not compensated (line {line}): the error was {:.4} mm / {:.4}° and is {:.4} mm / {:.4}° after {} iterations", before.position_mm, before.orientation_rad.to_degrees(), after.position_mm, after.orientation_rad.to_degrees(), report.iterations));
    }
    let worst = report.max_correction().to_degrees();
    if worst > max_deg {
        return Err(format!("singular (line {line}): a correction of {worst:.2}° exceeds --max-correction-deg {max_deg}"));
    }
    limits.check(&report.joints.map(normalize_rad)).map_err(|e| format!("compensated joints out of limits (line {line}): {e}"))?;
    Ok(report.clone())
}

/// The table of `rows`, every number from the [`TargetReport`]s.
pub fn table(rows: &[TargetReport], summary: &Summary) -> String {
    let width = rows.iter().map(|r| r.name.len()).max().unwrap_or(4).max(4);
    let mut s = format!("{:width$} {:>12} {:>12} {:>12} {:>12} {:>10}  status\n", "name", "before mm", "before deg", "after mm", "after deg", "max dq deg");
    for r in rows {
        match &r.outcome {
            Outcome::Compensated { before: b, after: a, max_correction_deg, .. } => {
                s += &format!("{:width$} {:>12.4} {:>12.4} {:>12.4} {:>12.4} {:>10.4}  ok\n", r.name, b.position_mm, b.orientation_deg, a.position_mm, a.orientation_deg, max_correction_deg);
            }
            Outcome::Refused { reason } => s += &format!("{:width$} {:>12} {:>12} {:>12} {:>12} {:>10}  REFUSED: {reason}\n", r.name, "-", "-", "-", "-", "-"),
        }
    }
    if !summary.refused.is_empty() {
        s += &format!("not compensated ({}): {}\n", summary.refused.len(), summary.refused.join(", "));
    }
    s
}
