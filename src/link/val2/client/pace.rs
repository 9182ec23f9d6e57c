//! How long to wait on this line (`protocols/val2/spec.md` §6, §7): the
//! spec's timeouts are the longest a controller may take; the waits after a
//! lost byte are scaled to what this session has measured of its own line.
//!
//! A lost prompt or echo byte is only ever noticed by a timeout. With the
//! spec's fixed ones (1 s between reply bytes, 2 s for a query's first byte,
//! 300 ms of silence to end a resynchronisation) a line that drops one byte in
//! 200 spends minutes per 30 touches waiting on a controller that answered in
//! a millisecond. So every attempt measures the line: the turnaround from the
//! end of what was sent to the first byte back, the time an echo takes per
//! byte, and the longest silence inside a burst the controller sent. A wait is
//! a margin over the largest of the recent measurements, never less than a
//! floor that covers scheduling jitter and a byte's time at the baud rate,
//! never more than the spec's. A timeout that fires anyway stretches the waits
//! (doubling, up to the spec's) until an attempt succeeds again, so a line
//! slower than measured (a burst of delayed bytes) costs a retry, not a stop.
//!
//! A motion's reply comes when the arm has stopped, and an `OK` is the prompt
//! alone: one byte, so one lost byte in 200 loses the whole reply of one
//! motion in 200, and each was a 120 s wait. The wait for a motion's first
//! byte is paced on the motions this session has measured (from the line end's
//! echo to the reply): a margin over the longest recent one. A motion longer
//! than that is not lost: the resynchronisation that follows waits as long as
//! the spec allows for the controller, which answers only once the arm has
//! stopped, and `WHERE` then settles whether it ran (recovery.rs) — a motion
//! is never sent again on a timeout alone. Calibration and `DELAY` keep the
//! spec's waits.
//!
//! Before the session has measured [`WARM`] motions there is nothing to pace
//! their replies on, and the spec's 120 s made a prompt lost in the first
//! motions of a session cost two minutes (one run of the noisy-line campaign
//! in ten). Those replies are waited for [`COLD_MOTION`] instead, the
//! resynchronisation after it the spec's 120 s: a motion still running then is
//! not lost either, its controller answers the resynchronisation when the arm
//! stops, and the motion counts as done on its own late `OK` (recovery.rs).

use std::collections::VecDeque;
use std::time::Duration;

use super::super::dialect::{CommandClass, Timeouts, byte_time};

/// Recent measurements kept per quantity: enough to see the line's worst of
/// the last few commands, few enough to forget a burst of noise that passed.
const WINDOW: usize = 32;
/// Measurements needed before the waits are scaled: until then, the spec's.
const WARM: usize = 4;
/// A wait is this many times the largest recent measurement …
const MARGIN: u32 = 4;
/// … plus this floor, for the scheduling of two processes on a busy machine
/// (the host and a controller, or the mock, on a pseudo-terminal).
const FLOOR: Duration = Duration::from_millis(40);
/// Timeouts in a row that may each double the waits.
const MAX_STRETCH: u32 = 6;
/// The wait for a motion's reply before any motion is measured: about as long
/// as a PUMA 560's longest motion across its work space at the speeds a plan
/// uses (a joint's 320° at 150°/s × SPEED 20 is 11 s, the mock's profile,
/// spec §7.1), short against the spec's 120 s. A motion that outlasts it
/// costs one resynchronisation, which waits the spec's 120 s, not a second
/// sending (see the module's text).
pub(super) const COLD_MOTION: Duration = Duration::from_secs(10);

/// The largest of the last [`WINDOW`] samples.
#[derive(Debug, Clone, Default)]
struct Window(VecDeque<Duration>);

impl Window {
    fn push(&mut self, d: Duration) {
        if self.0.len() == WINDOW {
            self.0.pop_front();
        }
        self.0.push_back(d);
    }

    fn max(&self) -> Option<Duration> {
        (self.0.len() >= WARM).then(|| self.0.iter().copied().max().unwrap_or_default())
    }
}

/// What the session has measured of its line, and the waits that follow.
#[derive(Debug, Clone, Default)]
pub(super) struct Pace {
    /// From the end of a write to the first byte back (an echo, or the reply
    /// of a command that does not move the arm).
    turnaround: Window,
    /// An echo's time from the end of the write to its last byte, per byte.
    echo_per_byte: Window,
    /// The longest silence between two bytes of one burst (an echo, a reply).
    gap: Window,
    /// From a motion's line end to its reply: how long this session's motions take.
    motion: Window,
    /// Timeouts since the last attempt that succeeded.
    stretch: u32,
    /// Pacing off: the spec's timeouts always (`LinkConfig::paced`).
    fixed: bool,
}

impl Pace {
    pub(super) fn new(paced: bool) -> Self {
        Pace { fixed: !paced, ..Pace::default() }
    }

    pub(super) fn turnaround(&mut self, d: Duration) {
        self.turnaround.push(d);
    }

    pub(super) fn echo(&mut self, d: Duration, len: usize) {
        self.echo_per_byte.push(d / len.max(1) as u32);
    }

    pub(super) fn motion(&mut self, d: Duration) {
        self.motion.push(d);
    }

    pub(super) fn gap(&mut self, d: Duration) {
        self.gap.push(d);
    }

    /// An attempt met a timeout: the next waits are longer.
    pub(super) fn timed_out(&mut self) {
        self.stretch = (self.stretch + 1).min(MAX_STRETCH);
    }

    /// An attempt came through whole: the waits go back to the measured (which
    /// now include whatever made the line slow, if it came through).
    pub(super) fn succeeded(&mut self) {
        self.stretch = 0;
    }

    /// `measured` scaled: margin, floor, stretch; `None` while not warm.
    fn scaled(&self, measured: Option<Duration>, at_least: Duration, spec: Duration) -> Duration {
        match measured {
            Some(m) if !self.fixed => (FLOOR + at_least + m * MARGIN).saturating_mul(1 << self.stretch).min(spec),
            _ => spec,
        }
    }

    /// How long the echo of `len` bytes may take at `baud`.
    pub(super) fn echo_timeout(&self, t: &Timeouts, len: usize, baud: u32) -> Duration {
        let measured = match (self.turnaround.max(), self.echo_per_byte.max()) {
            (Some(turn), Some(per_byte)) => Some(turn + per_byte * len as u32),
            _ => None,
        };
        self.scaled(measured, byte_time(baud) * len as u32, t.echo(len, baud))
    }

    /// How long the first byte of a reply may take after the echo.
    pub(super) fn first_byte(&self, class: CommandClass, baud: u32) -> Duration {
        let spec = class.timeouts().first_byte;
        match class {
            // A controller may send a reply only once it is all printed (the
            // mock does): a WHERE block's 320 bytes of line time come first.
            CommandClass::Query | CommandClass::Setting => self.scaled(self.turnaround.max(), byte_time(baud) * 320, spec),
            CommandClass::Motion => self.scaled(self.motion.max(), byte_time(baud), spec),
            // The controller answers when the calibration or the delay is
            // done: rare, and only it knows when.
            CommandClass::Calibration | CommandClass::Delay(_) => spec,
        }
    }

    /// How long to wait for the first byte of the reply to a command of
    /// `class` just sent: [`first_byte`](Self::first_byte), except a motion's
    /// before any is measured, [`COLD_MOTION`] (stretched by timeouts like
    /// the rest, up to the spec's). The resynchronisation after a motion keeps
    /// `first_byte`'s wait: the spec's until motions are measured.
    pub(super) fn reply_first_byte(&self, class: CommandClass, baud: u32) -> Duration {
        match class {
            CommandClass::Motion if !self.fixed && self.motion.max().is_none() => {
                COLD_MOTION.saturating_mul(1 << self.stretch).min(class.timeouts().first_byte)
            }
            _ => self.first_byte(class, baud),
        }
    }

    /// The longest silence between two bytes of a reply.
    pub(super) fn idle(&self, class: CommandClass, baud: u32) -> Duration {
        self.scaled(self.gap.max(), byte_time(baud) * 2, class.timeouts().idle)
    }

    /// The silence that ends what the controller has to say while
    /// resynchronising (at most `settle`, the configured one).
    pub(super) fn settle(&self, settle: Duration, baud: u32) -> Duration {
        self.scaled(self.gap.max(), byte_time(baud) * 2, settle)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Until measured, the spec's waits; measured at 1 ms, a margin over it;
    /// timeouts stretch them back to the spec's within a few attempts.
    #[test]
    fn waits_follow_the_measurements_within_the_spec() {
        let mut p = Pace::new(true);
        let q = CommandClass::Query;
        assert_eq!(p.idle(q, 9600), Duration::from_secs(1));
        assert_eq!(p.first_byte(q, 9600), Duration::from_secs(2));
        for _ in 0..WARM {
            p.gap(Duration::from_millis(1));
            p.turnaround(Duration::from_millis(3));
        }
        // 40 ms + 2 byte times at 9600 baud (2.08 ms) + 4 × 1 ms.
        let idle = p.idle(q, 9600);
        assert!((idle.as_secs_f64() - 0.04608).abs() < 1e-4, "{idle:?}");
        assert!((p.first_byte(q, 9600).as_secs_f64() - (0.04 + 320.0 / 960.0 + 0.012)).abs() < 1e-4);
        let m = CommandClass::Motion;
        assert_eq!(p.first_byte(m, 9600), Duration::from_secs(120), "no motion measured yet: the resynchronisation waits the spec's");
        assert_eq!(p.reply_first_byte(m, 9600), COLD_MOTION, "no motion measured yet: the reply is waited for the cold wait");
        assert_eq!(p.reply_first_byte(q, 9600), p.first_byte(q, 9600), "other classes: the same wait");
        for _ in 0..WARM {
            p.motion(Duration::from_millis(500));
        }
        assert!((p.first_byte(m, 9600).as_secs_f64() - (0.04 + 0.00104 + 2.0)).abs() < 1e-4);
        assert_eq!(p.reply_first_byte(m, 9600), p.first_byte(m, 9600), "measured: the paced wait for both");
        for k in 1..=MAX_STRETCH {
            p.timed_out();
            assert!(p.idle(q, 9600) >= idle * (1 << k).min(21), "stretch {k}");
        }
        assert_eq!(p.idle(q, 9600), Duration::from_secs(1), "never beyond the spec");
        p.succeeded();
        assert_eq!(p.idle(q, 9600), idle);
        // Off: the spec's, measured or not.
        let mut fixed = Pace::new(false);
        for _ in 0..WARM {
            fixed.gap(Duration::from_millis(1));
        }
        assert_eq!(fixed.idle(q, 9600), Duration::from_secs(1));
        assert_eq!(fixed.reply_first_byte(CommandClass::Motion, 9600), Duration::from_secs(120), "pacing off: the spec's, cold or not");
    }

    /// A timeout stretches the cold wait for a motion's reply as it stretches
    /// the measured ones, never beyond the spec's 120 s.
    #[test]
    fn the_cold_motion_wait_stretches_up_to_the_spec() {
        let mut p = Pace::new(true);
        let m = CommandClass::Motion;
        for k in 1..=MAX_STRETCH {
            p.timed_out();
            assert_eq!(p.reply_first_byte(m, 9600), (COLD_MOTION * (1 << k)).min(Duration::from_secs(120)), "stretch {k}");
        }
        p.succeeded();
        assert_eq!(p.reply_first_byte(m, 9600), COLD_MOTION);
    }
}
