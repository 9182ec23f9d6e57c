//! What can go wrong on the link: a fault of one attempt on the line
//! ([`LineFault`], which recovery may answer by trying again) and the errors
//! the link gives up with ([`LinkError`]), each naming the port and the
//! command.

use std::fmt;
use std::time::Duration;

use super::super::dialect::{ControllerError, EncodeError, LocationName, ReplyError};
use crate::agent::controller::Readings;
use crate::link::capture::CaptureWriteError;
use crate::link::transport::OpenError;

/// What went wrong with one attempt at a command, as the line showed it.
#[derive(Debug, Clone, PartialEq)]
pub enum LineFault {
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

impl fmt::Display for LineFault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LineFault::EchoMismatch { expected, got } => write!(f, "echo mismatch: sent {expected:?}, echoed {got:?}"),
            LineFault::EchoTimeout { expected, got, waited } => write!(f, "echo stopped after {got:?} of {expected:?} ({waited:?})"),
            LineFault::ReplyTimeout { got, waited } => write!(f, "no prompt within {waited:?}; got {got:?}"),
            LineFault::Garbled(e) => write!(f, "garbled reply: {e}"),
            LineFault::UnexpectedReply { expected, got } => write!(f, "expected {expected}, got {got}"),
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
    Capture(#[from] CaptureWriteError),
    #[error("serial line {port} is dead: nothing came back in {attempts} attempts to get the prompt ({waited:?} in all); check the cable, the port and the baud rate")]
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
    Exhausted { command: String, port: String, attempts: u32, fault: LineFault },
    #[error("WHERE on {port}: no two of {readings} readings agreed in {attempts} attempts ({faults} faults on the line{}); the line is too noisy to record a touch, or the arm is moving", last_fault.as_ref().map(|f| format!("; last: {f}")).unwrap_or_default())]
    Unsteady { port: String, attempts: u32, readings: u32, faults: u32, last_fault: Option<LineFault> },
    #[error(
        "`{command}` on {port}: {fault}; WHERE shows the arm at {now:?}, which is neither the target nor where it started, so the motion is not sent again"
    )]
    MotionUnconfirmed { command: String, port: String, fault: LineFault, now: Readings },
    #[error("LISTL {name} on {port}: no two of {listings} listings agreed")]
    ListingUnsteady { port: String, name: LocationName, listings: u32 },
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
