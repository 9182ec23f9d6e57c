//! The controller link (issue 4): transport, the VAL II dialect, the client,
//! capture and replay.
//!
//! The wire protocol is `protocols/val2/spec.md`; [`dialect`] is its I/O-free
//! form, shared with the mock controller. The agent uses [`Link`]'s typed
//! methods (`where_confirmed`, `probe_triggered`, `shift`, `move_to`, …) and
//! never sees bytes; [`open`] is the one call a command that talks to a robot
//! makes, with its `--capture FILE`.

pub mod dialect;
pub mod capture;
pub mod client;
pub mod replay;
pub mod transport;

pub use client::{Fault, Link, LinkConfig, LinkError, LinkStats, Where};
pub use dialect::{Command, ControllerError, LocationName, Reply, Target};
pub use transport::{SerialSettings, Transport};

/// Any transport, boxed: what [`open`] gives, with or without a capture.
pub type BoxedTransport = Box<dyn Transport>;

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
