//! probecal's integration tests, one binary with a module per area.

mod accuracy_model;
mod answers;
mod arm;
mod bad_options;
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

/// Runs `probecal ARGS` with its standard output closed before it prints
/// anything (a reader that left early, as `| head` does): the exit code and
/// what it said on standard error, after checking that nothing panicked.
pub(crate) fn probecal_with_stdout_closed<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> (Option<i32>, String) {
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_probecal"))
        .args(args)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let done = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&done.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "{stderr}");
    (done.status.code(), stderr)
}
