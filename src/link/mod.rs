//! The controller link (issue 4): transport, the VAL II dialect, the client,
//! capture and replay.
//!
//! The wire protocol is `protocols/val2/spec.md`; [`dialect`] is its I/O-free
//! form, shared with the mock controller.

pub mod dialect;
