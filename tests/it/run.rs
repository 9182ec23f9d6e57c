//! `probecal run --sim` end to end as a user runs it: the binary starts
//! `puma-mock` on a pseudo-terminal, collects, identifies and reports; then
//! `probecal replay` reproduces the captured session.

use std::process::Command;

/// The demo's plan (the realistic set-up with its step plate) with 12 touches
/// on each plate and face, in a temporary directory, so the test runs in seconds.
fn small_plan(dir: &std::path::Path) -> std::path::PathBuf {
    let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/plans/realistic-step-plate.toml")).unwrap();
    let text = text.replace("touches_per_plane = 60", "touches_per_plane = 12").replace("touches = 20", "touches = 12");
    let path = dir.join("plan.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn run_sim_then_replay() {
    let dir = tempfile::tempdir().unwrap();
    let plan = small_plan(dir.path());
    let out = dir.path().join("run");
    let capture = dir.path().join("session.cap");
    let o = Command::new(env!("CARGO_BIN_EXE_probecal"))
        .args(["run", "--sim", "--json", "--plan"])
        .arg(&plan)
        .arg("--out")
        .arg(&out)
        .arg("--capture")
        .arg(&capture)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    // Collected and identified: exit 0 (passed) or 4 (not passed); the
    // verdict is checked below.
    assert!(matches!(o.status.code(), Some(0 | 4)), "run --sim failed: {stderr}");
    let collected: usize = stderr.split("collected ").nth(1).and_then(|r| r.split(' ').next()).and_then(|n| n.parse().ok()).unwrap_or_else(|| panic!("{stderr}"));
    // 5 plates and faces of 12 touches; a few random locations may be given up.
    assert!(collected >= 55, "{stderr}");
    // The attempts the controller refused (the x plate's random orientations
    // reach a wrist limit, *Joint limit*: 32 of the default run's 60 x touches
    // are tried again) are counted once in the summary, each in the log as a
    // redraw record with its reason, and not printed one by one.
    let log = std::fs::read_to_string(out.join("touches.jsonl")).unwrap();
    let redraws = log.lines().filter(|l| l.contains("\"redraw\":")).count();
    assert!(redraws > 0, "the plan's x plate is expected to have refused attempts");
    assert!(stderr.contains(&format!("{redraws} attempts tried again at a new location")), "{stderr}");
    assert!(!stderr.contains("drawing a new location"), "each redraw printed: {stderr}");
    // The calibration report goes into --out by default.
    assert!(out.join("report.html").is_file() && out.join("deviations.png").is_file(), "no report in {}: {stderr}", out.display());
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stdout)));
    calibrated_model_in(&out, &summary, dir.path());
    // Held-out accuracy after calibration beats before on the three plates
    // (Table 5.6's errors put them a millimetre or so off before, Table 5.7);
    // the step faces are small and start out near 0.1 mm.
    for plane in summary["holdout"].as_array().unwrap() {
        let before = plane["before"]["max"].as_f64().unwrap();
        let after = plane["after"]["max"].as_f64().unwrap();
        assert!(after < before, "{plane}");
        if !plane["plane"].as_str().unwrap().starts_with("step") {
            assert!(after < before / 5.0, "{plane}");
        }
    }
    // The verdict is the predicted 3-D accuracy near the plates against
    // --pass-mm, whatever the held-out plane deviation says (today's default
    // runs hold out at a few hundredths of a millimetre while the arm is off
    // by tenths in space): the exit code follows the prediction.
    let v = &summary["verdict"];
    let predicted = summary["predicted_accuracy"].as_array().unwrap();
    assert_eq!(predicted.iter().map(|p| p["name"].as_str().unwrap()).collect::<Vec<_>>(), ["plates", "box"], "{v}");
    let plates = predicted[0]["rms_mm"].as_f64().unwrap();
    assert_eq!(v["predicted_rms_mm"].as_f64(), Some(plates));
    // It reads the 95 % bound of the RMS, not the expected RMS.
    let bound = predicted[0]["rms_bound_mm"].as_f64().unwrap();
    assert_eq!(v["predicted_rms_bound_mm"].as_f64(), Some(bound));
    let expect_pass = bound <= v["pass_mm"].as_f64().unwrap() && v["consistent"].as_bool().unwrap() && v["converged"].as_bool().unwrap();
    assert_eq!(v["passed"].as_bool(), Some(expect_pass), "{v}");
    assert_eq!(o.status.code(), Some(if expect_pass { 0 } else { 4 }), "{v}");
    // In simulation the truth stands beside the prediction in the report.
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("predicted-accuracy") && html.contains("true RMS"), "no predicted and true rows in the report");
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).arg("replay").arg(&capture).arg("--log").arg(out.join("touches.jsonl")).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "replay failed: {stdout} {}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains(&format!("touch log identical: {collected} touches")), "{stdout}");
    assert!(stdout.contains("identified parameters identical"), "{stdout}");
    // A capture damaged in the middle replays what is before the damage and
    // then fails as bad input naming the damaged line (protocols/capture.md),
    // not as an agent that no longer sends what it sent.
    let text = std::fs::read_to_string(&capture).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let at = lines.len() / 2;
    let damaged: String = lines[..at].iter().chain(&["garbage"]).chain(&lines[at..]).map(|l| format!("{l}\n")).collect();
    let bad = dir.path().join("damaged.cap");
    std::fs::write(&bad, damaged).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).arg("replay").arg(&bad).arg("--log").arg(out.join("touches.jsonl")).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains(&format!("line {}: corrupt record", at + 1)) && stderr.contains("the capture is damaged there"), "{stderr}");
}

/// An unattended run whose standard error nobody reads any more (the
/// terminal it was started from closed, `run … 2>&1 | head`) still collects
/// every touch, identifies and writes its report: the progress messages are
/// lost, not the run. `eprintln!` panics on a closed standard error, so before
/// the run ended at its first message (exit 101, nothing collected).
#[test]
fn a_run_whose_stderr_is_closed_still_collects_and_identifies() {
    let dir = tempfile::tempdir().unwrap();
    let plan = small_plan(dir.path());
    let out = dir.path().join("run");
    let mut child = Command::new(env!("CARGO_BIN_EXE_probecal"))
        .args(["run", "--sim", "--json", "--plan"])
        .arg(&plan)
        .arg("--out")
        .arg(&out)
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stderr.take());
    let done = child.wait_with_output().unwrap();
    assert!(matches!(done.status.code(), Some(0 | 4)), "run with its stderr closed ended {:?}", done.status);
    let summary: serde_json::Value = serde_json::from_slice(&done.stdout).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&done.stdout)));
    let log = std::fs::read_to_string(out.join("touches.jsonl")).unwrap();
    let touches = log.lines().filter(|l| l.contains("\"kind\":\"touch\"")).count();
    // 5 plates and faces of 12 touches, as run_sim_then_replay's.
    assert!(touches >= 55, "{touches} touches in the log");
    assert_eq!(summary["collection"]["recorded"].as_u64(), Some(touches as u64), "{}", summary["collection"]);
    assert!(out.join("report.html").is_file(), "no report in {}", out.display());
}

/// A plan whose start the arm cannot reach (the x plate's start moved 1.5 m
/// along the plate, beyond the PUMA's reach of about 1.2 m with the probe) is
/// refused after power-on and before the first motion, naming the plan file,
/// the field and the plate (exit code 2, bad input); nothing is touched.
#[test]
fn run_refuses_an_unreachable_start_naming_the_plan_file() {
    let dir = tempfile::tempdir().unwrap();
    let plan = small_plan(dir.path());
    let text = std::fs::read_to_string(&plan).unwrap().replace("start = [-639.0, -500.0, -150.0, -90.0, 0.0, 0.0]", "start = [-639.0, -2000.0, -150.0, -90.0, 0.0, 0.0]");
    assert!(text.contains("-2000.0"), "the x start moved");
    std::fs::write(&plan, text).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).args(["run", "--sim", "--plan"]).arg(&plan).arg("--out").arg(dir.path().join("run")).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains(&format!("{}:", plan.display())) && stderr.contains("planes[0]") && stderr.contains("plate \"x\"") && stderr.contains("nothing was moved"), "{stderr}");
}

/// A plan with a bad field is refused before anything moves, naming the field
/// (exit code 2, bad input).
#[test]
fn run_rejects_a_bad_plan() {
    let dir = tempfile::tempdir().unwrap();
    let plan = small_plan(dir.path());
    let text = std::fs::read_to_string(&plan).unwrap().replace("probe_step_mm = 0.5", "probe_step_mm = 9.0");
    std::fs::write(&plan, text).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).args(["run", "--sim", "--plan"]).arg(&plan).arg("--out").arg(dir.path().join("run")).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("motion.probe_step_mm"));
}

/// `--world-seed` draws the simulated world afresh: the seed is the one the
/// header records (so the report rebuilds that true robot), and the servo and
/// probe noise — hence where the touches read off — differ from the
/// scenario's own seed (56 in realistic.toml) on the same plan.
#[test]
fn run_sim_world_seed_overrides_the_scenarios() {
    let dir = tempfile::tempdir().unwrap();
    let plan = small_plan(dir.path());
    let mut logs = Vec::new();
    for (name, seed) in [("own", None), ("seven", Some("7"))] {
        let out = dir.path().join(name);
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_probecal"));
        cmd.args(["run", "--sim", "--plan"]).arg(&plan).arg("--out").arg(&out);
        if let Some(s) = seed {
            cmd.args(["--world-seed", s]);
        }
        let o = cmd.output().unwrap();
        // 0 passed, 4 not passed: collected and identified either way.
        assert!(matches!(o.status.code(), Some(0 | 4)), "run --sim ({name}) failed: {}", String::from_utf8_lossy(&o.stderr));
        let log = probecal::touch::log::read_log::<probecal::agent::Plan>(out.join("touches.jsonl")).unwrap();
        let probecal::touch::log::Source::Simulation { scenario_seed, .. } = log.header.source else { panic!("{name}: {:?}", log.header.source) };
        assert_eq!(scenario_seed, Some(seed.map_or(56, |s| s.parse::<u64>().unwrap())), "{name}");
        logs.push(log.touches.into_iter().map(|t| t.location).collect::<Vec<_>>());
    }
    assert_ne!(logs[0], logs[1], "another world seed, other noise: the touches' readings differ");
}

/// `run --out D` leaves the calibrated model in D: `params.json` is the
/// document `--json` printed, `compensate --params` accepts it, and the URDF
/// beside it reproduces the calibrated model's kinematics.
fn calibrated_model_in(out: &std::path::Path, summary: &serde_json::Value, scratch: &std::path::Path) {
    let params = out.join("params.json");
    let written: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&params).unwrap_or_else(|e| panic!("{}: {e}", params.display()))).unwrap();
    assert_eq!(written["errors"], summary["errors"]);
    let errors: Vec<(probecal::kinematics::ParamId, f64)> = written["errors"].as_object().unwrap().iter().map(|(k, v)| (k.parse().unwrap(), v.as_f64().unwrap())).collect();
    assert!(errors.len() >= 20, "{written}");
    let errors = probecal::kinematics::ParamVector::new(probecal::kinematics::ParamSet::new(errors.iter().map(|e| e.0)), errors.iter().map(|e| e.1).collect());
    let calibrated = probecal::kinematics::presets::puma560_probe().perturbed(&errors).unwrap();
    crate::export::urdf_reproduces(&out.join("calibrated.urdf"), &calibrated, 3);
    let yaml = std::fs::read_to_string(out.join("calibrated.yaml")).unwrap();
    assert!(yaml.contains("calibrated.urdf"), "{yaml}");
    let targets = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/listings/targets.lst");
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).arg("compensate").arg("--params").arg(&params).arg(targets).arg("-o").arg(scratch.join("compensated.lst")).output().unwrap();
    // Read and used: every target has its row (exit 4 means one was refused
    // as a singular correction, a judgement on the model, not on the file).
    let (stdout, stderr) = (String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr));
    assert!(matches!(o.status.code(), Some(0 | 4)), "compensate --params {}: {stdout}{stderr}", params.display());
    for t in ["t1", "t2", "t3", "t4", "t5"] {
        assert!(stdout.lines().any(|l| l.starts_with(t)), "{t} has no row: {stdout}");
    }
}

/// Ctrl-C during `run --sim`'s power-on and CALIBRATE (sent as soon as the
/// mock is up, in real time) is not lost: the run stops before it moves the
/// arm through a touch, says how to continue, exits 130 and identifies
/// nothing (the partial log is `identify`'s or `--resume`'s).
#[cfg(unix)]
#[test]
fn a_user_stop_ends_run_with_130_and_no_identification() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let mut sim = crate::sim_host::start_run_sim(&out);
    let status = crate::sim_host::interrupt_and_wait(&mut sim);
    let seen = sim.seen;
    assert_eq!(status.code(), Some(130), "{seen}");
    assert!(seen.contains("stopped at your request after") && seen.contains("continue with --resume"), "{seen}");
    assert!(!seen.contains("calibration report") && !seen.contains("identified parameters"), "a stopped run identifies nothing: {seen}");
    assert!(out.join("touches.jsonl").is_file(), "the log is there to resume");
}

/// The identification's and the report's options are checked before the arm
/// moves: a typing error found after the collection cost a whole unattended
/// run (220 touches were collected before `--pass-mm NaN` was refused, and a
/// `--prior-mm` below the evidence loop's 1e-9 floor panicked after them).
#[test]
fn run_refuses_bad_identification_options_before_collecting() {
    let dir = tempfile::tempdir().unwrap();
    let plan = small_plan(dir.path());
    let file = dir.path().join("a-file");
    std::fs::write(&file, "").unwrap();
    for (k, (flag, value, says)) in [("--pass-mm", "NaN", "--pass-mm must be a positive number"), ("--prior-mm", "1e-10", "--prior-mm must be at least"), ("--time-scale", "-1", "--time-scale must be"), ("--report", file.to_str().unwrap(), "--report")].into_iter().enumerate() {
        let out = dir.path().join(format!("run{k}"));
        let o = Command::new(env!("CARGO_BIN_EXE_probecal")).args(["run", "--sim", "--plan"]).arg(&plan).arg("--out").arg(&out).arg(format!("{flag}={value}")).output().unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{flag} {value}: {stderr}");
        assert!(stderr.contains(says), "{flag} {value}: {stderr}");
        assert!(!out.join("touches.jsonl").exists() && !stderr.contains("simulated PUMA"), "{flag} {value}: the mock was started or a log begun: {stderr}");
    }
}

/// `--resume` with the plan edited under the same name and seed (a plate
/// renamed) is refused before a touch is added, naming the field: the
/// appended touches would be on a plane the header does not declare, and the
/// whole log unreadable.
#[test]
fn resume_refuses_an_edited_plan_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let plan = small_plan(dir.path());
    let out = dir.path().join("run");
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).args(["run", "--sim", "--plan"]).arg(&plan).arg("--out").arg(&out).output().unwrap();
    assert!(matches!(o.status.code(), Some(0 | 4)), "{}", String::from_utf8_lossy(&o.stderr));
    // Cut the log after a few touches, as a stopped session leaves it.
    let log = out.join("touches.jsonl");
    let text = std::fs::read_to_string(&log).unwrap();
    let cut: String = text.lines().take(20).map(|l| format!("{l}\n")).collect();
    std::fs::write(&log, &cut).unwrap();
    let edited = dir.path().join("edited.toml");
    let plan_text = std::fs::read_to_string(&plan).unwrap();
    let renamed = plan_text.replacen("name = \"y\"", "name = \"yy\"", 1);
    assert_ne!(renamed, plan_text, "the plan names a plate y");
    std::fs::write(&edited, renamed).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).args(["run", "--sim", "--resume", "--plan"]).arg(&edited).arg("--out").arg(&out).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("another version of plan") && stderr.contains(".name differs"), "{stderr}");
    assert_eq!(std::fs::read_to_string(&log).unwrap(), cut, "the log was changed");
    // The plan as it was resumes.
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).args(["run", "--sim", "--resume", "--plan"]).arg(&plan).arg("--out").arg(&out).output().unwrap();
    assert!(matches!(o.status.code(), Some(0 | 4)), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A session that ended on a fault and was continued with `--resume`: its
/// capture replays the touches it wrote, and the later session's touches in
/// the same log are not held against it (it reported "touch log differs",
/// exit 1, for every resumed session).
#[test]
fn a_session_ended_by_a_fault_replays_though_the_log_was_resumed() {
    let dir = tempfile::tempdir().unwrap();
    let plan = small_plan(dir.path());
    let scenario_text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/mocks/scenarios/realistic-two-arms.toml")).unwrap();
    assert!(!scenario_text.contains("[faults]"), "the scenario has no faults of its own");
    let faulty = dir.path().join("power-loss.toml");
    std::fs::write(&faulty, format!("{scenario_text}\n[faults]\npower_loss_at_motion = 120\n")).unwrap();
    let out = dir.path().join("run");
    let capture = dir.path().join("first.cap");
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).args(["run", "--sim", "--scenario"]).arg(&faulty).arg("--plan").arg(&plan).arg("--out").arg(&out).arg("--capture").arg(&capture).output().unwrap();
    assert_eq!(o.status.code(), Some(3), "the power loss stops the first session: {}", String::from_utf8_lossy(&o.stderr));
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).args(["run", "--sim", "--resume", "--plan"]).arg(&plan).arg("--out").arg(&out).output().unwrap();
    assert!(matches!(o.status.code(), Some(0 | 4)), "{}", String::from_utf8_lossy(&o.stderr));
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).arg("replay").arg(&capture).arg("--log").arg(out.join("touches.jsonl")).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{stdout} {}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("the captured session ended on a fault after") && stdout.contains("later touches are a later session's") && stdout.contains("touch log identical"), "{stdout}");
}

