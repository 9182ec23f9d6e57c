//! `probecal run`: the whole job — collect the plan's touches, identify the
//! kinematic errors in the same process, verify on the held-out touches and
//! report. `--sim` does it against the simulated PUMA (`puma-mock`), started as
//! its own process on a pseudo-terminal and driven through the same serial code
//! a real robot uses.

use super::collect::{LineArgs, collect_on, controller_clock, open_log, prepare, session_clock, stop_on_ctrl_c, summarise};
use super::identify::{IdentifyArgs, SolveArgs};
use super::{CliError, Exit};
use crate::agent::plan::Plan;
use crate::report::SessionRecord;
use crate::sim::ScenarioWorld;
use crate::touch::log::Source;
use anyhow::Context;
use clap::Args;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use tokio::io::{AsyncBufReadExt, BufReader};

/// The source tree this binary was built from: where the demo finds its
/// default scenario and plan, and the mock's sources if it must build it.
const SOURCE_DIR: &str = env!("CARGO_MANIFEST_DIR");

/// The plan `run --sim` collects when none is given: the realistic set-up's
/// touches designed for accuracy (`probecal design`), the x plate touched in
/// both arm configurations so that the shoulder offset d3 is seen (README,
/// "Designing the touches"). The random plan of Appendix 5 is
/// scripts/plans/realistic-step-plate.toml.
pub const DEFAULT_SIM_PLAN: &str = "scripts/plans/realistic-two-arms-designed.toml";

/// The scenario `run --sim` simulates when none is given: the realistic world
/// (thesis §5.5.2) with the LEFT-arm clear point the default plan goes through.
pub const DEFAULT_SIM_SCENARIO: &str = "mocks/scenarios/realistic-two-arms.toml";

#[derive(Debug, Args)]
pub struct RunArgs {
    /// Run against the simulated PUMA: `puma-mock` serves a scenario on a
    /// pseudo-terminal and the job drives it like a real controller.
    #[arg(long)]
    pub sim: bool,
    /// The mock's scenario (with --sim; default mocks/scenarios/realistic-two-arms.toml:
    /// the realistic set-up with the clear point the two-arm plan needs).
    #[arg(long, requires = "sim")]
    pub scenario: Option<PathBuf>,
    /// Draw the simulated world with this seed instead of the scenario's (with
    /// --sim): another true robot where the scenario's errors are random, and
    /// other servo and probe noise. It is recorded in the touch log's header.
    #[arg(long, value_name = "SEED", requires = "sim")]
    pub world_seed: Option<u64>,
    /// Real seconds per simulated second for the mock (with --sim): 1 is real
    /// time, 0 waits for nothing.
    #[arg(long, default_value_t = 0.0, requires = "sim")]
    pub time_scale: f64,
    /// The controller's serial device (without --sim; `probecal ports` lists them).
    #[arg(long, env = "PROBECAL_PORT", required_unless_present = "sim")]
    pub port: Option<String>,
    /// The collection plan (default with --sim: scripts/plans/realistic-two-arms-designed.toml,
    /// the touches designed for that set-up, both arm configurations on the x plate).
    #[arg(long, required_unless_present = "sim")]
    pub plan: Option<PathBuf>,
    /// Where the touch log and the results go (a directory; default: a new
    /// probecal-runs/<plan>-<time> directory).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the touch log in --out after its last complete touch.
    #[arg(long, requires = "out")]
    pub resume: bool,
    #[command(flatten)]
    pub solve: SolveArgs,
    /// Where the calibration report (report.html and its figures as PNG) goes
    /// (default: the --out directory).
    #[arg(long, value_name = "DIR")]
    pub report: Option<PathBuf>,
    #[command(flatten)]
    pub line: LineArgs,
}

pub fn run(mut args: RunArgs) -> anyhow::Result<Exit> {
    // `--sim` serves its own pty. A PROBECAL_PORT in the environment is then
    // not used; a --port on the command line is a mistake.
    if args.sim && args.port.is_some() && args.port != std::env::var("PROBECAL_PORT").ok() {
        return Err(CliError::bad_input(anyhow::anyhow!("--sim drives the simulated controller on its own pseudo-terminal: --port cannot be used with it")).into());
    }
    // Everything the identification and the report will need is checked
    // before the arm moves: a typing error found after the collection costs a
    // whole unattended run.
    args.solve.check().map_err(CliError::bad_input)?;
    if !(args.time_scale >= 0.0 && args.time_scale.is_finite()) {
        return Err(CliError::bad_input(anyhow::anyhow!("--time-scale must be a non-negative number of real seconds per simulated second, got {}", args.time_scale)).into());
    }
    let source = Path::new(SOURCE_DIR);
    let plan_path = match &args.plan {
        Some(p) => p.clone(),
        None => source.join(DEFAULT_SIM_PLAN),
    };
    let plan = Plan::load(&plan_path).map_err(CliError::bad_input)?;
    if let Some(w) = plan.dead_probe_warning() {
        note!("warning: {}: {w}", plan_path.display());
    }
    let out = match &args.out {
        Some(d) => d.clone(),
        None => {
            let stamp = crate::report::utc_folder_stamp(time::OffsetDateTime::now_utc());
            PathBuf::from("probecal-runs").join(format!("{}-{stamp}", folder_name(&plan.name)))
        }
    };
    if let Some(dir) = &args.report {
        writable_dir(dir).map_err(CliError::bad_input).context("--report")?;
    }
    writable_dir(&out).map_err(CliError::bad_input).context("the run folder (--out)")?;
    let log_path = out.join("touches.jsonl");
    if args.sim {
        // The simulated controller is there to be driven: power and calibrate it.
        args.line.power_on = true;
    }
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build()?;
    let exit = rt.block_on(async {
        let mut mock = None;
        // The §5.5.2 shop-floor set-up: Table 5.6's errors, three plates and a
        // step plate, probe and servo noise.
        let scenario = args.sim.then(|| args.scenario.clone().unwrap_or_else(|| source.join(DEFAULT_SIM_SCENARIO)));
        // The seed the mock draws its true robot with, passed to it explicitly
        // and recorded, so the report can rebuild that robot (its volumetric
        // accuracy) from the scenario.
        let scenario_seed = match &scenario {
            Some(s) => {
                let world = ScenarioWorld::load(s).map_err(CliError::bad_input)?;
                Some(args.world_seed.unwrap_or(world.seed))
            }
            None => None,
        };
        let port = if let (Some(scenario), Some(seed)) = (&scenario, scenario_seed) {
            let (child, path) = spawn_mock(scenario, seed, args.time_scale).await?;
            note!("simulated PUMA 560 ({}) on {path}", scenario.display());
            mock = Some(child);
            path
        } else {
            args.port.clone().expect("clap requires --port without --sim")
        };
        let line = args.line.describe(&port);
        let source = match (&scenario, scenario_seed) {
            (Some(scenario), Some(seed)) => Source::Simulation { line, scenario: scenario.clone(), scenario_seed: Some(seed) },
            _ => Source::Serial { line },
        };
        let (mut log, first) = open_log(&log_path, &plan, args.resume, source)?;
        // Ctrl-C from here on stops the collection where it is safe (during
        // power-on and CALIBRATE it is kept); a stopped run identifies
        // nothing: the partial log is `identify`'s, or `--resume`'s.
        let stop = stop_on_ctrl_c();
        let mut link = args.line.open(&port).await?;
        prepare(&mut link, &args.line).await?;
        let started = std::time::Instant::now();
        let clock = controller_clock(&mut link).await;
        let report = collect_on(&plan, &plan_path, first, &mut link, &mut log, &stop).await?;
        let wall = started.elapsed().as_secs_f64();
        let sim_s = session_clock(clock, &report, &mut link).await;
        match sim_s {
            Some(c) => note!("collection took {wall:.1} s of wall time, {c:.1} s on the controller's clock ({:.2} s per touch)", c / report.touches.len().max(1) as f64),
            None => note!("collection took {wall:.1} s of wall time"),
        }
        // What the report shows of this session besides the log (time per
        // touch, probing resolution); the log's own lines stay as they are.
        SessionRecord::record(&report, &log_path, wall, args.sim.then_some(args.time_scale), sim_s)?;
        drop(link);
        if let Some(mut child) = mock {
            let _ = child.kill().await;
        }
        anyhow::Ok(summarise(&report, &log_path, plan.total_touches()))
    })?;
    if exit != Exit::Success {
        return Ok(exit);
    }
    note!();
    super::identify::run(IdentifyArgs {
        log: log_path,
        solve: args.solve,
        params: None,
        fix: None,
        holdout: plan.holdout_fraction,
        iterations: 20,
        sigmoid: None,
        keep_partial: false,
        report: Some(args.report.unwrap_or_else(|| out.clone())),
        write_model: Some(out),
    })
}

/// The plan's name as one folder name: what a file name cannot hold (a
/// separator, `..`, a control character) becomes `-`, so a name like
/// `../../x` names a folder inside probecal-runs, not a path out of it.
fn folder_name(plan: &str) -> String {
    let kept: String = plan.chars().map(|c| if c.is_alphanumeric() || matches!(c, '_' | '-' | '.' | '+') { c } else { '-' }).collect();
    let kept = kept.trim_start_matches('.');
    if kept.is_empty() { "plan".to_string() } else { kept.to_string() }
}

/// Makes `dir` (and its parents) and checks that a file can be written in it,
/// as the report and the model will be after the collection.
fn writable_dir(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating the directory {}", dir.display()))?;
    let probe = dir.join(format!(".probecal-write-check-{}", std::process::id()));
    std::fs::write(&probe, b"").with_context(|| format!("{} is not writable", dir.display()))?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Starts `puma-mock` on a pseudo-terminal and returns it with the device path
/// it printed.
async fn spawn_mock(scenario: &Path, seed: u64, time_scale: f64) -> anyhow::Result<(tokio::process::Child, String)> {
    let binary = mock_binary()?;
    let mut child = tokio::process::Command::new(&binary)
        .arg("--scenario")
        .arg(scenario)
        .arg("--seed")
        .arg(seed.to_string())
        .arg("--time-scale")
        .arg(time_scale.to_string())
        // The mock exits when this process does, even when it is killed and
        // cannot stop the mock itself.
        .arg("--host-pid")
        .arg(std::process::id().to_string())
        .stdout(Stdio::piped())
        .stdin(Stdio::null())
        .kill_on_drop(true)
        .spawn()
        .with_context(|| format!("starting {}", binary.display()))?;
    let stdout = child.stdout.take().expect("piped");
    let mut lines = BufReader::new(stdout).lines();
    let first = tokio::time::timeout(std::time::Duration::from_secs(10), lines.next_line()).await.context("puma-mock did not print its device path within 10 s")??;
    match first {
        Some(path) if !path.trim().is_empty() => Ok((child, path.trim().to_string())),
        _ => {
            let status = child.wait().await?;
            Err(CliError::bad_input(anyhow::anyhow!("puma-mock exited ({status}) without serving {}", scenario.display()))
                .with_hint(format!("if it says an argument is unexpected, {} is older than this probecal: rebuild it (cargo build -p puma-mock)", binary.display()))
                .into())
        }
    }
}

/// Finds the `puma-mock` executable: `$PROBECAL_MOCK`, or beside this one. A
/// `cargo run` of probecal builds only probecal, so on a first run from the
/// source tree the mock is built with the same cargo and profile.
fn mock_binary() -> anyhow::Result<PathBuf> {
    if let Some(p) = std::env::var_os("PROBECAL_MOCK") {
        return Ok(PathBuf::from(p));
    }
    let exe = std::env::current_exe().context("locating the probecal executable")?;
    let dir = exe.parent().map(Path::to_path_buf).unwrap_or_default();
    // Beside probecal, or one level up when running from target/*/deps (tests).
    let candidates = [dir.join("puma-mock"), dir.join("../puma-mock")];
    if let Some(found) = candidates.iter().find(|p| p.is_file()) {
        return Ok(found.clone());
    }
    let manifest = Path::new(SOURCE_DIR).join("mocks/Cargo.toml");
    if !manifest.is_file() {
        return Err(CliError::bad_input(anyhow::anyhow!("puma-mock is not beside {} and the sources are not at {SOURCE_DIR}", exe.display())).with_hint("set PROBECAL_MOCK to the puma-mock executable").into());
    }
    note!("building the simulated controller (puma-mock) once …");
    let cargo = std::env::var_os("CARGO").unwrap_or_else(|| "cargo".into());
    let mut build = std::process::Command::new(cargo);
    build.current_dir(SOURCE_DIR).args(["build", "--quiet", "-p", "puma-mock", "--bin", "puma-mock"]);
    if !cfg!(debug_assertions) {
        build.arg("--release");
    }
    // Build into the target directory this binary lives in, so the next run finds it.
    if let Some(target) = dir.parent().filter(|_| dir.file_name().is_some_and(|n| n == "release" || n == "debug")) {
        build.env("CARGO_TARGET_DIR", target);
    }
    let status = build.status().context("running cargo to build puma-mock")?;
    if !status.success() {
        anyhow::bail!("building puma-mock failed ({status})");
    }
    candidates.into_iter().find(|p| p.is_file()).ok_or_else(|| anyhow::anyhow!("built puma-mock, but it is not beside {}", exe.display()))
}

#[cfg(test)]
mod tests {
    use super::folder_name;

    #[test]
    fn a_plan_name_is_one_folder_inside_probecal_runs() {
        assert_eq!(folder_name("realistic-two-arms-designed"), "realistic-two-arms-designed");
        for name in ["../../evil", "/etc/x", "a/../b", "..", "", "a\\b", "x\ny"] {
            let folder = folder_name(name);
            let path = std::path::Path::new("probecal-runs").join(&folder);
            assert_eq!(path.components().count(), 2, "{name:?} gave {folder:?}");
            assert!(!folder.starts_with('.') && !folder.is_empty() && !folder.contains('/'), "{name:?} gave {folder:?}");
        }
    }
}
