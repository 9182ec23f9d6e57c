//! The unattended probe-collection agent (thesis §5.4, Appendix 5): the plan,
//! the random configurations, the probe cycle and its strategies, the safety
//! rules, the durable touch log and resume.
//!
//! The agent talks to the controller through [`controller::Controller`] and
//! never parses bytes; the link never decides motions.

pub mod collect;
pub mod controller;
pub mod cycle;
pub mod log;
pub mod plan;
pub mod reach;
pub mod sweep;

pub use collect::{CollectReport, Ended, Progress, TouchSink, collect};
pub use controller::{Controller, Fault, Readings};
pub use cycle::{Reachability, StopFlag, TouchOutcome};
pub use plan::{Plan, Strategy};
