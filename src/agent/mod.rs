//! The unattended probe-collection agent (issue 5).
pub mod log;
