//! The calibration report a technician reads (issue 7): one self-contained HTML
//! file with its figures inline as SVG, and the same figures as PNG beside it.
//!
//! It reproduces, for one identification, the thesis's Table 5.6 (identified
//! errors with their standard deviations, and the motions the data cannot see),
//! Table 5.7 (held-out deviation from each plane before and after), Figures 5.4
//! and 5.7 (each touch's deviation from its plane before and after), Figure 5.8
//! (a plane as the robot perceives it before and after), Figure 5.6 (the
//! network's states over time) and Figure 4.9 (the distribution of the residual
//! errors), under a verdict: the held-out accuracy before and after against the
//! robot's repeatability and a pass threshold the user sets. For a collected
//! log it shows the collection ([`collection`]: touches and failures per plate,
//! strategy, time per touch, probing resolution), and in simulation the true
//! volumetric accuracy before and after ([`volumetric`]).
//!
//! [`CalibrationReport`] is the one struct both the HTML and `probecal identify
//! --json` are made from, so the numbers in the page are the numbers in the JSON.
//! [`html`] writes the page, [`plots`] draws the figures.

pub mod collection;
pub mod html;
pub mod plots;
pub mod volumetric;

pub use collection::{CollectionSummary, SessionRecord};
pub use volumetric::{Truth, VolumetricAccuracy};

use crate::agent::log::TouchLog;
use crate::identify::planes::holdout_deviations;
use crate::identify::table::Stats;
use crate::identify::{IdentifyReport, PlaneModel};
use crate::kinematics::{LinkParam, ParamId, Robot};
use crate::touch::TouchSet;
use anyhow::Context as _;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Where the touches came from and how they were identified.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Context {
    pub robot: String,
    pub plan: String,
    pub seed: Option<u64>,
    /// The simulated scenario or the controller's serial port.
    pub source: String,
    pub log: String,
    /// When the report was made (UTC, ISO 8601).
    pub date: String,
    pub solver: String,
    pub model: String,
}

/// Held-out accuracy before and after against the robot's repeatability and
/// the user's threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Verdict {
    pub repeatability_mm: f64,
    pub pass_mm: f64,
    /// Held-out touches the accuracy is measured on.
    pub held_out: usize,
    /// Largest |deviation| and RMS deviation of the held-out touches from their
    /// planes (placed by the calibration touches), nominal model; `None` without
    /// held-out touches.
    pub before_max_mm: Option<f64>,
    pub before_rms_mm: Option<f64>,
    /// The same with the identified model.
    pub after_max_mm: Option<f64>,
    pub after_rms_mm: Option<f64>,
    /// The solver converged.
    pub converged: bool,
    /// Converged and the largest held-out deviation after is within `pass_mm`.
    pub passed: bool,
    /// The verdict in a sentence.
    pub statement: String,
}

/// One identified parameter error (a cell pair of Table 5.6).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ParameterRow {
    pub id: String,
    /// The link (0–6) and column (a, d, alpha, theta, beta) of a link parameter.
    pub link: Option<u8>,
    pub column: Option<String>,
    pub value: f64,
    pub sigma: Option<f64>,
    pub unit: String,
}

/// One plane's held-out statistics (a column pair of Table 5.7).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaneRow {
    pub plane: String,
    pub before: Stats,
    pub after: Stats,
}

/// One touch with its deviation from its plane before and after (Figures 5.4,
/// 5.7, 5.8).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TouchPoint {
    pub index: u64,
    pub plane: String,
    /// Held out for testing (otherwise it calibrated).
    pub test: bool,
    /// The ball centre by the nominal model, base coordinates, mm.
    pub nominal_mm: [f64; 3],
    /// Signed distance from the plane the calibration touches place, mm,
    /// by the nominal and by the identified model.
    pub before_mm: f64,
    pub after_mm: f64,
}

/// The network's trajectory in the first iteration (Figure 5.6): the states
/// that move most, lengths in cm and angles in rad as the figure plots them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RnnFigure {
    pub params: Vec<String>,
    pub units: Vec<String>,
    pub time_s: Vec<f64>,
    pub energy: Vec<f64>,
    /// `states[k][i]`: parameter `params[k]` at `time_s[i]`.
    pub states: Vec<Vec<f64>>,
}

/// Everything the report shows; also what `probecal identify --json` prints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CalibrationReport {
    pub context: Context,
    pub verdict: Verdict,
    /// The identified errors by name (mm, rad).
    pub errors: BTreeMap<String, f64>,
    pub parameters: Vec<ParameterRow>,
    pub report: IdentifyReport,
    pub holdout: Vec<PlaneRow>,
    pub calibration_touches: usize,
    pub test_touches: usize,
    pub warnings: Vec<String>,
    pub touches: Vec<TouchPoint>,
    pub rnn_figure: Option<RnnFigure>,
    /// How the touches were collected.
    pub collection: CollectionSummary,
    /// The true volumetric accuracy, when the true robot is known (simulation).
    pub volumetric: Option<VolumetricAccuracy>,
}

/// What [`CalibrationReport::build`] needs besides the identification.
pub struct Inputs<'a> {
    pub log: &'a TouchLog,
    pub log_path: &'a Path,
    pub nominal: &'a Robot,
    pub identified: &'a Robot,
    pub calibration: &'a TouchSet,
    pub test: &'a TouchSet,
    pub model: PlaneModel,
    pub repeatability_mm: f64,
    pub pass_mm: f64,
    /// The true robot, in simulation.
    pub truth: Option<&'a Truth>,
    /// The collecting session's record beside the log, if it describes it.
    pub session: Option<&'a SessionRecord>,
    /// Notes for the report's warnings besides the log's own (e.g. why the
    /// volumetric accuracy could not be measured).
    pub notes: Vec<String>,
}

impl CalibrationReport {
    pub fn build(inp: &Inputs<'_>, report: IdentifyReport) -> CalibrationReport {
        let before = holdout_deviations(inp.nominal, inp.calibration, inp.test, inp.model);
        let after = holdout_deviations(inp.identified, inp.calibration, inp.test, inp.model);
        let holdout: Vec<PlaneRow> = before.iter().zip(&after).map(|((n, b), (_, a))| PlaneRow { plane: n.clone(), before: Stats::of(b), after: Stats::of(a) }).collect();
        let all_before: Vec<f64> = before.iter().flat_map(|(_, v)| v.iter().copied()).collect();
        let all_after: Vec<f64> = after.iter().flat_map(|(_, v)| v.iter().copied()).collect();
        let verdict = verdict(&all_before, &all_after, report.was_successful(), inp.repeatability_mm, inp.pass_mm);
        let touches = touch_points(inp);
        let errors = report.errors.iter().map(|(id, v)| (id.to_string(), v)).collect();
        let parameters = report
            .errors
            .iter()
            .map(|(id, value)| {
                let (link, column) = match id {
                    ParamId::Link { link, param } => (Some(link), Some(column_name(param).to_string())),
                    ParamId::Tool(_) => (None, None),
                };
                let sigma = report.std_dev.iter().find(|(i, _)| *i == id).map(|(_, s)| *s);
                ParameterRow { id: id.to_string(), link, column, value, sigma, unit: id.unit().to_string() }
            })
            .collect();
        let rnn_figure = rnn_figure(&report);
        let h = &inp.log.header;
        let context = Context {
            robot: "PUMA 560 with trigger probe (nominal model: probecal's puma560_probe)".into(),
            plan: plan_name(&h.plan),
            seed: h.seed,
            source: source(&h.controller),
            log: inp.log_path.display().to_string(),
            date: utc_now(),
            solver: report.solver.name().to_string(),
            model: report.model.clone(),
        };
        CalibrationReport {
            context,
            verdict,
            errors,
            parameters,
            report,
            holdout,
            calibration_touches: inp.calibration.touches.len(),
            test_touches: inp.test.touches.len(),
            warnings: inp.log.warnings.iter().chain(&inp.notes).cloned().collect(),
            touches,
            rnn_figure,
            collection: CollectionSummary::of(inp.log, inp.session),
            volumetric: inp.truth.and_then(|t| VolumetricAccuracy::measure(t, inp.nominal, inp.identified, inp.log, h.seed.unwrap_or(0))),
        }
    }

    /// Writes `report.html` and the figures as PNG into `dir` (created if
    /// missing); returns the HTML file's path.
    pub fn write(&self, dir: &Path) -> anyhow::Result<PathBuf> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating the report directory {}", dir.display()))?;
        let figures = plots::figures(self)?;
        for f in &figures {
            let path = dir.join(format!("{}.png", f.name));
            std::fs::write(&path, &f.png).with_context(|| format!("writing {}", path.display()))?;
        }
        let path = dir.join("report.html");
        std::fs::write(&path, html::page(self, &figures)).with_context(|| format!("writing {}", path.display()))?;
        Ok(path)
    }
}

fn column_name(p: LinkParam) -> &'static str {
    match p {
        LinkParam::A => "a",
        LinkParam::D => "d",
        LinkParam::Alpha => "alpha",
        LinkParam::Theta => "theta",
        LinkParam::Beta => "beta",
    }
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt()
}

fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0f64, |m, x| m.max(x.abs()))
}

fn verdict(before: &[f64], after: &[f64], converged: bool, repeatability_mm: f64, pass_mm: f64) -> Verdict {
    let some = |f: fn(&[f64]) -> f64, v: &[f64]| if v.is_empty() { None } else { Some(f(v)) };
    let (before_max_mm, after_max_mm) = (some(max_abs, before), some(max_abs, after));
    let within = after_max_mm.is_some_and(|a| a <= pass_mm);
    let passed = converged && within;
    let statement = match (after_max_mm, before_max_mm) {
        (None, _) | (_, None) => "no touches were held out: the accuracy cannot be judged (lower --holdout only with another test)".to_string(),
        (Some(a), Some(b)) => {
            let vs_rep = if a <= repeatability_mm { "within" } else { "beyond" };
            let pass = if within { "within" } else { "beyond" };
            let conv = if converged { "" } else { "; the solver did not converge" };
            format!(
                "held-out accuracy {b:.4} mm before, {a:.4} mm after calibration (largest deviation over {} touches): {vs_rep} the robot's repeatability of {repeatability_mm} mm, {pass} the pass threshold of {pass_mm} mm{conv}",
                after.len()
            )
        }
    };
    Verdict { repeatability_mm, pass_mm, held_out: after.len(), before_max_mm, before_rms_mm: some(rms, before), after_max_mm, after_rms_mm: some(rms, after), converged, passed, statement }
}

fn touch_points(inp: &Inputs<'_>) -> Vec<TouchPoint> {
    let all = TouchSet { planes: inp.calibration.planes.clone(), references: inp.calibration.references.clone(), touches: inp.calibration.touches.iter().chain(&inp.test.touches).cloned().collect() };
    let test_index: std::collections::HashSet<u64> = inp.test.touches.iter().map(|t| t.index).collect();
    let before = holdout_deviations(inp.nominal, inp.calibration, &all, inp.model);
    let after = holdout_deviations(inp.identified, inp.calibration, &all, inp.model);
    let mut out = Vec::new();
    for ((plane, b), (_, a)) in before.iter().zip(&after) {
        for ((t, db), da) in all.on_plane(plane).zip(b).zip(a) {
            let p = inp.nominal.fk(&t.joints_rad()).translation.vector;
            out.push(TouchPoint { index: t.index, plane: plane.clone(), test: test_index.contains(&t.index), nominal_mm: [p.x, p.y, p.z], before_mm: *db, after_mm: *da });
        }
    }
    out
}

fn rnn_figure(report: &IdentifyReport) -> Option<RnnFigure> {
    let run = report.rnn.as_ref()?;
    let last = run.trace.last()?;
    let ids = report.errors.set.ids();
    let scale = |i: usize| if ids[i].is_length() { 0.1 } else { 1.0 };
    let mut order: Vec<usize> = (0..ids.len().min(last.states.len())).collect();
    order.sort_by(|&a, &b| (last.states[b] * scale(b)).abs().total_cmp(&(last.states[a] * scale(a)).abs()));
    order.truncate(6);
    Some(RnnFigure {
        params: order.iter().map(|&i| ids[i].to_string()).collect(),
        units: order.iter().map(|&i| if ids[i].is_length() { "cm" } else { "rad" }.to_string()).collect(),
        time_s: run.trace.iter().map(|s| s.time).collect(),
        energy: run.trace.iter().map(|s| s.energy).collect(),
        states: order.iter().map(|&i| run.trace.iter().map(|s| s.states[i] * scale(i)).collect()).collect(),
    })
}

fn plan_name(plan: &serde_json::Value) -> String {
    for key in ["name", "study"] {
        if let Some(s) = plan.get(key).and_then(|v| v.as_str()) {
            return s.to_string();
        }
    }
    "not recorded in the log".into()
}

fn source(controller: &serde_json::Value) -> String {
    if controller.is_null() {
        return "not recorded in the log (a simulation study's log)".into();
    }
    let port = controller.get("port").and_then(|v| v.as_str()).unwrap_or("an unrecorded port");
    if controller.get("sim").and_then(|v| v.as_bool()) == Some(true) {
        match controller.get("scenario").and_then(|v| v.as_str()) {
            Some(s) => format!("simulated PUMA 560 (puma-mock), scenario {s}, on {port}"),
            None => format!("simulated PUMA 560 (puma-mock), its default scenario, on {port}"),
        }
    } else {
        format!("controller on {port}")
    }
}

/// The current UTC time as `YYYY-MM-DD HH:MM:SS UTC`.
pub fn utc_now() -> String {
    let secs = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs() as i64).unwrap_or(0);
    utc_from_unix(secs)
}

/// Civil date of a Unix time (Howard Hinnant's days-from-civil inverse).
pub fn utc_from_unix(secs: i64) -> String {
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + if m <= 2 { 1 } else { 0 };
    format!("{y:04}-{m:02}-{d:02} {:02}:{:02}:{:02} UTC", rem / 3600, rem % 3600 / 60, rem % 60)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn civil_dates() {
        assert_eq!(utc_from_unix(0), "1970-01-01 00:00:00 UTC");
        // 2000-02-29 12:34:56 UTC, a leap day.
        assert_eq!(utc_from_unix(951_827_696), "2000-02-29 12:34:56 UTC");
    }

    #[test]
    fn verdict_fails_beyond_the_threshold_or_without_convergence() {
        let v = verdict(&[1.0, -2.0], &[0.05, -0.2], true, 0.1, 0.1);
        assert!(!v.passed);
        assert_eq!(v.after_max_mm, Some(0.2));
        let v = verdict(&[1.0, -2.0], &[0.05, -0.08], true, 0.1, 0.1);
        assert!(v.passed, "{}", v.statement);
        assert!(!verdict(&[1.0], &[0.01], false, 0.1, 0.1).passed);
        let v = verdict(&[], &[], true, 0.1, 0.1);
        assert!(!v.passed && v.after_max_mm.is_none());
    }
}
