//! Version-1 touch logs, as probecal wrote them before the typed header
//! (`tests/data/touch-log-v1/`), read as version 2: the header's fields land
//! in the typed ones, and the identifier gives bit for bit the same answer on
//! a version-1 log as on the same touches written as version 2.

use probecal::agent::Plan;
use probecal::identify::{PlaneModel, PlaneOptions, SolveOptions, identify_touches};
use probecal::kinematics::ParamSet;
use probecal::kinematics::presets::puma560_probe;
use probecal::touch::Facing;
use probecal::touch::log::{LOG_VERSION, Source, TouchLog, TouchLogWriter, read_log};
use std::path::{Path, PathBuf};
use std::process::Command;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/touch-log-v1").join(name)
}

/// The log's touches and failures written again by this probecal (version 2).
fn rewritten(log: &TouchLog<Plan>, dir: &Path) -> TouchLog<Plan> {
    let path = dir.join("v2.jsonl");
    let mut header = log.header.clone();
    header.version = LOG_VERSION;
    let mut w = TouchLogWriter::create(&path, &header).unwrap();
    for t in &log.touches {
        w.write_touch(t).unwrap();
    }
    for f in &log.failures {
        w.write_failure(f).unwrap();
    }
    read_log::<Plan>(&path).unwrap()
}

fn identified(log: &TouchLog<Plan>) -> probecal::kinematics::ParamVector {
    let planes = PlaneOptions { model: PlaneModel::Fit, ball_radius_mm: log.header.ball_radius_mm };
    identify_touches(&puma560_probe(), &ParamSet::probe_position(), &log.touch_set(), &planes, &SolveOptions::default()).unwrap().errors
}

/// `probecal run --sim`'s log: the plan, the simulated controller with its
/// scenario and seed, the step plate's reference facing the same way.
#[test]
fn a_version_1_run_log_reads_into_the_typed_header() {
    let log = read_log::<Plan>(fixture("run-sim.jsonl")).unwrap();
    assert!(log.warnings.is_empty() && log.damaged.is_none(), "{:?}", log.warnings);
    let h = &log.header;
    assert_eq!(h.version, 1);
    let plan = h.plan.as_ref().expect("the agent's plan");
    assert_eq!((plan.name.as_str(), plan.seed, plan.total_touches()), ("realistic-step-plate", 11, 220));
    let Source::Simulation { line, scenario, scenario_seed } = &h.source else { panic!("{:?}", h.source) };
    assert_eq!((line.baud, line.power_on, scenario.as_path(), *scenario_seed), (9600, true, Path::new("mocks/scenarios/realistic.toml"), Some(56)));
    assert_eq!(h.features.iter().map(|f| f.name.as_str()).collect::<Vec<_>>(), ["x", "z", "step.low", "step.high", "y"]);
    assert_eq!((h.references.len(), h.references[0].facing, h.ball_radius_mm), (1, Facing::SameWay, 3.0));
    assert_eq!((log.touches.len(), log.failures.len(), log.next_index()), (218, 2, 220));
}

/// `probecal simulate --write-log`'s logs: the study as the source, no plan,
/// a gauge block's reference facing outward.
#[test]
fn version_1_study_logs_read_into_the_typed_header() {
    let log = read_log::<Plan>(fixture("simulate.jsonl")).unwrap();
    assert!(log.warnings.is_empty(), "{:?}", log.warnings);
    let Source::Study(s) = &log.header.source else { panic!("{:?}", log.header.source) };
    assert_eq!((s.study.as_str(), s.seed, s.linear_error_mm, s.per_plane, s.calibration_per_plane), ("thesis §5.5.1", 1, 2.0, 60, 40));
    assert!(log.header.plan.is_none());
    assert_eq!(log.touches.len(), 180);
    let gauge = read_log::<Plan>(fixture("simulate-gauge.jsonl")).unwrap();
    let Source::Study(s) = &gauge.header.source else { panic!("{:?}", gauge.header.source) };
    assert_eq!((s.length_reference_mm, s.joint_noise_deg, s.probe_noise_mm), (Some(300.0), 0.002, 0.001));
    assert_eq!(gauge.header.references[0].facing, Facing::Outward);
    assert_eq!(gauge.header.features.len(), 5);
}

/// The same touches identify to the same parameters, to the last bit, from a
/// version-1 log and from its version-2 rewrite: nothing the identifier reads
/// changed meaning (the facings, the ball radius, the plane kinds).
#[test]
fn version_1_and_version_2_logs_identify_alike() {
    let dir = tempfile::tempdir().unwrap();
    for name in ["run-sim.jsonl", "simulate-gauge.jsonl"] {
        let v1 = read_log::<Plan>(fixture(name)).unwrap();
        let v2 = rewritten(&v1, dir.path());
        assert_eq!(v2.header.version, LOG_VERSION);
        assert_eq!((&v2.header.source, &v2.header.plan, &v2.header.features, &v2.header.references), (&v1.header.source, &v1.header.plan, &v1.header.features, &v1.header.references), "{name}");
        assert_eq!((&v2.touches, &v2.failures), (&v1.touches, &v1.failures), "{name}");
        assert_eq!(identified(&v1), identified(&v2), "{name}");
        std::fs::remove_file(dir.path().join("v2.jsonl")).unwrap();
    }
}

/// `probecal identify` on the version-1 run log: the collection from the typed
/// plan, the true volumetric accuracy from the scenario its header names.
#[test]
fn identify_reads_a_version_1_run_log() {
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).current_dir(env!("CARGO_MANIFEST_DIR")).arg("identify").arg(fixture("run-sim.jsonl")).arg("--json").output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(matches!(o.status.code(), Some(0 | 4)), "{stderr}");
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(json["context"]["plan"], "realistic-step-plate");
    assert_eq!(json["collection"]["strategy"], "edge-search");
    assert_eq!(json["collection"]["plates"][0]["planned"], 60);
    assert_eq!(json["volumetric"]["scenario_seed"], 56, "{stderr}");
}

/// A log that declares a sphere: the identifier refuses it, naming the sphere
/// and saying that sphere features have no error model yet (exit 2, bad
/// input), rather than identifying the planes as if the sphere were not there.
#[test]
fn identify_refuses_a_sphere_it_has_no_error_model_for() {
    use probecal::touch::{FeatureKind, FeatureSpec};
    let dir = tempfile::tempdir().unwrap();
    let mut log = read_log::<Plan>(fixture("simulate.jsonl")).unwrap();
    log.header.version = LOG_VERSION;
    log.header.features.push(FeatureSpec { name: "ball".into(), kind: FeatureKind::Sphere { radius_mm: 12.7 } });
    let path = dir.path().join("sphere.jsonl");
    let mut w = TouchLogWriter::create(&path, &log.header).unwrap();
    for t in &log.touches {
        w.write_touch(t).unwrap();
    }
    drop(w);
    let e = identify_touches(&puma560_probe(), &ParamSet::probe_position(), &read_log::<Plan>(&path).unwrap().touch_set(), &PlaneOptions::default(), &SolveOptions::default()).unwrap_err();
    assert!(matches!(&e, probecal::identify::IdentifyError::NoErrorModel { feature, .. } if feature == "ball"), "{e}");
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).arg("identify").arg(&path).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("\"ball\"") && stderr.contains("sphere features have no error model yet"), "{stderr}");
    assert!(!stderr.contains("Some(") && !stderr.contains("String("), "{stderr}");
}

/// A collection that stopped before the step plate (a user stop, a fault):
/// its log declares the step's length reference but has no touch on either
/// face. `identify` leaves the reference out, says so naming it, and
/// identifies the three plates (before this, exit 2: "length reference 0 names
/// planes step.low and step.high; both must be declared and touched").
#[test]
fn identify_leaves_out_a_reference_whose_faces_were_never_touched() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixture("run-sim.jsonl")).unwrap();
    let partial: String = text.lines().filter(|l| !l.contains("\"plane\":\"step.")).map(|l| format!("{l}\n")).collect();
    assert!(partial.lines().count() > 100 && partial.lines().count() < text.lines().count(), "the fixture has step touches to remove");
    let log = dir.path().join("stopped.jsonl");
    std::fs::write(&log, partial).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).current_dir(env!("CARGO_MANIFEST_DIR")).arg("identify").arg(&log).arg("--json").output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(matches!(o.status.code(), Some(0 | 4)), "{stderr}");
    assert!(stderr.contains("length reference step.low – step.high (25 mm) left out: no touch on step.low or step.high"), "{stderr}");
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let planes: Vec<&str> = json["holdout"].as_array().unwrap().iter().map(|p| p["plane"].as_str().unwrap()).collect();
    assert_eq!(planes, ["x", "z", "y"], "{stderr}");
}

/// A log of `plan`'s first touches at `indices` (each on the plane the plan
/// puts that index on), as `probecal collect` writes it.
fn collected_log(path: &Path, plan: &Plan, indices: impl IntoIterator<Item = u64>) {
    use probecal::touch::Touch;
    let mut w = TouchLogWriter::create(path, &probecal::cli::collect::header(plan, Source::Unrecorded)).unwrap();
    for index in indices {
        let plane = plan.planes[plan.plane_of(index).unwrap()].name.clone();
        w.write_touch(&Touch { index, plane, joints_deg: [10.0, -80.0, 95.0, 1.0, 40.0, index as f64], location: [500.0, 100.0, 200.0, 0.0, 90.0, 0.0] }).unwrap();
    }
}

fn edge_search_plan() -> Plan {
    Plan::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scripts/plans/edge-search-three-planes.toml")).unwrap()
}

/// The case: `(head -6 LOG; sed -n 7p LOG | tr -d '\n')`, then
/// `collect --resume`. The 7th line is a complete touch (index 5) lacking only
/// its newline: the resume path keeps it and starts at touch 6, and what it
/// appends lands on a line of its own. Before, it said "next touch 6", cut the
/// line, and the finished log had no index 5.
#[test]
fn resume_keeps_a_last_touch_that_lacks_only_its_newline() {
    let dir = tempfile::tempdir().unwrap();
    let plan = edge_search_plan();
    let full = dir.path().join("full.jsonl");
    collected_log(&full, &plan, 0..9);
    let text = std::fs::read_to_string(&full).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let cut = dir.path().join("l.jsonl");
    std::fs::write(&cut, lines[..6].iter().map(|l| format!("{l}\n")).collect::<String>() + lines[6]).unwrap();
    let (mut w, next) = probecal::cli::collect::open_log(&cut, &plan, true, Source::Unrecorded).unwrap();
    assert_eq!(next, 6);
    // What the resumed collection writes: touches 6, 7, 8 as before.
    let again = read_log::<Plan>(&full).unwrap();
    for t in &again.touches[6..] {
        w.write_touch(t).unwrap();
    }
    let after = read_log::<Plan>(&cut).unwrap();
    assert!(after.warnings.is_empty() && after.damaged.is_none(), "{:?}", after.warnings);
    assert_eq!(after.touches, again.touches, "every touch once, in order");
    assert_eq!(std::fs::read_to_string(&cut).unwrap(), text, "byte for byte the uninterrupted log");
}

/// `--resume` refuses a log whose indices are not 0, 1, 2, …: a jump (the
/// issue's last index 25 after 11 would leave 12–24 uncollected, exit 0), a
/// gap and a duplicate, each naming the line (both lines for a duplicate).
#[test]
fn resume_refuses_a_jump_a_gap_and_a_duplicate_with_the_lines() {
    let dir = tempfile::tempdir().unwrap();
    let plan = edge_search_plan();
    let cases: [(Vec<u64>, &str); 3] = [
        ((0..12).chain([25]).collect(), "line 14: field `index`: index 25 follows index 11 on line 13: a jump, indices 12–24 were never collected"),
        ((0..5).chain(7..12).collect(), "line 7: field `index`: index 7 follows index 4 on line 6: a gap, indices 5–6 were never collected"),
        ((0..12).chain([10]).collect(), "line 14: field `index`: index 10 is used twice: on line 12 and on line 14"),
    ];
    for (k, (indices, want)) in cases.into_iter().enumerate() {
        let path = dir.path().join(format!("{k}.jsonl"));
        collected_log(&path, &plan, indices.iter().copied());
        let before = std::fs::read(&path).unwrap();
        let e = probecal::cli::collect::open_log(&path, &plan, true, Source::Unrecorded).err().expect("refused");
        let e = format!("{e:#}");
        assert!(e.contains(&path.display().to_string()) && e.contains(want), "{indices:?}: {e}");
        assert_eq!(std::fs::read(&path).unwrap(), before, "a refused log is left as it was");
    }
}

/// `probecal identify` refuses two touches with index 10 (exit 2, bad input),
/// naming both lines, instead of identifying from them.
#[test]
fn identify_refuses_an_index_used_twice() {
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(fixture("simulate.jsonl")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    // Line 12 holds index 10 (line 1 is the header).
    assert!(lines[11].contains("\"index\":10,"), "{}", lines[11]);
    let path = dir.path().join("twice.jsonl");
    std::fs::write(&path, format!("{text}{}\n", lines[11])).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).arg("identify").arg(&path).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{stderr}");
    let last = lines.len() + 1;
    assert!(stderr.contains(&format!("line {last}: field `index`: index 10 is used twice: on line 12 and on line {last}")), "{stderr}");
}

/// A collection that failed before its first touch (power off, a port that
/// did not open: the log is created first) leaves a log of its header alone.
/// The retry without `--resume` starts it afresh instead of refusing it
/// ("exists; pass --resume"); a log with one touch, or one index given up,
/// is still never overwritten.
#[test]
fn a_log_with_no_touch_does_not_block_the_retry() {
    let dir = tempfile::tempdir().unwrap();
    let plan = edge_search_plan();
    let path = dir.path().join("touches.jsonl");
    collected_log(&path, &plan, 0..0);
    let (mut w, next) = probecal::cli::collect::open_log(&path, &plan, false, Source::Unrecorded).unwrap();
    assert_eq!(next, 0);
    let again = dir.path().join("full.jsonl");
    collected_log(&again, &plan, 0..1);
    w.write_touch(&read_log::<Plan>(&again).unwrap().touches[0]).unwrap();
    let log = read_log::<Plan>(&path).unwrap();
    assert_eq!(log.touches.len(), 1, "one header, then the retry's touch");
    assert_eq!(std::fs::read_to_string(&path).unwrap().lines().filter(|l| l.contains("\"kind\":\"header\"")).count(), 1);
    // Now it holds a touch: never overwritten.
    let e = probecal::cli::collect::open_log(&path, &plan, false, Source::Unrecorded).err().expect("a log with a touch is refused").to_string();
    assert!(e.contains("exists; a touch log is never overwritten"), "{e}");
    assert_eq!(read_log::<Plan>(&path).unwrap().touches.len(), 1);
    // Bytes that are not a log are not ours to remove either.
    let other = dir.path().join("notes.jsonl");
    std::fs::write(&other, "my notes\n").unwrap();
    assert!(probecal::cli::collect::open_log(&other, &plan, false, Source::Unrecorded).is_err());
    assert_eq!(std::fs::read_to_string(&other).unwrap(), "my notes\n");
}
