//! The controller link: the transport (a serial port by path, or any
//! `AsyncRead + AsyncWrite`), capture of every byte and its replay, and one
//! module per controller family: [`val2`] is VAL II's dialect, client and
//! [`Controller`](crate::agent::Controller). Another family (Adept's V+,
//! KUKA's KRL, ABB's RAPID) would be a sibling of `val2`, implementing the same
//! agent seam over the same transports.
//!
//! The agent uses a family's typed methods through its `Controller` and never
//! sees bytes; the link never decides motions.

pub mod capture;
pub mod replay;
pub mod transport;
pub mod val2;

pub use transport::{SerialSettings, Transport};

/// Any transport, boxed: what [`val2::open`] gives, with or without a capture.
pub type BoxedTransport = Box<dyn Transport>;
