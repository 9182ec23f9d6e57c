//! The conventions of embedded-tool command lines: colour only on a terminal
//! (and never with `NO_COLOR`), `error:` styled as clap styles its own,
//! `PROBECAL_PORT` / `PROBECAL_BAUD` for `--port` / `--baud`, `probecal ports`,
//! shell completions, and a cause printed only when the message above it does
//! not already say it.

use std::io::Read as _;
use std::path::Path;
use std::process::{Command, Output, Stdio};

const PLAN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/plans/edge-search-three-planes.toml");

fn probecal() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_probecal"));
    // The tests decide about colour themselves.
    for var in ["NO_COLOR", "CLICOLOR", "CLICOLOR_FORCE", "PROBECAL_PORT", "PROBECAL_BAUD", "PROBECAL_LOG"] {
        c.env_remove(var);
    }
    c.env("TERM", "xterm");
    c
}

/// A collection on a port that does not exist, with every log line on:
/// tracing output, then probecal's `error:`.
fn failing_collect(dir: &Path) -> Command {
    let mut c = probecal();
    c.args(["collect", "--port", "/dev/probecal-test-no-such-port", "--plan", PLAN, "--out"]).arg(dir.join("touches.jsonl")).env("PROBECAL_LOG", "trace");
    c
}

/// Lines of the log output (tracing's level words).
fn log_lines(text: &str) -> Vec<&str> {
    text.lines().filter(|l| ["TRACE", "DEBUG", " INFO", " WARN"].iter().any(|w| l.contains(w))).collect()
}

/// Runs `cmd` with its standard error on a fresh pseudo-terminal and returns
/// what the terminal received.
fn stderr_on_a_terminal(mut cmd: Command) -> String {
    let pty = nix::pty::openpty(None, None).unwrap();
    let mut child = cmd.stdin(Stdio::null()).stdout(Stdio::null()).stderr(Stdio::from(pty.slave)).spawn().unwrap();
    // Our copy of the slave went into the child's Command; once the child
    // exits, reading the master ends (EIO on Linux).
    drop(cmd);
    let mut master = std::fs::File::from(pty.master);
    let mut bytes = Vec::new();
    let mut buf = [0u8; 4096];
    loop {
        match master.read(&mut buf) {
            Ok(0) | Err(_) => break,
            Ok(n) => bytes.extend_from_slice(&buf[..n]),
        }
    }
    child.wait().unwrap();
    String::from_utf8_lossy(&bytes).into_owned()
}

/// Standard error to a file or a pipe carries no escape codes: not in the log
/// lines, not in `error:`.
#[test]
fn no_colour_when_stderr_is_not_a_terminal() {
    let dir = tempfile::tempdir().unwrap();
    let o = failing_collect(dir.path()).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!log_lines(&err).is_empty(), "PROBECAL_LOG=trace logs something: {err}");
    assert!(err.contains("\nerror: opening /dev/probecal-test-no-such-port"), "{err}");
    assert!(!err.contains('\x1b'), "escape codes in a pipe: {err:?}");
}

/// On a terminal the log lines are coloured and `error:` has clap's error
/// style; with NO_COLOR set, neither.
#[test]
fn colour_on_a_terminal_unless_no_color() {
    let dir = tempfile::tempdir().unwrap();
    let text = stderr_on_a_terminal(failing_collect(dir.path()));
    let style = clap::builder::styling::Styles::default().get_error().render().to_string();
    assert!(text.contains(&format!("{style}error:")), "error: is not in clap's style {style:?}: {text:?}");
    let logs = log_lines(&text);
    assert!(!logs.is_empty() && logs.iter().all(|l| l.contains('\x1b')), "{text:?}");
    // A directory of its own: the failed start above may leave a log behind.
    let dir = tempfile::tempdir().unwrap();
    let mut plain = failing_collect(dir.path());
    plain.env("NO_COLOR", "1");
    let text = stderr_on_a_terminal(plain);
    assert!(text.contains("error: opening") && !text.contains('\x1b'), "NO_COLOR: {text:?}");
}

/// `PROBECAL_PORT` stands in for `--port` and `PROBECAL_BAUD` for `--baud`:
/// a collection against the mock on a pseudo-terminal, named only by the
/// environment, runs and records both in its log's header.
#[test]
fn port_and_baud_from_the_environment() {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
    let scenario = puma_mock::Scenario::load(concat!(env!("CARGO_MANIFEST_DIR"), "/mocks/scenarios/thesis-small.toml")).unwrap();
    let options = puma_mock::ServeOptions { time_scale: 0.0 };
    let mock = puma_mock::Mock::new(&scenario, 5).unwrap().with_options(options);
    let (path, _serving) = rt.block_on(async { puma_mock::spawn_pty(mock, options) }).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let plan = dir.path().join("plan.toml");
    std::fs::write(&plan, std::fs::read_to_string(PLAN).unwrap().replace("touches_per_plane = 60", "touches_per_plane = 1")).unwrap();
    let log = dir.path().join("touches.jsonl");
    let o: Output = probecal()
        .args(["collect", "--power-on", "--plan"])
        .arg(&plan)
        .arg("--out")
        .arg(&log)
        .env("PROBECAL_PORT", &path)
        .env("PROBECAL_BAUD", "19200")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&log).unwrap();
    let header: serde_json::Value = serde_json::from_str(text.lines().next().unwrap()).unwrap();
    assert_eq!(header["source"]["line"]["port"].as_str(), Some(path.to_str().unwrap()), "{header}");
    assert_eq!(header["source"]["line"]["baud"], 19200, "{header}");
    assert_eq!(text.lines().filter(|l| l.contains("\"kind\":\"touch\"")).count(), 3, "one touch a plane: {text}");
    // The command line wins over the environment; a bad value is named as --baud's.
    let o = probecal().args(["collect", "--plan", PLAN, "--out"]).arg(dir.path().join("x.jsonl")).env("PROBECAL_PORT", &path).env("PROBECAL_BAUD", "fast").output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("invalid value 'fast' for '--baud <BAUD>'"), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A PROBECAL_PORT in the environment does not stop `run --sim` (which serves
/// its own pty); a `--port` on its command line does.
#[test]
fn run_sim_ignores_probecal_port_but_not_port() {
    let dir = tempfile::tempdir().unwrap();
    let bad_plan = dir.path().join("bad.toml");
    std::fs::write(&bad_plan, "name = \"x\"\n").unwrap();
    let o = probecal().args(["run", "--sim", "--plan"]).arg(&bad_plan).arg("--out").arg(dir.path().join("o")).env("PROBECAL_PORT", "/dev/ttyUSB7").output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("plan") && !err.contains("--port"), "got past the port to the plan: {err}");
    let o = probecal().args(["run", "--sim", "--port", "/dev/ttyUSB7", "--plan"]).arg(&bad_plan).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2));
    assert!(err.contains("--port cannot be used with it"), "{err}");
}

/// `probecal ports` lists what the serial library finds: each line starts
/// with a device that exists (none on a machine without serial ports, said on
/// standard error).
#[test]
fn ports_lists_existing_devices() {
    let o = probecal().arg("ports").output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    for line in out.lines() {
        let device = line.split("  ").next().unwrap();
        assert!(Path::new(device).exists(), "{line}");
    }
    if out.is_empty() {
        assert!(String::from_utf8_lossy(&o.stderr).contains("no serial ports found"));
    }
}

/// The completion scripts name probecal's commands and flags; bash's is valid
/// bash (`bash -n`).
#[test]
fn completions_print() {
    for (shell, marker) in [("bash", "_probecal()"), ("zsh", "#compdef probecal"), ("fish", "complete -c probecal")] {
        let o = probecal().args(["completions", shell]).output().unwrap();
        assert!(o.status.success(), "{shell}: {}", String::from_utf8_lossy(&o.stderr));
        let script = String::from_utf8_lossy(&o.stdout);
        assert!(script.contains(marker) && script.contains("check-listing") && script.contains("export") && script.contains("power-on"), "{shell}: {script}");
        if shell == "bash" && Path::new("/bin/bash").exists() {
            let dir = tempfile::tempdir().unwrap();
            let file = dir.path().join("probecal.bash");
            std::fs::write(&file, script.as_bytes()).unwrap();
            let check = Command::new("/bin/bash").arg("-n").arg(&file).output().unwrap();
            assert!(check.status.success(), "bash -n: {}", String::from_utf8_lossy(&check.stderr));
        }
    }
}

/// An error whose message already quotes its cause does not print it again
/// as `caused by`; one whose message does not, does.
#[test]
fn caused_by_does_not_repeat_the_message_above() {
    let o = probecal().args(["identify", "/nonexistent/touches.jsonl"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
    let o = probecal().args(["compensate", "--params", "/nonexistent/params.json", "x.lst"]).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("error: cannot read parameter file /nonexistent/params.json\n  caused by: No such file or directory"), "{err}");
}
