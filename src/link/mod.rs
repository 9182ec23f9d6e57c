//! The controller link (issue 4): transport, the VAL II dialect, the client,
//! capture and replay.
//!
//! The wire protocol is `protocols/val2/spec.md`; [`dialect`] is its I/O-free
//! form, shared with the mock controller.

pub mod dialect;
pub mod capture;
pub mod client;
pub mod replay;
pub mod transport;

pub use client::{Fault, Link, LinkConfig, LinkError, LinkStats, Where};
pub use dialect::{Command, ControllerError, LocationName, Reply, Target};
pub use transport::{SerialSettings, Transport};
