//! The collection loop: every touch of the plan, in order, each recorded in the
//! durable log the moment it is complete, failures handled as the plan says,
//! and a clean stop on a fault or a stop request.
//!
//! Each touch's location comes from a [`Locations`] provider (the plan's
//! designed list where it has one, its random draw otherwise), which the
//! probe cycle then probes.
//!
//! A touch is appended to the log only once its readings are in hand, so a
//! crash at any moment leaves a log whose last complete line is the last
//! complete touch; resuming starts at the next index and, because a provider
//! gives every index its location from that index alone (the random draw from
//! its own stream), touches exactly where the uninterrupted run would have.

use super::controller::{Controller, Fault, Memo};
use super::cycle::{Located, Reachability, TouchAt, TouchOutcome, depart, locate, touch};
use super::locations::{FromPlan, Locations, clearance_of};
use super::plan::{OnFailedTouch, Plan};
use super::preflight::{Preflight, check_plan_reach};
use super::reach::Reckoned;
use super::redundancy::{Checked, ReadingCheck};
use super::route;
use super::strategy::StopFlag;
use super::sweep::Guarded;
use crate::touch::Touch;

/// Where touches go as they are made. The durable implementation is the JSON
/// Lines log; tests may keep them in memory.
pub trait TouchSink {
    fn record(&mut self, touch: &Touch) -> std::io::Result<()>;
    /// A touch index that was used up without a touch (skipped after failing).
    fn record_failure(&mut self, index: u64, plane: &str, reason: &str) -> std::io::Result<()>;
    /// Attempt `attempt` of touch `index` failed and a new location is about
    /// to be drawn for it: recorded before the draw, so that no location is
    /// ever abandoned without a word. By default a failure record of the
    /// index whose reason says so; the touch itself may follow under the same
    /// index.
    fn record_redraw(&mut self, index: u64, plane: &str, attempt: u32, reason: &str) -> std::io::Result<()> {
        self.record_failure(index, plane, &redraw_reason(attempt, reason))
    }
}

/// The reason a redraw's failure record gives.
pub fn redraw_reason(attempt: u32, reason: &str) -> String {
    format!("attempt {} failed, a new location is drawn: {reason}", attempt + 1)
}

/// Touches kept in memory (a replay, a test).
#[derive(Debug, Default, Clone, PartialEq)]
pub struct MemorySink {
    pub touches: Vec<Touch>,
    pub failures: Vec<(u64, String, String)>,
}

impl TouchSink for MemorySink {
    fn record(&mut self, touch: &Touch) -> std::io::Result<()> {
        self.touches.push(touch.clone());
        Ok(())
    }

    fn record_failure(&mut self, index: u64, plane: &str, reason: &str) -> std::io::Result<()> {
        self.failures.push((index, plane.to_string(), reason.to_string()));
        Ok(())
    }
}

/// Progress reports for a front end (the CLI's progress bar); the library
/// itself prints nothing.
pub trait Progress {
    fn touch_done(&self, index: u64, plane: &str, total: u64, outcome: &TouchOutcome);
}

/// No progress reports.
pub struct Silent;

impl Progress for Silent {
    fn touch_done(&self, _: u64, _: &str, _: u64, _: &TouchOutcome) {}
}

/// Why a collection ended before the plan's last touch.
#[derive(Debug, Clone, PartialEq)]
pub enum Ended {
    /// Every touch of the plan was attempted.
    Complete,
    /// A stop was requested; the current touch's retract was finished.
    Stopped,
    /// A touch failed and the plan says abort.
    Aborted { index: u64, reason: String },
    /// The controller or the line failed; nothing more was commanded.
    Fault(Fault),
    /// The plan asks for a location the arm cannot reach (checked before the
    /// first motion, [`super::preflight`]); nothing was moved.
    Unreachable { reason: String },
}

/// What a collection did.
#[derive(Debug, Clone, PartialEq)]
pub struct CollectReport {
    pub touches: Vec<Touch>,
    /// (index, plane, reason) of every touch index given up.
    pub failures: Vec<(u64, String, String)>,
    /// (index, plane, reason) of every attempt that failed and was followed by
    /// another at a new location, in order.
    pub redraws: Vec<(u64, String, String)>,
    /// Edge bracket width of each touch, mm, in the order of `touches`.
    pub resolutions_mm: Vec<f64>,
    /// Motions commanded, over all touches.
    pub motions: u64,
    pub ended: Ended,
    /// The next index a resume would start at.
    pub next_index: u64,
}

/// A failure to keep a touch on disk: the collection stops rather than go on
/// touching without recording.
#[derive(Debug, thiserror::Error)]
#[error("cannot write the touch log after touch {index}: {source}")]
pub struct SinkError {
    pub index: u64,
    pub source: std::io::Error,
    /// Everything collected so far, including the touch that could not be written.
    pub report: Box<CollectReport>,
}

/// What a collection goes by: the plan, where each touch goes, what the arm
/// can reach, who is told of each touch, and when to stop.
#[derive(Clone, Copy)]
pub struct Collection<'a> {
    pub plan: &'a Plan,
    pub locations: &'a dyn Locations,
    pub reach: &'a dyn Reachability,
    pub progress: &'a dyn Progress,
    pub stop: &'a dyn StopFlag,
    /// Whether a reading may be taken once where the reading check passes it
    /// ([`crate::agent::redundancy::Checked`]); off: every reading confirmed.
    pub single_readings: bool,
}

impl<'a> Collection<'a> {
    /// The plan at its own locations (its designed lists, else Appendix 5's
    /// random draws: [`FromPlan`]), with no progress reports.
    pub fn new(plan: &'a Plan, reach: &'a dyn Reachability, stop: &'a dyn StopFlag) -> Self {
        Collection { plan, locations: &FromPlan, reach, progress: &Silent, stop, single_readings: false }
    }

    /// The same, taking each touch's location from `locations`.
    pub fn with_locations(self, locations: &'a dyn Locations) -> Self {
        Collection { locations, ..self }
    }

    /// The same, taking a reading once where its check against the
    /// controller's model passes it. A last digit substituted on the line can
    /// pass that check (the tool point moved by at most
    /// `ReadingCheck::largest_passing_mm`, up to 0.04 mm): off by default.
    pub fn with_single_readings(self, on: bool) -> Self {
        Collection { single_readings: on, ..self }
    }

    /// The same, reporting each touch to `progress`.
    pub fn with_progress(self, progress: &'a dyn Progress) -> Self {
        Collection { progress, ..self }
    }
}

/// Gives touch `index` up for `reason`: in the report, then on disk (a
/// failure record), and, when the plan says abort, as the collection's end.
/// `Ok(true)`: the collection ends here.
fn give_up(plan: &Plan, report: &mut CollectReport, sink: &mut dyn TouchSink, index: u64, plane: &str, reason: String) -> std::io::Result<bool> {
    report.next_index = index + 1;
    report.failures.push((index, plane.to_string(), reason.clone()));
    sink.record_failure(index, plane, &reason)?;
    if plan.on_failed_touch == OnFailedTouch::Abort {
        report.ended = Ended::Aborted { index, reason };
        return Ok(true);
    }
    Ok(false)
}

/// Runs the plan from touch `first_index` on.
pub async fn collect<C: Controller>(run: &Collection<'_>, first_index: u64, controller: &mut C, sink: &mut dyn TouchSink) -> Result<CollectReport, SinkError> {
    let Collection { plan, locations, reach, progress, stop, single_readings } = *run;
    let total = plan.total_touches();
    let mut memo = Memo::new(controller);
    let mut report = CollectReport { touches: Vec::new(), failures: Vec::new(), redraws: Vec::new(), resolutions_mm: Vec::new(), motions: 0, ended: Ended::Complete, next_index: first_index };
    if let Some(tool) = plan.tool
        && let Err(f) = memo.set_tool(tool).await
    {
        report.ended = Ended::Fault(f);
        return Ok(report);
    }
    // Every reading is checked against the controller's model with the TOOL
    // the controller reports, when the reach check knows the robot.
    let reading_check = match reach.reading_check() {
        Some(check) => match memo.tool().await {
            Ok(Some(tool)) => Some(ReadingCheck { single_readings, ..check.with_tool(tool) }),
            Ok(None) => Some(ReadingCheck { single_readings, ..check }),
            Err(f) => {
                report.ended = Ended::Fault(f);
                return Ok(report);
            }
        },
        None => None,
    };
    let mut checked = Checked::new(&mut memo, reading_check);
    // Before the first motion: every location the plan names, reachable from
    // where the controller will be.
    if let Some(sweep) = reach.sweep_check(plan) {
        match check_plan_reach(plan, locations, first_index, &sweep.robot, &mut checked).await {
            Ok(()) => {}
            Err(Preflight::Unreachable(reason)) => {
                report.ended = Ended::Unreachable { reason };
                return Ok(report);
            }
            Err(Preflight::Fault(f)) => {
                report.ended = Ended::Fault(f);
                return Ok(report);
            }
        }
    }
    // Every joint-interpolated move is checked against the plates first, when
    // the reach check knows the robot to check it with.
    // The joints reckoned as the arm moves, for the check before each
    // approach (`reach::Reckoned`), when the reach check knows the robot.
    let mut reckoned = Reckoned::new(&mut checked, reach.sweep_check(plan).map(|s| s.robot));
    let mut guarded = Guarded { inner: &mut reckoned, check: reach.sweep_check(plan) };
    let controller = &mut guarded;
    let attempts = match plan.on_failed_touch {
        OnFailedTouch::Retry => plan.max_retries + 1,
        OnFailedTouch::Skip | OnFailedTouch::Abort => 1,
    };
    // Where each plate is, as the arm perceives it: found on its first touch of
    // the session (`None`: not yet looked for).
    let mut located: Vec<Option<Located>> = vec![None; plan.planes.len()];
    // The deepest each plate has been found along −normal this session (the
    // located plate, then its touches), mm from its declared point: a touch
    // probes no further than half the probe's over-travel past it.
    let mut deepest: Vec<f64> = vec![f64::INFINITY; plan.planes.len()];
    // How many times in a row each plate's search was refused by the
    // controller (a joint limit on a step).
    let mut refused_searches: Vec<u32> = vec![0; plan.planes.len()];
    // The plate the arm is at.
    let mut current: Option<usize> = None;
    for index in first_index..total {
        let plane_index = plan.plane_of(index).expect("index below the plan's total");
        let plane = plan.planes[plane_index].name.clone();
        if located[plane_index].is_none() {
            if let Some(prev) = current.filter(|&p| p != plane_index) {
                let offset = match located[prev] {
                    Some(Located::Found { offset_mm }) => offset_mm,
                    _ => 0.0,
                };
                if let Err(fault) = depart(plan, prev, offset, controller).await {
                    report.ended = Ended::Fault(fault);
                    return Ok(report);
                }
            }
            // The session's first plate: the arm is wherever the controller
            // had it (parked, or where a restart left it), not at a plate's
            // clear point the plan's moves start from.
            if current.is_none()
                && let Some(check) = &controller.check
                && let Err(fault) = route::toward_plate(plan, plane_index, &check.clone(), controller).await
            {
                report.ended = Ended::Fault(fault);
                return Ok(report);
            }
            current = Some(plane_index);
            match locate(plan, plane_index, controller, stop).await {
                Ok(l) => {
                    tracing::info!(%plane, ?l, "located the plate");
                    located[plane_index] = Some(l);
                }
                // A search motion the controller refused (a joint limit on a
                // step) did not happen: the arm is where the last step left
                // it, above or against the plate, and the next locate backs
                // away along the normal first. This touch fails; the plate is
                // searched for again at the next one, unless the refusal came
                // on every attempt the plan allows a touch.
                Err(Fault::Refused(why)) => {
                    refused_searches[plane_index] += 1;
                    let tries = refused_searches[plane_index];
                    if tries > plan.max_retries {
                        let start = crate::kinematics::val2::Location::from_values(plan.planes[plane_index].start);
                        report.ended = Ended::Fault(Fault::Refused(why.context(format!(
                            "plate {plane:?} could not be located: the controller refused a motion of its search on each of {tries} attempts (touches {}–{index}); its start {start} lies where the arm cannot search from: teach planes[{plane_index}].start elsewhere on the plate, or check the arm's joint limits there",
                            index + 1 - u64::from(tries)
                        ))));
                        return Ok(report);
                    }
                    let reason = format!("plate {plane:?} could not be located (attempt {tries}): the controller refused a motion of the search: {why}; it is searched for again at the next touch");
                    tracing::warn!(index, %plane, %reason, "touch failed");
                    match give_up(plan, &mut report, sink, index, &plane, reason) {
                        Ok(false) => continue,
                        Ok(true) => return Ok(report),
                        Err(source) => return Err(SinkError { index, source, report: Box::new(report) }),
                    }
                }
                Err(fault) => {
                    report.ended = Ended::Fault(fault);
                    return Ok(report);
                }
            }
        }
        let offset_mm = match located[plane_index] {
            Some(Located::Found { offset_mm }) => offset_mm,
            Some(Located::Stopped) => {
                report.ended = Ended::Stopped;
                return Ok(report);
            }
            Some(Located::NotFound { past_mm }) => {
                let reason = format!("no contact: plate {plane:?} not found down to {past_mm:.2} mm past where the plan puts it (its motion.plate_tolerance_mm and half the probe's over-travel): is the plate there, does the probe trigger?");
                match give_up(plan, &mut report, sink, index, &plane, reason) {
                    Ok(false) => continue,
                    Ok(true) => return Ok(report),
                    Err(source) => return Err(SinkError { index, source, report: Box::new(report) }),
                }
            }
            None => unreachable!("located above"),
        };
        let mut last_reason = String::new();
        let mut done = false;
        for attempt in 0..attempts {
            let Some(location) = locations.location(plan, plane_index, index, attempt) else {
                if attempt == 0 {
                    last_reason = format!("no location for touch {index} of plane {plane:?}");
                }
                break;
            };
            let at = TouchAt { plane_index, offset_mm, deepest_mm: deepest[plane_index].min(offset_mm), index, location };
            let outcome = match touch(plan, &at, controller, reach, stop).await {
                Ok(o) => o,
                // A motion the controller refused did not happen: the touch
                // fails, the collection goes on.
                Err(Fault::Refused(reason)) => TouchOutcome::Failed { reason: reason.to_string() },
                Err(fault) => {
                    tracing::error!(index, %plane, %fault, "collection stopped by a controller fault");
                    report.ended = Ended::Fault(fault);
                    return Ok(report);
                }
            };
            progress.touch_done(index, &plane, total, &outcome);
            // A touch whose readings were taken before a fault is recorded
            // like any other, and then the fault ends the collection.
            let (outcome, then) = match outcome {
                TouchOutcome::TouchedThenFault { readings, resolution_mm, motions, fault } => (TouchOutcome::Touched { readings, resolution_mm, motions }, Some(fault)),
                o => (o, None),
            };
            match outcome {
                TouchOutcome::Touched { readings, resolution_mm, motions } => {
                    deepest[plane_index] = deepest[plane_index].min(clearance_of(plan, &plan.planes[plane_index], 0.0, &readings.location));
                    let t = Touch { index, plane: plane.clone(), joints_deg: readings.joints_deg, location: readings.location };
                    report.motions += u64::from(motions);
                    report.touches.push(t.clone());
                    report.resolutions_mm.push(resolution_mm);
                    report.next_index = index + 1;
                    if let Err(source) = sink.record(&t) {
                        return Err(SinkError { index, source, report: Box::new(report) });
                    }
                    if let Some(fault) = then {
                        tracing::error!(index, %plane, %fault, "collection stopped by a controller fault after the touch was recorded");
                        report.ended = Ended::Fault(fault);
                        return Ok(report);
                    }
                    done = true;
                    break;
                }
                TouchOutcome::TouchedThenFault { .. } => unreachable!("made a Touched above"),
                TouchOutcome::Failed { reason } => {
                    // A retry draws a new location: the failure is on disk
                    // first, with its reason.
                    if attempt + 1 < attempts && locations.location(plan, plane_index, index, attempt + 1).is_some() {
                        // Counted by the front end, recorded in the log: a
                        // refused approach is routine near the reach's edge.
                        tracing::info!(index, %plane, attempt, %reason, "touch attempt failed; drawing a new location");
                        report.redraws.push((index, plane.clone(), reason.clone()));
                        if let Err(source) = sink.record_redraw(index, &plane, attempt, &reason) {
                            return Err(SinkError { index, source, report: Box::new(report) });
                        }
                    } else {
                        tracing::info!(index, %plane, attempt, %reason, "touch attempt failed");
                    }
                    last_reason = reason;
                }
                TouchOutcome::Stopped => {
                    report.ended = Ended::Stopped;
                    return Ok(report);
                }
            }
        }
        if !done {
            tracing::warn!(index, %plane, reason = %last_reason, "touch given up");
            match give_up(plan, &mut report, sink, index, &plane, last_reason) {
                Ok(false) => {}
                Ok(true) => return Ok(report),
                Err(source) => return Err(SinkError { index, source, report: Box::new(report) }),
            }
        }
        if stop.stop_requested() {
            report.ended = Ended::Stopped;
            return Ok(report);
        }
    }
    Ok(report)
}
