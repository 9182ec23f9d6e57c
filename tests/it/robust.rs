//! The agent against the mock on a bad day: a serial line that drops bytes
//! (the link rides through it without losing or repeating a touch), and
//! joint-interpolated transitions between plates (taught clear points carry
//! the plans through any world; a move whose nominal swept path meets a plate
//! is refused before it is sent). Paused tokio time, as in `agent.rs`.

use crate::agent::{Memory, connect_with, plan, run};
use probecal::agent::collect::Ended;
use probecal::agent::controller::Fault;
use probecal::link::val2::dialect::ControllerError;

/// Collects `plan` on thesis-small (seed `seed`) with `drop_rate` of the bytes
/// to the host lost; returns the sink, the report's end and the link's stats.
async fn collect_dropping(drop_rate: f64, seed: u64, touches_per_plane: u32) -> (Memory, Ended, probecal::link::val2::LinkStats, usize) {
    let (_mock, mut link) = connect_with("mocks/scenarios/thesis-small.toml", seed, |s| s.faults.drop_rate = drop_rate).await.expect("connect");
    let plan = plan("edge-search-three-planes", touches_per_plane);
    let mut sink = Memory::default();
    let report = run(&plan, &mut link, &mut sink).await;
    // Whatever happened, every touch made is in the sink, once.
    assert_eq!(sink.touches, report.touches, "drop {drop_rate}: the sink has exactly the report's touches");
    let mut idx: Vec<u64> = sink.touches.iter().map(|t| t.index).collect();
    idx.dedup();
    assert_eq!(idx.len(), sink.touches.len(), "drop {drop_rate}: a touch recorded twice");
    (sink, report.ended, link.stats(), plan.total_touches() as usize)
}

/// A 30-touch plan on a line that drops one byte in 500 (seeded by the
/// scenario's seed 52) completes, and its touches are where a clean line's
/// are: within the edge search's bracket (1.5 × 0.004 mm, as in
/// `agent::both_strategies_touch_all_three_planes`) plus the 0.01 mm print
/// resolution of WHERE, on every axis.
#[tokio::test(start_paused = true)]
async fn a_line_dropping_one_byte_in_500_still_collects_a_30_touch_plan() {
    let (clean, ended, _, total) = collect_dropping(0.0, 52, 10).await;
    assert_eq!((ended, clean.touches.len()), (Ended::Complete, total));
    let (lossy, ended, stats, _) = collect_dropping(0.002, 52, 10).await;
    println!("drop 0.2 %: {} touches, {} failures, {ended:?}, {stats:?}", lossy.touches.len(), lossy.failures.len());
    assert_eq!(ended, Ended::Complete, "{stats:?}");
    assert_eq!(lossy.touches.len() + lossy.failures.len(), total);
    assert!(lossy.touches.len() >= 27, "only {} of {total} touches", lossy.touches.len());
    assert!(stats.faults >= 10, "the line was meant to be lossy: {stats:?}");
    let bound = 1.5 * 0.004 + 0.01 + 1e-9;
    for t in &lossy.touches {
        let c = clean.touches.iter().find(|c| c.index == t.index).expect("the clean run made every touch");
        for k in 0..3 {
            assert!((t.location[k] - c.location[k]).abs() <= bound, "touch {}: {:?} vs clean {:?}", t.index, t.location, c.location);
        }
    }
}

/// The measurement: the same plan at 0.2 % and 1 % dropped bytes over three
/// worlds (seeds 52–54, which also seed the faults). 1 % is not required to
/// complete (a 250-byte WHERE comes through whole 8 % of the time); a stop
/// must be a clean one on a line fault naming the port, with every touch so
/// far kept once (checked in `collect_dropping`).
#[tokio::test(start_paused = true)]
async fn dropped_bytes_at_0_2_and_1_percent_complete_or_stop_cleanly() {
    for rate in [0.002, 0.01] {
        for seed in [52u64, 53, 54] {
            let (sink, ended, stats, total) = collect_dropping(rate, seed, 10).await;
            println!("drop {:.1} %, seed {seed}: {} of {total} touches, {} failures, {ended:?}, {stats:?}", rate * 100.0, sink.touches.len(), sink.failures.len());
            match ended {
                Ended::Complete => assert_eq!(sink.touches.len() + sink.failures.len(), total),
                Ended::Fault(Fault::Line(why)) => assert!(rate > 0.005 && why.to_string().contains("duplex"), "drop {rate}, seed {seed}: {why}"),
                other => panic!("drop {rate}, seed {seed}: {other:?}"),
            }
        }
    }
}

/// Both three-plane plans pass between plates through the scenarios' taught
/// clear points, and complete for the scenarios' own seeds (52, 54) and
/// others; with the starts as via points, seeds 6 and 7 broke the probe on
/// the first MOVE (see `the_old_via_points_are_refused_before_moving`).
#[tokio::test(start_paused = true)]
async fn taught_clear_points_carry_both_plans_through_many_worlds() {
    for (scenario, seeds) in [("thesis-small", [52u64, 5, 6, 7, 8]), ("thesis-large", [54, 5, 6, 7, 8])] {
        for name in ["thesis-three-planes", "edge-search-three-planes"] {
            for seed in seeds {
                let (mock, mut link) = connect_with(&format!("mocks/scenarios/{scenario}.toml"), seed, |_| {}).await.unwrap();
                let plan = plan(name, 2);
                let mut sink = Memory::default();
                let report = run(&plan, &mut link, &mut sink).await;
                assert_eq!(report.ended, Ended::Complete, "{scenario} seed {seed}, {name}: {report:?}");
                assert_eq!(sink.touches.len(), 6, "{scenario} seed {seed}, {name}: failures {:?}", report.failures);
                let last = mock.with_controller(|c| c.last_error.clone());
                assert!(!matches!(last, Some(ControllerError::ProbeDamaged)), "{scenario} seed {seed}, {name}: {last:?}");
            }
        }
    }
}

/// The plans as they were, with the starts as via points: for the scenario's
/// own seed the MOVE from the park to #start.x (or on to #start.y) swept the
/// probe through a plate. The agent now refuses that MOVE before it is sent,
/// with an error naming it, and the probe is never damaged.
#[tokio::test(start_paused = true)]
async fn the_old_via_points_are_refused_before_moving() {
    for seed in [52u64, 6, 7] {
        let (mock, mut link) = connect_with("mocks/scenarios/thesis-small.toml", seed, |_| {}).await.unwrap();
        let mut plan = plan("thesis-three-planes", 2);
        for p in &mut plan.planes {
            p.via_point = Some(format!("start.{}", p.name));
        }
        let mut sink = Memory::default();
        let report = run(&plan, &mut link, &mut sink).await;
        println!("seed {seed}: {:?} after {} touches", report.ended, sink.touches.len());
        match &report.ended {
            Ended::Fault(Fault::Unsafe(why)) => assert!(why.contains("MOVE #start.") && why.contains("plate"), "{why}"),
            other => panic!("seed {seed}: expected a refused transition, got {other:?}"),
        }
        let last = mock.with_controller(|c| c.last_error.clone());
        assert!(!matches!(last, Some(ControllerError::ProbeDamaged)), "seed {seed}: {last:?}");
        assert!(mock.with_world(|w| !w.probe_state().damaged), "seed {seed}: the probe was damaged");
    }
}

/// 400 confirmed readings of a still arm on a line dropping one byte in 100
/// (seed 53) are all the clean reading (taken on a clean line of the same
/// world): a spoilt number that still parses (a lost sign, digit or point) is
/// outvoted field by field and never confirmed, and at most a few give up.
#[tokio::test(start_paused = true)]
async fn confirmed_readings_at_1_percent_drop_are_never_spoilt() {
    let (_m, mut clean_link) = connect_with("mocks/scenarios/thesis-small.toml", 53, |_| {}).await.unwrap();
    let truth = clean_link.where_confirmed().await.unwrap();
    let (_mock, mut link) = connect_with("mocks/scenarios/thesis-small.toml", 53, |s| s.faults.drop_rate = 0.01).await.unwrap();
    let (mut ok, mut wrong, mut gave_up) = (0, 0, 0);
    for _ in 0..400 {
        match link.where_confirmed().await {
            Ok(w) if w == truth => ok += 1,
            Ok(w) => {
                wrong += 1;
                println!("spoilt reading confirmed: {w:?}, truth {truth:?}");
            }
            Err(e) => {
                gave_up += 1;
                assert!(e.to_string().contains("duplex"), "{e}");
            }
        }
    }
    println!("1 % drop: {ok} confirmed, {wrong} spoilt, {gave_up} given up of 400; {:?}", link.stats());
    assert_eq!(wrong, 0);
    assert!(ok >= 390, "{ok}");
}
