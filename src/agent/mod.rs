//! The unattended probe-collection agent (thesis §5.4, Appendix 5): the plan,
//! where each touch goes, the probe cycle and its strategies, the safety
//! rules, and the durable touch log ([`crate::touch::log`]) as the sink of
//! the touches, with resume.
//!
//! The agent talks to the controller through [`controller::Controller`] and
//! never parses bytes; the link never decides motions. The seams, each a trait
//! with its default beside it: the controller ([`Controller`]; VAL II's is in
//! [`crate::link::val2`]), the probing strategy ([`strategy::ProbingStrategy`]:
//! the thesis's cycle, the edge search) and the locations provider
//! ([`locations::Locations`]: the plan's random draw, or a designed list).

pub mod collect;
pub mod controller;
pub mod cycle;
#[cfg(test)]
mod fake;
pub mod locations;
pub mod log_sink;
pub mod plan;
pub mod preflight;
pub mod reach;
pub mod redundancy;
pub mod route;
pub mod strategy;
pub mod sweep;

pub use collect::{CollectReport, Collection, Ended, Progress, TouchSink, collect};
pub use controller::{Controller, Fault, Readings};
pub use cycle::{Reachability, TouchOutcome};
pub use locations::Locations;
pub use plan::{Plan, Strategy};
pub use strategy::{ProbingStrategy, StopFlag};
