//! One attempt of a command line on the bytes (`protocols/val2/spec.md` §1,
//! §6): the echo checked character by character before the CR that executes
//! the line, the reply read to the prompt, and synchronisation with the
//! prompt after a fault. Every wait is `pace`'s, and every attempt that comes
//! through whole is measured for it.

use std::time::Duration;

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::time::{Instant, timeout_at};
use tracing::{debug, warn};

use super::super::dialect::{CR, CTRL_U, CommandClass, LF, MAX_REPLY, Progress, Reply};
use super::pace::Pace;
use super::recovery::{AttemptError, Expect};
use super::{LineFault, Link, LinkError};
use crate::link::transport::Transport;

const WRITE_TIMEOUT: Duration = Duration::from_secs(5);

/// One Ctrl-U CR is answered by two prompts, each `CR LF .` on the wire
/// (spec §1: Ctrl-U is echoed CR LF and answered like an empty line, and so
/// is the CR after it).
const SYNC_ANSWER: &[u8] = b"\r\n.\r\n.";
const PROMPT_LINE: &[u8] = b"\r\n.";

/// Prompts at the start of a line in `bytes` (`CR LF .` cannot overlap itself).
fn count_prompts(bytes: &[u8]) -> usize {
    bytes.windows(PROMPT_LINE.len()).filter(|w| *w == PROMPT_LINE).count()
}

fn lossy(bytes: &[u8]) -> String {
    let s = String::from_utf8_lossy(bytes);
    if s.chars().count() > 200 { format!("{}…", s.chars().take(200).collect::<String>()) } else { s.into_owned() }
}

impl<S: Transport> Link<S> {
    /// Sends the line, checks its echo before sending the CR that executes it,
    /// and reads the reply up to the prompt.
    pub(super) async fn attempt(&mut self, line: &str, class: CommandClass, expect: Expect) -> Result<Reply, AttemptError> {
        if !self.rx.is_empty() {
            // Nothing should come between a prompt and our next line; what did is
            // late output of an earlier fault.
            warn!(port = %self.port, stray = %lossy(&self.rx.iter().copied().collect::<Vec<_>>()), "discarding stray input before a command");
            self.rx.clear();
        }
        let t = class.timeouts();
        let baud = self.cfg.baud;
        let sent = line.as_bytes();
        debug!(port = %self.port, command = %line, "send");
        self.stats.lines_sent += 1;
        self.write(sent).await?;
        let waited = self.pace.echo_timeout(&t, sent.len(), baud);
        let mut echo = Burst::new(self);
        let deadline = echo.start + waited;
        let mut got = Vec::with_capacity(sent.len());
        for &want in sent {
            let Some(b) = self.next_byte(deadline).await? else {
                self.timed_out();
                return Err(AttemptError::NotExecuted(LineFault::EchoTimeout { expected: line.into(), got: lossy(&got), waited }));
            };
            echo.saw(self);
            got.push(b);
            if b != want {
                let fault = LineFault::EchoMismatch { expected: line.into(), got: lossy(&got) };
                // A line end in the echo means the controller took a line that
                // we did not finish: it may be executing something.
                return Err(if b == CR || b == LF { AttemptError::MaybeExecuted(fault) } else { AttemptError::NotExecuted(fault) });
            }
        }
        self.write(&[CR]).await?;
        let waited = self.pace.echo_timeout(&t, 2, baud);
        let mut line_end = Burst::new(self);
        let deadline = line_end.start + waited;
        for want in [CR, LF] {
            match self.next_byte(deadline).await? {
                Some(b) if b == want => {
                    line_end.saw(self);
                    got.push(b)
                }
                Some(b) => {
                    got.push(b);
                    return Err(AttemptError::MaybeExecuted(LineFault::EchoMismatch { expected: format!("{line}\r\n"), got: lossy(&got) }));
                }
                None => {
                    self.timed_out();
                    return Err(AttemptError::MaybeExecuted(LineFault::EchoTimeout { expected: format!("{line}\r\n"), got: lossy(&got), waited }));
                }
            }
        }
        let (first, idle) = (self.pace.reply_first_byte(class, baud), self.pace.idle(class, baud));
        let (reply, burst) = self.read_reply(first, idle).await?;
        if let Err(LineFault::ReplyTimeout { .. }) = &reply {
            self.timed_out();
        }
        let r = match reply {
            Err(f) => Err(AttemptError::MaybeExecuted(f)),
            Ok(r) if expect.accepts(&r) => Ok(r),
            Ok(r) => Err(AttemptError::MaybeExecuted(LineFault::UnexpectedReply { expected: expect.name(), got: format!("{r:?}") })),
        };
        if r.is_ok() {
            // Whole: what it took is what this line takes.
            echo.measure(&mut self.pace, Some(sent.len()));
            line_end.measure(&mut self.pace, None);
            // A motion's first byte comes when the arm has stopped: how long
            // motions take, not the line's turnaround.
            burst.measure_reply(&mut self.pace, class);
            self.pace.succeeded();
        }
        r
    }

    /// An attempt met a timeout: counted, and the next waits are longer.
    fn timed_out(&mut self) {
        self.stats.timeouts += 1;
        self.pace.timed_out();
    }

    async fn read_reply(&mut self, first: Duration, idle: Duration) -> Result<(Result<Reply, LineFault>, Burst), LinkError> {
        self.parser.reset();
        let mut waited = first;
        let mut burst = Burst::new(self);
        if !self.rx.is_empty() {
            // The reply began in the read that brought the echo's line end.
            burst.first = Some(burst.start);
            burst.last = Some(burst.start);
        }
        let mut deadline = burst.start + first;
        loop {
            if self.rx.is_empty() && !self.fill(deadline).await? {
                return Ok((Err(LineFault::ReplyTimeout { got: lossy(self.parser.buffered()), waited }), burst));
            }
            burst.saw(self);
            deadline = Instant::now() + idle;
            waited = idle;
            let chunk = self.rx.make_contiguous();
            match self.parser.feed(chunk) {
                Progress::Incomplete => self.rx.clear(),
                Progress::Complete { consumed, reply } => {
                    self.rx.drain(..consumed);
                    return Ok((reply.map_err(LineFault::Garbled), burst));
                }
            }
        }
    }

    /// Gets the controller to a fresh prompt: Ctrl-U cancels any half-typed
    /// line, CR asks for a prompt, and everything is read until the line is
    /// quiet. `first` is how long to wait for the first byte (a controller busy
    /// with a motion answers when it is done).
    pub(super) async fn sync(&mut self, class: CommandClass) -> Result<(), LinkError> {
        self.sync_heard(class).await.map(|_| ())
    }

    /// [`Link::sync`], returning what was heard up to the prompt that ended it.
    pub(super) async fn sync_heard(&mut self, class: CommandClass) -> Result<Vec<u8>, LinkError> {
        let first = self.pace.first_byte(class, self.cfg.baud);
        let settle = self.pace.settle(self.cfg.settle, self.cfg.baud);
        let mut heard = Vec::new();
        let mut anything = false;
        // Every Ctrl-U CR written in this synchronisation is answered, even
        // those written while the controller was busy with a motion: it reads
        // them when the arm stops and answers each in turn. Until every one is
        // answered the line is not quiet, and a command sent then would read
        // a stale answer as its echo.
        let mut written = 0usize;
        let mut prompts = 0usize;
        // After a motion the controller may still be moving, and answers
        // only when the arm stops: its resynchronisation doubles its wait at
        // each attempt (up to the spec's wait for a motion) and does not give
        // up before the spec's wait has passed, however short the session's
        // recent motions were. Paced on a few short steps alone, five attempts
        // gave a 20 s motion 5 s before the line was called dead. Each attempt
        // writes one Ctrl-U CR, so a long motion is answered a handful of them,
        // not one every paced wait.
        let spec = class.timeouts().first_byte;
        let patient = matches!(class, CommandClass::Motion);
        let started = Instant::now();
        let mut wait = first;
        let mut attempt = 0u32;
        loop {
            attempt += 1;
            if attempt > self.cfg.sync_attempts && !(patient && started.elapsed() < spec) {
                break;
            }
            if attempt > 1 && patient {
                wait = wait.saturating_mul(2).min(spec);
            }
            self.write(&[CTRL_U, CR]).await?;
            written += 1;
            heard.clear();
            heard.extend(self.rx.drain(..));
            prompts += count_prompts(&heard);
            let mut deadline = Instant::now() + wait;
            // Bounded so that a line spewing garbage cannot keep us here.
            while heard.len() < MAX_REPLY {
                match self.next_byte(deadline).await? {
                    Some(b) => {
                        heard.push(b);
                        // The whole answer to a Ctrl-U CR (spec §1: each is
                        // answered CR LF and the prompt, in order, after
                        // whatever came before). When every one written has
                        // been answered nothing more is owed, so no silence
                        // need be waited for.
                        if heard.ends_with(PROMPT_LINE) {
                            prompts += 1;
                        }
                        if heard.ends_with(SYNC_ANSWER) && prompts >= 2 * written {
                            debug!(port = %self.port, attempt, discarded = %lossy(&heard), "synchronised");
                            return Ok(heard);
                        }
                        deadline = Instant::now() + settle;
                    }
                    None => break,
                }
            }
            anything |= !heard.is_empty();
            if heard.ends_with(b"\r\n.") {
                debug!(port = %self.port, attempt, discarded = %lossy(&heard), "synchronised");
                return Ok(heard);
            }
            debug!(port = %self.port, attempt, heard = %lossy(&heard), "no prompt yet");
        }
        if anything {
            Err(LinkError::NoPrompt { port: self.port.clone(), attempts: attempt - 1, got: lossy(&heard) })
        } else {
            Err(LinkError::DeadLine { port: self.port.clone(), attempts: attempt - 1, waited: started.elapsed() })
        }
    }

    // Bytes.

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
                self.rx_at = Instant::now();
                self.fills += 1;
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


/// When the bytes of one burst (an echo, a reply) arrived: the first, the
/// last, and the longest silence between two reads that brought bytes.
pub(super) struct Burst {
    start: Instant,
    fills: u64,
    first: Option<Instant>,
    last: Option<Instant>,
    max_gap: Duration,
}

impl Burst {
    /// A burst expected from now on (bytes already read belong to it only if
    /// they arrived after now).
    fn new<S>(link: &Link<S>) -> Burst {
        Burst { start: Instant::now(), fills: link.fills, first: None, last: None, max_gap: Duration::ZERO }
    }

    /// Notes a read that brought bytes, if one did since last time.
    fn saw<S>(&mut self, link: &Link<S>) {
        if link.fills == self.fills {
            return;
        }
        self.fills = link.fills;
        let at = link.rx_at.max(self.start);
        match self.last {
            None => self.first = Some(at),
            Some(last) => self.max_gap = self.max_gap.max(at - last),
        }
        self.last = Some(at);
    }

    /// An echo of `len` bytes (or a line end: no per-byte figure): its
    /// turnaround, its time per byte, its silences.
    fn measure(&self, pace: &mut Pace, len: Option<usize>) {
        let (Some(first), Some(last)) = (self.first, self.last) else { return };
        pace.turnaround(first - self.start);
        if let Some(len) = len {
            pace.echo(last - self.start, len);
        }
        pace.gap(self.max_gap);
    }

    /// A reply: its silences, and its first byte's latency: the line's
    /// turnaround, or for a motion how long it took.
    fn measure_reply(&self, pace: &mut Pace, class: CommandClass) {
        let Some(first) = self.first else { return };
        match class {
            CommandClass::Query | CommandClass::Setting => pace.turnaround(first - self.start),
            CommandClass::Motion => pace.motion(first - self.start),
            CommandClass::Calibration | CommandClass::Delay(_) => {}
        }
        pace.gap(self.max_gap);
    }
}
