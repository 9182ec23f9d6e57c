//! Nothing broken on the arm, nothing corrupted recorded: the agent against
//! the mock with faults on the line, the probe and the controller (the fault
//! campaign's cases), end to end through the real link code with paused time,
//! as in `agent.rs`.

use crate::agent::{Memory, connect_with, plan, run};
use probecal::kinematics::presets::puma560_probe;
use probecal::kinematics::val2::Location;
use probecal::touch::Touch;

/// How far a recorded touch's location is from the nominal forward
/// kinematics of its joints (the controller's own model with its TOOL, which
/// is how the mock computes the location it prints): mm and degrees.
fn fk_gap(t: &Touch) -> (f64, f64) {
    let pose = puma560_probe().fk(&t.joints_deg.map(f64::to_radians));
    let printed = Location::from_values(t.location).to_pose();
    ((pose.translation.vector - printed.translation.vector).norm(), pose.rotation.angle_to(&printed.rotation).to_degrees())
}

/// The print resolution's worth of disagreement between a clean reading's
/// joints and its location: six joints rounded by up to 0.0005° each, at a
/// lever of at most the arm's 1.2 m reach with the probe (`agent::reach`),
/// move the tool point by at most 6 × 1200 mm × 8.7e-6 = 0.063 mm, and the
/// printed X Y Z are rounded by up to √3 × 0.005 mm = 0.009 mm; the rotation
/// by 6 × 0.0005° plus 3 × 0.0005° for the printed O A T.
const CLEAN_MM: f64 = 0.1;
const CLEAN_DEG: f64 = 0.0045;

/// The fault campaign's case (issue: mock seed 5, 0.5 % of the bytes to the
/// host dropped, the edge-search plan with 10 touches a plane): two WHERE
/// replies that lost the same digit agreed, and touch 1 was recorded with
/// J3 = 1.006 instead of 12.006, 72 mm from its location. Over the in-memory
/// line of these tests seed 5 loses other bytes than the pty did and records
/// no spoilt touch; a sweep of seeds 1–59 at 0.5 % and 1 % found the same
/// defect at (30, 0.5 %: touch 3, 0.22 mm), (24, 1 %: touch 8, 317 mm) and
/// (34, 1 %: touch 9, 542 mm), which are kept here with the issue's. Every
/// recorded touch's joints must reproduce its location to the print
/// resolution, and the line's spoilt readings must have been seen and read
/// again (the collection goes on).
#[tokio::test(start_paused = true)]
async fn a_corrupted_joint_reading_is_never_recorded() {
    for (seed, rate) in [(5u64, 0.005), (30, 0.005), (24, 0.01), (34, 0.01)] {
        let (_mock, mut link) = connect_with("mocks/scenarios/thesis-small.toml", seed, |s| s.faults.drop_rate = rate).await.unwrap();
        let plan = plan("edge-search-three-planes", 10);
        let mut sink = Memory::default();
        let report = run(&plan, &mut link, &mut sink).await;
        println!("seed {seed}, drop {rate}: {:?} after {} touches, {} failures {:?}; {:?}", report.ended, sink.touches.len(), sink.failures.len(), report.failures, link.stats());
        assert!(sink.touches.len() >= 20, "seed {seed}: the line was lossy, not dead: {report:?}");
        for t in &sink.touches {
            let (mm, deg) = fk_gap(t);
            assert!(mm <= CLEAN_MM && deg <= CLEAN_DEG, "seed {seed}, drop {rate}: touch {}: its joints' forward kinematics are {mm:.3} mm, {deg:.4}° from its location: {t:?}", t.index);
        }
    }
}

/// A probe whose signal never comes (the mock's `--probe never-triggers`):
/// the campaign saw the first plate search take 18 steps of 3 mm into the
/// plate until the controller answered *Probe damaged*. On the shop floor's
/// plan (realistic-step-plate: its plates are declared where the arm finds
/// them, within 1.7 mm over seeds 5–8 and 56) no search goes further past
/// where the plate should be than half the probe's 6.5 mm over-travel, so the
/// probe is never damaged (the mock damages it past 6.5 mm), and every touch
/// fails with "no contact" naming its plate and the depth, for both
/// strategies; the collection goes on to its end.
#[tokio::test(start_paused = true)]
async fn a_probe_that_never_triggers_is_not_driven_into_the_plate() {
    use probecal::agent::collect::Ended;
    use probecal::agent::plan::Strategy;
    use probecal::link::val2::dialect::ControllerError;
    use puma_mock::ProbeFault;
    for strategy in [Strategy::EdgeSearch, Strategy::Thesis] {
        let (mock, mut link) = connect_with("mocks/scenarios/realistic.toml", 56, |s| s.faults.probe = ProbeFault::NeverTriggers).await.unwrap();
        let mut plan = plan("realistic-step-plate", 2);
        plan.strategy = strategy;
        assert_eq!(plan.motion.plate_tolerance_mm, 0.0, "the shop floor's plan trusts its plates");
        let mut sink = Memory::default();
        let report = run(&plan, &mut link, &mut sink).await;
        assert_eq!(report.ended, Ended::Complete, "{strategy:?}: {report:?}");
        assert!(sink.touches.is_empty(), "{strategy:?}: a touch without a trigger: {:?}", sink.touches);
        assert_eq!(report.failures.len() as u64, plan.total_touches(), "{strategy:?}: {report:?}");
        for (index, plane, reason) in &report.failures {
            assert!(reason.contains("no contact") && reason.contains(&format!("plate {plane:?}")) && reason.contains("3.25 mm past"), "{strategy:?}, touch {index}: {reason}");
        }
        let last = mock.with_controller(|c| c.last_error.clone());
        assert!(!matches!(last, Some(ControllerError::ProbeDamaged)), "{strategy:?}: {last:?}");
        assert!(mock.with_world(|w| !w.probe_state().damaged), "{strategy:?}: the probe was damaged");
    }
}

/// What a sink was told, in order.
#[derive(Debug, Clone, PartialEq)]
enum Record {
    Touch(u64),
    Failure(u64, String),
}

#[derive(Default)]
struct Ordered(Vec<Record>);

impl probecal::agent::collect::TouchSink for Ordered {
    fn record(&mut self, touch: &Touch) -> std::io::Result<()> {
        self.0.push(Record::Touch(touch.index));
        Ok(())
    }
    fn record_failure(&mut self, index: u64, _: &str, reason: &str) -> std::io::Result<()> {
        self.0.push(Record::Failure(index, reason.to_string()));
        Ok(())
    }
}

/// An injected *Joint limit* on a probing step (the campaign: touch 3 moved
/// to a new random location with no word): every touch recorded away from its
/// first draw has, before it, a failure record of its index giving the reason
/// and saying a new location is drawn. Touches at their first draw are the
/// plan's random location across the plate to the arm's settling (0.2 mm, as
/// in `agent::a_designed_list_is_touched_where_it_says`); a redraw is tens of
/// millimetres away. The injected command numbers are ones that fall on
/// touches' motions for this plan and world (seed 5); at least one must have
/// caused a redraw, or the test proves nothing.
#[tokio::test(start_paused = true)]
async fn every_redraw_is_logged_with_its_reason_first() {
    use probecal::agent::collect::{Collection, Ended, collect};
    use probecal::agent::locations::{RandomLocations, place, Locations};
    use probecal::agent::reach::NominalReach;
    use puma_mock::scenario::InjectedError;
    let plan = plan("edge-search-three-planes", 3);
    let reach = NominalReach::new(puma560_probe(), plan.tool, None);
    let stop = std::sync::atomic::AtomicBool::new(false);
    let mut redrawn = 0;
    for command in [150u64, 180, 210, 240, 270, 300] {
        let (_mock, mut link) = connect_with("mocks/scenarios/thesis-small.toml", 5, |s| s.faults.error_replies = vec![InjectedError { command, text: "Joint limit".into() }]).await.unwrap();
        let mut sink = Ordered::default();
        let report = collect(&Collection::new(&plan, &reach, &stop), 0, &mut link, &mut sink).await.unwrap();
        if report.ended != Ended::Complete {
            println!("command {command}: {:?}", report.ended);
            continue;
        }
        for t in &report.touches {
            let i = plan.planes.iter().position(|p| p.name == t.plane).unwrap();
            let normal = plan.planes[i].unit_normal();
            let first = place(&plan, &plan.planes[i], 0.0, &RandomLocations.location(&plan, i, t.index, 0).unwrap());
            let across = (0..3).filter(|&k| normal[k].abs() < 0.5).map(|k| (t.location[k] - first[k]).abs()).fold(0.0, f64::max);
            if across <= 0.2 {
                continue;
            }
            redrawn += 1;
            let at = sink.0.iter().position(|r| *r == Record::Touch(t.index)).unwrap();
            let logged = sink.0[..at].iter().any(|r| matches!(r, Record::Failure(i, why) if *i == t.index && why.contains("new location is drawn") && why.contains("Joint limit")));
            println!("command {command}: touch {} redrawn ({across:.1} mm from its first draw); records {:?}", t.index, sink.0);
            assert!(logged, "command {command}: touch {} was moved {across:.1} mm to a new location with no failure record before it: {:?}", t.index, sink.0);
        }
    }
    assert!(redrawn > 0, "no injected *Joint limit* caused a redraw: choose other command numbers");
}

/// A start the arm cannot reach (2 m out, beyond the PUMA's 1.2 m with the
/// probe) on the second plate: refused before the first motion, naming the
/// plate and the field, with the mock's arm where it was parked and no motion
/// made. The unchanged plan passes the check (the collection completes).
#[tokio::test(start_paused = true)]
async fn an_unreachable_start_is_refused_before_the_first_motion() {
    use probecal::agent::collect::Ended;
    let (mock, mut link) = connect_with("mocks/scenarios/thesis-small.toml", 5, |_| {}).await.unwrap();
    let mut p = plan("edge-search-three-planes", 1);
    p.planes[1].start[0] = 2000.0;
    let before = mock.with_controller(|c| c.motions);
    let mut sink = Memory::default();
    let report = run(&p, &mut link, &mut sink).await;
    let Ended::Unreachable { reason } = &report.ended else { panic!("expected a refused plan, got {:?}", report.ended) };
    assert!(reason.contains("planes[1].start") && reason.contains(&format!("plate {:?}", p.planes[1].name)), "{reason}");
    assert_eq!(mock.with_controller(|c| c.motions), before, "the arm moved before the plan was refused");
    let (_mock, mut link) = connect_with("mocks/scenarios/thesis-small.toml", 5, |_| {}).await.unwrap();
    let report = run(&plan("edge-search-three-planes", 1), &mut link, &mut Memory::default()).await;
    assert_eq!(report.ended, Ended::Complete, "{report:?}");
}

/// Resume after a controller restart (the campaign: `head -11` of a clean
/// seed-5 log of 10 touches a plane, a fresh mock, `collect --resume`): the
/// fresh controller has the arm parked at its power-on joints over the z
/// plate (the scenarios' `controller.joints_deg`), and the resumed collection
/// starts at touch 10, the y plate's first. The direct `MOVE #clear.y` from
/// there sweeps the probe through plate x (RIGHT arm to LEFT); it was refused
/// by the swept-path check and the collection stopped (exit 3) before. The
/// agent must find its way through the taught clear points instead, on both
/// thesis worlds and with both strategies: touches 10–29 all recorded, the
/// probe never damaged, the direct move never made.
#[tokio::test(start_paused = true)]
async fn a_resume_after_a_controller_restart_finds_a_safe_way_to_the_next_plate() {
    use probecal::agent::collect::{Collection, Ended, collect};
    use probecal::agent::reach::NominalReach;
    for scenario in ["mocks/scenarios/thesis-small.toml", "mocks/scenarios/thesis-large.toml"] {
        for name in ["thesis-three-planes", "edge-search-three-planes"] {
            let plan = plan(name, 10);
            assert_eq!(plan.plane_of(10).map(|i| plan.planes[i].name.as_str()), Some("y"), "touch 10 is the y plate's first");
            let (mock, mut link) = connect_with(scenario, 5, |_| {}).await.unwrap();
            let reach = NominalReach::new(puma560_probe(), plan.tool, None);
            let stop = std::sync::atomic::AtomicBool::new(false);
            let mut sink = Memory::default();
            let report = collect(&Collection::new(&plan, &reach, &stop), 10, &mut link, &mut sink).await.unwrap();
            assert_eq!(report.ended, Ended::Complete, "{scenario}, {name}: {report:?}");
            let indices: Vec<u64> = sink.touches.iter().map(|t| t.index).collect();
            assert_eq!(indices, (10..30).collect::<Vec<_>>(), "{scenario}, {name}: failures {:?}", report.failures);
            assert!(mock.with_world(|w| !w.probe_state().damaged), "{scenario}, {name}: the probe was damaged");
        }
    }
}

/// The TOOL the agent sets for a plan's `tool` translation is a translation:
/// in VAL II's O A T convention (`R = Rz(O − 90°)·Ry(A + 90°)·Rz(T)`,
/// ../shared/reference/val2.md, checked against the thesis's real listing in
/// `val2_convention.rs`) the identity rotation is O A T = (90, −90, 0), not
/// (0, 0, 0), which is a rotation of 120° about (1, −1, 1)/√3 that swings
/// a 302 mm probe's tip by some 520 mm. The controller's TOOL after
/// `set_tool` must be the identity rotation by that independent formula, and
/// setting the probe's own offset (the scenarios' default TOOL, Table 5.1's
/// 5, 0, 302.34 mm) must leave `WHERE` where it was.
#[tokio::test(start_paused = true)]
async fn the_tool_the_agent_sets_is_not_rotated() {
    use probecal::agent::controller::Controller;
    let (_mock, mut link) = connect_with("mocks/scenarios/thesis-small.toml", 5, |_| {}).await.unwrap();
    let before = Controller::readings(&mut link).await.unwrap();
    Controller::set_tool(&mut link, [5.0, 0.0, 302.34]).await.unwrap();
    let tool = Controller::tool(&mut link).await.unwrap().expect("the controller reports its TOOL");
    let rotation = crate::val2_convention::val2_rotation(tool[3], tool[4], tool[5]);
    assert!(rotation.angle().to_degrees() < 1e-9, "TOOL {tool:?} is rotated by {:.1}°", rotation.angle().to_degrees());
    assert_eq!(&tool[..3], &[5.0, 0.0, 302.34], "the translation is the plan's");
    let after = Controller::readings(&mut link).await.unwrap();
    let moved = (0..3).map(|k| (after.location[k] - before.location[k]).powi(2)).sum::<f64>().sqrt();
    // The print resolution of 0.01 mm per axis.
    assert!(moved <= 0.02, "the same probe offset moved the reported tool point {moved:.2} mm: {:?} → {:?}", before.location, after.location);
}

/// The controller behind, with the mock's command number (`commands`, what
/// the scenario's `error_replies` count) noted around each straight step
/// along `toward` (a search or probing step toward a plate), and every such
/// step refused when `refuse_all` is set (a joint limit the arm meets on
/// every search of that plate).
struct SearchSteps<'a, C> {
    inner: &'a mut C,
    mock: puma_mock::Mock,
    toward: [f64; 3],
    steps: Vec<std::ops::RangeInclusive<u64>>,
    refuse_all: bool,
}

impl<C: probecal::agent::Controller> probecal::agent::controller::Layer for SearchSteps<'_, C> {
    type Behind = C;
    fn behind(&mut self) -> &mut C {
        self.inner
    }
    async fn move_straight_by(&mut self, d: [f64; 3]) -> Result<(), probecal::agent::Fault> {
        let along = d.iter().zip(&self.toward).map(|(a, b)| a * b).sum::<f64>();
        let across = d.iter().zip(&self.toward).map(|(a, b)| (a - along * b).abs()).fold(0.0, f64::max);
        if along > 0.0 && across < 1e-9 {
            if self.refuse_all {
                return Err(probecal::agent::Fault::Refused(probecal::agent::controller::Why::said("*Joint limit*")));
            }
            let before = self.mock.with_controller(|c| c.commands);
            let r = self.inner.move_straight_by(d).await;
            self.steps.push(before + 1..=self.mock.with_controller(|c| c.commands));
            return r;
        }
        self.inner.move_straight_by(d).await
    }
}

/// An injected *Joint limit* on a search step while locating a plate (the
/// campaign: it stopped the whole collection): that touch fails with a
/// failure record naming the plate and the refusal, and the plate is searched
/// for again at the next touch, which is recorded; the collection completes.
/// The command numbers are those of the second search step toward plate x
/// (the session's first plate) on a clean run of the same world (seed 5),
/// found through the layer above, so that they fall on the search whatever
/// the commands before it; at least one must have been refused (the DO
/// MOVES), or the test proves nothing.
#[tokio::test(start_paused = true)]
async fn a_joint_limit_on_a_search_step_fails_that_touch_only() {
    use probecal::agent::collect::{Collection, Ended, collect};
    use probecal::agent::reach::NominalReach;
    use puma_mock::scenario::InjectedError;
    let plan = plan("edge-search-three-planes", 3);
    let reach = NominalReach::new(puma560_probe(), plan.tool, None);
    let stop = std::sync::atomic::AtomicBool::new(false);
    let (mock, mut link) = connect_with("mocks/scenarios/thesis-small.toml", 5, |_| {}).await.unwrap();
    let mut spy = SearchSteps { inner: &mut link, mock: mock.clone(), toward: [-1.0, 0.0, 0.0], steps: Vec::new(), refuse_all: false };
    let clean = collect(&Collection::new(&plan, &reach, &stop), 0, &mut spy, &mut Memory::default()).await.unwrap();
    assert_eq!(clean.ended, Ended::Complete, "{clean:?}");
    let search = spy.steps.get(1).cloned().expect("the search of plate x takes more than one step");
    let mut refused = 0;
    for command in search {
        let (_mock, mut link) = connect_with("mocks/scenarios/thesis-small.toml", 5, |s| s.faults.error_replies = vec![InjectedError { command, text: "Joint limit".into() }]).await.unwrap();
        let mut sink = Memory::default();
        let report = collect(&Collection::new(&plan, &reach, &stop), 0, &mut link, &mut sink).await.unwrap();
        println!("command {command}: {:?}, failures {:?}", report.ended, report.failures);
        assert_eq!(report.ended, Ended::Complete, "command {command}: a refused search step stopped the collection: {report:?}");
        if let Some((index, plane, reason)) = report.failures.iter().find(|f| f.2.contains("could not be located")) {
            refused += 1;
            assert_eq!((*index, plane.as_str()), (0, "x"), "{reason}");
            assert!(reason.contains("Joint limit") && reason.contains("searched for again"), "{reason}");
            let indices: Vec<u64> = sink.touches.iter().map(|t| t.index).collect();
            assert_eq!(indices, (1..9).collect::<Vec<_>>(), "command {command}: every other touch recorded, plate x's after it found");
        }
    }
    assert!(refused > 0, "no injected command fell on the search step: the layer's numbers are off");
}

/// The same refusal on every search of plate x: after the plan's
/// `max_retries` + 1 attempts (4 for the edge-search plan) the collection
/// stops with a message naming the plate, the attempts and what to change,
/// the failed touches recorded first, nothing touched on plate x.
#[tokio::test(start_paused = true)]
async fn a_joint_limit_on_every_search_of_a_plate_stops_with_a_clear_message() {
    use probecal::agent::collect::{Collection, Ended, collect};
    use probecal::agent::reach::NominalReach;
    let plan = plan("edge-search-three-planes", 6);
    assert_eq!(plan.max_retries, 3, "the numbers below assume the example plan's");
    let reach = NominalReach::new(puma560_probe(), plan.tool, None);
    let stop = std::sync::atomic::AtomicBool::new(false);
    let (mock, mut link) = connect_with("mocks/scenarios/thesis-small.toml", 5, |_| {}).await.unwrap();
    let mut spy = SearchSteps { inner: &mut link, mock, toward: [-1.0, 0.0, 0.0], steps: Vec::new(), refuse_all: true };
    let mut sink = Memory::default();
    let report = collect(&Collection::new(&plan, &reach, &stop), 0, &mut spy, &mut sink).await.unwrap();
    let Ended::Fault(fault) = &report.ended else { panic!("expected a stop, got {report:?}") };
    let said = fault.to_string();
    assert!(said.contains("plate \"x\" could not be located") && said.contains("each of 4 attempts") && said.contains("planes[0].start"), "{said}");
    assert_eq!(sink.failures, vec![0, 1, 2], "three touches failed and recorded before the stop");
    assert!(sink.touches.is_empty(), "{:?}", sink.touches);
    assert_eq!(report.next_index, 3, "a resume tries the fourth attempt's touch again");
}

/// A plate whose random orientation range the arm cannot reach: the x
/// plate's O range moved to −60…−40° (the example plan's −20° end already
/// puts J5 at −100.5°, past its −100° limit, in the arm's RIGHT, ABOVE
/// configuration there). The plan is refused before the first motion naming
/// the plate and the field; with the plan's own range it runs (the
/// collection of `an_unreachable_start_is_refused_before_the_first_motion`).
#[tokio::test(start_paused = true)]
async fn a_random_range_the_arm_cannot_reach_is_refused_before_the_first_motion() {
    use probecal::agent::collect::Ended;
    let (mock, mut link) = connect_with("mocks/scenarios/thesis-small.toml", 5, |_| {}).await.unwrap();
    let mut p = plan("edge-search-three-planes", 2);
    p.planes[0].random.o = [-60.0, -40.0];
    let before = mock.with_controller(|c| c.motions);
    let report = run(&p, &mut link, &mut Memory::default()).await;
    let Ended::Unreachable { reason } = &report.ended else { panic!("expected a refused plan, got {:?}", report.ended) };
    assert!(reason.contains("planes[0].random") && reason.contains("plate \"x\""), "{reason}");
    assert_eq!(mock.with_controller(|c| c.motions), before, "the arm moved before the plan was refused");
}

/// The locations the provider actually gives are checked too: a designed list
/// whose every location on plate x is turned 50° in O from the plate's start
/// (out of the wrist's reach there, as above), the plan's ranges unchanged, is
/// refused before the first motion naming the plate, the field and how many
/// locations were tried; the same list at the starts runs.
#[tokio::test(start_paused = true)]
async fn a_designed_list_the_arm_cannot_reach_on_a_plate_is_refused() {
    use probecal::agent::collect::{Collection, Ended, collect};
    use probecal::agent::locations::Listed;
    use probecal::agent::reach::NominalReach;
    let p = plan("edge-search-three-planes", 2);
    let reach = NominalReach::new(puma560_probe(), p.tool, None);
    let stop = std::sync::atomic::AtomicBool::new(false);
    for turned in [true, false] {
        let lists = p.planes.iter().enumerate().map(|(i, plane)| {
            let mut at = plane.start;
            if i == 0 && turned {
                at[3] -= 50.0;
            }
            vec![at; 2]
        });
        let listed = Listed::new(&p, lists.collect()).unwrap();
        let (mock, mut link) = connect_with("mocks/scenarios/thesis-small.toml", 5, |_| {}).await.unwrap();
        let before = mock.with_controller(|c| c.motions);
        let report = collect(&Collection::new(&p, &reach, &stop).with_locations(&listed), 0, &mut link, &mut Memory::default()).await.unwrap();
        if !turned {
            assert_eq!(report.ended, Ended::Complete, "{report:?}");
            continue;
        }
        let Ended::Unreachable { reason } = &report.ended else { panic!("expected a refused plan, got {:?}", report.ended) };
        assert!(reason.contains("planes[0].random") && reason.contains("plate \"x\"") && reason.contains("none of the 2 locations"), "{reason}");
        assert_eq!(mock.with_controller(|c| c.motions), before, "the arm moved before the plan was refused");
    }
}

/// A start that is not over its plate (the step plate's low face, 40 mm
/// deep, with the plan's start moved 60 mm past its edge: the table lies
/// 30 mm lower there): the preflight cannot know where the physical plate
/// ends, so it passes, and each touch of that face then finds nothing where
/// the face should be. The search stops half the probe's over-travel past the
/// declared face (the shop floor's plan declares its plates exactly), every
/// touch of it fails "no contact" naming the face, the probe is never
/// damaged, and the other plates are touched as before.
#[tokio::test(start_paused = true)]
async fn an_off_plate_start_fails_its_touches_with_no_contact_and_harms_nothing() {
    use probecal::agent::collect::Ended;
    let (mock, mut link) = connect_with("mocks/scenarios/realistic.toml", 5, |_| {}).await.unwrap();
    let mut plan = plan("realistic-step-plate", 2);
    let low = plan.planes.iter().position(|p| p.name == "step.low").unwrap();
    plan.planes[low].start[1] -= 60.0;
    let mut sink = Memory::default();
    let report = run(&plan, &mut link, &mut sink).await;
    assert_eq!(report.ended, Ended::Complete, "{report:?}");
    let on_low: Vec<_> = report.failures.iter().filter(|(_, plane, _)| plane == "step.low").collect();
    assert_eq!(on_low.len(), 2, "both touches of the off-plate face fail: {report:?}");
    for (index, _, reason) in on_low {
        assert!(reason.contains("no contact") && reason.contains("plate \"step.low\""), "touch {index}: {reason}");
    }
    assert!(sink.touches.iter().all(|t| t.plane != "step.low"), "a touch recorded off the face");
    assert!(sink.touches.len() >= 6, "the other plates are touched: {} touches", sink.touches.len());
    assert!(mock.with_world(|w| !w.probe_state().damaged), "the probe was damaged");
}
