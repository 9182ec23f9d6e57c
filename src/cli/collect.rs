//! `probecal collect`: run a plan's touches on a controller and keep them in a
//! touch log, with a progress bar on a terminal; `--resume` continues a log.

use super::{CliError, Exit};
use crate::agent::collect::{CollectReport, Collection, Ended, Progress, collect};
use crate::agent::cycle::TouchOutcome;
use crate::agent::plan::Plan;
use crate::agent::reach::NominalReach;
use crate::kinematics::presets::puma560_probe;
use crate::link::val2::{Link, LinkConfig};
use crate::link::transport::SerialSettings;
use crate::touch::log::{LogHeader, SerialLine, Source, TouchLogWriter, parse_log};
use crate::touch::{Facing, FeatureSpec, ReferenceSpec};
use anyhow::Context;
use clap::Args;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

#[derive(Debug, Args)]
pub struct CollectArgs {
    /// The controller's serial device (e.g. /dev/ttyUSB0; `probecal ports` lists them).
    #[arg(long, env = "PROBECAL_PORT")]
    pub port: String,
    /// The collection plan (TOML; see scripts/plans/).
    #[arg(long)]
    pub plan: PathBuf,
    /// The touch log to write (JSON Lines).
    #[arg(long)]
    pub out: PathBuf,
    /// Continue the log after its last complete touch.
    #[arg(long)]
    pub resume: bool,
    #[command(flatten)]
    pub line: LineArgs,
}

/// How to bring up the controller.
#[derive(Debug, Clone, Args)]
pub struct LineArgs {
    /// Baud rate of the serial line.
    #[arg(long, default_value_t = 9600, env = "PROBECAL_BAUD")]
    pub baud: u32,
    /// Switch arm power on and calibrate if the controller needs it (otherwise
    /// a controller with power off is an error: a person should be there).
    #[arg(long)]
    pub power_on: bool,
    /// Record every byte on the line, both ways, with its time (protocols/capture.md).
    #[arg(long, value_name = "FILE")]
    pub capture: Option<PathBuf>,
}

impl LineArgs {
    /// What the log's header says about the line: enough for a replay to
    /// bring the controller up the same way.
    pub fn describe(&self, port: &str) -> SerialLine {
        SerialLine { port: port.to_string(), baud: self.baud, power_on: self.power_on, capture: self.capture.clone() }
    }

    /// Opens the serial line, capturing it if asked.
    pub async fn open(&self, port: &str) -> anyhow::Result<Link<crate::link::BoxedTransport>> {
        let settings = SerialSettings::new(port.to_string()).with_baud(self.baud);
        crate::link::val2::open(&settings, LinkConfig::default(), self.capture.as_deref()).await.map_err(CliError::controller).with_context(|| format!("opening {port}"))
    }
}

/// Progress on a terminal: touches done, the plane, the attempts that failed
/// and were tried again at a new location (counted, not printed: each is in
/// the touch log as a redraw record with its reason), the ETA.
pub struct Bar {
    bar: indicatif::ProgressBar,
    failed_attempts: std::cell::Cell<u64>,
}

impl Bar {
    pub fn new(total: u64, done: u64) -> Self {
        let bar = indicatif::ProgressBar::new(total);
        bar.set_style(indicatif::ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} touches  plane {msg}  ETA {eta}").expect("valid template"));
        bar.set_position(done);
        Bar { bar, failed_attempts: std::cell::Cell::new(0) }
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}

/// The progress line's message: the plane, and how many attempts failed so
/// far (a refused approach, a touch before probing; each tried again).
fn progress_message(plane: &str, failed_attempts: u64) -> String {
    match failed_attempts {
        0 => plane.to_string(),
        1 => format!("{plane}  1 attempt failed, tried again"),
        n => format!("{plane}  {n} attempts failed, tried again"),
    }
}

impl Progress for Bar {
    fn touch_done(&self, _index: u64, plane: &str, _total: u64, outcome: &TouchOutcome) {
        match outcome {
            TouchOutcome::Touched { .. } | TouchOutcome::TouchedThenFault { .. } => self.bar.inc(1),
            TouchOutcome::Failed { .. } => self.failed_attempts.set(self.failed_attempts.get() + 1),
            TouchOutcome::Stopped => {}
        }
        self.bar.set_message(progress_message(plane, self.failed_attempts.get()));
    }
}

/// The log's header for a plan collected from `source`.
pub fn header(plan: &Plan, source: Source) -> LogHeader<Plan> {
    let mut h = LogHeader::new(source, plan.plane_specs().iter().map(FeatureSpec::from).collect());
    h.plan = Some(plan.clone());
    h.seed = Some(plan.seed);
    // The plan requires reference faces to face the same way (a step plate).
    h.references = plan.references.iter().map(|r| ReferenceSpec::new(r, Facing::SameWay)).collect();
    h.ball_radius_mm = plan.probe.ball_radius_mm;
    h
}

/// Opens the log: a new one, or the existing one to resume, checked against the
/// plan. Returns the writer and the first touch index to collect.
pub fn open_log(path: &Path, plan: &Plan, resume: bool, source: Source) -> anyhow::Result<(TouchLogWriter, u64)> {
    if resume {
        let (w, log) = TouchLogWriter::append::<Plan>(path).map_err(CliError::bad_input)?;
        let name = log.header.plan.as_ref().map(|p| p.name.as_str());
        if log.header.seed != Some(plan.seed) || name != Some(plan.name.as_str()) {
            let named = name.map_or("no plan".to_string(), |n| format!("plan {n:?}"));
            let seed = log.header.seed.map_or("no seed".to_string(), |s| format!("seed {s}"));
            return Err(CliError::bad_input(anyhow::anyhow!("{} was written by another plan or seed (its header names {named}, {seed}; this is plan {:?}, seed {})", path.display(), plan.name, plan.seed))
                .with_hint("resume with the plan that wrote the log")
                .into());
        }
        // The same name and seed with the plates, counts or strategy edited
        // would append touches the header does not describe (a plane it does
        // not declare makes the whole log unreadable): the plan must be the one
        // recorded, field for field.
        if let Some(recorded) = &log.header.plan {
            if let Some(field) = first_difference(&serde_json::to_value(recorded)?, &serde_json::to_value(plan)?, "") {
                return Err(CliError::bad_input(anyhow::anyhow!("{} was written by another version of plan {:?}: {field} differs from the one its header records", path.display(), plan.name))
                    .with_hint("resume with the plan as it was when the log was started, or start a new log with --out")
                    .into());
            }
        }
        let next = log.next_index();
        note!("resuming {} after {} touches and {} given-up indices: next touch {next}", path.display(), log.touches.len(), log.failures.iter().filter(|f| f.gives_up()).count());
        Ok((w, next))
    } else {
        if path.exists() {
            // A log that holds only its header is what a collection that failed
            // before its first touch (power off, a port that did not open)
            // leaves: no touch to protect, so the retry starts it afresh.
            // Anything else — a touch, a given-up index, or bytes that do not
            // read as a log — is never overwritten.
            let empty = std::fs::read(path).ok().and_then(|bytes| parse_log::<Plan>(path, &bytes).ok()).is_some_and(|log| log.touches.is_empty() && log.failures.is_empty() && log.damaged.is_none() && log.torn_line.is_none());
            if !empty {
                return Err(CliError::bad_input(anyhow::anyhow!("{} exists; a touch log is never overwritten", path.display())).with_hint("pass --resume to continue it, or choose another --out").into());
            }
            note!("{} holds no touch (a collection that stopped before its first): starting it afresh", path.display());
            std::fs::remove_file(path).map_err(CliError::bad_input).with_context(|| format!("removing {}", path.display()))?;
        }
        Ok((TouchLogWriter::create(path, &header(plan, source)).map_err(CliError::bad_input)?, 0))
    }
}

/// The first field (a dotted path, `plates[1].name`) in which two plans'
/// JSON forms differ, or `None` when they are the same.
fn first_difference(a: &serde_json::Value, b: &serde_json::Value, at: &str) -> Option<String> {
    use serde_json::Value;
    let here = || if at.is_empty() { "the plan".to_string() } else { format!("field {at}") };
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            for (k, va) in x {
                let path = if at.is_empty() { k.clone() } else { format!("{at}.{k}") };
                match y.get(k) {
                    Some(vb) => {
                        if let Some(d) = first_difference(va, vb, &path) {
                            return Some(d);
                        }
                    }
                    None => return Some(format!("field {path}")),
                }
            }
            y.keys().find(|k| !x.contains_key(*k)).map(|k| if at.is_empty() { format!("field {k}") } else { format!("field {at}.{k}") })
        }
        (Value::Array(x), Value::Array(y)) => {
            if x.len() != y.len() {
                return Some(format!("{} (its length)", here()));
            }
            x.iter().zip(y).enumerate().find_map(|(i, (va, vb))| first_difference(va, vb, &format!("{at}[{i}]")))
        }
        _ => (a != b).then(here),
    }
}

/// Brings the controller to where a collection can start.
pub async fn prepare<S: crate::link::transport::Transport>(link: &mut Link<S>, line: &LineArgs) -> anyhow::Result<()> {
    let status = link.status().await.map_err(CliError::controller)?;
    if !status.power {
        if !line.power_on {
            return Err(CliError::controller(anyhow::anyhow!("arm power is off on {}", link.port())).with_hint("switch it on at the controller, or pass --power-on").into());
        }
        link.enable_power().await.map_err(CliError::controller)?;
    }
    if !status.calibrated {
        if !line.power_on {
            return Err(CliError::controller(anyhow::anyhow!("the arm on {} is not calibrated", link.port())).with_hint("run CALIBRATE at the controller, or pass --power-on").into());
        }
        link.calibrate().await.map_err(CliError::controller)?;
    }
    Ok(())
}

/// A flag that Ctrl-C sets; the collection finishes its retract and stops.
pub fn stop_on_ctrl_c() -> Arc<AtomicBool> {
    let stop = Arc::new(AtomicBool::new(false));
    let flag = stop.clone();
    tokio::spawn(async move {
        if tokio::signal::ctrl_c().await.is_ok() {
            note!("stopping after the current touch's retract (Ctrl-C again to quit at once; the log stays consistent either way)");
            flag.store(true, Ordering::SeqCst);
            // tokio keeps SIGINT caught once it has been: the second Ctrl-C
            // is honoured here, not by the default action. Every touch so far
            // is synced; the arm finishes the motion the controller has.
            if tokio::signal::ctrl_c().await.is_ok() {
                note!("quitting at once; continue with --resume");
                std::process::exit(Exit::Interrupted as i32);
            }
        }
    });
    stop
}

/// Runs the plan on an open link into an open log.
pub async fn collect_on<S: crate::link::transport::Transport>(plan: &Plan, plan_path: &Path, first: u64, link: &mut Link<S>, log: &mut TouchLogWriter, stop: &AtomicBool) -> anyhow::Result<CollectReport> {
    let reach = NominalReach::new(puma560_probe(), plan.tool, None);
    let bar = Bar::new(plan.total_touches(), first);
    let result = collect(&Collection::new(plan, &reach, stop).with_progress(&bar), first, link, log).await;
    bar.finish();
    let mut report = result.map_err(|e| anyhow::anyhow!("{e}; {} touches are in the log", e.report.touches.len()))?;
    // The plan's fields are named in the plan's own words; the file is what
    // the technician opens to mend them.
    if let Ended::Unreachable { reason } = &mut report.ended {
        *reason = format!("{}: {reason}", plan_path.display());
    }
    Ok(report)
}

/// The controller's own clock, s, when its `STATUS` reports one (the
/// simulated controller does, spec §5.4; VAL II does not). A controller that
/// cannot answer now leaves the timing unknown; the collection is not its
/// business.
pub async fn controller_clock<S: crate::link::transport::Transport>(link: &mut Link<S>) -> Option<f64> {
    link.status().await.ok().and_then(|s| s.clock_s)
}

/// The controller's seconds since `before` (a [`controller_clock`] reading)
/// for the session `report` ended; not asked after a fault (a dead line would
/// only make the host wait out its retries for a figure).
pub async fn session_clock<S: crate::link::transport::Transport>(before: Option<f64>, report: &CollectReport, link: &mut Link<S>) -> Option<f64> {
    let before = before?;
    if matches!(report.ended, Ended::Fault(_)) {
        return None;
    }
    controller_clock(link).await.map(|after| after - before).filter(|d| *d >= 0.0)
}

/// One line a human reads about how a collection ended, and its exit code.
pub fn summarise(report: &CollectReport, log: &Path, total: u64) -> Exit {
    let n = report.touches.len();
    match &report.ended {
        Ended::Complete => {
            note!(
                "collected {n} touches ({} indices given up, {} attempts tried again at a new location; the reasons are in the log) into {}",
                report.failures.len(),
                report.redraws.len(),
                log.display()
            );
            Exit::Success
        }
        Ended::Stopped => {
            note!("stopped at your request after {n} touches; {} holds everything so far — continue with --resume (next touch {} of {total})", log.display(), report.next_index);
            Exit::Interrupted
        }
        Ended::Aborted { index, reason } => {
            note!("aborted at touch {index} as the plan asks: {reason}; {n} touches are in {}", log.display());
            Exit::Failure
        }
        Ended::Unreachable { reason } => {
            note!("error: the plan cannot be run: {reason}; nothing was moved ({n} touches are in {})", log.display());
            Exit::BadInput
        }
        Ended::Fault(f) => {
            note!("error: the collection stopped at touch {}: {f}\n  {n} touches are safe in {}; continue with --resume once the controller is fixed", report.next_index, log.display());
            Exit::Controller
        }
    }
}

pub fn run(args: CollectArgs) -> anyhow::Result<Exit> {
    let plan = Plan::load(&args.plan).map_err(CliError::bad_input)?;
    if let Some(w) = plan.dead_probe_warning() {
        note!("warning: {}: {w}", args.plan.display());
    }
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    rt.block_on(async {
        let (mut log, first) = open_log(&args.out, &plan, args.resume, Source::Serial { line: args.line.describe(&args.port) })?;
        // Ctrl-C from here on stops the collection where it is safe: during
        // power-on and CALIBRATE it is kept, and the collection then stops
        // before its first motion.
        let stop = stop_on_ctrl_c();
        let mut link = args.line.open(&args.port).await?;
        prepare(&mut link, &args.line).await?;
        let started = std::time::Instant::now();
        let clock = controller_clock(&mut link).await;
        let report = collect_on(&plan, &args.plan, first, &mut link, &mut log, &stop).await?;
        let sim_s = session_clock(clock, &report, &mut link).await;
        // The report's time per touch and probing resolution (crate::report::collection).
        crate::report::SessionRecord::record(&report, &args.out, started.elapsed().as_secs_f64(), None, sim_s)?;
        Ok(summarise(&report, &args.out, plan.total_touches()))
    })
}
