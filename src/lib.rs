//! probecal: unattended kinematic recalibration of an industrial robot with a
//! trigger probe and a flat plate (Zhong, *Robot Calibration Using Artificial
//! Neural Networks*, Chapters 3–7).
//!
//! The modules follow the data flow: the [`agent`] drives the controller through
//! the [`link`] and records [`touch::Touch`]es in the touch log ([`touch::log`],
//! the contract between agent and identifier); the [`identify`] module turns
//! them into parameter errors of the [`kinematics`] model and [`compensate`]
//! corrects commands with them; [`sim`] is the simulated world the mock
//! controller runs on; [`study`] holds the thesis's simulation studies, above
//! the product path; [`report`] lays out the calibration report (HTML and PNG);
//! [`export`] writes the calibrated model for other tools (URDF, YAML); [`cli`]
//! is the command line; [`fuzz`] holds the properties the fuzz targets
//! and the test suite both check.
//!
//! The command line and the report it writes are the default `cli` feature;
//! without it (`--no-default-features`) the library builds without clap,
//! indicatif, plotters or anyhow, for a program that embeds the agent or the
//! identifier.

pub mod agent;
#[cfg(feature = "cli")]
pub mod cli;
pub mod compensate;
pub mod design;
pub mod export;
pub mod files;
pub mod fuzz;
pub mod identify;
pub mod kinematics;
pub mod link;
#[cfg(feature = "cli")]
pub mod report;
pub mod sim;
pub mod study;
pub mod touch;
