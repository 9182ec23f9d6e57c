//! The VAL II client: one command in flight,
//! the echo checked before the line is executed, a timeout per command class,
//! replies parsed by the dialect, error lines mapped to typed errors naming the
//! command and the port, and recovery that never moves the arm unexpectedly
//! (`protocols/val2/spec.md` §6). The agent never parses bytes; the link never
//! decides motions.
//!
//! This file is the typed API, one method a command; `recovery` is the
//! policy that decides what is tried again after a fault on the line (spec
//! §6), `wire` one attempt of a command line on the bytes, `pace` how long
//! to wait on this line (the spec's timeouts scaled to the round trips the
//! session measures), and `error` what can go wrong.

mod error;
mod pace;
mod recovery;
mod wire;

pub use error::{LineFault, LinkError};
pub use recovery::consensus;

use std::collections::VecDeque;
use std::time::Duration;

use tracing::info;

use super::dialect::{Command, CommandClass, ListedLocation, LocationName, PROBE_SIGNAL, Reply, ReplyParser, Status, Target, ToolSource};
use crate::agent::controller::Readings;
use crate::link::transport::{SerialSettings, Transport};
use recovery::Expect;

/// How the link behaves; `Default` is right for a VAL II controller at 9600 baud.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkConfig {
    /// The line's speed, for the time an echo takes.
    pub baud: u32,
    /// How many times a command is tried again after a fault on the line.
    pub retries: u32,
    /// How many `WHERE` readings [`Link::where_confirmed`] may take (faulty ones
    /// included) to find two (three, on a line that has had faults) that
    /// agree. A reading is about 250 bytes, so on a line that drops or garbles
    /// one byte in 200 seven in ten fail, and at one in 100 nine in ten: 64
    /// readings leave well under 1e-4 of a chance that too few come through.
    /// Each costs a reading's round trip (`pace`), not a fixed timeout.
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
    /// Whether the waits for an echo, a query's reply, the bytes of a reply and
    /// the end of a resynchronisation are scaled to the round trips measured on
    /// this session (`pace`), within the spec's timeouts; off, the spec's
    /// timeouts always. A motion's reply is always waited for as long as the
    /// spec allows.
    pub paced: bool,
}

impl Default for LinkConfig {
    fn default() -> Self {
        LinkConfig {
            baud: 9600,
            // At 1 % dropped bytes a 150-byte listing fails four times in five
            // and a long MOVES line's echo one time in two: 31 attempts fail
            // together about once in 1e3 listings, 1e9 motions. Each costs the
            // line's round trip (`pace`), and a line that stays dead is still
            // given up on by the resynchronisation within seconds.
            retries: 30,
            confirm_readings: 64,
            backoff: Duration::from_millis(50),
            backoff_max: Duration::from_secs(1),
            sync_attempts: 5,
            settle: Duration::from_millis(300),
            position_tolerance_mm: 0.05,
            angle_tolerance_deg: 0.05,
            joint_tolerance_deg: 0.01,
            unmoved_tolerance_deg: 0.003,
            paced: true,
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
    /// Attempts given up on by a timeout (a lost echo byte, a lost prompt).
    pub timeouts: u64,
    /// Motions the link reported done: each ran once on the controller (a
    /// motion is only sent again when it is shown not to have run).
    pub motions_done: u64,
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
    last_where: Option<Readings>,
    /// Where the tool point should be: the last confirmed `WHERE`, carried
    /// through the motions completed since (a `MOVES` target, a shift added).
    /// It lets a shift whose reply was lost be confirmed as done without a
    /// `WHERE` before every step; it never proves a motion did not happen.
    reckoned: Option<[f64; 6]>,
    /// The named location the last completed motion went to, while nothing
    /// has moved the arm or redefined a location since: after `MOVE #clear.x`
    /// neither a `WHERE` nor a reckoned location says where the arm is, and
    /// this does (its listing, read when a lost reply must be settled).
    at_named: Option<LocationName>,
    /// The state of an input (its number, whether on) as `DO TYPE SIG` last
    /// reported it, while no motion has happened since: a shift whose reply
    /// was lost and whose start nothing else tells is shown to have run when
    /// the input is found changed after it (the probe was on before a
    /// back-off off the plate and is off after it).
    last_input: Option<(u32, bool)>,
    stats: LinkStats,
    /// The line's measured round trips and the waits they give.
    pace: pace::Pace,
    /// When the last bytes arrived, and how many reads have brought bytes:
    /// what `pace` is measured from.
    rx_at: tokio::time::Instant,
    fills: u64,
    /// The signal the motion being sent is guarded by (`DO REACTI n` before
    /// each attempt of it), while [`Link::guarded_shift`] runs.
    guarded: Option<i32>,
    /// The line's fault count (faults and timeouts) when the last single
    /// reading ([`Link::where_once`]) ended: a single reading is offered only
    /// while the line has stayed quiet since.
    quiet_mark: u64,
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
        let pace = pace::Pace::new(cfg.paced);
        let mut link = Link { io, port: port.into(), cfg, rx: VecDeque::new(), parser: ReplyParser::new(), last_where: None, reckoned: None, at_named: None, last_input: None, stats: LinkStats::default(), pace, rx_at: tokio::time::Instant::now(), fills: 0, guarded: None, quiet_mark: 0 };
        link.sync(CommandClass::Query).await?;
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
    pub async fn where_(&mut self) -> Result<Readings, LinkError> {
        let w = self.where_reply().await?;
        self.last_where = Some(w);
        Ok(w)
    }

    /// One `WHERE` and its readings, remembered nowhere.
    async fn where_reply(&mut self) -> Result<Readings, LinkError> {
        match self.run(&Command::Where, Expect::Where).await? {
            Reply::Where { location, joints } => Ok(Readings { location, joints_deg: joints }),
            other => unreachable!("run returns only the expected reply, got {other:?}"),
        }
    }

    /// One `WHERE` for a caller that proves it intact itself (the location is
    /// the controller's forward kinematics of the joints: `agent::redundancy`),
    /// offered only on a quiet line: `None` when the line met a fault (an
    /// echo, a lost or garbled reply, a timeout) since the last single
    /// reading ended or during this one (its reply then came on a retry). The
    /// reply's own format is checked by the parser (every value of a group
    /// printed to the same decimals, so a lost last digit does not parse).
    /// It is not remembered as the last `WHERE`: only confirmed readings, and
    /// a location the caller proved ([`vouch_location`](Link::vouch_location)),
    /// settle a motion whose reply was lost.
    pub async fn where_once(&mut self) -> Result<Option<Readings>, LinkError> {
        let faults = |s: &LinkStats| s.faults + s.timeouts;
        let before = faults(&self.stats);
        let out = if before == self.quiet_mark {
            let r = self.where_reply().await?;
            (faults(&self.stats) == before).then_some(r)
        } else {
            None
        };
        self.quiet_mark = faults(&self.stats);
        Ok(out)
    }

    /// A location the caller proved from a [`where_once`](Link::where_once)
    /// reading (`agent::redundancy`: within `ReadingCheck::largest_passing_mm`,
    /// 0.044 mm, of the controller's forward kinematics of its joints) becomes
    /// the reckoned location the next motions are carried from. That settles
    /// a shift whose reply was lost after a single reading (the retract after
    /// a guarded touch, where nothing else says where the arm stopped): the
    /// shift reached its target within the position tolerance (0.05 mm), or
    /// a long one did not run. The joints stay unvouched (`last_where` is
    /// not set): the check bounds the tip, not each joint's last digit, and
    /// `last_where`'s joints decide that a motion is sent again.
    pub fn vouch_location(&mut self, location: [f64; 6]) {
        self.reckoned = Some(location);
    }

    /// `DO TYPE SIG(n)`: whether input n is on (for n < 0: whether −n is off).
    pub async fn signal(&mut self, n: i32) -> Result<bool, LinkError> {
        match self.run(&Command::TypeSignal(n), Expect::Signal).await? {
            Reply::Signal(yes) => {
                self.last_input = Some((n.unsigned_abs(), if n > 0 { yes } else { !yes }));
                Ok(yes)
            }
            other => unreachable!("run returns only the expected reply, got {other:?}"),
        }
    }

    /// After anything that may have moved the arm in a way the link cannot
    /// follow (power, `CALIBRATE`, `ABORT`, a resynchronisation): nothing
    /// known says where it is, or what its inputs show.
    fn forget_where_the_arm_is(&mut self) {
        self.last_where = None;
        self.reckoned = None;
        self.at_named = None;
        self.last_input = None;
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

    /// `DO REACTI 1001` then `DO MOVES SHIFT(HERE BY dx, dy, dz)`: a straight
    /// step that stops as soon as the probe triggers (spec §3.1), the arm
    /// braking to a stop past the trigger point. The reaction is armed again
    /// before every attempt of the motion (it lasts one motion). A lost
    /// reply is settled by `WHERE` anywhere on the step's line, since the arm
    /// may have stopped anywhere on it; where the arm is afterwards is not
    /// reckoned (only a `WHERE` says).
    pub async fn guarded_shift(&mut self, dx: f64, dy: f64, dz: f64) -> Result<(), LinkError> {
        self.guarded_shift_until(dx, dy, dz, PROBE_SIGNAL).await
    }

    /// The same with the reaction on `signal`: `DO REACTI signal` stops the
    /// step when that input comes on, `DO REACTI -signal` when it goes off
    /// (the probe's release, as a step away from the plate).
    pub async fn guarded_shift_until(&mut self, dx: f64, dy: f64, dz: f64, signal: i32) -> Result<(), LinkError> {
        self.guarded = Some(signal);
        let r = self.motion(Command::Moves(Target::Shift([dx, dy, dz]))).await;
        self.guarded = None;
        r
    }

    /// `SPEED n ALWAYS`, n in percent. `ALWAYS` changes nothing in the
    /// dialect (§3), but in a VAL II program the setting without it holds for
    /// the next motion only (Appendix 5's probe program writes it), so the
    /// host keeps it: 7 bytes against a real controller's meaning.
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

    /// `FINE ALWAYS` (with `ALWAYS`, as [`speed`](Self::speed) says why).
    pub async fn fine(&mut self) -> Result<(), LinkError> {
        self.setting(Command::Fine { always: true }).await
    }

    /// `COARSE ALWAYS` (with `ALWAYS`, as [`speed`](Self::speed) says why).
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
        self.forget_where_the_arm_is();
        self.setting(Command::DisablePower).await
    }

    /// `CALIBRATE`. It moves the joints a little, so a lost reply is not
    /// answered by sending it again blindly: `STATUS` tells whether it was
    /// done, and only when it says not is the line sent again (a line whose
    /// echo was spoilt before its CR was never executed; one whose reply was
    /// lost was waited out by the resynchronisation, so a calibration that ran
    /// shows in `STATUS`). Before, one spoilt echo byte (`CALIBRAE`) ended the
    /// session.
    pub async fn calibrate(&mut self) -> Result<(), LinkError> {
        self.forget_where_the_arm_is();
        let line = self.encode(&Command::Calibrate)?;
        let mut last = None;
        for attempt in 0..=self.cfg.retries {
            if attempt > 0 {
                self.back_off(attempt).await;
            }
            match self.attempt_with_sync(&line, CommandClass::Calibration, Expect::Ok).await? {
                Ok(Reply::Error(error)) => return Err(LinkError::Controller { command: line, port: self.port.clone(), error }),
                Ok(_) => return Ok(()),
                Err(fault) => {
                    if self.status().await?.calibrated {
                        info!(port = %self.port, %fault, "CALIBRATE's reply was lost; STATUS says it was done");
                        return Ok(());
                    }
                    tracing::warn!(port = %self.port, %fault, attempt, "CALIBRATE not done (STATUS); sending it again");
                    last = Some(fault);
                }
            }
        }
        let fault = last.expect("the loop records a fault before it goes round again");
        Err(LinkError::Exhausted { command: line, port: self.port.clone(), attempts: self.cfg.retries + 1, fault })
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
        self.forget_where_the_arm_is();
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
        self.forget_where_the_arm_is();
        self.rx.clear();
        self.parser.reset();
        self.stats.resyncs += 1;
        self.sync(CommandClass::Motion).await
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
}
