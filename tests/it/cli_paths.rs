//! The collection's refusals and continuations on the binary, as a user meets
//! them: `collect --resume` of a log another plan or seed wrote, a controller
//! with its arm power off (or not calibrated) without `--power-on`, and `run`
//! stopped by the user and then resumed. Each against `puma-mock` on a
//! pseudo-terminal (in this process, so the test can see what the controller
//! did) or `run --sim`'s own.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const EDGE_PLAN: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/plans/edge-search-three-planes.toml");

fn probecal() -> Command {
    Command::new(env!("CARGO_BIN_EXE_probecal"))
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The edge-search plan with one touch a plate (3 in all), seed `seed`, in `dir`.
fn one_a_plate(dir: &Path, file: &str, seed: u64) -> PathBuf {
    edge_plan(dir, file, seed, 1)
}

/// The edge-search plan with `n` touches a plate, seed `seed`, in `dir`.
fn edge_plan(dir: &Path, file: &str, seed: u64, n: u32) -> PathBuf {
    let text = std::fs::read_to_string(EDGE_PLAN).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        let line = if line.starts_with("touches_per_plane =") {
            format!("touches_per_plane = {n}")
        } else if line.starts_with("seed =") {
            format!("seed = {seed}")
        } else {
            line.to_string()
        };
        out += &line;
        out.push('\n');
    }
    assert!(out.contains(&format!("touches_per_plane = {n}")) && out.contains(&format!("seed = {seed}")), "the plan's fields moved: {out}");
    let path = dir.join(file);
    std::fs::write(&path, out).unwrap();
    path
}

/// thesis-small (seed 5) on a pseudo-terminal at time scale 0, its state
/// changed by `change` first; the runtime serving it must outlive the test's
/// use of the port.
fn mock_on_a_pty(change: impl FnOnce(&mut puma_mock::Scenario)) -> (tokio::runtime::Runtime, puma_mock::Mock, String) {
    let rt = tokio::runtime::Builder::new_multi_thread().worker_threads(1).enable_all().build().unwrap();
    let mut scenario = puma_mock::Scenario::load(concat!(env!("CARGO_MANIFEST_DIR"), "/mocks/scenarios/thesis-small.toml")).unwrap();
    change(&mut scenario);
    let options = puma_mock::ServeOptions { time_scale: 0.0 };
    let mock = puma_mock::Mock::new(&scenario, 5).unwrap().with_options(options);
    let (path, serving) = rt.block_on(async { puma_mock::spawn_pty(mock.clone(), options) }).unwrap();
    // The pty is served until the runtime is dropped.
    std::mem::forget(serving);
    (rt, mock, path.to_string_lossy().into_owned())
}

fn collect(plan: &Path, out: &Path, port: &str, extra: &[&str]) -> Output {
    probecal().args(["collect", "--port", port, "--plan"]).arg(plan).arg("--out").arg(out).args(extra).output().unwrap()
}

/// A log written by one plan is continued only by that plan and seed: with
/// another seed, or another plan, `collect --resume` refuses before it opens
/// the port (exit 2), names both plans and seeds in words (no `Some(…)` of
/// the header's fields) and says what to do; the log is left as it was. With
/// the plan that wrote it, it resumes after its touches.
#[test]
fn collect_resume_refuses_a_log_of_another_plan_or_seed() {
    let dir = tempfile::tempdir().unwrap();
    let plan = one_a_plate(dir.path(), "plan.toml", 7);
    let log = dir.path().join("touches.jsonl");
    let (_rt, _mock, port) = mock_on_a_pty(|_| {});
    let o = collect(&plan, &log, &port, &["--power-on"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let written = std::fs::read(&log).unwrap();
    // Another seed of the same plan: its random locations are other ones.
    let reseeded = one_a_plate(dir.path(), "reseeded.toml", 8);
    let o = collect(&reseeded, &log, "/nonexistent/port", &["--resume"]);
    let text = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{text}");
    assert!(text.contains("written by another plan or seed") && text.contains("seed 7") && text.contains("seed 8") && text.contains("resume with the plan that wrote the log"), "{text}");
    assert!(!text.contains("Some(") && !text.contains("/nonexistent/port"), "the refusal comes before the port, in words: {text}");
    // Another plan altogether.
    let other = dir.path().join("other.toml");
    std::fs::write(&other, std::fs::read_to_string(&reseeded).unwrap().replace("seed = 8", "seed = 7").replacen("name = \"", "name = \"other-", 1)).unwrap();
    let o = collect(&other, &log, "/nonexistent/port", &["--resume"]);
    let text = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{text}");
    assert!(text.contains("written by another plan or seed") && text.contains("other-") && !text.contains("Some("), "{text}");
    assert_eq!(std::fs::read(&log).unwrap(), written, "a refused resume leaves the log as it was");
    // The plan that wrote it resumes after its three touches (nothing is left to do).
    let o = collect(&plan, &log, &port, &["--resume"]);
    assert!(o.status.success() && stderr(&o).contains("after 3 touches"), "{}", stderr(&o));
}

/// Without `--power-on` the host switches nothing on: a controller with its
/// arm power off is refused (exit 3, the port named, the hint to pass
/// `--power-on`), as is one powered but not calibrated, and the arm has not
/// moved (the controller ran no motion, its power still off). The header-only
/// log such a refusal leaves does not block the retry with `--power-on`, which
/// collects every touch.
#[test]
fn collect_without_power_on_refuses_and_moves_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let plan = one_a_plate(dir.path(), "plan.toml", 7);
    let log = dir.path().join("touches.jsonl");
    let (_rt, mock, port) = mock_on_a_pty(|_| {});
    let o = collect(&plan, &log, &port, &[]);
    let text = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{text}");
    assert!(text.contains(&format!("arm power is off on {port}")) && text.contains("--power-on"), "{text}");
    assert_eq!(mock.with_controller(|c| (c.power, c.motions)), (false, 0), "nothing was switched on or moved");
    let (_rt2, mock2, port2) = mock_on_a_pty(|s| s.controller.power = true);
    let o = collect(&plan, &log, &port2, &[]);
    let text = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{text}");
    assert!(text.contains(&format!("the arm on {port2} is not calibrated")) && text.contains("--power-on"), "{text}");
    assert_eq!(mock2.with_controller(|c| (c.calibrated, c.motions)), (false, 0), "nothing was calibrated or moved");
    let o = collect(&plan, &log, &port, &["--power-on"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let read = probecal::touch::log::read_log::<probecal::agent::Plan>(&log).unwrap();
    assert_eq!(read.touches.iter().map(|t| t.index).collect::<Vec<_>>(), [0, 1, 2]);
}

/// `run` stopped by the user (`a_user_stop_ends_run_with_130_and_no_identification`
/// stops the default plan; here the edge-search plan at 10 touches a plate,
/// 30 in all, on thesis-small, stopped the same way in its power-on) leaves a
/// log that `run --resume` continues into the same folder: every index once,
/// and then it identifies (exit 0 or 4: collected and identified, the verdict
/// is the identification's).
#[cfg(unix)]
#[test]
fn run_resumes_after_a_user_stop() {
    let dir = tempfile::tempdir().unwrap();
    let plan = edge_plan(dir.path(), "plan.toml", 7, 10);
    let out = dir.path().join("run");
    let scenario = concat!(env!("CARGO_MANIFEST_DIR"), "/mocks/scenarios/thesis-small.toml");
    let mut sim = crate::sim_host::start_run_sim_with(&out, &["--scenario".as_ref(), scenario.as_ref(), "--plan".as_ref(), plan.as_os_str()]);
    let status = crate::sim_host::interrupt_and_wait(&mut sim);
    let seen = sim.seen;
    assert_eq!(status.code(), Some(130), "{seen}");
    let o = probecal()
        .args(["run", "--sim", "--scenario", scenario, "--resume", "--plan"])
        .arg(&plan)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let text = stderr(&o);
    assert!(matches!(o.status.code(), Some(0 | 4)), "{text}");
    assert!(text.contains("resuming"), "{text}");
    let read = probecal::touch::log::read_log::<probecal::agent::Plan>(&out.join("touches.jsonl")).unwrap();
    let mut indices: Vec<u64> = read.touches.iter().map(|t| t.index).chain(read.failures.iter().filter(|f| f.gives_up()).map(|f| f.index)).collect();
    indices.sort_unstable();
    assert_eq!(indices, (0..30).collect::<Vec<u64>>(), "{text}");
}
