//! The simulated controller does not outlive the `probecal run --sim` that
//! started it: killed with SIGKILL or SIGTERM mid-collection, the host cannot
//! stop its mock itself, so the mock watches for its host's death (the
//! parent-death signal on Linux, its parent process elsewhere) and exits.
//! The test finds the mock's process through Linux's /proc.
#![cfg(target_os = "linux")]

use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use std::time::{Duration, Instant};

/// The process ids of `pid`'s children (Linux's /proc/PID/task/*/children).
fn children(pid: u32) -> Vec<u32> {
    let mut out = Vec::new();
    for task in std::fs::read_dir(format!("/proc/{pid}/task")).unwrap().flatten() {
        let text = std::fs::read_to_string(task.path().join("children")).unwrap_or_default();
        out.extend(text.split_whitespace().filter_map(|c| c.parse::<u32>().ok()));
    }
    out
}

/// A process is gone when /proc has no entry for it or it is a zombie (exited,
/// waiting for whoever adopted it to reap it).
fn exited(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        Err(_) => true,
        // The state follows the parenthesised command name.
        Ok(stat) => stat.rsplit_once(')').is_some_and(|(_, rest)| rest.trim_start().starts_with(['Z', 'X'])),
    }
}

fn mock_dies_with_run(signal: Signal) {
    let dir = tempfile::tempdir().unwrap();
    // Mid-collection when it is killed (real time: many minutes of touches).
    // Its standard error stays open (a closed pipe would fail its writes).
    let crate::sim_host::RunningSim { mut run, stderr: _stderr, .. } = crate::sim_host::start_run_sim(&dir.path().join("run"));
    let mocks: Vec<u32> = children(run.id()).into_iter().filter(|c| std::fs::read_to_string(format!("/proc/{c}/comm")).is_ok_and(|n| n.trim() == "puma-mock")).collect();
    assert_eq!(mocks.len(), 1, "one puma-mock child of run: {mocks:?}");
    let mock = mocks[0];
    // Let the collection get going (power on, calibrate, the first moves).
    std::thread::sleep(Duration::from_millis(500));
    assert!(!exited(mock), "the mock is serving");
    kill(Pid::from_raw(run.id() as i32), signal).unwrap();
    let status = run.wait().unwrap();
    assert!(!status.success(), "run was killed: {status}");
    let killed = Instant::now();
    while !exited(mock) {
        if killed.elapsed() > Duration::from_secs(2) {
            let _ = kill(Pid::from_raw(mock as i32), Signal::SIGKILL);
            panic!("puma-mock {mock} still running 2 s after its host got {signal}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

#[test]
fn mock_exits_when_run_is_killed() {
    mock_dies_with_run(Signal::SIGKILL);
}

#[test]
fn mock_exits_when_run_is_terminated() {
    mock_dies_with_run(Signal::SIGTERM);
}
