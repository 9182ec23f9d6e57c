//! The recovery policy (`protocols/val2/spec.md` §6): a query or a setting
//! is tried again after any fault on the line; a motion is sent again only
//! when its line was cancelled unexecuted or `WHERE` shows the arm did not
//! move, taken as done when `WHERE` shows it at the target, and otherwise
//! reported with where the arm is; readings without a checksum are taken
//! until they agree ([`consensus`]).

use tracing::{info, warn};

use super::super::dialect::{Command, CommandClass, ControllerError, LocationName, Reply, ReplyError, Target};
use super::{Link, LineFault, LinkError};
use crate::agent::controller::Readings;
use crate::kinematics::transform::rotation_angle_between;
use crate::kinematics::val2::Location;
use crate::link::transport::Transport;

/// What reply a command expects.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Expect {
    Ok,
    Where,
    Tool,
    Signal,
    Listing,
    Status,
}

impl Expect {
    pub(super) fn name(self) -> &'static str {
        match self {
            Expect::Ok => "no output",
            Expect::Where => "a WHERE block",
            Expect::Tool => "a TOOL block",
            Expect::Signal => "a signal value",
            Expect::Listing => "a listing",
            Expect::Status => "a STATUS block",
        }
    }

    pub(super) fn accepts(self, r: &Reply) -> bool {
        matches!(
            (self, r),
            (_, Reply::Error(_))
                | (Expect::Ok, Reply::Ok)
                | (Expect::Where, Reply::Where { .. })
                | (Expect::Tool, Reply::Tool(_))
                | (Expect::Signal, Reply::Signal(_))
                | (Expect::Listing, Reply::Listing(_))
                | (Expect::Status, Reply::Status(_))
        )
    }
}

/// How one attempt failed: whether the controller may have executed the line
/// decides what recovery is safe.
pub(super) enum AttemptError {
    /// The line was cancelled before its CR: it was not executed.
    NotExecuted(LineFault),
    /// The CR went out (or an echo showed an unexpected line end): the line
    /// may have been executed.
    MaybeExecuted(LineFault),
    Fatal(LinkError),
}

impl From<LinkError> for AttemptError {
    fn from(e: LinkError) -> Self {
        AttemptError::Fatal(e)
    }
}

/// What `WHERE` says about a motion whose reply was lost.
#[derive(Debug, PartialEq)]
enum Verdict {
    Reached,
    /// A guarded step of unknown start, its reaction's input in the state
    /// it waits for: over, wherever it stopped.
    Reacted,
    /// A guarded release of unknown start with the input still on: over,
    /// without the release.
    Unreleased,
    /// A shift of unknown start after which an input read before it has
    /// changed: the arm moved, so the shift ran, to its end.
    InputChanged,
    NotMoved,
    Unknown,
}

impl<S: Transport> Link<S> {
    /// `WHERE`, read until the readings agree (see [`consensus`]). The dialect
    /// has no checksum, so a dropped or garbled digit (`604.19` → `60.19`,
    /// `604.29`) still parses. With the arm standing still every reading shows
    /// the same values, and a fault spoils one or two of a reading's twelve; on
    /// a line that drops one byte in a hundred, nine readings in ten are spoilt,
    /// and the few ways a number can lose a byte and still parse (a sign, a
    /// leading digit, the point) make two spoilt readings agree often enough
    /// (5 in 400 confirmations, measured on the mock) that "two agree" is not
    /// enough. A reading that fails outright (echo, timeout, garbled block) is
    /// re-read after a resynchronisation, with backoff, within
    /// `confirm_readings` attempts.
    /// This is what a touch is recorded with, and what settles a motion whose
    /// reply was lost.
    pub async fn where_confirmed(&mut self) -> Result<Readings, LinkError> {
        let line = self.encode(&Command::Where)?;
        let mut seen: Vec<Readings> = Vec::new();
        let (mut faults, mut in_a_row) = (0u32, 0u32);
        let mut last_fault = None;
        for _ in 0..self.cfg.confirm_readings {
            if in_a_row > 0 {
                self.back_off(in_a_row).await;
            }
            match self.attempt_with_sync(&line, CommandClass::Query, Expect::Where).await? {
                Ok(Reply::Where { location, joints }) => {
                    in_a_row = 0;
                    let w = Readings { location, joints_deg: joints };
                    if seen.first().is_some_and(|first| *first != w) {
                        warn!(port = %self.port, first = ?seen[0], other = ?w, "WHERE readings of a still arm differ; reading again");
                        self.stats.faults += 1;
                    }
                    seen.push(w);
                    let fields: Vec<[f64; 12]> = seen.iter().map(|w| std::array::from_fn(|k| if k < 6 { w.location[k] } else { w.joints_deg[k - 6] })).collect();
                    // While the line is spoiling readings (one of this
                    // confirmation's failed, or two differ), two readings
                    // spoilt the same way (a lost `2` in -250.00, twice)
                    // happen: three must agree then. Two clean ones in a row
                    // are enough.
                    let spoiling = faults > 0 || seen.iter().any(|r| *r != seen[0]);
                    let agree = if spoiling { 3 } else { 2 };
                    if let Some(v) = consensus_of(&fields, agree) {
                        let w = Readings { location: std::array::from_fn(|k| v[k]), joints_deg: std::array::from_fn(|k| v[k + 6]) };
                        self.last_where = Some(w);
                        self.reckoned = Some(w.location);
                        return Ok(w);
                    }
                }
                Ok(Reply::Error(ControllerError::Other(text))) => {
                    // An error text the dialect does not know may be a garbled reading.
                    faults += 1;
                    in_a_row += 1;
                    last_fault = Some(LineFault::Garbled(ReplyError::Malformed { line: 1, text, reason: "unknown error text".into() }));
                }
                Ok(Reply::Error(error)) => return Err(LinkError::Controller { command: line, port: self.port.clone(), error }),
                Ok(other) => unreachable!("attempt returns only the expected reply, got {other:?}"),
                Err(f) => {
                    warn!(port = %self.port, fault = %f, "WHERE reading lost; reading again");
                    faults += 1;
                    in_a_row += 1;
                    last_fault = Some(f);
                }
            }
        }
        Err(LinkError::Unsteady { port: self.port.clone(), attempts: self.cfg.confirm_readings, readings: seen.len() as u32, faults, last_fault })
    }

    /// `LISTL name` of one location, read until the listings agree (see
    /// [`consensus`]). Like `WHERE`, a listing has no checksum: a dropped digit
    /// must not make the agent check a move other than the one it sends. A
    /// listing whose name was spoilt on the line is read again.
    pub async fn listl_confirmed(&mut self, name: &LocationName) -> Result<[f64; 6], LinkError> {
        let mut seen: Vec<[f64; 6]> = Vec::new();
        for _ in 0..self.cfg.confirm_readings {
            let listed = self.listl(std::slice::from_ref(name)).await?;
            let Some(values) = listed.into_iter().find(|l| l.name == *name).map(|l| l.values) else { continue };
            seen.push(values);
            if let Some(v) = consensus(&seen) {
                return Ok(v);
            }
        }
        Err(LinkError::ListingUnsteady { port: self.port.clone(), name: name.clone(), listings: seen.len() as u32 })
    }

    /// Waits before attempt `n + 1` after `n` faults in a row. A single fault
    /// is retried at once: on a line that loses bytes at random, a second in a
    /// row is the first sign of a burst worth waiting out.
    pub(super) async fn back_off(&self, n: u32) {
        if n < 2 {
            return;
        }
        let d = self.cfg.backoff.saturating_mul(1u32 << (n - 2).min(16)).min(self.cfg.backoff_max);
        if !d.is_zero() {
            tokio::time::sleep(d).await;
        }
    }

    pub(super) fn encode(&self, command: &Command) -> Result<String, LinkError> {
        command.encode().map_err(|source| LinkError::Encode { command: format!("{command:?}"), source })
    }

    pub(super) async fn setting(&mut self, command: Command) -> Result<(), LinkError> {
        self.run(&command, Expect::Ok).await.map(|_| ())
    }

    /// A query or a setting: both are safe to repeat, so any fault on the line
    /// is answered by synchronising and trying again.
    pub(super) async fn run(&mut self, command: &Command, expect: Expect) -> Result<Reply, LinkError> {
        debug_assert!(!command.is_motion(), "motions go through Link::motion");
        if matches!(command, Command::Point { .. }) {
            // `POINT to = from` may redefine where the arm was taken to be.
            self.at_named = None;
        }
        let line = self.encode(command)?;
        let class = command.class();
        let mut fault = None;
        for attempt in 0..=self.cfg.retries {
            if attempt > 0 {
                self.back_off(attempt).await;
            }
            match self.attempt_with_sync(&line, class, expect).await? {
                // An error text the dialect does not know may be a garbled one.
                Ok(Reply::Error(ControllerError::Other(text))) if attempt < self.cfg.retries => {
                    warn!(port = %self.port, command = %line, %text, "unknown error text; trying again");
                    fault = Some(LineFault::Garbled(ReplyError::Malformed { line: 1, text, reason: "unknown error text".into() }));
                }
                Ok(Reply::Error(error)) => return Err(LinkError::Controller { command: line, port: self.port.clone(), error }),
                Ok(reply) => return Ok(reply),
                Err(f) => {
                    warn!(port = %self.port, command = %line, fault = %f, attempt, "fault on the line; trying again");
                    fault = Some(f);
                }
            }
        }
        let fault = fault.expect("the loop runs at least once and records a fault before it ends");
        Err(LinkError::Exhausted { command: line, port: self.port.clone(), attempts: self.cfg.retries + 1, fault })
    }

    /// One attempt; after a fault the line is resynchronised before this returns,
    /// so that the next command starts clean. The fault comes back as `Err` of the
    /// inner result; a fatal error as the outer one.
    pub(super) async fn attempt_with_sync(&mut self, line: &str, class: CommandClass, expect: Expect) -> Result<Result<Reply, LineFault>, LinkError> {
        let r = self.attempt(line, class, expect).await;
        if matches!(r, Err(AttemptError::NotExecuted(_) | AttemptError::MaybeExecuted(_))) {
            self.stats.faults += 1;
            self.stats.resyncs += 1;
        }
        match r {
            Ok(r) => Ok(Ok(r)),
            Err(AttemptError::Fatal(e)) => Err(e),
            Err(AttemptError::NotExecuted(f)) => {
                self.sync(CommandClass::Query).await?;
                Ok(Err(f))
            }
            Err(AttemptError::MaybeExecuted(f)) => {
                // The controller may still be busy with it (a motion, a
                // calibration): it answers the synchronisation only when done.
                self.sync(class).await?;
                Ok(Err(f))
            }
        }
    }

    /// A motion: sent again only when the line was cancelled unexecuted, or when
    /// `WHERE` shows the arm did not move; taken as done when `WHERE` shows it at
    /// the target; otherwise reported with the location found. After a lost or
    /// garbled reply the link re-reads (a resynchronisation that waits as long as
    /// a motion may take, then a confirmed `WHERE`) rather than re-sends.
    pub(super) async fn motion(&mut self, command: Command) -> Result<(), LinkError> {
        let line = self.encode(&command)?;
        let from = Start { before: self.last_where.take(), reckoned: self.reckoned.take(), named: self.at_named.take(), input: self.last_input.take() };
        let mut last = None;
        for attempt in 0..=self.cfg.retries {
            if attempt > 0 {
                self.back_off(attempt).await;
            }
            if let Some(n) = self.guarded {
                // A reaction lasts one motion: armed for this attempt.
                self.setting(Command::ReactI(n)).await?;
            }
            match self.attempt(&line, CommandClass::Motion, Expect::Ok).await {
                Ok(Reply::Error(ControllerError::Other(text))) => {
                    // An error text the dialect does not know may be a spoilt one
                    // (`*Joint limi*`): the motion may or may not have run.
                    self.stats.faults += 1;
                    let f = LineFault::Garbled(ReplyError::Malformed { line: 1, text, reason: "unknown error text".into() });
                    match self.settle(&command, &line, &from, f).await? {
                        None => return Ok(self.completed(&command)),
                        Some(f) => last = Some(f),
                    }
                }
                Ok(Reply::Error(error)) => {
                    if matches!(error, ControllerError::LocationOutOfRange | ControllerError::JointLimit) {
                        // Refused before it started: the arm is where it was.
                        self.last_where = from.before;
                        self.reckoned = from.reckoned;
                        self.at_named = from.named;
                        self.last_input = from.input;
                    }
                    return Err(LinkError::Controller { command: line, port: self.port.clone(), error });
                }
                Ok(_) => {
                    self.reckoned = if self.guarded.is_some() { None } else { reckon(&command, from.reckoned) };
                    return Ok(self.completed(&command));
                }
                Err(AttemptError::Fatal(e)) => return Err(e),
                Err(AttemptError::NotExecuted(f)) => {
                    self.stats.faults += 1;
                    self.stats.resyncs += 1;
                    warn!(port = %self.port, command = %line, fault = %f, "motion line cancelled before execution; sending it again");
                    self.sync(CommandClass::Query).await?;
                    last = Some(f);
                }
                Err(AttemptError::MaybeExecuted(f)) => {
                    self.stats.resyncs += 1;
                    let silent = matches!(&f, LineFault::ReplyTimeout { got, .. } if got.is_empty());
                    let heard = self.sync_heard(CommandClass::Motion).await?;
                    if silent && late_ok(&heard) {
                        // Not lost, only longer than the paced wait (pace.rs):
                        // the motion's OK, then the answers to our Ctrl-U CRs,
                        // which the controller gives once the arm has stopped.
                        self.reckoned = if self.guarded.is_some() { None } else { reckon(&command, from.reckoned) };
                        return Ok(self.completed(&command));
                    }
                    self.stats.faults += 1;
                    match self.settle(&command, &line, &from, f).await? {
                        None => return Ok(self.completed(&command)),
                        Some(f) => last = Some(f),
                    }
                }
            }
        }
        let fault = last.expect("the loop records a fault before it goes round again");
        Err(LinkError::Exhausted { command: line, port: self.port.clone(), attempts: self.cfg.retries + 1, fault })
    }

    /// Notes a motion done (its reckoned location already set, by `reckon` or
    /// by the confirmed `WHERE` that settled it): which named location it went
    /// to, if any.
    fn completed(&mut self, command: &Command) {
        self.at_named = match command {
            Command::Move(Target::Named(name)) | Command::Moves(Target::Named(name)) => Some(name.clone()),
            _ => None,
        };
        self.stats.motions_done += 1;
    }

    /// Settles a motion whose reply was lost or spoilt by a confirmed `WHERE`:
    /// `None` when it ran, `Some(fault)` when it did not and may be sent again,
    /// an error when `WHERE` cannot tell.
    ///
    /// A motion shown not to have run is sent again as often as the attempts
    /// allow, not once: each verdict is made afresh against where the arm was
    /// before the first attempt, so a motion is never run twice however many
    /// times it is sent. A controller refusing it (`*Joint limit*`) while the
    /// line spoils the refusal's text is the usual cause, and the refusal
    /// comes through whole on a later attempt.
    async fn settle(&mut self, command: &Command, line: &str, from: &Start, f: LineFault) -> Result<Option<LineFault>, LinkError> {
        // One reading could be a spoilt one: confirmed, or no verdict.
        let now = self.where_confirmed().await?;
        match self.verdict(command, from, &now).await? {
            Verdict::Reached => {
                self.stats.motions_confirmed_by_where += 1;
                info!(port = %self.port, command = %line, fault = %f, "motion reply lost; WHERE shows the arm at the target");
                Ok(None)
            }
            Verdict::Reacted => {
                self.stats.motions_confirmed_by_where += 1;
                info!(port = %self.port, command = %line, fault = %f, "guarded motion reply lost; WHERE shows the arm stopped and the signal in the state the reaction waited for");
                Ok(None)
            }
            Verdict::Unreleased => {
                self.stats.motions_confirmed_by_where += 1;
                warn!(port = %self.port, command = %line, fault = %f, "guarded release reply lost; the probe is still on: taken as a release that ended pressed (it may not have moved), not sent again");
                Ok(None)
            }
            Verdict::InputChanged => {
                self.stats.motions_confirmed_by_where += 1;
                info!(port = %self.port, command = %line, fault = %f, "motion reply lost; the signal read before it has changed, so it ran");
                Ok(None)
            }
            Verdict::NotMoved => {
                warn!(port = %self.port, command = %line, fault = %f, "motion reply lost; WHERE shows the arm did not move; sending it again");
                self.stats.motions_resent += 1;
                // `from` proves where the arm is, for the next verdict.
                self.last_where = None;
                self.reckoned = None;
                Ok(Some(f))
            }
            Verdict::Unknown => Err(LinkError::MotionUnconfirmed { command: line.to_string(), port: self.port.clone(), fault: f, now }),
        }
    }

    async fn verdict(&mut self, command: &Command, from: &Start, now: &Readings) -> Result<Verdict, LinkError> {
        let (Command::Move(target) | Command::Moves(target)) = command else {
            return Ok(Verdict::Unknown);
        };
        let (before, reckoned) = (from.before.as_ref(), from.reckoned);
        let mut target_values = None;
        let reached = match target {
            Target::Trans(v) => Some(self.pose_close(&now.location, v)),
            // Without a WHERE since the last motion, where the arm should have
            // been tells where the step should have taken it.
            Target::Shift(d) => before.map(|b| b.location).or(reckoned).map(|from| {
                let mut expected = from;
                for k in 0..3 {
                    expected[k] += d[k];
                }
                // A guarded step stops wherever the trigger came: anywhere
                // on its line is where it may have ended.
                if self.guarded.is_some() { self.on_line(&now.location, &from, &expected) } else { self.pose_close(&now.location, &expected) }
            }),
            // The listing is read until it agrees, like WHERE: a spoilt digit
            // in it would make a motion that ran look as if it had not.
            Target::Named(name) => match self.listl_confirmed(name).await {
                Ok(values) => {
                    target_values = Some(values);
                    Some(if name.is_precision_point() { max_diff(&now.joints_deg, &values) <= self.cfg.joint_tolerance_deg } else { self.pose_close(&now.location, &values) })
                }
                Err(LinkError::Controller { .. }) => Some(false),
                Err(e) => return Err(e),
            },
        };
        if reached == Some(true) {
            return Ok(Verdict::Reached);
        }
        if reached.is_none()
            && let (Some(n), Target::Shift(_)) = (self.guarded, target)
        {
            // A guarded step with nothing to say where it started (after a
            // guarded stop, which is not reckoned, and no `WHERE` since):
            // its line is unknown, but its end is not. With the input in the
            // state the reaction waits for, the step is over at that state:
            // it ran and stopped there, or it never ran and, the input
            // already being in that state, sending it again would not move
            // the arm (spec §3.1). Either way the arm is where the completed
            // step leaves it. With the input in the other state the step may
            // not have run or may have run to its end without the trigger,
            // and that stays undecided — except for a release (n < 0: a step
            // away from the contact, stopping when the probe lets go). Still
            // pressed, the arm is somewhere between the step's start and its
            // end, which is what a release step that ran to its end without
            // the release leaves too: its caller reads the signal and goes on
            // away from the plate either way, so it is taken as over, and
            // not sent again.
            if self.signal(n).await? {
                return Ok(Verdict::Reacted);
            }
            if n < 0 {
                return Ok(Verdict::Unreleased);
            }
        }
        if reached.is_none()
            && self.guarded.is_none()
            && let (Some((input, was_on)), Target::Shift(_)) = (from.input, target)
        {
            // A shift with nothing to say where it started (a back-off from
            // a guarded stop), but an input read before it (the probe on,
            // pressed on the plate). Found changed, the arm moved: the shift
            // ran, and an unguarded motion that starts runs to its end (only
            // an error stops it short, which the next command meets again).
            // Unchanged, it may not have run, and that stays undecided.
            if self.signal(input as i32).await? != was_on {
                return Ok(Verdict::InputChanged);
            }
        }
        let mut unmoved = before.map(|b| max_diff(&b.joints_deg, &now.joints_deg) <= self.cfg.unmoved_tolerance_deg).or_else(|| match target {
            // No WHERE before it, but a shift of many tolerances that would have
            // left the arm far from where the last motions put it: WHERE showing
            // it still there proves it did not run (a refusal whose text was
            // spoilt, say).
            Target::Shift(d) if (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() > 4.0 * self.cfg.position_tolerance_mm => reckoned.map(|r| self.pose_close(&now.location, &r)),
            // The same for a transformation target far from where the arm
            // should be (a `*Joint limit*` refusal spoilt on the line).
            Target::Trans(v) => reckoned.filter(|r| distance_mm(v, r) > 4.0 * self.cfg.position_tolerance_mm).map(|r| self.pose_close(&now.location, &r)),
            _ => None,
        });
        if unmoved.is_none()
            && let Some(name) = from.named.as_ref().filter(|n| !matches!(target, Target::Named(t) if t == *n))
        {
            // After a motion to a named location (`MOVE #clear.x`, then the
            // `MOVES` to a plate's first approach) neither a `WHERE` nor a
            // reckoned location says where the arm was; that location's
            // listing does. The arm still there, with the target many
            // tolerances away (WHERE is not at it: `reached` is false), means
            // the motion did not run.
            let far = match target {
                Target::Trans(v) => distance_mm(v, &now.location) > 4.0 * self.cfg.position_tolerance_mm,
                Target::Shift(d) => (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() > 4.0 * self.cfg.position_tolerance_mm,
                // Two precision points many joint tolerances apart; another
                // pair of names cannot be compared without the arm's model.
                Target::Named(t) => t.is_precision_point() && name.is_precision_point() && target_values.is_some_and(|v| max_diff(&v, &now.joints_deg) > 4.0 * self.cfg.joint_tolerance_deg),
            };
            if far {
                unmoved = match self.listl_confirmed(name).await {
                    Ok(values) => Some(if name.is_precision_point() { max_diff(&now.joints_deg, &values) <= self.cfg.joint_tolerance_deg } else { self.pose_close(&now.location, &values) }),
                    Err(LinkError::Controller { .. }) => None,
                    Err(e) => return Err(e),
                };
            }
        }
        // where_confirmed() refreshed last_where; it stays, as it is where the arm is.
        Ok(if unmoved == Some(true) { Verdict::NotMoved } else { Verdict::Unknown })
    }

    /// Whether `p` lies on the straight line from `a` to `b` (within the
    /// position tolerance) with `a`'s orientation.
    fn on_line(&self, p: &[f64; 6], a: &[f64; 6], b: &[f64; 6]) -> bool {
        let ab: [f64; 3] = std::array::from_fn(|k| b[k] - a[k]);
        let ap: [f64; 3] = std::array::from_fn(|k| p[k] - a[k]);
        let len2: f64 = ab.iter().map(|x| x * x).sum();
        let t = if len2 > 0.0 { (ab.iter().zip(&ap).map(|(x, y)| x * y).sum::<f64>() / len2).clamp(0.0, 1.0) } else { 0.0 };
        let mut nearest = *a;
        for k in 0..3 {
            nearest[k] += t * ab[k];
        }
        self.pose_close(p, &nearest)
    }

    fn pose_close(&self, a: &[f64; 6], b: &[f64; 6]) -> bool {
        let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        d <= self.cfg.position_tolerance_mm && rotation_angle_deg(a, b) <= self.cfg.angle_tolerance_deg
    }
}

/// The values a still arm's readings agree on, field by field: each field's
/// most frequent value, taken when it is in at least two readings and in at
/// least two more than any other value of that field. Two clean readings in a
/// row agree at once; a spoilt field is outvoted by the readings that are clean
/// in it (each fault spoils a different field), and two readings spoilt the
/// same way are not enough against a clean one.
pub fn consensus<const N: usize>(readings: &[[f64; N]]) -> Option<[f64; N]> {
    consensus_of(readings, 2)
}

/// [`consensus`] with each field's value in at least `agree` readings (and in
/// two more than any other value).
pub fn consensus_of<const N: usize>(readings: &[[f64; N]], agree: usize) -> Option<[f64; N]> {
    let mut out = [0.0; N];
    for k in 0..N {
        let mut counts: Vec<(f64, usize)> = Vec::new();
        for r in readings {
            match counts.iter_mut().find(|(v, _)| *v == r[k]) {
                Some((_, n)) => *n += 1,
                None => counts.push((r[k], 1)),
            }
        }
        counts.sort_by_key(|c| std::cmp::Reverse(c.1));
        let best = counts.first()?;
        let second = counts.get(1).map_or(0, |c| c.1);
        if best.1 < agree || best.1 < second + 2 {
            return None;
        }
        out[k] = best.0;
    }
    Some(out)
}

/// Where the arm was before a motion's first attempt: the `WHERE` read since
/// the last motion, the location reckoned through the motions since the last
/// `WHERE`, the named location the last motion went to, and what an input
/// showed there. Any of them may be unknown.
struct Start {
    before: Option<Readings>,
    reckoned: Option<[f64; 6]>,
    named: Option<LocationName>,
    /// An input's state read since the last motion (number, on).
    input: Option<(u32, bool)>,
}

fn distance_mm(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    ((0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>()).sqrt()
}

/// What a motion that outlasted the wait for its reply leaves on the line
/// when the host resynchronised while the arm moved: its OK (the prompt
/// alone, its echo's CR LF having come before) and then the answer to each
/// Ctrl-U CR the host wrote meanwhile, one or more (spec §1).
fn late_ok(heard: &[u8]) -> bool {
    const ANSWER: &[u8] = b"\r\n.\r\n.";
    match heard.strip_prefix(b".") {
        Some(rest) => !rest.is_empty() && rest.len() % ANSWER.len() == 0 && rest.chunks(ANSWER.len()).all(|c| c == ANSWER),
        None => false,
    }
}

/// Where a completed motion leaves the tool point, as far as the link can
/// tell without asking: at a transformation target, or a shift away from where
/// it was; unknown after a motion to a named location.
fn reckon(command: &Command, from: Option<[f64; 6]>) -> Option<[f64; 6]> {
    match command {
        Command::Move(Target::Trans(v)) | Command::Moves(Target::Trans(v)) => Some(*v),
        Command::Moves(Target::Shift(d)) | Command::Move(Target::Shift(d)) => from.map(|mut l| {
            for k in 0..3 {
                l[k] += d[k];
            }
            l
        }),
        _ => None,
    }
}

fn max_diff(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max)
}

/// The angle of the rotation between two orientations O A T, degrees, with
/// VAL II's convention of [`Location::to_pose`]. Comparing rotations, not O A
/// T numbers, because near A = ±90° only O ∓ T is defined.
fn rotation_angle_deg(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    rotation_angle_between(&Location::from_values(*a).to_pose(), &Location::from_values(*b).to_pose()).to_degrees()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn orientation_comparison_sees_through_the_a_90_ambiguity() {
        // At A = 90 only O − T is defined: (30, 90, 10) and (50, 90, 30) are one
        // orientation.
        assert!(rotation_angle_deg(&[0.0, 0.0, 0.0, 30.0, 90.0, 10.0], &[0.0, 0.0, 0.0, 50.0, 90.0, 30.0]) < 1e-6);
        let d = rotation_angle_deg(&[0.0, 0.0, 0.0, 30.0, 45.0, 10.0], &[0.0, 0.0, 0.0, 30.0, 45.0, 11.0]);
        assert!((d - 1.0).abs() < 1e-9, "{d}");
    }
}

