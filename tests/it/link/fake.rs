//! A scripted fake controller, in probe-rs's `FakeProbe` manner: a script of
//! what the host must write and what the controller answers, played over
//! `tokio::io::duplex`. Anything the host writes that the script does not expect
//! fails the test, so a test reads as the conversation it allows — a motion sent
//! twice where the script has it once is caught.

use std::time::Duration;

use probecal::link::val2::dialect::{CR, CTRL_U, Reply};
use tokio::io::{AsyncReadExt, AsyncWriteExt, DuplexStream};
use tokio::task::JoinHandle;

#[derive(Debug, Clone)]
pub enum Step {
    /// The host must write exactly these bytes next (in any chunking).
    Expect(Vec<u8>),
    /// The controller sends these bytes.
    Send(Vec<u8>),
    /// The controller takes this long (simulated time) before its next step.
    Wait(Duration),
    /// The controller goes quiet: it reads and ignores everything until the host
    /// closes the line. Ends the script.
    Silent,
    /// The controller hangs up. Ends the script.
    Hangup,
}

pub fn expect(b: impl AsRef<[u8]>) -> Step {
    Step::Expect(b.as_ref().to_vec())
}

pub fn send(b: impl AsRef<[u8]>) -> Step {
    Step::Send(b.as_ref().to_vec())
}

/// The host's synchronisation (Ctrl-U CR) and a controller at its prompt.
pub fn sync() -> Vec<Step> {
    vec![expect([CTRL_U, CR]), send("\r\n.\r\n.")]
}

/// A well-behaved exchange: the line, its echo, the CR, its CR LF, the reply.
pub fn exchange(line: &str, reply: &Reply) -> Vec<Step> {
    exchange_raw(line, reply.format().as_bytes())
}

/// An exchange whose reply bytes (after the echo) are given as they are.
pub fn exchange_raw(line: &str, reply: &[u8]) -> Vec<Step> {
    vec![expect(line), send(line), expect([CR]), send("\r\n"), send(reply)]
}

/// The line and its echo, and then nothing: the reply is lost.
pub fn lost_reply(line: &str) -> Vec<Step> {
    vec![expect(line), send(line), expect([CR]), send("\r\n")]
}

/// What the fake saw: every byte the host wrote.
#[derive(Debug)]
pub struct Transcript {
    pub host: Vec<u8>,
}

impl Transcript {
    /// How many times the host sent `line` and then the CR that executes it.
    pub fn executed(&self, line: &str) -> usize {
        let mut needle = line.as_bytes().to_vec();
        needle.push(CR);
        self.host.windows(needle.len()).filter(|w| *w == needle.as_slice()).count()
    }
}

/// Plays `script` on one end of a duplex pipe; the other end is the host's.
/// The handle ends with the transcript, or a description of the first byte the
/// host got wrong.
pub fn spawn(script: Vec<Step>) -> (DuplexStream, JoinHandle<Result<Transcript, String>>) {
    let (host, mut ctl) = tokio::io::duplex(64 * 1024);
    let handle = tokio::spawn(async move {
        let mut seen: Vec<u8> = Vec::new();
        let mut pending: Vec<u8> = Vec::new();
        let mut buf = [0u8; 1024];
        for (k, step) in script.into_iter().enumerate() {
            match step {
                Step::Expect(want) => {
                    while pending.len() < want.len() {
                        let n = ctl.read(&mut buf).await.map_err(|e| e.to_string())?;
                        if n == 0 {
                            return Err(format!("step {k}: host closed the line while {:?} was expected; it had sent {:?}", lossy(&want), lossy(&pending)));
                        }
                        seen.extend(&buf[..n]);
                        pending.extend(&buf[..n]);
                        let m = pending.len().min(want.len());
                        if pending[..m] != want[..m] {
                            return Err(format!("step {k}: host wrote {:?}, the script expects {:?}", lossy(&pending), lossy(&want)));
                        }
                    }
                    pending.drain(..want.len());
                }
                Step::Send(bytes) => {
                    if ctl.write_all(&bytes).await.is_err() {
                        return Err(format!("step {k}: host closed the line before the controller could send {:?}", lossy(&bytes)));
                    }
                }
                Step::Wait(d) => tokio::time::sleep(d).await,
                Step::Silent => loop {
                    match ctl.read(&mut buf).await {
                        Ok(0) | Err(_) => return Ok(Transcript { host: seen }),
                        Ok(n) => seen.extend(&buf[..n]),
                    }
                },
                Step::Hangup => return Ok(Transcript { host: seen }),
            }
        }
        // The script is over: the host must not write any more.
        if !pending.is_empty() {
            return Err(format!("host wrote {:?} after the end of the script", lossy(&pending)));
        }
        match ctl.read(&mut buf).await {
            Ok(0) | Err(_) => Ok(Transcript { host: seen }),
            Ok(n) => Err(format!("host wrote {:?} after the end of the script", lossy(&buf[..n]))),
        }
    });
    (host, handle)
}

fn lossy(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}
