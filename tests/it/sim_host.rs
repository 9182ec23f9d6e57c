//! `probecal run --sim` started as a user starts it, in real time (time scale
//! 1, so the default plan's 220 touches take many minutes and a signal lands
//! mid-run), for the tests that stop or kill it.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Child, ChildStderr, Command, Stdio};
use std::time::{Duration, Instant};

/// A running `run --sim` whose mock is serving: the process, its standard
/// error (read up to the mock's device line) and what was read so far.
pub struct RunningSim {
    pub run: Child,
    pub stderr: BufReader<ChildStderr>,
    pub seen: String,
}

/// Starts `probecal run --sim --time-scale 1 --out OUT` and returns once the
/// host names its mock's device. Building the mock on a first run takes a
/// while on a busy machine: 600 s at most.
pub fn start_run_sim(out: &Path) -> RunningSim {
    start_run_sim_with(out, &[])
}

/// The same with `args` added (a scenario, a plan).
pub fn start_run_sim_with(out: &Path, args: &[&std::ffi::OsStr]) -> RunningSim {
    let mut run = Command::new(env!("CARGO_BIN_EXE_probecal"))
        .args(["run", "--sim", "--time-scale", "1", "--out"])
        .arg(out)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let mut stderr = BufReader::new(run.stderr.take().unwrap());
    let mut seen = String::new();
    let deadline = Instant::now() + Duration::from_secs(600);
    loop {
        let mut line = String::new();
        if stderr.read_line(&mut line).unwrap() == 0 || Instant::now() > deadline {
            let _ = run.kill();
            panic!("run --sim ended or stalled before starting its mock: {seen}");
        }
        seen += &line;
        if line.starts_with("simulated PUMA 560") {
            return RunningSim { run, stderr, seen };
        }
    }
}

/// Ctrl-C 200 ms after the mock is up (power-on and CALIBRATE take seconds
/// of the controller's time at time scale 1: the signal lands in them), then
/// waits for the run to end (at most 120 s) and reads the rest of its
/// standard error into `seen`. Returns its exit status.
pub fn interrupt_and_wait(sim: &mut RunningSim) -> std::process::ExitStatus {
    use std::io::Read;
    std::thread::sleep(Duration::from_millis(200));
    nix::sys::signal::kill(nix::unistd::Pid::from_raw(sim.run.id() as i32), nix::sys::signal::Signal::SIGINT).unwrap();
    let started = Instant::now();
    let status = loop {
        if let Some(s) = sim.run.try_wait().unwrap() {
            break s;
        }
        if started.elapsed() > Duration::from_secs(120) {
            let _ = sim.run.kill();
            panic!("run did not stop within 120 s of Ctrl-C: {}", sim.seen);
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    sim.stderr.read_to_string(&mut sim.seen).unwrap();
    status
}
