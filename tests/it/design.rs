//! `probecal design`: designed touches predict better than the plan's random
//! draws, every designed location passes the preflight the collection makes,
//! the written plan reads back as designed, a collection touches its list and
//! loses none of it, and the probe-cycle check refuses the touches a design
//! made without it lost.

use crate::agent::{Memory, connect, repo};
use probecal::agent::collect::{Collection, Ended, collect};
use probecal::agent::plan::Plan;
use probecal::agent::preflight::check_plan_reach;
use probecal::agent::reach::NominalReach;
use probecal::design::{CycleCheck, DesignOptions, design, narrowed, nominal_robot, plate_configuration, taught_points, to_toml};
use probecal::agent::preflight::LIMIT_MARGIN_DEG;
use probecal::kinematics::presets::puma560_probe;
use std::path::Path;
use std::sync::atomic::AtomicBool;

fn realistic() -> Plan {
    Plan::load(Path::new(&repo("scripts/plans/realistic-step-plate.toml"))).unwrap()
}

/// A smaller design than the README's (60 touches from 200 candidates a
/// plate, so that the test is quick in a debug build).
fn small(seed: u64) -> DesignOptions {
    let mut o = DesignOptions::new(60, seed);
    o.candidates_per_plate = 200;
    o.points = taught_points(Path::new(&repo("mocks/scenarios/realistic.toml"))).unwrap();
    o
}

/// Over three seeds the designed plan's predicted near-plate RMS (after rigid
/// alignment, `identify::predict`, from its calibration touches) is below
/// that of the plan's own random draws (its split between plates scaled to
/// the same 60 touches), noise and prior (0.58 against 0.71 mm on seed 1,
/// the README's 220-touch design 0.26 against 0.46 mm). The design
/// kept the better of its two criteria. Every designed location is reached
/// by the preflight the collection makes before its first motion, on the
/// realistic scenario's controller, and the written plan reads back as the
/// design's.
#[tokio::test(start_paused = true)]
async fn designed_touches_predict_better_than_random_and_pass_preflight() {
    let plan = realistic();
    for seed in 1..=3 {
        let d = design(&plan, &small(seed)).unwrap();
        let kept = d.kept_choice();
        assert!(d.choices.iter().all(|c| c.predicted[0].rms_mm >= kept.predicted[0].rms_mm), "seed {seed}: the better criterion is kept");
        let (designed, random) = (kept.predicted[0].rms_mm, d.random_predicted[0].rms_mm);
        println!("seed {seed}: designed {designed:.3} mm ({}), random {random:.3} mm, per plate {:?}", d.kept.name(), kept.per_plate);
        assert!(designed < random, "seed {seed}: designed {designed} mm, random {random} mm");
        assert_eq!(d.plan.total_touches(), 60);
        let text = to_toml(&d, "test", 0.0).unwrap();
        assert!(text.contains("# predicted_plates_rms_mm = "), "{text}");
        let back = Plan::parse(&text, "designed.toml").unwrap();
        assert_eq!(back, d.plan, "seed {seed}: the TOML reads back as designed");
        let (_mock, mut link) = connect("mocks/scenarios/realistic.toml", seed).await;
        check_plan_reach(&back, &probecal::agent::locations::FromPlan, 0, &puma560_probe(), &mut link).await.unwrap_or_else(|e| panic!("seed {seed}: {e:?}"));
    }
}

/// A designed plan collected on the realistic scenario: every listed touch
/// is made (a listed touch gets one try, so none may be refused), each where
/// its list says across the plate (within the 0.2 mm of the arm's
/// settling and the print resolution: `agent::a_designed_list_is_touched_where_it_says`).
#[tokio::test(start_paused = true)]
async fn a_designed_plan_is_collected_where_it_lists() {
    let plan = realistic();
    let mut o = small(4);
    o.touches = 40;
    let d = design(&plan, &o).unwrap();
    // Every listed touch is made: the design checked each one's probe cycle,
    // in the order it is made, against the controller's limits (before that
    // check a design lost touches on the y plate to *Joint limit*).
    let sink = collect_every_listed_touch(&d, 4).await;
    for t in &sink.touches {
        let i = d.plan.planes.iter().position(|p| p.name == t.plane).unwrap();
        let want = d.plan.planes[i].locations.as_ref().unwrap()[(t.index - d.plan.first_index(i)) as usize];
        let n = d.plan.planes[i].unit_normal();
        for k in (0..3).filter(|&k| n[k].abs() < 0.5) {
            assert!((t.location[k] - want[k]).abs() < 0.2, "touch {}: recorded {:?}, listed {want:?}", t.index, t.location);
        }
    }
}

/// A guarded plan (the realistic plan with `strategy = "guarded"`, whose
/// retract lifts only the approach clearance, so that the next approach is a
/// line 8 mm above the plate) designed and then collected on the realistic
/// scenario: every listed touch is made, none refused by the controller.
#[tokio::test(start_paused = true)]
async fn a_designed_guarded_plan_is_collected_without_losing_a_touch() {
    let mut plan = realistic();
    plan.strategy = probecal::agent::plan::Strategy::Guarded;
    let mut o = small(5);
    o.touches = 40;
    let d = design(&plan, &o).unwrap();
    assert_eq!(d.plan.strategy, probecal::agent::plan::Strategy::Guarded);
    collect_every_listed_touch(&d, 5).await;
}

/// Collects a designed plan on the realistic scenario (world seed `seed`) and
/// asserts that it ends complete with every listed touch made, none given up.
async fn collect_every_listed_touch(d: &probecal::design::Design, seed: u64) -> Memory {
    let (_mock, mut link) = connect("mocks/scenarios/realistic.toml", seed).await;
    let reach = NominalReach::new(puma560_probe(), d.plan.tool, None);
    let stop = AtomicBool::new(false);
    let mut sink = Memory::default();
    let report = collect(&Collection::new(&d.plan, &reach, &stop), 0, &mut link, &mut sink).await.unwrap();
    assert_eq!(report.ended, Ended::Complete, "{report:?}");
    assert!(report.failures.is_empty(), "{:?}", report.failures);
    assert_eq!(sink.touches.len() as u64, d.plan.total_touches(), "{report:?}");
    sink
}

/// The guarded cycle's approach starts where its short retract left the
/// arm, the approach clearance (8 mm) above the touch before, not the edge
/// search's 50 mm: two locations of the realistic plan's x plate (candidates
/// of a design, seed 7), the first at roll −41°, the second at +130° and
/// 66 mm along y. From 50 mm up the straight line between them keeps every
/// joint 1° inside its limits; from 8 mm up the nominal inverse the
/// controller follows takes J4 to −109.009°, inside the margin of its −110°
/// limit. The check made for the plan's strategy refuses the second touch
/// for the guarded cycle and passes it for the edge search (before the check
/// followed the strategy it passed both, modelling the 50 mm retract).
#[test]
fn the_cycle_check_refuses_an_approach_the_guarded_cycle_cannot_make() {
    use probecal::agent::plan::Strategy;
    const FIRST: [f64; 6] = [-638.7642397872921, -518.4082210834345, -101.92332627317131, -85.05396564398387, 4.326242270413392, -41.13954320658631];
    const SECOND: [f64; 6] = [-638.6123935044479, -452.6149205380239, -137.21817205916824, -104.46537613645637, -4.453407414927799, 129.7204351742168];
    let points = taught_points(Path::new(&repo("mocks/scenarios/realistic.toml"))).unwrap();
    let made = |strategy: Strategy| {
        let mut plan = realistic();
        plan.strategy = strategy;
        let robot = nominal_robot(&plan);
        let limits = narrowed(LIMIT_MARGIN_DEG);
        let cycle = CycleCheck { plan: &plan, robot: &robot, limits };
        let plane = plan.planes.iter().find(|p| p.name == "x").unwrap();
        let (_, q0) = plate_configuration(&plan, plane, &robot, &limits, &points).unwrap();
        (cycle.retract_mm(), cycle.sequence(plane, &[FIRST, SECOND], &q0).unwrap())
    };
    let (lift, edge) = made(Strategy::EdgeSearch);
    assert_eq!(lift, 50.0, "the edge search's retract is the plan's retract height");
    assert!(edge.iter().all(Result::is_ok), "{edge:?}");
    let (lift, guarded) = made(Strategy::Guarded);
    assert_eq!(lift, 8.0, "the guarded cycle's retract is the plan's approach clearance");
    assert!(guarded[0].is_ok(), "{guarded:?}");
    let why = guarded[1].as_ref().unwrap_err();
    assert!(why.contains("the approach") && why.contains("joint 4"), "{why}");
}

/// The touches a design made without the probe-cycle check lost, on every
/// world seed the same ten of the y plate's 102 (touch indices 124, 135, 141,
/// 146, 168, 177, 178, 188, 190 and 194 of `tests/data/run-sim-designed` as
/// recorded with that plan, each a probing step `SHIFT(HERE BY 0, 3, 0)`
/// refused with *Joint limit*), are each refused by the check, made in that
/// plan's order with the preflight's margin; and the README's designed plan
/// passes it everywhere.
#[test]
fn the_cycle_check_refuses_the_touches_an_unchecked_design_lost() {
    const LOST: [u64; 10] = [124, 135, 141, 146, 168, 177, 178, 188, 190, 194];
    let points = taught_points(Path::new(&repo("mocks/scenarios/realistic.toml"))).unwrap();
    let refused = |plan: &Plan| -> Vec<u64> {
        let robot = nominal_robot(plan);
        let limits = narrowed(LIMIT_MARGIN_DEG);
        let cycle = CycleCheck { plan, robot: &robot, limits };
        let mut out = Vec::new();
        for (i, plane) in plan.planes.iter().enumerate() {
            let (_, q0) = plate_configuration(plan, plane, &robot, &limits, &points).unwrap();
            let made = cycle.sequence(plane, plane.locations.as_ref().unwrap(), &q0).unwrap();
            out.extend(made.iter().enumerate().filter(|(_, m)| m.is_err()).map(|(k, _)| plan.first_index(i) + k as u64));
        }
        out
    };
    let before = Plan::load(Path::new(&repo("tests/data/design/designed-before-cycle-check.toml"))).unwrap();
    let flagged = refused(&before);
    println!("refused in the unchecked design: {flagged:?}");
    for lost in LOST {
        assert!(flagged.contains(&lost), "touch {lost} was lost on every seed but passes the check: {flagged:?}");
    }
    let now = Plan::load(Path::new(&repo("scripts/plans/realistic-step-plate-designed.toml"))).unwrap();
    assert_eq!(refused(&now), Vec::<u64>::new());
}

/// A pilot log gives the design the widths and the noise the run's
/// identification estimates: on the random plan's stored seed-1 log
/// (tests/data/run-sim-seeds) the evidence widths lie in the range the ten
/// stored seeds give (0.50–0.68 mm, 0.0055–0.0066 rad: `probecal identify
/// tests/data/run-sim-seeds/seed-N.jsonl --holdout 0.3333333333333333 --json`,
/// `report.prior_sigmas`, N = 1…10) and the noise near the
/// default's 0.011 mm; a design made with them states them, and predicts
/// under them (its prediction differs from the one under Table 5.6's).
#[test]
fn a_pilot_log_gives_the_design_its_widths() {
    use probecal::design::{THESIS_WIDTHS, pilot_widths};
    let (prior, noise) = pilot_widths(Path::new(&repo("tests/data/run-sim-seeds/seed-1.jsonl"))).unwrap();
    println!("pilot: {prior:?}, noise {noise} mm");
    // The quoted range is to two digits: 0.495 rounds to its 0.50.
    assert!((0.495..=0.685).contains(&prior.length_mm), "{prior:?}");
    assert!((0.00545..=0.00665).contains(&prior.angle_rad), "{prior:?}");
    assert!((0.008..=0.014).contains(&noise), "{noise}");
    let plan = realistic();
    let thesis = design(&plan, &small(1)).unwrap();
    assert_eq!(thesis.prior, THESIS_WIDTHS);
    let mut o = small(1);
    o.prior = prior;
    o.noise_mm = noise;
    let piloted = design(&plan, &o).unwrap();
    assert_eq!(piloted.prior, prior);
    assert_ne!(piloted.kept_choice().predicted[0].rms_mm, thesis.kept_choice().predicted[0].rms_mm);
    // A log that is not one is refused naming it.
    let err = pilot_widths(Path::new(&repo("README.md"))).unwrap_err().to_string();
    assert!(err.contains("README.md"), "{err}");
    // A pilot damaged part way is refused naming the line, as `identify`
    // refuses it (it was read up to the damage without a word).
    let text = std::fs::read_to_string(repo("tests/data/run-sim-seeds/seed-1.jsonl")).unwrap();
    let mut lines: Vec<&str> = text.lines().collect();
    lines.insert(150, "garbage");
    let dir = tempfile::tempdir().unwrap();
    let damaged = dir.path().join("pilot.jsonl");
    std::fs::write(&damaged, lines.join("\n") + "\n").unwrap();
    let err = pilot_widths(&damaged).unwrap_err().to_string();
    assert!(err.contains("line 151 is damaged"), "{err}");
}

/// The report of a designed plan's run shows each plate's listed and touched
/// locations and the design's stated prediction beside the run's and the
/// truth: on the stored seed-1 log of the README's designed plan, the plan's
/// header note (0.211 mm near the plates) and the run's own 0.214 mm
/// (`map::designed_plan_seeds_volumetric_accuracy`'s figure).
#[test]
fn the_report_shows_the_designed_touches_and_the_stated_prediction() {
    let dir = std::env::temp_dir().join(format!("probecal-design-report-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_probecal"))
        .args(["identify", &repo("tests/data/run-sim-designed/seed-1.jsonl"), "--holdout", "0.3333333333333333", "--report"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(dir.join("report.html").exists(), "{}", String::from_utf8_lossy(&out.stderr));
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    let at = html.find("<h2>Designed touches</h2>").expect("the section");
    let section = &html[at..html[at..].find("<h2>Figures").map_or(html.len(), |e| at + e)];
    let plan = Plan::load(Path::new(&repo("scripts/plans/realistic-step-plate-designed.toml"))).unwrap();
    for p in &plan.planes {
        let n = p.locations.as_ref().unwrap().len();
        assert!(section.contains(&format!("<td class=\"l\">{}</td><td>{n}</td><td>{n}</td>", p.name)), "plate {}: {section}", p.name);
    }
    let note = plan.design.as_ref().unwrap();
    assert!(section.contains(&format!("<td class=\"l\">plates</td><td>{:.3}</td><td>0.214</td>", note.predicted_plates_rms_mm)), "{section}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// A reader that closes early (`probecal design … | head -1`) ends the command
/// quietly: no panic in the print, exit 0 (the plan is written before anything
/// is printed).
#[test]
fn a_closed_pipe_ends_the_design_quietly() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("D.toml");
    let out_arg = out.display().to_string();
    let (code, stderr) = crate::probecal_with_stdout_closed(&["design", &repo("scripts/plans/realistic-step-plate.toml"), "-o", &out_arg, "--touches", "40"]);
    assert_eq!(code, Some(0), "{stderr}");
    assert!(out.exists());
}

/// The two-arm plan (scripts/plans/realistic-two-arms.toml) swings the arm
/// from the RIGHT configuration to the LEFT to touch the x plate again. The
/// swept-probe check (agent::sweep, the plates widened as the agent widens
/// them) passes the plan's own way there, from #clear.y (LEFT, after the y
/// plate) to #clear.x.left, and refuses the configuration change made in
/// front of the x plate — a joint move from #clear.x (RIGHT) straight to
/// #clear.x.left, whose J1 turns 220° — before the arm moves. The joints are
/// the scenario's taught points (mocks/scenarios/realistic-two-arms.toml).
#[test]
fn the_swept_check_refuses_the_arm_change_in_front_of_the_x_plate() {
    use probecal::agent::sweep::SweepCheck;
    let plan = Plan::load(Path::new(&repo("scripts/plans/realistic-two-arms.toml"))).unwrap();
    let points = taught_points(Path::new(&repo("mocks/scenarios/realistic-two-arms.toml"))).unwrap();
    let point = |name: &str| -> [f64; 6] { *points.get(name).unwrap_or_else(|| panic!("#{name} taught")) };
    let check = SweepCheck::new(nominal_robot(&plan), &plan);
    check.check(&point("clear.y"), &point("clear.x.left")).unwrap();
    let err = check.check(&point("clear.x"), &point("clear.x.left")).unwrap_err();
    // The x plate is in the plan twice (x and x.left): either name is it.
    assert!(err.contains("plate \"x"), "{err}");
}
