//! probecal's integration tests, one binary with a module per area.

mod ik;
mod kinematics;
mod link;
