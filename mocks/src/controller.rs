//! The controller's state machine, free of I/O: it takes parsed commands
//! (`probecal::link::val2::dialect::Command`) and answers with replies, time to wait,
//! or a motion to run, on top of the simulated world (`probecal::sim::World`).
//!
//! The controller knows only the nominal model (Table 5.1's links with its
//! current TOOL): it turns Cartesian targets into joints with the nominal
//! closed-form inverse (`inverse_nearest`, keeping the arm's configuration) and
//! reports locations with the nominal forward kinematics, while the world moves
//! the TRUE robot along the same joint path. A motion does not stop on the probe
//! signal unless a reaction is armed for it (`DO REACTI`, spec §3.1): the stop
//! then starts a trigger latency after the TRUE trigger and brakes from the
//! speed the arm had, so the arm ends past the trigger edge by what the
//! latency and the braking carry it (a reading after the stop is that wrong).
//! Otherwise it stops only for an abort, a power failure, a damaged probe, or
//! the probe's body meeting a solid of the world (a riser block:
//! `*Collision*`, spec §4: "the arm stopped").

use crate::scenario::{ProbeFault, Scenario};
use crate::timing::{MotionLimits, Profile};
use probecal::kinematics::presets::PUMA560_LINKS;
use probecal::kinematics::val2::Location;
use probecal::kinematics::{IkError, JointLimits, Joints, Pose, Robot, inverse_nearest};
use probecal::link::val2::dialect::{Accuracy, Command, ControllerError, ListedLocation, LocationName, ProbeState, Reply, Status, Target, ToolSource};
use probecal::sim::{JointPath, SweepEvent, TrueTouch, World};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::BTreeMap;
use std::time::Duration;

/// A true touch with the simulated time it happened at.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedTouch {
    pub at: Duration,
    pub touch: TrueTouch,
}

/// A `WHERE` as the truth saw it: what was printed, and how far the TRUE
/// ball was from switching the probe's signal at that moment.
#[derive(Debug, Clone, PartialEq)]
pub struct TrueReading {
    pub at: Duration,
    /// The location as printed (X Y Z O A T).
    pub location: [f64; 6],
    /// The joints as printed (degrees).
    pub joints: [f64; 6],
    /// The true ball's clearance from the trigger edge of the surface it is
    /// nearest, mm, along that surface's normal: positive off the surface
    /// (the distance still to go before the signal comes on), negative
    /// pressed past the edge; `None` with no surface in reach.
    pub edge_gap_mm: Option<f64>,
}

/// One executed line and what it cost on the simulated clock: from the end
/// of the previous line's reply to the end of this one's (its bytes in, the
/// echo, the controller's time, the reply), and the part of that on the line.
#[derive(Debug, Clone, PartialEq)]
pub struct CommandCost {
    pub text: String,
    /// The clock when its reply had been sent.
    pub done: Duration,
    pub total: Duration,
    pub line: Duration,
    /// The line's share of the clock when its reply had been sent.
    pub line_at: Duration,
}

/// Why a motion stops before its end.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    PowerLoss,
    ProbeDamage,
    /// The probe's body met a solid (a riser's wall or top, not with the ball).
    Collision,
    Abort,
    /// The armed reaction saw its signal: the arm braked to a stop.
    Reaction,
}

/// A motion that has been checked and planned, not yet run.
#[derive(Debug, Clone)]
pub struct MotionPlan {
    pub path: JointPath,
    pub profile: Profile,
    /// Planning time before the arm moves, s; settling after, s.
    pub planning_s: f64,
    pub settle_s: f64,
    /// A stop the world or a fault already decides: at this time into the
    /// motion (from its start, planning included), s.
    pub stop: Option<(f64, StopReason)>,
    /// Where a reaction's stop leaves the arm, as a fraction of the path (a
    /// braked stop ends further on than the profile at the time it ends).
    pub reaction_fraction: Option<f64>,
}

impl MotionPlan {
    /// The time the whole motion takes if nothing stops it, s.
    pub fn total_s(&self) -> f64 {
        self.planning_s + self.profile.duration() + self.settle_s
    }

    /// When the motion ends: at its planned stop or at its end, s.
    pub fn end_s(&self) -> f64 {
        self.stop.map_or(self.total_s(), |(t, _)| t.min(self.total_s()))
    }

    /// The path fraction reached at time `t` into the motion.
    fn fraction_at(&self, t: f64) -> f64 {
        self.profile.fraction_at(t - self.planning_s)
    }
}

/// What a command asks of the I/O layer.
#[derive(Debug)]
pub enum Step {
    /// Reply now.
    Reply(Reply),
    /// Wait this long, then reply (DELAY, CALIBRATE).
    Wait(Duration, Reply),
    /// Run this motion (the I/O layer watches for ABORT), then call
    /// [`Controller::finish_motion`].
    Motion(MotionPlan),
}

/// The controller.
#[derive(Debug, Clone)]
pub struct Controller {
    pub world: World,
    /// Table 5.1's links without a tool: the controller's own model of the arm.
    nominal: Robot,
    pub power: bool,
    pub calibrated: bool,
    pub speed: f64,
    pub accuracy: Accuracy,
    tool_values: [f64; 6],
    tool: Pose,
    locations: BTreeMap<String, [f64; 6]>,
    points: BTreeMap<String, [f64; 6]>,
    pub last_error: Option<ControllerError>,
    pub limits: MotionLimits,
    probe_fault: ProbeFault,
    power_loss_at_motion: Option<u64>,
    power_loss_fraction: f64,
    injected: BTreeMap<u64, String>,
    /// Commands executed and motions started, from 1.
    pub commands: u64,
    pub motions: u64,
    /// The simulated clock: everything the controller and its line have spent.
    pub clock: Duration,
    /// The part of `clock` spent on bytes on the line.
    pub line_clock: Duration,
    pub touches: Vec<TimedTouch>,
    /// Every `WHERE` answered, with the truth beside it.
    pub readings: Vec<TrueReading>,
    /// Every line executed, with its cost (a capture with the mock's costs).
    pub costs: Vec<CommandCost>,
    /// The reaction armed for the next motion (`DO REACTI n`).
    pub reaction: Option<i32>,
    /// Draws the trigger latency of each reaction.
    rng: ChaCha8Rng,
}

fn map_ik(e: IkError) -> ControllerError {
    match e {
        IkError::JointLimit { .. } => ControllerError::JointLimit,
        _ => ControllerError::LocationOutOfRange,
    }
}

impl Controller {
    /// The controller of a checked scenario, its world drawn from `seed`.
    pub fn new(scenario: &Scenario, seed: u64) -> Result<Controller, probecal::sim::SimError> {
        let c = &scenario.controller;
        let q = c.joints_deg.map(f64::to_radians);
        let mut world = World::new(&scenario.world, seed, q)?;
        for name in &scenario.faults.no_plate {
            if let Some(i) = world.plane_index(name) {
                world.planes[i].present = false;
            }
        }
        let lower = |m: &BTreeMap<String, [f64; 6]>| m.iter().map(|(k, v)| (k.to_lowercase(), *v)).collect();
        Ok(Controller {
            world,
            nominal: Robot::new(PUMA560_LINKS),
            power: c.power,
            calibrated: c.calibrated,
            speed: c.speed,
            accuracy: Accuracy::Fine,
            tool_values: c.tool,
            tool: location(&c.tool).to_pose(),
            locations: lower(&c.locations),
            points: lower(&c.precision_points),
            last_error: None,
            limits: MotionLimits::default(),
            probe_fault: scenario.faults.probe,
            power_loss_at_motion: scenario.faults.power_loss_at_motion,
            power_loss_fraction: scenario.faults.power_loss_fraction.unwrap_or(0.5),
            injected: scenario.faults.error_replies.iter().map(|e| (e.command, e.text.clone())).collect(),
            commands: 0,
            motions: 0,
            clock: Duration::ZERO,
            line_clock: Duration::ZERO,
            touches: Vec::new(),
            readings: Vec::new(),
            costs: Vec::new(),
            reaction: None,
            // Its own stream of the seed: arming reactions leaves the world's
            // draws as they were.
            rng: ChaCha8Rng::seed_from_u64(seed ^ 0x7eac_71a1_a7e0_c7ed),
        })
    }

    /// The nominal TOOL frame at joints `q`: what the controller believes.
    pub fn nominal_tool_pose(&self, q: &Joints) -> Pose {
        self.nominal.fk(q) * self.tool
    }

    /// The location WHERE prints for joints `q` (unrounded; the reply rounds).
    fn location_values(&self, q: &Joints) -> [f64; 6] {
        let l = Location::from_pose(&self.nominal_tool_pose(q));
        [l.x, l.y, l.z, l.o, l.a, l.t]
    }

    /// The probe signal as the controller reads input 1001.
    pub fn probe_signal(&self) -> bool {
        match self.probe_fault {
            ProbeFault::None => self.world.signal(),
            ProbeFault::NeverTriggers => false,
            ProbeFault::StuckOn => true,
        }
    }

    fn probe_state(&self) -> ProbeState {
        if self.world.damaged() {
            ProbeState::Damaged
        } else if self.probe_signal() {
            ProbeState::On
        } else {
            ProbeState::Off
        }
    }

    /// Joints for a nominal TOOL pose, near the current ones.
    fn ik(&self, pose: &Pose, near: &Joints) -> Result<Joints, ControllerError> {
        let flange = pose * self.tool.inverse();
        inverse_nearest(&self.nominal, &flange, near, &JointLimits::PUMA560).map_err(map_ik)
    }

    fn fail(&mut self, e: ControllerError) -> Step {
        self.last_error = Some(e.clone());
        Step::Reply(Reply::Error(e))
    }

    /// Executes one line, counted as command number `self.commands + 1`. A parse
    /// error is answered with its error line.
    pub fn execute_line(&mut self, parsed: Result<Command, probecal::link::val2::dialect::ParseError>) -> Step {
        self.commands += 1;
        if let Some(text) = self.injected.get(&self.commands).cloned() {
            return self.fail(ControllerError::from_text(&text));
        }
        match parsed {
            Ok(cmd) => self.execute(cmd),
            Err(e) => self.fail(e.controller_error()),
        }
    }

    /// Executes one parsed command.
    pub fn execute(&mut self, cmd: Command) -> Step {
        let here = self.world.reading();
        match cmd {
            Command::Blank => Step::Reply(Reply::Ok),
            Command::Where => {
                let location = printed(self.location_values(&here), 2);
                let st = self.world.scene().state(&self.world.true_joints());
                let edge_gap_mm = st.surface.map(|_| self.world.probe_state().threshold_mm - st.penetration_mm);
                let joints = printed(here.map(f64::to_degrees), 3);
                self.readings.push(TrueReading { at: self.clock, location, joints, edge_gap_mm });
                Step::Reply(Reply::Where { location, joints })
            }
            Command::Here(LocationName::Transformation(n)) => {
                let v = self.location_values(&here);
                self.locations.insert(n, v);
                Step::Reply(Reply::Ok)
            }
            Command::Here(LocationName::PrecisionPoint(n)) => {
                self.points.insert(n, here.map(f64::to_degrees));
                Step::Reply(Reply::Ok)
            }
            Command::Speed { percent, .. } => {
                self.speed = percent;
                Step::Reply(Reply::Ok)
            }
            Command::ShowTool => Step::Reply(Reply::Tool(self.tool_values)),
            Command::SetTool(src) => {
                let v = match src {
                    ToolSource::Trans(v) => v,
                    ToolSource::Named(n) => match self.locations.get(&n.to_lowercase()) {
                        Some(v) => *v,
                        None => return self.fail(ControllerError::UndefinedLocation),
                    },
                };
                self.tool_values = v;
                self.tool = location(&v).to_pose();
                Step::Reply(Reply::Ok)
            }
            Command::Fine { .. } => {
                self.accuracy = Accuracy::Fine;
                Step::Reply(Reply::Ok)
            }
            Command::Coarse { .. } => {
                self.accuracy = Accuracy::Coarse;
                Step::Reply(Reply::Ok)
            }
            Command::TypeSignal(n) => {
                // Only input 1001 (the probe) is wired; the others read off.
                let on = if n.abs() == probecal::link::val2::dialect::PROBE_SIGNAL { self.probe_signal() } else { false };
                Step::Reply(Reply::Signal(if n < 0 { !on } else { on }))
            }
            Command::ListL(names) => {
                let items: Option<Vec<ListedLocation>> = if names.is_empty() {
                    Some(
                        self.locations
                            .iter()
                            .map(|(k, v)| ListedLocation { name: LocationName::Transformation(k.clone()), values: *v })
                            .chain(self.points.iter().map(|(k, v)| ListedLocation { name: LocationName::PrecisionPoint(k.clone()), values: *v }))
                            .collect(),
                    )
                } else {
                    names.into_iter().map(|n| self.lookup(&n).map(|values| ListedLocation { name: n, values })).collect()
                };
                let items = items.map(|v| {
                    v.into_iter()
                        .map(|mut l| {
                            l.values = printed(l.values, if l.name.is_precision_point() { 3 } else { 2 });
                            l
                        })
                        .collect()
                });
                match items {
                    Some(items) => Step::Reply(Reply::Listing(items)),
                    None => self.fail(ControllerError::UndefinedLocation),
                }
            }
            Command::Point { to, from } => {
                if to.is_precision_point() != from.is_precision_point() {
                    return self.fail(ControllerError::InvalidSyntax);
                }
                let Some(v) = self.lookup(&from) else { return self.fail(ControllerError::UndefinedLocation) };
                match to {
                    LocationName::Transformation(n) => self.locations.insert(n, v),
                    LocationName::PrecisionPoint(n) => self.points.insert(n, v),
                };
                Step::Reply(Reply::Ok)
            }
            Command::EnablePower => {
                self.power = true;
                Step::Reply(Reply::Ok)
            }
            Command::DisablePower => {
                self.power = false;
                Step::Reply(Reply::Ok)
            }
            Command::Calibrate => {
                if !self.power {
                    return self.fail(ControllerError::ArmPowerOff);
                }
                self.calibrated = true;
                Step::Wait(Duration::from_secs_f64(self.limits.calibrate_s), Reply::Ok)
            }
            Command::Status => Step::Reply(Reply::Status(Status {
                power: self.power,
                calibrated: self.calibrated,
                speed: self.speed,
                accuracy: self.accuracy,
                tool: self.tool_values,
                probe: self.probe_state(),
                last_error: self.last_error.clone(),
                // The simulated controller's clock (spec §5.4): what a host
                // measures a cycle in, where the wall clock runs at
                // `--time-scale`.
                clock_s: Some(self.clock.as_secs_f64()),
            })),
            Command::Abort => {
                // Clears a latched fault other than a damaged probe.
                if self.last_error != Some(ControllerError::ProbeDamaged) {
                    self.last_error = None;
                }
                Step::Reply(Reply::Ok)
            }
            Command::Delay(s) => Step::Wait(Duration::from_secs_f64(s), Reply::Ok),
            Command::ReactI(n) => {
                self.reaction = Some(n);
                Step::Reply(Reply::Ok)
            }
            Command::Move(t) => self.plan(t, false),
            Command::Moves(t) => self.plan(t, true),
        }
    }

    fn lookup(&self, n: &LocationName) -> Option<[f64; 6]> {
        match n {
            LocationName::Transformation(k) => self.locations.get(k).copied(),
            LocationName::PrecisionPoint(k) => self.points.get(k).copied(),
        }
    }

    /// Checks and plans a motion.
    fn plan(&mut self, target: Target, straight: bool) -> Step {
        // A reaction is armed for one motion: this one, even if it is refused.
        let reaction = self.reaction.take();
        if !self.power {
            return self.fail(ControllerError::ArmPowerOff);
        }
        if !self.calibrated {
            return self.fail(ControllerError::NotCalibrated);
        }
        if self.world.damaged() {
            return self.fail(ControllerError::ProbeDamaged);
        }
        let here = self.world.reading();
        let from_pose = self.nominal_tool_pose(&here);
        // The target as joints (a precision point) or as a nominal pose.
        let (joints, pose) = match target {
            Target::Named(LocationName::PrecisionPoint(n)) => match self.points.get(&n) {
                Some(v) => {
                    let q = v.map(f64::to_radians);
                    if let Err(e) = JointLimits::PUMA560.check(&q) {
                        return self.fail(map_ik(e));
                    }
                    (Some(q), self.nominal_tool_pose(&q))
                }
                None => return self.fail(ControllerError::UndefinedLocation),
            },
            Target::Named(LocationName::Transformation(n)) => match self.locations.get(&n) {
                Some(v) => (None, location(v).to_pose()),
                None => return self.fail(ControllerError::UndefinedLocation),
            },
            Target::Trans(v) => (None, location(&v).to_pose()),
            Target::Shift(d) => {
                let mut p = from_pose;
                p.translation.vector += nalgebra::Vector3::new(d[0], d[1], d[2]);
                (None, p)
            }
        };
        let l = self.limits;
        let scale = self.speed / 100.0;
        let (path, profile) = if straight {
            let path = match JointPath::cartesian_line(&from_pose, &pose, here, 2.0, 0.5f64.to_radians(), |p, q| self.ik(p, q)) {
                Ok(p) => p,
                Err(e) => return self.fail(e),
            };
            let length = (pose.translation.vector - from_pose.translation.vector).norm();
            let angle = from_pose.rotation.angle_to(&pose.rotation).to_degrees();
            let profile = Profile::slowest([
                Profile { distance: length, speed: l.cartesian_speed_mm_s * scale, accel: l.cartesian_accel_mm_s2 },
                Profile { distance: angle, speed: l.rotation_speed_deg_s * scale, accel: l.rotation_accel_deg_s2 },
            ]);
            (path, profile)
        } else {
            let to = match joints {
                Some(q) => q,
                None => match self.ik(&pose, &here) {
                    Ok(q) => q,
                    Err(e) => return self.fail(e),
                },
            };
            let profile = Profile::slowest((0..6).map(|i| Profile {
                distance: (to[i] - here[i]).abs().to_degrees(),
                speed: l.joint_speed_deg_s[i] * scale,
                accel: l.joint_accel_deg_s2[i],
            }));
            (JointPath::Line { from: here, to }, profile)
        };
        self.motions += 1;
        let settle_s = match self.accuracy {
            Accuracy::Fine => l.settle_fine_s,
            Accuracy::Coarse => l.settle_coarse_s,
        };
        let mut plan = MotionPlan { path, profile, planning_s: l.planning_s, settle_s, stop: None, reaction_fraction: None };
        // A stylus driven past its over-travel stops the arm there: find where,
        // on a copy of the world.
        let mut preview = self.world.clone();
        let r = preview.execute(&plan.path, None);
        let damage = r.sweep.events.iter().find_map(|e| if let SweepEvent::Damage { s, .. } = e { Some(*s) } else { None });
        if let Some(n) = reaction {
            self.react(&mut plan, n, &r.sweep.events);
        }
        if let Some(s) = damage.filter(|s| plan.reaction_fraction.is_none_or(|f| *s < f)) {
            plan.stop = Some((plan.planning_s + profile.time_at(s), StopReason::ProbeDamage));
            plan.reaction_fraction = None;
        }
        // The body driven into a block stops the arm where it meets it, if
        // nothing stopped it before.
        if let Some(s) = self.world.collision_along(&plan.path) {
            let t = plan.planning_s + profile.time_at(s);
            let before = match plan.stop {
                None => true,
                Some((_, StopReason::Reaction)) => plan.reaction_fraction.is_none_or(|f| s < f),
                Some((u, _)) => t < u,
            };
            if before {
                plan.stop = Some((t, StopReason::Collision));
                plan.reaction_fraction = None;
            }
        }
        if self.power_loss_at_motion == Some(self.motions) {
            let t = plan.planning_s + self.power_loss_fraction * profile.duration();
            if plan.stop.is_none_or(|(s, _)| t < s) {
                plan.stop = Some((t, StopReason::PowerLoss));
            }
        }
        Step::Motion(plan)
    }

    /// Plans the stop of a motion with a reaction armed on signal `n`: when
    /// the signal is already in the state the reaction waits for, the arm
    /// does not move; otherwise from the first change to it along the path
    /// (the TRUE trigger or release of the preview `events`), a latency
    /// drawn from [`MotionLimits::reaction_latency_s`], then braking from the
    /// speed at that moment. A stop that would come after the motion's end
    /// changes nothing.
    fn react(&mut self, plan: &mut MotionPlan, n: i32, events: &[SweepEvent]) {
        let wanted = n > 0;
        if n.abs() != probecal::link::val2::dialect::PROBE_SIGNAL {
            // Only the probe is wired: the other inputs read off.
            if !wanted {
                plan.stop = Some((plan.planning_s, StopReason::Reaction));
                plan.reaction_fraction = Some(0.0);
            }
            return;
        }
        if self.probe_signal() == wanted {
            plan.stop = Some((plan.planning_s, StopReason::Reaction));
            plan.reaction_fraction = Some(0.0);
            return;
        }
        // A probe that never triggers, or stays on, is what the controller sees.
        let change = match self.probe_fault {
            ProbeFault::None => events.iter().find_map(|e| match e {
                SweepEvent::Trigger { s, .. } if wanted => Some(*s),
                SweepEvent::Release { s, .. } if !wanted => Some(*s),
                _ => None,
            }),
            ProbeFault::NeverTriggers | ProbeFault::StuckOn => None,
        };
        let Some(s) = change else { return };
        let (lo, hi) = self.limits.reaction_latency_s;
        let latency = if hi > lo { self.rng.random_range(lo..hi) } else { lo };
        let seen = plan.profile.time_at(s) + latency;
        if seen >= plan.profile.duration() {
            return;
        }
        let (fraction, braking) = plan.profile.stop_from(seen);
        plan.stop = Some((plan.planning_s + seen + braking + plan.settle_s, StopReason::Reaction));
        plan.reaction_fraction = Some(fraction);
    }

    /// Runs a planned motion to its end, or to `abort_at` s into it if an ABORT
    /// came first. Returns the reply and how long the motion took, s. `start` is
    /// the simulated time the motion began, for the touch records.
    pub fn finish_motion(&mut self, plan: &MotionPlan, abort_at: Option<f64>, start: Duration) -> (Reply, f64) {
        let mut stop = plan.stop.filter(|(t, _)| *t < plan.total_s());
        if let Some(t) = abort_at {
            if t < plan.end_s() {
                stop = Some((t, StopReason::Abort));
            }
        }
        let (fraction, elapsed) = match stop {
            Some((t, StopReason::Reaction)) => (plan.reaction_fraction.unwrap_or_else(|| plan.fraction_at(t)), t),
            Some((t, _)) => (plan.fraction_at(t), t),
            None => (1.0, plan.total_s()),
        };
        let report = self.world.execute(&plan.path, if fraction < 1.0 || stop.is_some() { Some(fraction) } else { None });
        for (e, touch) in report.sweep.events.iter().filter(|e| matches!(e, SweepEvent::Trigger { .. })).zip(report.touches) {
            let at = start + Duration::from_secs_f64(plan.planning_s + plan.profile.time_at(e.s()));
            self.touches.push(TimedTouch { at, touch });
        }
        let reply = match stop.map(|(_, r)| r) {
            // Stopped by its reaction: the motion is done (VAL II would go on
            // to the reaction's program; the host asks the signal).
            None | Some(StopReason::Reaction) => Reply::Ok,
            Some(StopReason::Abort) => Reply::Error(ControllerError::Aborted),
            Some(StopReason::PowerLoss) => {
                self.power = false;
                Reply::Error(ControllerError::PowerFailure)
            }
            Some(StopReason::ProbeDamage) => Reply::Error(ControllerError::ProbeDamaged),
            Some(StopReason::Collision) => Reply::Error(ControllerError::Collision),
        };
        if let Reply::Error(e) = &reply {
            self.last_error = Some(e.clone());
        }
        (reply, elapsed)
    }
}

/// Values rounded as the controller prints them (X Y Z to 2 decimals, angles to
/// 3), with no negative zero: VAL prints 0.000, not -0.000, for a value that
/// rounds to zero.
fn printed(mut v: [f64; 6], first_decimals: i32) -> [f64; 6] {
    for (i, x) in v.iter_mut().enumerate() {
        let d = if i < 3 { first_decimals } else { 3 };
        let s = 10f64.powi(d);
        *x = (*x * s).round() / s + 0.0;
    }
    v
}

fn location(v: &[f64; 6]) -> Location {
    Location::new(v[0], v[1], v[2], v[3], v[4], v[5])
}
