//! `puma-mock`: a simulated PUMA 560 behind a VAL II-style controller, speaking
//! the dialect of `protocols/val2/spec.md` over any byte stream, on top of the
//! simulated world `probecal::sim`.
//!
//! * [`Mock`] is one controller with its world; [`Mock::serve`] talks to a host
//!   over any `AsyncRead + AsyncWrite` stream until it closes; clones share the
//!   controller, so a test can read the simulated clock ([`Mock::clock`]) and the
//!   TRUE touch points ([`Mock::true_touches`]) while or after a session runs.
//! * [`spawn_pty`] serves a mock on a fresh pseudo-terminal and returns the
//!   device path a serial client opens; [`serve`] is the one-call form.
//! * Time is simulated (see [`timing`]): each byte costs 10 bits at the baud
//!   rate, each motion its profile's duration, `DELAY` its time. The mock waits
//!   that long on tokio's clock times [`ServeOptions::time_scale`], so under
//!   `tokio::time::pause()` a session runs in moments of wall time, while
//!   [`Mock::clock`] always holds the full simulated duration.
//! * Faults (the scenario's `[faults]`, see [`scenario::Faults`]) are injected on
//!   the line (dropped, garbled, delayed bytes to the host; a line that goes
//!   dead), in the probe (never triggers, stuck on, no plate) and in the
//!   controller (power lost mid-move, error replies).

pub mod controller;
pub mod line;
pub mod pty;
pub mod scenario;
pub mod timing;

pub use controller::{CommandCost, Controller, MotionPlan, Step, TimedTouch, TrueReading};
pub use pty::spawn_pty;
pub use scenario::{Faults, ProbeFault, Scenario, ScenarioError};

use line::{FaultyLine, Input};
use probecal::link::val2::dialect::{CR, CTRL_U, Command, LF};
use probecal::sim::World;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncWrite};

/// How a session runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServeOptions {
    /// Real (tokio) seconds waited per simulated second: 1 for a faithful line
    /// (and for tests under paused time), 0 to wait for nothing.
    pub time_scale: f64,
}

impl Default for ServeOptions {
    fn default() -> Self {
        ServeOptions { time_scale: 1.0 }
    }
}

/// One simulated controller and its world. Clones share it.
#[derive(Debug, Clone)]
pub struct Mock {
    shared: Arc<Mutex<Controller>>,
    scenario: Arc<Scenario>,
    seed: u64,
    options: ServeOptions,
}

impl Mock {
    /// The mock of a (checked) scenario with its world drawn from `seed`.
    pub fn new(scenario: &Scenario, seed: u64) -> Result<Mock, probecal::sim::SimError> {
        Ok(Mock { shared: Arc::new(Mutex::new(Controller::new(scenario, seed)?)), scenario: Arc::new(scenario.clone()), seed, options: ServeOptions::default() })
    }

    /// The same controller and world (shared, not copied) behind a line with
    /// other byte faults: a host that reconnects after the line went dead finds
    /// the arm where it left it.
    pub fn with_line_faults(&self, faults: Faults) -> Mock {
        let mut scenario = (*self.scenario).clone();
        scenario.faults = faults;
        Mock { shared: self.shared.clone(), scenario: Arc::new(scenario), seed: self.seed, options: self.options }
    }

    pub fn with_options(mut self, options: ServeOptions) -> Self {
        self.options = options;
        self
    }

    fn lock(&self) -> MutexGuard<'_, Controller> {
        // A panic elsewhere while holding the lock must not hide the state from
        // the test that wants to look at it.
        self.shared.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The simulated time spent so far: bytes on the line, motions, delays.
    pub fn clock(&self) -> Duration {
        self.lock().clock
    }

    /// The part of [`Mock::clock`] spent transmitting bytes; the rest is the
    /// controller's own (motions, delays, calibration).
    pub fn line_clock(&self) -> Duration {
        self.lock().line_clock
    }

    /// Every probe trigger so far: the TRUE ball centre and surface point, the
    /// joint readings, and the simulated time.
    pub fn true_touches(&self) -> Vec<TimedTouch> {
        self.lock().touches.clone()
    }

    /// Every line executed so far, with what it cost on the simulated clock.
    pub fn command_costs(&self) -> Vec<CommandCost> {
        self.lock().costs.clone()
    }

    /// Every `WHERE` answered so far, with the true ball's distance from the
    /// trigger edge at that moment.
    pub fn true_readings(&self) -> Vec<TrueReading> {
        self.lock().readings.clone()
    }

    /// A look at the world (true robot, planes, probe state).
    pub fn with_world<R>(&self, f: impl FnOnce(&World) -> R) -> R {
        f(&self.lock().world)
    }

    /// A look at the whole controller.
    pub fn with_controller<R>(&self, f: impl FnOnce(&mut Controller) -> R) -> R {
        f(&mut self.lock())
    }

    /// Serves the host on `stream` until the host closes it. The controller's
    /// state persists across sessions (a reconnecting host finds the arm where
    /// it left it).
    pub async fn serve<S: AsyncRead + AsyncWrite + Unpin>(&self, stream: S) -> std::io::Result<()> {
        let (rd, wr) = tokio::io::split(stream);
        let baud = self.scenario.controller.baud;
        let mut input = Input::new(rd);
        // A session's faults draw from their own stream of the seed.
        let mut out = FaultyLine::new(wr, self.scenario.faults.clone(), self.seed ^ 0x5eed_f00d, baud, self.options.time_scale, self.shared.clone());
        let dead_after = self.scenario.faults.dead_after_bytes;
        let mut line: Vec<u8> = Vec::new();
        let mut echo: Vec<u8> = Vec::new();
        // Echo bytes beyond the received ones (CR → CR LF, Ctrl-U → CR LF .).
        let mut extra = 0usize;
        let mut received: u64 = 0;
        loop {
            if input.is_empty() {
                // Everything received so far is echoed before waiting for more.
                out.send_charging(&echo, extra).await?;
                echo.clear();
                extra = 0;
                if !input.fill().await? {
                    return Ok(());
                }
            }
            // The bytes took their time to arrive.
            let n = input.take_uncharged();
            if n > 0 {
                out.spend_line(timing::bytes_time(n, baud)).await;
            }
            let Some(b) = input.pop() else { continue };
            received += 1;
            if dead_after.is_some_and(|n| received > n) {
                out.kill();
            }
            match b {
                LF => {}
                CTRL_U => {
                    line.clear();
                    echo.extend_from_slice(b"\r\n.");
                    extra += 2;
                }
                CR => {
                    echo.extend_from_slice(b"\r\n");
                    out.send_charging(&echo, extra + 1).await?;
                    echo.clear();
                    extra = 0;
                    let text = String::from_utf8_lossy(&line).into_owned();
                    line.clear();
                    self.run_line(&text, &mut input, &mut out).await?;
                }
                _ => {
                    // Keep a bounded line; the parser reports it too long anyway.
                    if line.len() < 4096 {
                        line.push(b);
                    }
                    echo.push(b);
                }
            }
        }
    }

    /// Executes one line and sends its reply and the prompt.
    async fn run_line<R: AsyncRead + Unpin, W: AsyncWrite + Unpin>(&self, text: &str, input: &mut Input<R>, out: &mut FaultyLine<W>) -> std::io::Result<()> {
        let parsed = Command::parse(text);
        let step = self.lock().execute_line(parsed);
        let reply = match step {
            Step::Reply(r) => r,
            Step::Wait(d, r) => {
                out.spend(d).await;
                r
            }
            Step::Motion(plan) => {
                let start = self.clock();
                let abort_at = self.run_motion(&plan, input, out).await?;
                let (reply, elapsed) = self.lock().finish_motion(&plan, abort_at, start);
                // The clock was advanced while waiting; settle the exact elapsed time.
                let waited = self.clock().saturating_sub(start);
                let exact = Duration::from_secs_f64(elapsed);
                if exact > waited {
                    out.spend(exact - waited).await;
                }
                reply
            }
        };
        out.send(reply.format().as_bytes()).await?;
        let mut c = self.lock();
        let (before, line_before) = c.costs.last().map_or((Duration::ZERO, Duration::ZERO), |k| (k.done, k.line_at));
        let (done, line_at) = (c.clock, c.line_clock);
        c.costs.push(CommandCost { text: text.to_string(), done, total: done.saturating_sub(before), line: line_at.saturating_sub(line_before), line_at });
        Ok(())
    }

    /// Waits out a motion, watching the input for a complete `ABORT` line (the
    /// one thing that interrupts a motion, spec §1). Returns when, into the
    /// motion, it was aborted (s). Bytes that arrive are held, not echoed.
    async fn run_motion<R: AsyncRead + Unpin, W: AsyncWrite + Unpin>(&self, plan: &MotionPlan, input: &mut Input<R>, out: &mut FaultyLine<W>) -> std::io::Result<Option<f64>> {
        let total = Duration::from_secs_f64(plan.end_s());
        let scale = self.options.time_scale;
        let start = tokio::time::Instant::now();
        let deadline = start + total.mul_f64(scale);
        let mut spent = Duration::ZERO;
        loop {
            if scale <= 0.0 || input.holds_abort() {
                break;
            }
            tokio::select! {
                _ = tokio::time::sleep_until(deadline) => break,
                got = input.fill() => {
                    if !got? {
                        break;
                    }
                }
            }
        }
        if scale > 0.0 {
            let real = tokio::time::Instant::now() - start;
            spent = Duration::from_secs_f64((real.as_secs_f64() / scale).min(total.as_secs_f64()));
        }
        let aborted = input.holds_abort() && spent < total;
        // Bytes that came during the motion were sent while it ran: no extra time.
        input.take_uncharged();
        out.advance_clock(spent);
        Ok(aborted.then(|| spent.as_secs_f64()))
    }
}

/// Serves `scenario` (its world drawn from `seed`) on `stream` until it closes.
pub async fn serve<S: AsyncRead + AsyncWrite + Unpin>(stream: S, scenario: &Scenario, seed: u64) -> Result<Mock, ServeError> {
    let mock = Mock::new(scenario, seed)?;
    mock.serve(stream).await?;
    Ok(mock)
}

/// Why a mock could not serve.
#[derive(Debug, thiserror::Error)]
pub enum ServeError {
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    #[error("the scenario's world: {0}")]
    World(#[from] probecal::sim::SimError),
    #[error("the line: {0}")]
    Io(#[from] std::io::Error),
}
