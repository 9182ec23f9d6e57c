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
    let mut run = Command::new(env!("CARGO_BIN_EXE_probecal"))
        .args(["run", "--sim", "--time-scale", "1", "--out"])
        .arg(out)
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
