//! The replay transport: stands in for the controller by serving a capture's
//! controller bytes in answer to the host's writes, and checks every byte the
//! host writes against the recorded ones. The first divergence fails the write
//! with its offset, what the capture expected and what the host wrote, so a
//! replayed session either runs exactly as recorded or says where it parted.
//!
//! A controller chunk is released once the host has written as many bytes as
//! it had when the chunk was recorded: the conversation's order is kept
//! whatever the pace. As fast as possible by default; [`Pace::Realtime`] also
//! waits for each chunk's recorded time offset.

use std::collections::VecDeque;
use std::fmt;
use std::pin::Pin;
use std::sync::{Arc, Mutex};
use std::task::{Context, Poll, Waker};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::time::{Instant, Sleep};

use super::capture::{CaptureFile, Direction};

/// How fast the controller's bytes come.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pace {
    AsFastAsPossible,
    /// At the recorded time offsets.
    Realtime,
}

/// Where the host's writes parted from the capture.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub struct Divergence {
    /// Offset in the host-to-controller byte stream.
    pub offset: usize,
    /// What the capture has from there (a few bytes), or that it ends there.
    pub expected: String,
    /// What the host wrote from there.
    pub got: String,
}

impl fmt::Display for Divergence {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "replay diverged at host byte {}: the capture has {}, the host wrote {:?}", self.offset, self.expected, self.got)
    }
}

struct Chunk {
    /// Host bytes written before this chunk in the recording.
    gate: usize,
    at: Duration,
    bytes: Vec<u8>,
}

struct State {
    host: Vec<u8>,
    host_pos: usize,
    chunks: VecDeque<Chunk>,
    divergence: Option<Divergence>,
    reader: Option<Waker>,
}

/// A view of a replay's progress that outlives the transport (the link owns
/// that).
#[derive(Clone)]
pub struct ReplayHandle(Arc<Mutex<State>>);

impl ReplayHandle {
    pub fn divergence(&self) -> Option<Divergence> {
        self.0.lock().expect("replay state").divergence.clone()
    }

    /// Whether the host wrote every recorded byte and read every controller
    /// chunk.
    pub fn finished(&self) -> bool {
        let s = self.0.lock().expect("replay state");
        s.host_pos == s.host.len() && s.chunks.is_empty()
    }

    /// Host bytes matched so far, of how many recorded.
    pub fn host_progress(&self) -> (usize, usize) {
        let s = self.0.lock().expect("replay state");
        (s.host_pos, s.host.len())
    }
}

/// The transport.
pub struct Replay {
    state: Arc<Mutex<State>>,
    pace: Pace,
    start: Instant,
    sleep: Option<Pin<Box<Sleep>>>,
}

fn show(bytes: &[u8]) -> String {
    format!("{:?}", String::from_utf8_lossy(bytes))
}

impl Replay {
    pub fn new(capture: &CaptureFile, pace: Pace) -> (Replay, ReplayHandle) {
        let mut gate = 0;
        let mut chunks = VecDeque::new();
        let mut host = Vec::new();
        for r in &capture.records {
            match r.direction {
                Direction::Host => {
                    host.extend(&r.bytes);
                    gate += r.bytes.len();
                }
                Direction::Controller => chunks.push_back(Chunk { gate, at: r.at, bytes: r.bytes.clone() }),
            }
        }
        let state = Arc::new(Mutex::new(State { host, host_pos: 0, chunks, divergence: None, reader: None }));
        (Replay { state: state.clone(), pace, start: Instant::now(), sleep: None }, ReplayHandle(state))
    }
}

impl AsyncRead for Replay {
    fn poll_read(mut self: Pin<&mut Self>, cx: &mut Context<'_>, buf: &mut ReadBuf<'_>) -> Poll<std::io::Result<()>> {
        let this = &mut *self;
        let mut s = this.state.lock().expect("replay state");
        let (gate, at) = match s.chunks.front() {
            // The capture is over: the controller hangs up.
            None => return Poll::Ready(Ok(())),
            Some(c) => (c.gate, c.at),
        };
        if gate > s.host_pos {
            s.reader = Some(cx.waker().clone());
            return Poll::Pending;
        }
        if this.pace == Pace::Realtime {
            let due = this.start + at;
            if Instant::now() < due {
                let sleep = this.sleep.get_or_insert_with(|| Box::pin(tokio::time::sleep_until(due)));
                sleep.as_mut().reset(due);
                if sleep.as_mut().poll(cx).is_pending() {
                    return Poll::Pending;
                }
            }
        }
        let chunk = s.chunks.front_mut().expect("checked above");
        let n = chunk.bytes.len().min(buf.remaining());
        buf.put_slice(&chunk.bytes[..n]);
        chunk.bytes.drain(..n);
        if chunk.bytes.is_empty() {
            s.chunks.pop_front();
        }
        Poll::Ready(Ok(()))
    }
}

impl AsyncWrite for Replay {
    fn poll_write(self: Pin<&mut Self>, _cx: &mut Context<'_>, buf: &[u8]) -> Poll<std::io::Result<usize>> {
        let mut s = self.state.lock().expect("replay state");
        if let Some(d) = &s.divergence {
            return Poll::Ready(Err(std::io::Error::other(d.clone())));
        }
        let pos = s.host_pos;
        let recorded = &s.host[pos.min(s.host.len())..];
        let same = recorded.iter().zip(buf).take_while(|(a, b)| a == b).count();
        if same < buf.len() {
            let offset = pos + same;
            let expected = if same < recorded.len() { show(&recorded[same..(same + 16).min(recorded.len())]) } else { "its end".into() };
            let d = Divergence { offset, expected, got: String::from_utf8_lossy(&buf[same..]).into_owned() };
            s.divergence = Some(d.clone());
            return Poll::Ready(Err(std::io::Error::other(d)));
        }
        s.host_pos += buf.len();
        if let Some(w) = s.reader.take() {
            w.wake();
        }
        Poll::Ready(Ok(buf.len()))
    }

    fn poll_flush(self: Pin<&mut Self>, _cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Poll::Ready(Ok(()))
    }

    fn poll_shutdown(self: Pin<&mut Self>, _cx: &mut Context<'_>) -> Poll<std::io::Result<()>> {
        Poll::Ready(Ok(()))
    }
}
