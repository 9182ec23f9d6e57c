//! The controller's side of the serial line: input held in order (so that an
//! `ABORT` typed during a motion can be seen before its turn), and output that
//! costs its transmission time and passes through the scenario's line faults —
//! dropped, garbled and delayed bytes, and a line that goes dead.

use crate::controller::Controller;
use crate::scenario::Faults;
use crate::timing::bytes_time;
use probecal::link::val2::dialect::{CR, Command, LF};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};

/// Bytes from the host, held until the controller takes them.
pub struct Input<R> {
    rd: R,
    pending: VecDeque<u8>,
    uncharged: usize,
}

impl<R: AsyncRead + Unpin> Input<R> {
    pub fn new(rd: R) -> Self {
        Input { rd, pending: VecDeque::new(), uncharged: 0 }
    }

    pub fn is_empty(&self) -> bool {
        self.pending.is_empty()
    }

    /// Reads what the host has sent; false at the end of the stream.
    pub async fn fill(&mut self) -> std::io::Result<bool> {
        let mut buf = [0u8; 512];
        let n = match self.rd.read(&mut buf).await {
            Ok(n) => n,
            // A pseudo-terminal whose other side closed reads as EIO.
            Err(e) if e.raw_os_error() == Some(nix::libc::EIO) => 0,
            Err(e) => return Err(e),
        };
        self.pending.extend(&buf[..n]);
        self.uncharged += n;
        Ok(n > 0)
    }

    pub fn pop(&mut self) -> Option<u8> {
        self.pending.pop_front()
    }

    /// The number of bytes read since the last call: their transmission time is
    /// still to be put on the clock.
    pub fn take_uncharged(&mut self) -> usize {
        std::mem::take(&mut self.uncharged)
    }

    /// Whether a complete line among the held bytes is `ABORT`.
    pub fn holds_abort(&self) -> bool {
        let mut line = Vec::new();
        for &b in &self.pending {
            match b {
                CR => {
                    if matches!(Command::parse(&String::from_utf8_lossy(&line)), Ok(Command::Abort)) {
                        return true;
                    }
                    line.clear();
                }
                LF => {}
                _ => line.push(b),
            }
        }
        false
    }
}

/// Output to the host, on the simulated clock, through the line's faults.
pub struct FaultyLine<W> {
    wr: W,
    faults: Faults,
    rng: ChaCha8Rng,
    baud: u32,
    scale: f64,
    shared: Arc<Mutex<Controller>>,
    dead: bool,
}

impl<W: AsyncWrite + Unpin> FaultyLine<W> {
    pub fn new(wr: W, faults: Faults, seed: u64, baud: u32, scale: f64, shared: Arc<Mutex<Controller>>) -> Self {
        FaultyLine { wr, faults, rng: ChaCha8Rng::seed_from_u64(seed), baud, scale, shared, dead: false }
    }

    /// Puts `d` on the simulated clock without waiting (the wait happened).
    pub fn advance_clock(&mut self, d: Duration) {
        let mut c = self.shared.lock().unwrap_or_else(|e| e.into_inner());
        c.clock += d;
    }

    /// Spends `d` of simulated time: on the clock, and waited on tokio's clock
    /// scaled by the time scale.
    pub async fn spend(&mut self, d: Duration) {
        self.advance_clock(d);
        if self.scale > 0.0 && !d.is_zero() {
            tokio::time::sleep(d.mul_f64(self.scale)).await;
        }
    }

    /// Spends `d` on transmission: on the clock and on its line share.
    pub async fn spend_line(&mut self, d: Duration) {
        self.shared.lock().unwrap_or_else(|e| e.into_inner()).line_clock += d;
        self.spend(d).await;
    }

    /// The line goes dead: nothing is sent any more.
    pub fn kill(&mut self) {
        self.dead = true;
    }

    /// Sends bytes to the host: they arrive after their transmission time, minus
    /// what the faults take away or hold back.
    pub async fn send(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.send_charging(bytes, bytes.len()).await
    }

    /// Sends bytes, charging the clock for only `charged` of them: an echo goes
    /// out while its line comes in (the line is full duplex), so only the bytes
    /// it adds (the LF after a CR) cost time of their own.
    pub async fn send_charging(&mut self, bytes: &[u8], charged: usize) -> std::io::Result<()> {
        if self.dead || bytes.is_empty() {
            return Ok(());
        }
        self.spend_line(bytes_time(charged, self.baud)).await;
        if !self.faults.on_the_line() {
            return self.write(bytes).await;
        }
        let mut out = Vec::with_capacity(bytes.len());
        for &b in bytes {
            let f = &self.faults;
            let (drop, garble, delay) = (f.drop_rate, f.garble_rate, f.delay_rate);
            if self.rng.random_bool(drop) {
                continue;
            }
            if self.rng.random_bool(delay) {
                // What came before is on its way; this byte is late.
                self.write(&out).await?;
                out.clear();
                let d = Duration::from_secs_f64(self.faults.delay_ms / 1000.0);
                self.spend(d).await;
            }
            if self.rng.random_bool(garble) {
                let mut g = self.rng.random_range(0x20u8..0x7f);
                if g == b {
                    g = if b == b'~' { b'!' } else { b + 1 };
                }
                out.push(g);
            } else {
                out.push(b);
            }
        }
        self.write(&out).await
    }

    async fn write(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        if bytes.is_empty() {
            return Ok(());
        }
        self.wr.write_all(bytes).await?;
        self.wr.flush().await
    }
}
