//! probecal's integration tests, one binary with a module per area.

mod accuracy_model;
mod answers;
mod arm;
mod agent;
mod cli;
mod cli_paths;
mod cmm;
mod design;
mod fuzz_bodies;
mod compensate;
mod conventions;
mod export;
mod faulty;
mod ik;
mod kinematics;
mod identify;
mod inverse_nn;
mod link;
mod map;
mod listing_limits;
mod mock_lifetime;
mod predict;
mod robust;
mod touch_log;
mod report;
mod run;
#[cfg(unix)]
mod sim_host;
mod val2_convention;
