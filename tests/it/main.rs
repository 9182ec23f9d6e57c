//! probecal's integration tests, one binary with a module per area.

mod cli;
mod ik;
mod kinematics;
mod link;
