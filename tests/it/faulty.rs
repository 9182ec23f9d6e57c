//! The faulty scenario (`mocks/scenarios/faulty.toml`, the thesis-small world
//! with one plate on a bad line) and its plan (`scripts/plans/faulty-one-plate.toml`):
//! a plan written for another cell is refused before the arm moves, naming
//! every precision point the controller lacks; the scenario's own plan runs
//! through its line faults and injected *Collision* to the power loss the
//! scenario stages, keeps every touch, and a resume with power on completes it.

use crate::agent::{Memory, connect, plan, run};
use probecal::agent::collect::{Collection, Ended, collect};
use probecal::agent::controller::Fault;
use probecal::agent::reach::NominalReach;
use probecal::kinematics::presets::puma560_probe;
use std::sync::atomic::AtomicBool;

const FAULTY: &str = "mocks/scenarios/faulty.toml";

/// The default `run --sim` plan names four via points (`clear.x`, `clear.z`,
/// `clear.step` by two plates, `clear.y`); the faulty controller has taught
/// none. One refusal lists all four with the fields that name them, and the
/// arm has not moved (the mock counts every motion it starts).
#[tokio::test(start_paused = true)]
async fn a_plan_naming_untaught_points_is_refused_with_every_one_of_them() {
    let (mock, mut link) = connect(FAULTY, 58).await;
    let plan = plan("realistic-step-plate", 4);
    let mut sink = Memory::default();
    let report = run(&plan, &mut link, &mut sink).await;
    let Ended::Unreachable { reason } = &report.ended else { panic!("expected a refusal before the first motion, got {:?}", report.ended) };
    for named in ["#clear.x (named by planes[0].via_point", "#clear.z (named by planes[1].via_point", "#clear.step (named by planes[2].via_point, planes[3].via_point", "#clear.y (named by planes[4].via_point"] {
        assert!(reason.contains(named), "{named:?} missing from: {reason}");
    }
    assert!(reason.contains("4 precision points"), "{reason}");
    assert!(reason.contains("realistic-step-plate"), "the plan is named: {reason}");
    assert_eq!(mock.with_controller(|c| c.motions), 0, "nothing may move before the plan is checked");
    assert!(sink.touches.is_empty() && sink.failures.is_empty());
}

/// The scenario answers its 40th command with *Collision* and cuts arm power
/// halfway through its 12th motion. Each stops the collection (a collision
/// leaves the arm where nobody has checked it; without power nothing may
/// move) with every touch so far kept once, and each resume goes on from the
/// next index, as `collect --resume` does (power switched back on after the
/// loss, as `--power-on` does): the sessions end collision, power loss,
/// complete, and each of the 30 indices is recorded exactly once (as a touch
/// or a given-up failure). The touches lie on the one plate (ball centre 3 mm
/// above z = −450 mm, within the few millimetres that the ±0.15 mm /
/// ±0.015 rad errors move the arm's perceived plate).
#[tokio::test(start_paused = true)]
async fn the_faulty_scenarios_plan_stops_at_each_staged_fault_and_resumes_to_the_end() {
    let (mock, mut link) = connect(FAULTY, 58).await;
    let plan = plan("faulty-one-plate", 30);
    let reach = NominalReach::new(puma560_probe(), plan.tool, None);
    let stop = AtomicBool::new(false);
    let mut sink = Memory::default();
    let mut next = 0;
    let mut ends = Vec::new();
    for _session in 0..4 {
        let report = collect(&Collection::new(&plan, &reach, &stop), next, &mut link, &mut sink).await.unwrap();
        assert_eq!(report.next_index as usize, sink.touches.len() + sink.failures.len(), "the resume starts after what was kept");
        next = report.next_index;
        let end = match &report.ended {
            Ended::Complete => "complete",
            Ended::Fault(Fault::PowerOff(_)) => {
                link.enable_power().await.expect("power back on");
                "power off"
            }
            Ended::Fault(Fault::Controller(why)) if why.to_string().contains("Collision") => "collision",
            other => panic!("an end the scenario does not stage: {other:?}"),
        };
        ends.push(end);
        if end == "complete" {
            break;
        }
    }
    assert_eq!(ends, ["collision", "power off", "complete"]);
    assert!(mock.with_controller(|c| c.motions) >= 12);
    let mut indices: Vec<u64> = sink.touches.iter().map(|t| t.index).chain(sink.failures.iter().copied()).collect();
    indices.sort();
    assert_eq!(indices, (0..30).collect::<Vec<_>>(), "every index once");
    assert!(sink.touches.len() >= 27, "the line faults cost at most a few touches: {} of 30", sink.touches.len());
    for t in &sink.touches {
        assert!((t.location[2] - (-447.0)).abs() < 5.0, "touch {} at z {} is not on the z plate", t.index, t.location[2]);
    }
}
