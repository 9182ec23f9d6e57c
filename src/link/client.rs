//! The client the agent talks to: one command in flight, the echo checked before
//! the line is executed, a timeout per command class, replies parsed by the
//! dialect, error lines mapped to typed errors naming the command and the port,
//! and recovery that never moves the arm unexpectedly (`protocols/val2/spec.md`
//! §6). The agent never parses bytes; the link never decides motions.

use std::collections::VecDeque;
use std::fmt;
use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::time::{Instant, timeout_at};
use tracing::{debug, info, warn};

use super::dialect::{
    CR, CTRL_U, Command, CommandClass, ControllerError, EncodeError, LF, ListedLocation, LocationName, MAX_REPLY, PROBE_SIGNAL, Progress, Reply,
    ReplyError, ReplyParser, Status, Target, ToolSource,
};
use super::transport::{OpenError, SerialSettings, Transport};

/// The current location as `WHERE` printed it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Where {
    /// X Y Z (mm), O A T (degrees) of the tool point.
    pub location: [f64; 6],
    /// J1 … J6, degrees.
    pub joints: [f64; 6],
}

/// How the link behaves; `Default` is right for a VAL II controller at 9600 baud.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkConfig {
    /// The line's speed, for the time an echo takes.
    pub baud: u32,
    /// How many times a command is tried again after a fault on the line.
    pub retries: u32,
    /// How many `WHERE` readings [`Link::where_confirmed`] may take (faulty ones
    /// included) to find two that agree. A reading is about 250 bytes, so on a
    /// line that drops one byte in 500 four in ten are spoilt: 16 readings leave
    /// about 1e-5 of a chance that fewer than two are clean.
    pub confirm_readings: u32,
    /// The pause before trying again after a fault on the line, doubled after
    /// each further fault in a row up to `backoff_max`: a burst of noise (a
    /// welder starting up, a loose connector) is waited out rather than retried
    /// into.
    pub backoff: Duration,
    pub backoff_max: Duration,
    /// How many times synchronisation sends Ctrl-U CR before giving up.
    pub sync_attempts: u32,
    /// The silence that ends what the controller has to say while synchronising.
    pub settle: Duration,
    /// How close (mm) `WHERE` must be to a motion's target for the link to take
    /// a motion whose reply was lost as done.
    pub position_tolerance_mm: f64,
    /// The same for orientation (degrees, angle of the rotation between them).
    pub angle_tolerance_deg: f64,
    /// The same for a precision point's joints (degrees, each joint).
    pub joint_tolerance_deg: f64,
    /// How close (degrees) every joint must be to where it was for the link to
    /// take a motion whose reply was lost as not done. Print resolution is
    /// 0.001° and an arm standing still reads the same joints, so this is a
    /// few print units: a step that moved the arm at all must not look unmoved,
    /// or it would be sent again.
    pub unmoved_tolerance_deg: f64,
}

impl Default for LinkConfig {
    fn default() -> Self {
        LinkConfig {
            baud: 9600,
            // An occasional dropped byte (0.2 %) spoils one short query in 20;
            // seven attempts in a row fail about once in 1e9 queries, while a
            // line that stays bad is still given up on within seconds.
            retries: 6,
            confirm_readings: 16,
            backoff: Duration::from_millis(50),
            backoff_max: Duration::from_secs(1),
            sync_attempts: 5,
            settle: Duration::from_millis(300),
            position_tolerance_mm: 0.05,
            angle_tolerance_deg: 0.05,
            joint_tolerance_deg: 0.01,
            unmoved_tolerance_deg: 0.003,
        }
    }
}

/// Counts of what the link did, for a run's report on the line's health.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkStats {
    /// Command lines sent (every attempt counts).
    pub lines_sent: u64,
    /// Attempts that met a fault on the line (echo, lost or garbled reply).
    pub faults: u64,
    /// Motions whose reply was lost and that `WHERE` showed had happened.
    pub motions_confirmed_by_where: u64,
    /// Motions sent a second time because `WHERE` showed they had not run.
    pub motions_resent: u64,
    /// Synchronisations after connecting.
    pub resyncs: u64,
}

/// What went wrong with one attempt at a command, as the line showed it.
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// The controller echoed something other than what was sent.
    EchoMismatch { expected: String, got: String },
    /// The echo stopped coming.
    EchoTimeout { expected: String, got: String, waited: Duration },
    /// No complete reply (no prompt) in time.
    ReplyTimeout { got: String, waited: Duration },
    /// A complete reply that the dialect cannot read.
    Garbled(ReplyError),
    /// A well-formed reply of the wrong kind for the command.
    UnexpectedReply { expected: &'static str, got: String },
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Fault::EchoMismatch { expected, got } => write!(f, "echo mismatch: sent {expected:?}, echoed {got:?}"),
            Fault::EchoTimeout { expected, got, waited } => write!(f, "echo stopped after {got:?} of {expected:?} ({waited:?})"),
            Fault::ReplyTimeout { got, waited } => write!(f, "no prompt within {waited:?}; got {got:?}"),
            Fault::Garbled(e) => write!(f, "garbled reply: {e}"),
            Fault::UnexpectedReply { expected, got } => write!(f, "expected {expected}, got {got}"),
        }
    }
}

/// Everything that can go wrong on the link; each names the port, and the
/// command where there is one.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error(transparent)]
    Open(#[from] OpenError),
    #[error(transparent)]
    Capture(#[from] super::capture::CaptureWriteError),
    #[error("serial line {port} is dead: nothing came back in {attempts} attempts to get the prompt (each waiting {waited:?}); check the cable, the port and the baud rate")]
    DeadLine { port: String, attempts: u32, waited: Duration },
    #[error("no prompt from the controller on {port} in {attempts} attempts; last heard {got:?}; check the baud rate and that the controller is at its monitor prompt")]
    NoPrompt { port: String, attempts: u32, got: String },
    #[error("serial line {port} was closed by the other end")]
    Closed { port: String },
    #[error("writing to {port} stalled for {waited:?} (flow control?)")]
    WriteStalled { port: String, waited: Duration },
    #[error("I/O error on {port}: {source}")]
    Io { port: String, source: std::io::Error },
    #[error("cannot send {command}: {source}")]
    Encode { command: String, source: EncodeError },
    #[error("`{command}` on {port}: the controller answered {error}")]
    Controller { command: String, port: String, error: ControllerError },
    #[error("`{command}` on {port}: gave up after {attempts} attempts; last fault: {fault}")]
    Exhausted { command: String, port: String, attempts: u32, fault: Fault },
    #[error("WHERE on {port}: no two of {readings} readings agreed in {attempts} attempts ({faults} faults on the line{}); the line is too noisy to record a touch, or the arm is moving", last_fault.as_ref().map(|f| format!("; last: {f}")).unwrap_or_default())]
    Unsteady { port: String, attempts: u32, readings: u32, faults: u32, last_fault: Option<Fault> },
    #[error(
        "`{command}` on {port}: {fault}; WHERE shows the arm at {now:?}, which is neither the target nor where it started, so the motion is not sent again"
    )]
    MotionUnconfirmed { command: String, port: String, fault: Fault, now: Where },
}

impl LinkError {
    /// The controller's error line, if that is what this is.
    pub fn controller_error(&self) -> Option<&ControllerError> {
        match self {
            LinkError::Controller { error, .. } => Some(error),
            _ => None,
        }
    }
}

/// What reply a command expects.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Expect {
    Ok,
    Where,
    Tool,
    Signal,
    Listing,
    Status,
}

impl Expect {
    fn name(self) -> &'static str {
        match self {
            Expect::Ok => "no output",
            Expect::Where => "a WHERE block",
            Expect::Tool => "a TOOL block",
            Expect::Signal => "a signal value",
            Expect::Listing => "a listing",
            Expect::Status => "a STATUS block",
        }
    }

    fn accepts(self, r: &Reply) -> bool {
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
enum AttemptError {
    /// The line was cancelled before its CR: it was not executed.
    NotExecuted(Fault),
    /// The CR went out (or an echo showed an unexpected line end): the line
    /// may have been executed.
    MaybeExecuted(Fault),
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
    NotMoved,
    Unknown,
}

const WRITE_TIMEOUT: Duration = Duration::from_secs(5);

fn lossy(bytes: &[u8]) -> String {
    let s = String::from_utf8_lossy(bytes);
    if s.chars().count() > 200 { format!("{}…", s.chars().take(200).collect::<String>()) } else { s.into_owned() }
}

/// A connection to a controller at its monitor prompt.
pub struct Link<S> {
    io: S,
    port: String,
    cfg: LinkConfig,
    rx: VecDeque<u8>,
    parser: ReplyParser,
    /// The last location `WHERE` reported, while no motion has happened since;
    /// it tells whether a motion with a lost reply moved the arm.
    last_where: Option<Where>,
    /// Where the tool point should be: the last confirmed `WHERE`, carried
    /// through the motions completed since (a `MOVES` target, a shift added).
    /// It lets a shift whose reply was lost be confirmed as done without a
    /// `WHERE` before every step; it never proves a motion did not happen.
    reckoned: Option<[f64; 6]>,
    stats: LinkStats,
}

impl Link<tokio_serial::SerialStream> {
    /// Opens a serial port and synchronises with the controller on it.
    pub async fn open(settings: &SerialSettings, cfg: LinkConfig) -> Result<Self, LinkError> {
        let port = settings.open()?;
        Link::connect(port, settings.path.clone(), LinkConfig { baud: settings.baud, ..cfg }).await
    }
}

impl<S: Transport> Link<S> {
    /// Takes over a stream to the controller and synchronises: whatever is
    /// pending is discarded, and Ctrl-U CR is sent until the prompt comes.
    /// `port` names the line in every error.
    pub async fn connect(io: S, port: impl Into<String>, cfg: LinkConfig) -> Result<Self, LinkError> {
        let mut link = Link { io, port: port.into(), cfg, rx: VecDeque::new(), parser: ReplyParser::new(), last_where: None, reckoned: None, stats: LinkStats::default() };
        link.sync(CommandClass::Query.timeouts().first_byte).await?;
        info!(port = %link.port, "controller at its prompt");
        Ok(link)
    }

    /// The name of the line, as errors give it.
    pub fn port(&self) -> &str {
        &self.port
    }

    /// What the link has done so far.
    pub fn stats(&self) -> LinkStats {
        self.stats
    }

    pub fn config(&self) -> &LinkConfig {
        &self.cfg
    }

    /// The stream, e.g. to finish a capture.
    pub fn into_inner(self) -> S {
        self.io
    }

    // --- the typed API -----------------------------------------------------

    /// `WHERE`.
    pub async fn where_(&mut self) -> Result<Where, LinkError> {
        match self.run(&Command::Where, Expect::Where).await? {
            Reply::Where { location, joints } => {
                let w = Where { location, joints };
                self.last_where = Some(w);
                Ok(w)
            }
            other => unreachable!("run returns only the expected reply, got {other:?}"),
        }
    }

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
    pub async fn where_confirmed(&mut self) -> Result<Where, LinkError> {
        let line = self.encode(&Command::Where)?;
        let mut seen: Vec<Where> = Vec::new();
        let (mut faults, mut in_a_row) = (0u32, 0u32);
        let mut last_fault = None;
        for _ in 0..self.cfg.confirm_readings {
            if in_a_row > 0 {
                self.back_off(in_a_row).await;
            }
            match self.attempt_with_sync(&line, CommandClass::Query, Expect::Where).await? {
                Ok(Reply::Where { location, joints }) => {
                    in_a_row = 0;
                    let w = Where { location, joints };
                    if seen.first().is_some_and(|first| *first != w) {
                        warn!(port = %self.port, first = ?seen[0], other = ?w, "WHERE readings of a still arm differ; reading again");
                        self.stats.faults += 1;
                    }
                    seen.push(w);
                    let fields: Vec<[f64; 12]> = seen.iter().map(|w| std::array::from_fn(|k| if k < 6 { w.location[k] } else { w.joints[k - 6] })).collect();
                    if let Some(v) = consensus(&fields) {
                        let w = Where { location: std::array::from_fn(|k| v[k]), joints: std::array::from_fn(|k| v[k + 6]) };
                        self.last_where = Some(w);
                        self.reckoned = Some(w.location);
                        return Ok(w);
                    }
                }
                Ok(Reply::Error(ControllerError::Other(text))) => {
                    // An error text the dialect does not know may be a garbled reading.
                    faults += 1;
                    in_a_row += 1;
                    last_fault = Some(Fault::Garbled(ReplyError::Malformed { line: 1, text, reason: "unknown error text".into() }));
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

    /// Waits before attempt `n + 1` after `n` faults in a row.
    async fn back_off(&self, n: u32) {
        let d = self.cfg.backoff.saturating_mul(1u32 << (n - 1).min(16)).min(self.cfg.backoff_max);
        if !d.is_zero() {
            tokio::time::sleep(d).await;
        }
    }

    /// `DO TYPE SIG(n)`: whether input n is on (for n < 0: whether −n is off).
    pub async fn signal(&mut self, n: i32) -> Result<bool, LinkError> {
        match self.run(&Command::TypeSignal(n), Expect::Signal).await? {
            Reply::Signal(on) => Ok(on),
            other => unreachable!("run returns only the expected reply, got {other:?}"),
        }
    }

    /// Whether the trigger probe (input 1001) is on.
    pub async fn probe_triggered(&mut self) -> Result<bool, LinkError> {
        self.signal(PROBE_SIGNAL).await
    }

    /// `DO MOVE target`: returns when the motion has completed.
    pub async fn move_to(&mut self, target: Target) -> Result<(), LinkError> {
        self.motion(Command::Move(target)).await
    }

    /// `DO MOVES target`: straight line; returns when the motion has completed.
    pub async fn moves_to(&mut self, target: Target) -> Result<(), LinkError> {
        self.motion(Command::Moves(target)).await
    }

    /// `DO MOVES SHIFT(HERE BY dx, dy, dz)`: a straight step in world axes, mm.
    pub async fn shift(&mut self, dx: f64, dy: f64, dz: f64) -> Result<(), LinkError> {
        self.motion(Command::Moves(Target::Shift([dx, dy, dz]))).await
    }

    /// `SPEED n ALWAYS`, n in percent.
    pub async fn speed(&mut self, percent: f64) -> Result<(), LinkError> {
        self.setting(Command::Speed { percent, always: true }).await
    }

    /// Bare `TOOL`: the tool transformation X Y Z O A T.
    pub async fn tool(&mut self) -> Result<[f64; 6], LinkError> {
        match self.run(&Command::ShowTool, Expect::Tool).await? {
            Reply::Tool(v) => Ok(v),
            other => unreachable!("run returns only the expected reply, got {other:?}"),
        }
    }

    /// `TOOL TRANS(x, y, z, o, a, t)`.
    pub async fn set_tool(&mut self, tool: [f64; 6]) -> Result<(), LinkError> {
        self.setting(Command::SetTool(ToolSource::Trans(tool))).await
    }

    /// `FINE ALWAYS`.
    pub async fn fine(&mut self) -> Result<(), LinkError> {
        self.setting(Command::Fine { always: true }).await
    }

    /// `COARSE ALWAYS`.
    pub async fn coarse(&mut self) -> Result<(), LinkError> {
        self.setting(Command::Coarse { always: true }).await
    }

    /// `HERE name` / `HERE #name`.
    pub async fn here(&mut self, name: LocationName) -> Result<(), LinkError> {
        self.setting(Command::Here(name)).await
    }

    /// `POINT to = from`.
    pub async fn point(&mut self, to: LocationName, from: LocationName) -> Result<(), LinkError> {
        self.setting(Command::Point { to, from }).await
    }

    /// `LISTL names` (every location when `names` is empty).
    pub async fn listl(&mut self, names: &[LocationName]) -> Result<Vec<ListedLocation>, LinkError> {
        match self.run(&Command::ListL(names.to_vec()), Expect::Listing).await? {
            Reply::Listing(v) => Ok(v),
            other => unreachable!("run returns only the expected reply, got {other:?}"),
        }
    }

    pub async fn enable_power(&mut self) -> Result<(), LinkError> {
        self.setting(Command::EnablePower).await
    }

    pub async fn disable_power(&mut self) -> Result<(), LinkError> {
        self.last_where = None;
        self.reckoned = None;
        self.setting(Command::DisablePower).await
    }

    /// `CALIBRATE`. It moves the joints a little, so a lost reply is not
    /// answered by sending it again: `STATUS` tells whether it was done.
    pub async fn calibrate(&mut self) -> Result<(), LinkError> {
        self.last_where = None;
        self.reckoned = None;
        let line = self.encode(&Command::Calibrate)?;
        match self.attempt_with_sync(&line, CommandClass::Calibration, Expect::Ok).await? {
            Ok(Reply::Error(error)) => Err(LinkError::Controller { command: line, port: self.port.clone(), error }),
            Ok(_) => Ok(()),
            Err(fault) => {
                if self.status().await?.calibrated {
                    info!(port = %self.port, %fault, "CALIBRATE's reply was lost; STATUS says it was done");
                    Ok(())
                } else {
                    Err(LinkError::Exhausted { command: line, port: self.port.clone(), attempts: 1, fault })
                }
            }
        }
    }

    /// `STATUS`.
    pub async fn status(&mut self) -> Result<Status, LinkError> {
        match self.run(&Command::Status, Expect::Status).await? {
            Reply::Status(s) => Ok(s),
            other => unreachable!("run returns only the expected reply, got {other:?}"),
        }
    }

    /// `ABORT`.
    pub async fn abort(&mut self) -> Result<(), LinkError> {
        self.last_where = None;
        self.reckoned = None;
        self.setting(Command::Abort).await
    }

    /// `DELAY s`.
    pub async fn delay(&mut self, seconds: f64) -> Result<(), LinkError> {
        self.setting(Command::Delay(seconds)).await
    }

    /// Gets the controller back to a fresh prompt, waiting as long as a motion
    /// may take. Needed after a command's future was dropped before it finished
    /// (a shutdown signal, an outer timeout): the link cannot know where that
    /// command got to. The arm's location is unknown after it: ask `WHERE`.
    pub async fn resync(&mut self) -> Result<(), LinkError> {
        self.last_where = None;
        self.reckoned = None;
        self.rx.clear();
        self.parser.reset();
        self.stats.resyncs += 1;
        self.sync(CommandClass::Motion.timeouts().first_byte).await
    }

    /// Any command, with the recovery its class allows; an error line is an
    /// `Err`. The typed methods above are what the agent should use.
    pub async fn execute(&mut self, command: &Command) -> Result<Reply, LinkError> {
        if command.is_motion() {
            self.motion(command.clone()).await.map(|_| Reply::Ok)
        } else {
            let expect = match command {
                Command::Where => Expect::Where,
                Command::ShowTool => Expect::Tool,
                Command::TypeSignal(_) => Expect::Signal,
                Command::ListL(_) => Expect::Listing,
                Command::Status => Expect::Status,
                Command::Calibrate => return self.calibrate().await.map(|_| Reply::Ok),
                _ => Expect::Ok,
            };
            self.run(command, expect).await
        }
    }

    // --- recovery policy -----------------------------------------------------

    fn encode(&self, command: &Command) -> Result<String, LinkError> {
        command.encode().map_err(|source| LinkError::Encode { command: format!("{command:?}"), source })
    }

    async fn setting(&mut self, command: Command) -> Result<(), LinkError> {
        self.run(&command, Expect::Ok).await.map(|_| ())
    }

    /// A query or a setting: both are safe to repeat, so any fault on the line
    /// is answered by synchronising and trying again.
    async fn run(&mut self, command: &Command, expect: Expect) -> Result<Reply, LinkError> {
        debug_assert!(!command.is_motion(), "motions go through Link::motion");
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
                    fault = Some(Fault::Garbled(ReplyError::Malformed { line: 1, text, reason: "unknown error text".into() }));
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
    async fn attempt_with_sync(&mut self, line: &str, class: CommandClass, expect: Expect) -> Result<Result<Reply, Fault>, LinkError> {
        let r = self.attempt(line, class, expect).await;
        if matches!(r, Err(AttemptError::NotExecuted(_) | AttemptError::MaybeExecuted(_))) {
            self.stats.faults += 1;
            self.stats.resyncs += 1;
        }
        match r {
            Ok(r) => Ok(Ok(r)),
            Err(AttemptError::Fatal(e)) => Err(e),
            Err(AttemptError::NotExecuted(f)) => {
                self.sync(CommandClass::Query.timeouts().first_byte).await?;
                Ok(Err(f))
            }
            Err(AttemptError::MaybeExecuted(f)) => {
                // The controller may still be busy with it (a motion, a
                // calibration): it answers the synchronisation only when done.
                self.sync(class.timeouts().first_byte).await?;
                Ok(Err(f))
            }
        }
    }

    /// A motion: sent again only when the line was cancelled unexecuted, or when
    /// `WHERE` shows the arm did not move; taken as done when `WHERE` shows it at
    /// the target; otherwise reported with the location found. After a lost or
    /// garbled reply the link re-reads (a resynchronisation that waits as long as
    /// a motion may take, then a confirmed `WHERE`) rather than re-sends.
    async fn motion(&mut self, command: Command) -> Result<(), LinkError> {
        let line = self.encode(&command)?;
        let before = self.last_where.take();
        let reckoned = self.reckoned.take();
        let mut resent = false;
        let mut last = None;
        for attempt in 0..=self.cfg.retries {
            if attempt > 0 {
                self.back_off(attempt).await;
            }
            match self.attempt(&line, CommandClass::Motion, Expect::Ok).await {
                Ok(Reply::Error(ControllerError::Other(text))) => {
                    // An error text the dialect does not know may be a spoilt one
                    // (`*Joint limi*`): the motion may or may not have run.
                    self.stats.faults += 1;
                    let f = Fault::Garbled(ReplyError::Malformed { line: 1, text, reason: "unknown error text".into() });
                    match self.settle(&command, &line, before.as_ref(), reckoned, f, &mut resent).await? {
                        None => return Ok(()),
                        Some(f) => last = Some(f),
                    }
                }
                Ok(Reply::Error(error)) => {
                    if matches!(error, ControllerError::LocationOutOfRange | ControllerError::JointLimit) {
                        // Refused before it started: the arm is where it was.
                        self.last_where = before;
                        self.reckoned = reckoned;
                    }
                    return Err(LinkError::Controller { command: line, port: self.port.clone(), error });
                }
                Ok(_) => {
                    self.reckoned = reckon(&command, reckoned);
                    return Ok(());
                }
                Err(AttemptError::Fatal(e)) => return Err(e),
                Err(AttemptError::NotExecuted(f)) => {
                    self.stats.faults += 1;
                    self.stats.resyncs += 1;
                    warn!(port = %self.port, command = %line, fault = %f, "motion line cancelled before execution; sending it again");
                    self.sync(CommandClass::Query.timeouts().first_byte).await?;
                    last = Some(f);
                }
                Err(AttemptError::MaybeExecuted(f)) => {
                    self.stats.faults += 1;
                    self.stats.resyncs += 1;
                    self.sync(CommandClass::Motion.timeouts().first_byte).await?;
                    match self.settle(&command, &line, before.as_ref(), reckoned, f, &mut resent).await? {
                        None => return Ok(()),
                        Some(f) => last = Some(f),
                    }
                }
            }
        }
        let fault = last.expect("the loop records a fault before it goes round again");
        Err(LinkError::Exhausted { command: line, port: self.port.clone(), attempts: self.cfg.retries + 1, fault })
    }

    /// Settles a motion whose reply was lost or spoilt by a confirmed `WHERE`:
    /// `None` when it ran, `Some(fault)` when it did not and may be sent once
    /// more, an error when `WHERE` cannot tell.
    async fn settle(&mut self, command: &Command, line: &str, before: Option<&Where>, reckoned: Option<[f64; 6]>, f: Fault, resent: &mut bool) -> Result<Option<Fault>, LinkError> {
        // One reading could be a spoilt one: confirmed, or no verdict.
        let now = self.where_confirmed().await?;
        match self.verdict(command, before, reckoned, &now).await? {
            Verdict::Reached => {
                self.stats.motions_confirmed_by_where += 1;
                info!(port = %self.port, command = %line, fault = %f, "motion reply lost; WHERE shows the arm at the target");
                Ok(None)
            }
            Verdict::NotMoved if !*resent => {
                warn!(port = %self.port, command = %line, fault = %f, "motion reply lost; WHERE shows the arm did not move; sending it once more");
                *resent = true;
                self.stats.motions_resent += 1;
                // `before` proves where the arm is, for the next verdict.
                self.last_where = None;
                Ok(Some(f))
            }
            _ => Err(LinkError::MotionUnconfirmed { command: line.to_string(), port: self.port.clone(), fault: f, now }),
        }
    }

    async fn verdict(&mut self, command: &Command, before: Option<&Where>, reckoned: Option<[f64; 6]>, now: &Where) -> Result<Verdict, LinkError> {
        let (Command::Move(target) | Command::Moves(target)) = command else {
            return Ok(Verdict::Unknown);
        };
        let reached = match target {
            Target::Trans(v) => Some(self.pose_close(&now.location, v)),
            // Without a WHERE since the last motion, where the arm should have
            // been tells where the step should have taken it.
            Target::Shift(d) => before.map(|b| b.location).or(reckoned).map(|from| {
                let mut expected = from;
                for k in 0..3 {
                    expected[k] += d[k];
                }
                self.pose_close(&now.location, &expected)
            }),
            Target::Named(name) => match self.listl(std::slice::from_ref(name)).await {
                Ok(listed) => listed.iter().find(|l| l.name == *name).map(|l| {
                    if name.is_precision_point() {
                        max_diff(&now.joints, &l.values) <= self.cfg.joint_tolerance_deg
                    } else {
                        self.pose_close(&now.location, &l.values)
                    }
                }),
                Err(LinkError::Controller { .. }) => Some(false),
                Err(e) => return Err(e),
            },
        };
        let unmoved = before.map(|b| max_diff(&b.joints, &now.joints) <= self.cfg.unmoved_tolerance_deg).or_else(|| match target {
            // No WHERE before it, but a shift of many tolerances that would have
            // left the arm far from where the last motions put it: WHERE showing
            // it still there proves it did not run (a refusal whose text was
            // spoilt, say).
            Target::Shift(d) if (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() > 4.0 * self.cfg.position_tolerance_mm => reckoned.map(|r| self.pose_close(&now.location, &r)),
            _ => None,
        });
        // where_confirmed() refreshed last_where; it stays, as it is where the arm is.
        Ok(match (reached, unmoved) {
            (Some(true), _) => Verdict::Reached,
            (_, Some(true)) => Verdict::NotMoved,
            _ => Verdict::Unknown,
        })
    }

    fn pose_close(&self, a: &[f64; 6], b: &[f64; 6]) -> bool {
        let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
        d <= self.cfg.position_tolerance_mm && rotation_angle_deg(a, b) <= self.cfg.angle_tolerance_deg
    }

    // --- one attempt on the wire --------------------------------------------

    /// Sends the line, checks its echo before sending the CR that executes it,
    /// and reads the reply up to the prompt.
    async fn attempt(&mut self, line: &str, class: CommandClass, expect: Expect) -> Result<Reply, AttemptError> {
        if !self.rx.is_empty() {
            // Nothing should come between a prompt and our next line; what did is
            // late output of an earlier fault.
            warn!(port = %self.port, stray = %lossy(&self.rx.iter().copied().collect::<Vec<_>>()), "discarding stray input before a command");
            self.rx.clear();
        }
        let t = class.timeouts();
        let sent = line.as_bytes();
        debug!(port = %self.port, command = %line, "send");
        self.stats.lines_sent += 1;
        self.write(sent).await?;
        let waited = t.echo(sent.len(), self.cfg.baud);
        let deadline = Instant::now() + waited;
        let mut got = Vec::with_capacity(sent.len());
        for &want in sent {
            let Some(b) = self.next_byte(deadline).await? else {
                return Err(AttemptError::NotExecuted(Fault::EchoTimeout { expected: line.into(), got: lossy(&got), waited }));
            };
            got.push(b);
            if b != want {
                let fault = Fault::EchoMismatch { expected: line.into(), got: lossy(&got) };
                // A line end in the echo means the controller took a line that
                // we did not finish: it may be executing something.
                return Err(if b == CR || b == LF { AttemptError::MaybeExecuted(fault) } else { AttemptError::NotExecuted(fault) });
            }
        }
        self.write(&[CR]).await?;
        let waited = t.echo(2, self.cfg.baud);
        let deadline = Instant::now() + waited;
        for want in [CR, LF] {
            match self.next_byte(deadline).await? {
                Some(b) if b == want => got.push(b),
                Some(b) => {
                    got.push(b);
                    return Err(AttemptError::MaybeExecuted(Fault::EchoMismatch { expected: format!("{line}\r\n"), got: lossy(&got) }));
                }
                None => return Err(AttemptError::MaybeExecuted(Fault::EchoTimeout { expected: format!("{line}\r\n"), got: lossy(&got), waited })),
            }
        }
        let reply = self.read_reply(t.first_byte, t.idle).await?;
        match reply {
            Err(f) => Err(AttemptError::MaybeExecuted(f)),
            Ok(r) if expect.accepts(&r) => Ok(r),
            Ok(r) => Err(AttemptError::MaybeExecuted(Fault::UnexpectedReply { expected: expect.name(), got: format!("{r:?}") })),
        }
    }

    async fn read_reply(&mut self, first: Duration, idle: Duration) -> Result<Result<Reply, Fault>, LinkError> {
        self.parser.reset();
        let mut waited = first;
        let mut deadline = Instant::now() + first;
        loop {
            if self.rx.is_empty() && !self.fill(deadline).await? {
                return Ok(Err(Fault::ReplyTimeout { got: lossy(self.parser.buffered()), waited }));
            }
            deadline = Instant::now() + idle;
            waited = idle;
            let chunk = self.rx.make_contiguous();
            match self.parser.feed(chunk) {
                Progress::Incomplete => self.rx.clear(),
                Progress::Complete { consumed, reply } => {
                    self.rx.drain(..consumed);
                    return Ok(reply.map_err(Fault::Garbled));
                }
            }
        }
    }

    /// Gets the controller to a fresh prompt: Ctrl-U cancels any half-typed
    /// line, CR asks for a prompt, and everything is read until the line is
    /// quiet. `first` is how long to wait for the first byte (a controller busy
    /// with a motion answers when it is done).
    async fn sync(&mut self, first: Duration) -> Result<(), LinkError> {
        let mut heard = Vec::new();
        let mut anything = false;
        for attempt in 1..=self.cfg.sync_attempts {
            self.write(&[CTRL_U, CR]).await?;
            heard.clear();
            heard.extend(self.rx.drain(..));
            let mut deadline = Instant::now() + first;
            // Bounded so that a line spewing garbage cannot keep us here.
            while heard.len() < MAX_REPLY {
                match self.next_byte(deadline).await? {
                    Some(b) => {
                        heard.push(b);
                        deadline = Instant::now() + self.cfg.settle;
                    }
                    None => break,
                }
            }
            anything |= !heard.is_empty();
            if heard.ends_with(b"\r\n.") {
                debug!(port = %self.port, attempt, discarded = %lossy(&heard), "synchronised");
                return Ok(());
            }
            debug!(port = %self.port, attempt, heard = %lossy(&heard), "no prompt yet");
        }
        if anything {
            Err(LinkError::NoPrompt { port: self.port.clone(), attempts: self.cfg.sync_attempts, got: lossy(&heard) })
        } else {
            Err(LinkError::DeadLine { port: self.port.clone(), attempts: self.cfg.sync_attempts, waited: first })
        }
    }

    // --- bytes -----------------------------------------------------------------

    async fn write(&mut self, bytes: &[u8]) -> Result<(), LinkError> {
        let deadline = Instant::now() + WRITE_TIMEOUT;
        let io = async {
            self.io.write_all(bytes).await?;
            self.io.flush().await
        };
        match timeout_at(deadline, io).await {
            Ok(Ok(())) => Ok(()),
            Ok(Err(e)) => Err(self.io_error(e)),
            Err(_) => Err(LinkError::WriteStalled { port: self.port.clone(), waited: WRITE_TIMEOUT }),
        }
    }

    fn io_error(&self, e: std::io::Error) -> LinkError {
        match e.kind() {
            std::io::ErrorKind::BrokenPipe | std::io::ErrorKind::UnexpectedEof | std::io::ErrorKind::ConnectionReset => LinkError::Closed { port: self.port.clone() },
            _ => LinkError::Io { port: self.port.clone(), source: e },
        }
    }

    /// Reads what is there into `rx`; false if nothing came by `deadline`.
    async fn fill(&mut self, deadline: Instant) -> Result<bool, LinkError> {
        let mut buf = [0u8; 1024];
        match timeout_at(deadline, self.io.read(&mut buf)).await {
            Err(_) => Ok(false),
            Ok(Ok(0)) => Err(LinkError::Closed { port: self.port.clone() }),
            Ok(Ok(n)) => {
                self.rx.extend(&buf[..n]);
                Ok(true)
            }
            Ok(Err(e)) => Err(self.io_error(e)),
        }
    }

    async fn next_byte(&mut self, deadline: Instant) -> Result<Option<u8>, LinkError> {
        if self.rx.is_empty() && !self.fill(deadline).await? {
            return Ok(None);
        }
        Ok(self.rx.pop_front())
    }
}

/// The values a still arm's readings agree on, field by field: each field's
/// most frequent value, taken when it is in at least two readings and in at
/// least two more than any other value of that field. Two clean readings in a
/// row agree at once; a spoilt field is outvoted by the readings that are clean
/// in it (each fault spoils a different field), and two readings spoilt the
/// same way are not enough against a clean one.
pub fn consensus<const N: usize>(readings: &[[f64; N]]) -> Option<[f64; N]> {
    let mut out = [0.0; N];
    for k in 0..N {
        let mut counts: Vec<(f64, usize)> = Vec::new();
        for r in readings {
            match counts.iter_mut().find(|(v, _)| *v == r[k]) {
                Some((_, n)) => *n += 1,
                None => counts.push((r[k], 1)),
            }
        }
        counts.sort_by(|a, b| b.1.cmp(&a.1));
        let best = counts.first()?;
        let second = counts.get(1).map_or(0, |c| c.1);
        if best.1 < 2 || best.1 < second + 2 {
            return None;
        }
        out[k] = best.0;
    }
    Some(out)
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

type Mat3 = [[f64; 3]; 3];

fn rz(deg: f64) -> Mat3 {
    let (s, c) = deg.to_radians().sin_cos();
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}

fn ry(deg: f64) -> Mat3 {
    let (s, c) = deg.to_radians().sin_cos();
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}

fn mul(a: &Mat3, b: &Mat3) -> Mat3 {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

/// VAL II's orientation: `R = Rz(O − 90°)·Ry(A + 90°)·Rz(T)`
/// (`../shared/reference/val2.md`). Comparing rotations, not O A T numbers,
/// because near A = ±90° only O ∓ T is defined.
fn oat_rotation(v: &[f64; 6]) -> Mat3 {
    mul(&mul(&rz(v[3] - 90.0), &ry(v[4] + 90.0)), &rz(v[5]))
}

/// The angle of the rotation between two orientations, degrees.
fn rotation_angle_deg(a: &[f64; 6], b: &[f64; 6]) -> f64 {
    let (ra, rb) = (oat_rotation(a), oat_rotation(b));
    // trace(Raᵀ Rb) = Σ Ra[k][i] Rb[k][i]
    let trace: f64 = (0..3).flat_map(|i| (0..3).map(move |k| (i, k))).map(|(i, k)| ra[k][i] * rb[k][i]).sum();
    ((trace - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees()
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
