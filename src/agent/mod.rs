//! The unattended probe-collection agent (issue 5).
