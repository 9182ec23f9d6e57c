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
