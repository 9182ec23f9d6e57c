//! probecal: unattended kinematic recalibration of an industrial robot with a
//! trigger probe and a flat plate (Zhong, *Robot Calibration Using Artificial
//! Neural Networks*, Chapters 3–7).
//!
//! The crate is laid out as the data flows: [`kinematics`] is the robot model the
//! rest stands on.

pub mod kinematics;
