//! probecal's integration tests, one binary with a module per area.

mod kinematics;
mod identify;
