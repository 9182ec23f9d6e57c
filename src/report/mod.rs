//! The calibration report a technician reads: one self-contained HTML file
//! with its figures inline as SVG, and the same figures as PNG beside it.
//!
//! It reproduces, for one identification, the thesis's Table 5.6 (identified
//! errors with their standard deviations, and the motions the data cannot see),
//! Table 5.7 (held-out deviation from each plane before and after), Figures 5.4
//! and 5.7 (each touch's deviation from its plane before and after), Figure 5.8
//! (a plane as the robot perceives it before and after), Figure 5.6 (the
//! network's states over time) and Figure 4.9 (the distribution of the residual
//! errors), under a verdict: the predicted 3-D accuracy near the plates and in
//! the touches' box against a pass threshold the user sets, with the held-out
//! accuracy before and after as its consistency check (and, in simulation, the
//! true 3-D figures beside the predicted ones). For a collected
//! log it shows the collection ([`collection`]: touches and failures per plate,
//! strategy, time per touch, probing resolution), and in simulation the true
//! volumetric accuracy before and after, as the study measured it
//! ([`volumetric`]).
//!
//! The report renders and never computes: the identifier gives the
//! identification, the held-out deviations and the verdict
//! ([`crate::identify::holdout`]), the study the true volumetric accuracy, the
//! log the collection; this module lays them out. [`CalibrationReport`] is the
//! one struct both the HTML and `probecal identify --json` are made from, so
//! the numbers in the page are the numbers in the JSON. [`html`] writes the
//! page, [`plots`] draws the figures.

pub mod collection;
pub mod designed;
pub mod escape;
pub mod html;
pub mod plots;
pub mod verdict;
pub mod volumetric;

pub use collection::{CollectionSummary, SessionRecord};

pub use crate::identify::holdout::{PlaneRow, TouchPoint, Verdict};

use crate::agent::plan::Plan;
use crate::identify::IdentifyReport;
use crate::identify::holdout::HeldOut;
use crate::identify::predict::PredictedAccuracy;
use crate::kinematics::{LinkParam, ParamId};
use crate::study::volumetric::VolumetricAccuracy;
use crate::touch::log::{Source, TouchLog};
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
    /// The predicted 3-D accuracy after calibration per volume (`plates`,
    /// `box`), after rigid alignment ([`crate::identify::predict`]); empty when
    /// the identification gave no covariance.
    pub predicted_accuracy: Vec<PredictedAccuracy>,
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
    /// The plan's designed locations and the prediction it stated, when it
    /// lists them ([`designed`]).
    #[serde(default)]
    pub designed: Option<designed::DesignedTouches>,
}

/// What [`CalibrationReport::build`] lays out besides the identification:
/// the identifier's held-out check and verdict ([`crate::identify::holdout`]),
/// the study's volumetric truth, the collection.
pub struct Inputs<'a> {
    pub log: &'a TouchLog<Plan>,
    pub log_path: &'a Path,
    pub held_out: HeldOut,
    pub verdict: Verdict,
    /// The predicted 3-D accuracy ([`crate::identify::predict`]).
    pub predicted_accuracy: Vec<PredictedAccuracy>,
    /// Touches that calibrated and that were held out.
    pub calibration_touches: usize,
    pub test_touches: usize,
    /// The true volumetric accuracy, in simulation (`study::volumetric`).
    pub volumetric: Option<VolumetricAccuracy>,
    /// The collecting session's record beside the log, if it describes it.
    pub session: Option<&'a SessionRecord>,
    /// Notes for the report's warnings besides the log's own (e.g. why the
    /// volumetric accuracy could not be measured).
    pub notes: Vec<String>,
}

impl CalibrationReport {
    pub fn build(inp: Inputs<'_>, report: IdentifyReport) -> CalibrationReport {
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
            plan: plan_name(h.plan.as_ref(), &h.source),
            seed: h.seed,
            source: h.source.describe(),
            log: inp.log_path.display().to_string(),
            date: utc_now(),
            solver: report.solver.name().to_string(),
            model: report.model.clone(),
        };
        CalibrationReport {
            context,
            verdict: inp.verdict,
            predicted_accuracy: inp.predicted_accuracy,
            errors,
            parameters,
            report,
            holdout: inp.held_out.planes,
            calibration_touches: inp.calibration_touches,
            test_touches: inp.test_touches,
            warnings: inp.log.warnings.iter().chain(&inp.notes).cloned().collect(),
            touches: inp.held_out.touches,
            rnn_figure,
            collection: CollectionSummary::of(inp.log, inp.session),
            volumetric: inp.volumetric,
            designed: designed::DesignedTouches::of(inp.log),
        }
    }

    /// Writes `report.html` and the figures as PNG into `dir` (created if
    /// missing); returns the HTML file's path.
    pub fn write(&self, dir: &Path) -> anyhow::Result<PathBuf> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating the report directory {}", dir.display()))?;
        let figures = plots::figures(self)?;
        for f in &figures {
            let path = dir.join(format!("{}.png", f.name));
            crate::files::write_whole(&path, &f.png).with_context(|| format!("writing {}", path.display()))?;
        }
        let path = dir.join("report.html");
        crate::files::write_whole(&path, html::page(self, &figures)).with_context(|| format!("writing {}", path.display()))?;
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

fn plan_name(plan: Option<&Plan>, source: &Source) -> String {
    match (plan, source) {
        (Some(p), _) => p.name.clone(),
        (None, Source::Study(s)) => s.study.clone(),
        (None, _) => "not recorded in the log".into(),
    }
}

/// The current UTC time as `YYYY-MM-DD HH:MM:SS UTC`, the report's date.
pub fn utc_now() -> String {
    utc_text(time::OffsetDateTime::now_utc())
}

/// A UTC time as the report prints it: `YYYY-MM-DD HH:MM:SS UTC`.
pub fn utc_text(t: time::OffsetDateTime) -> String {
    t.to_offset(time::UtcOffset::UTC)
        .format(time::macros::format_description!("[year]-[month]-[day] [hour]:[minute]:[second] UTC"))
        .expect("the format names only the fields a date-time has")
}

/// A UTC time as a run folder's name carries it: `YYYY-MM-DDTHH-MM-SSZ`
/// (ISO 8601 with `-` for `:`, which some file systems refuse), so run
/// folders sort by time and read as dates.
pub fn utc_folder_stamp(t: time::OffsetDateTime) -> String {
    t.to_offset(time::UtcOffset::UTC)
        .format(time::macros::format_description!("[year]-[month]-[day]T[hour]-[minute]-[second]Z"))
        .expect("the format names only the fields a date-time has")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_as_the_report_and_run_folders_print_them() {
        let epoch = time::OffsetDateTime::UNIX_EPOCH;
        assert_eq!(utc_text(epoch), "1970-01-01 00:00:00 UTC");
        // 2000-02-29 12:34:56 UTC, a leap day (Unix time 951 827 696).
        let leap = time::OffsetDateTime::from_unix_timestamp(951_827_696).unwrap();
        assert_eq!(utc_text(leap), "2000-02-29 12:34:56 UTC");
        assert_eq!(utc_folder_stamp(leap), "2000-02-29T12-34-56Z");
        // Another offset is printed as the same instant in UTC.
        let east = leap.to_offset(time::UtcOffset::from_hms(2, 0, 0).unwrap());
        assert_eq!(utc_text(east), "2000-02-29 12:34:56 UTC");
    }
}
