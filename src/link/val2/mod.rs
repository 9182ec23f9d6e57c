//! The VAL II controller family: the wire protocol is
//! `protocols/val2/spec.md`; [`dialect`] is its I/O-free form, shared with the
//! mock controller; the client is the host's side of the line ([`Link`]),
//! and its `Controller` implementation is what the agent drives (the agent's
//! operations as typed link calls, each link error classified by what the
//! agent must do about it). [`open`] is the one call a command that talks to a
//! robot makes, with its `--capture FILE`.

mod client;
mod controller;
pub mod dialect;

pub use client::{LineFault, Link, LinkConfig, LinkError, LinkStats, consensus};
pub use dialect::{Command, ControllerError, LocationName, Reply, Target};

use super::{BoxedTransport, SerialSettings, capture};

/// Opens the serial port of `settings`, records the session into `capture` if
/// given (`protocols/capture.md`), and synchronises with the controller.
pub async fn open(settings: &SerialSettings, config: LinkConfig, capture: Option<&std::path::Path>) -> Result<Link<BoxedTransport>, LinkError> {
    let port = settings.open()?;
    let config = LinkConfig { baud: settings.baud, ..config };
    let io: BoxedTransport = match capture {
        Some(path) => Box::new(capture::Capturing::create(port, path, &capture::CaptureHeader::new(settings.path.clone(), Some(settings.clone())))?),
        None => Box::new(port),
    };
    Link::connect(io, settings.path.clone(), config).await
}
