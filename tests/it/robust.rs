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

/// The fault campaign of the lossy-line defects: the faults a run is made under.
#[derive(Debug, Clone, Copy)]
enum LineFaults {
    Drop(f64),
    Garble(f64),
}

impl LineFaults {
    fn apply(self, s: &mut puma_mock::Scenario) {
        match self {
            LineFaults::Drop(r) => s.faults.drop_rate = r,
            LineFaults::Garble(r) => s.faults.garble_rate = r,
        }
    }
}

/// What one campaign run did, and what it must not have done.
struct CampaignRun {
    ended: Ended,
    /// Touch and given-up indices, in the order recorded.
    indices: Vec<u64>,
    touches: usize,
    /// Touches whose joints, through the controller's own model and TOOL, miss
    /// their recorded location by more than the print resolution allows: (index, mm).
    corrupted: Vec<(u64, f64)>,
    /// Motions the controller executed, and those the link reported done.
    executed: u64,
    done: u64,
    stats: probecal::link::val2::LinkStats,
    wall: std::time::Duration,
    simulated_s: f64,
}

/// How far `t`'s joints put the ball centre from its recorded location, through
/// the controller's own model (the nominal PUMA 560 and its TOOL), and how far
/// the print resolution alone may put it: X Y Z print to 0.01 mm (0.005 of
/// rounding) and each joint to 0.001° (0.0005°), which moves the centre by
/// what that joint's step moves it (to first order, measured by stepping it).
fn joints_to_location(mock: &puma_mock::Mock, t: &probecal::touch::Touch) -> (f64, f64) {
    mock.with_controller(|c| {
        let at = |q: [f64; 6]| c.nominal_tool_pose(&q.map(f64::to_radians)).translation.vector;
        let here = at(t.joints_deg);
        let recorded = nalgebra::Vector3::new(t.location[0], t.location[1], t.location[2]);
        let slack = 0.005 * 3f64.sqrt()
            + (0..6)
                .map(|k| {
                    let mut q = t.joints_deg;
                    q[k] += 0.0005;
                    (at(q) - here).norm()
                })
                .sum::<f64>();
        ((here - recorded).norm(), slack)
    })
}

/// One 30-touch run of the edge-search plan on thesis-small, world `seed`
/// (which seeds the line's faults too), the mock at `time_scale`.
async fn campaign_run(faults: LineFaults, seed: u64, time_scale: f64) -> CampaignRun {
    campaign_run_with(probecal::agent::plan::Strategy::EdgeSearch, faults, seed, time_scale).await
}

/// [`campaign_run`] with the plan probing by `strategy`.
async fn campaign_run_with(strategy: probecal::agent::plan::Strategy, faults: LineFaults, seed: u64, time_scale: f64) -> CampaignRun {
    use crate::agent::repo;
    let started = std::time::Instant::now();
    let mut scenario = puma_mock::Scenario::load(repo("mocks/scenarios/thesis-small.toml")).unwrap();
    faults.apply(&mut scenario);
    let mock = puma_mock::Mock::new(&scenario, seed).unwrap().with_options(puma_mock::ServeOptions { time_scale });
    let (host, controller) = tokio::io::duplex(1 << 16);
    let served = mock.clone();
    tokio::spawn(async move { served.serve(controller).await });
    let mut link = probecal::link::val2::Link::connect(host, "duplex", Default::default()).await.expect("connect");
    link.enable_power().await.expect("power");
    link.calibrate().await.expect("calibrate");
    let mut plan = plan("edge-search-three-planes", 10);
    plan.strategy = strategy;
    let mut sink = Memory::default();
    let report = run(&plan, &mut link, &mut sink).await;
    assert_eq!(sink.touches, report.touches, "{faults:?} seed {seed}: the sink has exactly the report's touches");
    let mut indices: Vec<u64> = sink.touches.iter().map(|t| t.index).chain(sink.failures.iter().copied()).collect();
    indices.sort_unstable();
    let corrupted = sink
        .touches
        .iter()
        .filter_map(|t| {
            let (d, slack) = joints_to_location(&mock, t);
            (d > slack + 1e-6).then_some((t.index, d))
        })
        .collect();
    CampaignRun {
        ended: report.ended,
        indices,
        touches: sink.touches.len(),
        corrupted,
        executed: mock.with_controller(|c| c.motions),
        done: link.stats().motions_done,
        stats: link.stats(),
        wall: started.elapsed(),
        simulated_s: mock.clock().as_secs_f64(),
    }
}

/// What is wrong with a run, if anything: not complete, an index lost or
/// recorded twice, a corrupted reading recorded, a motion executed twice (the
/// controller ran more motions than the link reported done: each is sent again
/// only when `WHERE` shows it did not run).
fn campaign_problems(what: &str, r: &CampaignRun) -> Vec<String> {
    let mut p = Vec::new();
    if r.ended != Ended::Complete {
        p.push(format!("{what}: ended {:?} after {} touches", r.ended, r.touches));
    } else if r.indices != (0..30).collect::<Vec<u64>>() {
        p.push(format!("{what}: indices {:?}, not 0–29 once each", r.indices));
    }
    if r.executed != r.done {
        p.push(format!("{what}: the controller executed {} motions, the link reported {} done", r.executed, r.done));
    }
    for (index, mm) in &r.corrupted {
        // Recording a spoilt WHERE is item 1 of the fault campaign (the agent's
        // redundancy check of joints against location), on the `arm` branch.
        p.push(format!("{what}: touch {index}'s joints are {mm:.3} mm from its recorded location (a corrupted reading)"));
    }
    p
}

/// The fault campaign, the part CI runs: over three worlds (seeds 5, 52, 53),
/// at 0.5 % and 1 % of the bytes to the host dropped and at 0.5 % garbled,
/// every run completes with every index 0–29 once, no run records a corrupted
/// reading, and no motion is executed twice. Until the link sent a motion
/// that `WHERE` had shown not to have run only once more, garble 0.5 % on
/// seed 5 stopped after 6 touches (`MotionUnconfirmed` on a `DO MOVES
/// TRANS(…)` whose echo's LF came back as `.`). Paused time with the mock at
/// time scale 1: deterministic, and the simulated time is a 9600 baud line's.
/// The whole campaign over ten seeds, on a pseudo-terminal at time scale 0
/// with wall times, is `scripts/fault-campaign.sh`.
#[tokio::test(start_paused = true)]
async fn fault_campaign_every_run_completes_clean() {
    let mut problems = Vec::new();
    for faults in [LineFaults::Drop(0.005), LineFaults::Drop(0.01), LineFaults::Garble(0.005)] {
        for seed in [5u64, 52, 53] {
            let r = campaign_run(faults, seed, 1.0).await;
            let what = format!("{faults:?} seed {seed}");
            println!("{what}: {:?}, {} touches, {:.0} simulated s, {} motions, {:?}", r.ended, r.touches, r.simulated_s, r.executed, r.stats);
            problems.extend(campaign_problems(&what, &r));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// The same campaign with the guarded cycle, which reads no `WHERE` between
/// its passes: a shift whose reply is lost after a guarded stop has no start
/// the link knows, and is settled by the probe's input (spec §6). Over the
/// same three worlds and faults, every run completes clean. Before that
/// settlement, 7 of these 9 runs stopped with `MotionUnconfirmed`
/// (and on the pseudo-terminal, `STRATEGY=guarded scripts/fault-campaign.sh`,
/// 14 of the 20 dropped-byte runs over seeds 1–10).
#[tokio::test(start_paused = true)]
async fn guarded_fault_campaign_every_run_completes_clean() {
    let mut problems = Vec::new();
    for faults in [LineFaults::Drop(0.005), LineFaults::Drop(0.01), LineFaults::Garble(0.005)] {
        for seed in [5u64, 52, 53] {
            let r = campaign_run_with(probecal::agent::plan::Strategy::Guarded, faults, seed, 1.0).await;
            let what = format!("guarded, {faults:?} seed {seed}");
            println!("{what}: {:?}, {} touches, {:.0} simulated s, {} motions, {:?}", r.ended, r.touches, r.simulated_s, r.executed, r.stats);
            problems.extend(campaign_problems(&what, &r));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// A stream to the controller that spoils one byte it sends back: `byte`
/// where it follows `after` (the echo of a command line and its CR, for the
/// LF: `…)\r.` for `…)\r\n`, as a garbled byte does), the first `times` times.
struct Spoil<S> {
    inner: S,
    after: Vec<u8>,
    byte: u8,
    times: u32,
    spoilt: std::sync::Arc<std::sync::atomic::AtomicU32>,
    window: std::collections::VecDeque<u8>,
}

impl<S: tokio::io::AsyncRead + Unpin> tokio::io::AsyncRead for Spoil<S> {
    fn poll_read(mut self: std::pin::Pin<&mut Self>, cx: &mut std::task::Context<'_>, buf: &mut tokio::io::ReadBuf<'_>) -> std::task::Poll<std::io::Result<()>> {
        let start = buf.filled().len();
        let this = &mut *self;
        let r = std::pin::Pin::new(&mut this.inner).poll_read(cx, buf);
        for b in &mut buf.filled_mut()[start..] {
            let original = *b;
            if original == this.byte && this.spoilt.load(std::sync::atomic::Ordering::SeqCst) < this.times && this.window.iter().copied().eq(this.after.iter().copied()) {
                *b = b'.';
                this.spoilt.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            }
            this.window.push_back(original);
            if this.window.len() > this.after.len() {
                this.window.pop_front();
            }
        }
        r
    }
}

impl<S: tokio::io::AsyncWrite + Unpin> tokio::io::AsyncWrite for Spoil<S> {
    fn poll_write(mut self: std::pin::Pin<&mut Self>, cx: &mut std::task::Context<'_>, buf: &[u8]) -> std::task::Poll<std::io::Result<usize>> {
        std::pin::Pin::new(&mut self.inner).poll_write(cx, buf)
    }
    fn poll_flush(mut self: std::pin::Pin<&mut Self>, cx: &mut std::task::Context<'_>) -> std::task::Poll<std::io::Result<()>> {
        std::pin::Pin::new(&mut self.inner).poll_flush(cx)
    }
    fn poll_shutdown(mut self: std::pin::Pin<&mut Self>, cx: &mut std::task::Context<'_>) -> std::task::Poll<std::io::Result<()>> {
        std::pin::Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

type Spoilt = std::sync::Arc<std::sync::atomic::AtomicU32>;

/// A clean thesis-small controller (seed 5) behind a line that spoils `byte`
/// after `after` the first `times` times, connected.
async fn spoiling_line(after: &[u8], byte: u8, times: u32) -> (puma_mock::Mock, probecal::link::val2::Link<Spoil<tokio::io::DuplexStream>>, Spoilt) {
    let scenario = puma_mock::Scenario::load(crate::agent::repo("mocks/scenarios/thesis-small.toml")).unwrap();
    let mock = puma_mock::Mock::new(&scenario, 5).unwrap();
    let (host, controller) = tokio::io::duplex(1 << 16);
    let served = mock.clone();
    tokio::spawn(async move { served.serve(controller).await });
    let spoilt = std::sync::Arc::new(std::sync::atomic::AtomicU32::new(0));
    let line = Spoil { inner: host, after: after.to_vec(), byte, times, spoilt: spoilt.clone(), window: Default::default() };
    let link = probecal::link::val2::Link::connect(line, "spoilt", Default::default()).await.expect("connect");
    (mock, link, spoilt)
}

/// [`spoiling_line`] spoiling the echo's LF of `command`, with the arm
/// powered, calibrated and moved to the taught clear point `#clear.z`, so
/// that neither a `WHERE` nor a reckoned location tells where the next motion
/// starts.
async fn spoiling(command: &probecal::link::val2::Command, times: u32) -> (puma_mock::Mock, probecal::link::val2::Link<Spoil<tokio::io::DuplexStream>>, Spoilt) {
    use probecal::link::val2::{LocationName, Target};
    let mut echo = command.encode().unwrap().into_bytes();
    echo.push(b'\r');
    let (mock, mut link, spoilt) = spoiling_line(&echo, b'\n', times).await;
    link.enable_power().await.unwrap();
    link.calibrate().await.unwrap();
    link.move_to(Target::Named(LocationName::parse("#clear.z").unwrap())).await.unwrap();
    (mock, link, spoilt)
}

/// [`spoiling`] `command`'s echo, then the arm at SPEED 2 stopped by a
/// guarded pass on the z plate, where neither a reckoned location nor a
/// `WHERE` tells where it stopped (the probe's signal is not read either).
/// From `#start.z`, 27 mm above where the ball meets the plate (the plans go
/// there from `#clear.z`), down to the plate (its face at z = −450, the ball
/// 3 mm) and 20 mm beyond, more than the world's errors (0.015 rad) move the
/// true ball from the nominal: the reaction stops the arm on the trigger.
/// SPEED 2 keeps a reaction's stop well inside the probe's over-travel
/// (spec §3.1).
async fn spoiling_on_the_z_plate(command: &probecal::link::val2::Command) -> (puma_mock::Mock, probecal::link::val2::Link<Spoil<tokio::io::DuplexStream>>, Spoilt) {
    use probecal::link::val2::{LocationName, Target};
    let (mock, mut link, spoilt) = spoiling(command, 1).await;
    link.move_to(Target::Named(LocationName::parse("#start.z").unwrap())).await.unwrap();
    link.speed(2.0).await.unwrap();
    let at = link.where_().await.unwrap();
    let plate_ball_z = -450.0 + 3.0;
    link.guarded_shift(0.0, 0.0, plate_ball_z - at.location[2] - 20.0).await.expect("the pass stops on the plate");
    (mock, link, spoilt)
}

/// `CALIBRATE` whose echo loses a byte before its CR (`CALIBRA.E`: cancelled,
/// never executed; seed 3 at 0.5 % dropped bytes met `CALIBRAE` on the
/// pseudo-terminal) is sent again once `STATUS` says the arm is not
/// calibrated, and the session goes on. Before, the link gave up after that
/// one attempt and the collection ended before its first touch.
#[tokio::test(start_paused = true)]
async fn calibrate_is_sent_again_when_its_echo_is_spoilt() {
    let (mock, mut link, spoilt) = spoiling_line(b"CALIBRA", b'T', 2).await;
    link.enable_power().await.unwrap();
    link.calibrate().await.expect("calibrated after the spoilt echoes");
    assert_eq!(spoilt.load(std::sync::atomic::Ordering::SeqCst), 2, "both echoes were spoilt");
    assert!(mock.with_controller(|c| c.calibrated));
}

/// The seed-5 garbled stop, made deterministic: a `MOVES` the controller
/// refuses (out of reach), right after a `MOVE #clear.z`, whose
/// echo's LF is spoilt twice, so that its refusal is lost twice. `WHERE`
/// shows the arm still at `#clear.z` (its listing, read back), far from the
/// target: the motion did not run, and is sent again until its refusal comes
/// through whole, which the link reports as the controller's. The controller
/// ran no motion. Before, the link knew no start for a motion after a named
/// one and stopped with `MotionUnconfirmed`; and it sent a motion shown not
/// to have run only once more, so a second lost reply stopped it too.
#[tokio::test(start_paused = true)]
async fn a_refused_motion_whose_replies_are_lost_is_settled_by_where_the_arm_was() {
    use probecal::link::val2::{Command, ControllerError, LinkError, Target};
    // 2000 mm from the base: beyond the PUMA's reach (about 900 mm).
    let target = [2000.0, 0.0, 0.0, 0.0, 90.0, 0.0];
    let (mock, mut link, spoilt) = spoiling(&Command::Moves(Target::Trans(target)), 2).await;
    let before = mock.with_controller(|c| c.motions);
    let err = link.moves_to(Target::Trans(target)).await.expect_err("the controller refuses it");
    assert_eq!(spoilt.load(std::sync::atomic::Ordering::SeqCst), 2, "both line ends were spoilt");
    // The mock refuses a straight line out of reach as `*Joint limit*` (the
    // inverse fails along its path); either refusal is the controller's own.
    assert!(matches!(err, LinkError::Controller { error: ControllerError::JointLimit | ControllerError::LocationOutOfRange, .. }), "{err}");
    assert_eq!(mock.with_controller(|c| c.motions), before, "the controller ran no motion");
    assert_eq!(link.stats().motions_resent, 2, "{:?}", link.stats());
}

/// The other side: a `MOVES` that runs, after `MOVE #clear.z`, whose echo's LF
/// is spoilt: `WHERE` shows the arm at its target, the link takes it as done
/// and does not send it again (the controller ran it once).
#[tokio::test(start_paused = true)]
async fn a_motion_that_ran_whose_reply_is_lost_is_not_sent_again() {
    use probecal::link::val2::{Command, Target};
    let (mock, mut link, _) = spoiling(&Command::Where, 0).await;
    let here = link.where_confirmed().await.unwrap().location;
    // 20 mm up from the clear point over the z plate, away from every plate.
    let target = [here[0], here[1], here[2] + 20.0, here[3], here[4], here[5]];
    let (mock2, mut link2, spoilt) = spoiling(&Command::Moves(Target::Trans(target)), 1).await;
    drop((mock, link));
    let before = mock2.with_controller(|c| c.motions);
    link2.moves_to(Target::Trans(target)).await.expect("it ran");
    assert_eq!(spoilt.load(std::sync::atomic::Ordering::SeqCst), 1);
    assert_eq!(mock2.with_controller(|c| c.motions), before + 1, "run once");
    assert_eq!((link2.stats().motions_confirmed_by_where, link2.stats().motions_resent), (1, 0), "{:?}", link2.stats());
}

/// A retract whose reply is lost right after a guarded step and a reading
/// taken once: the guarded step leaves no reckoned location (it stops
/// wherever the trigger came) and a single reading is not a confirmed one,
/// so nothing says where the shift started and the link stops with
/// `MotionUnconfirmed`, unless the reading was proved intact and vouched for
/// (`Controller::vouch`, as `agent::redundancy` does after its check): then
/// `WHERE` shows the arm 7 mm up from it, the shift is taken as done and not
/// sent again. Guarded + single readings on the garbled line of seed 3
/// (`a_touch_read_once_is_never_a_corrupted_reading`) met exactly this.
#[tokio::test(start_paused = true)]
async fn a_shift_after_a_vouched_single_reading_is_settled_by_where() {
    use probecal::link::val2::{Command, LinkError, Target};
    let retract = Command::Moves(Target::Shift([0.0, 0.0, 7.0]));
    for vouched in [false, true] {
        let (mock, mut link, spoilt) = spoiling(&retract, 1).await;
        // A guarded step up from `#clear.z`, away from the plate: it runs to
        // its end without a trigger, and is not reckoned.
        link.guarded_shift(0.0, 0.0, 5.0).await.expect("the guarded step runs");
        let once = link.where_once().await.unwrap().expect("a quiet line offers a single reading");
        if vouched {
            link.vouch_location(once.location);
        }
        let before = mock.with_controller(|c| c.motions);
        let r = link.shift(0.0, 0.0, 7.0).await;
        assert_eq!(spoilt.load(std::sync::atomic::Ordering::SeqCst), 1, "the retract's reply was spoilt");
        assert_eq!(mock.with_controller(|c| c.motions), before + 1, "the retract ran once (vouched: {vouched})");
        if vouched {
            r.expect("settled from the vouched location");
            assert_eq!((link.stats().motions_confirmed_by_where, link.stats().motions_resent), (1, 0), "{:?}", link.stats());
        } else {
            assert!(matches!(r, Err(LinkError::MotionUnconfirmed { .. })), "{r:?}");
        }
    }
}

/// A guarded step whose start nothing tells (a guarded stop on the plate,
/// then a back-off, neither reckoned nor read) and whose echo's LF is
/// spoilt: `WHERE` cannot place the arm on the step's line. Toward the
/// plate, the probe is then on, the state the reaction waited for: the step
/// is over, taken as done and not sent again (it ran once). Away from the
/// plate in the air the probe stays off: the step may not have run, or may
/// have run to its end, and the link stops with `MotionUnconfirmed` as
/// before. The guarded cycle on the 0.5 % dropping line of seed 1
/// (`STRATEGY=guarded scripts/fault-campaign.sh`) stopped on the first
/// case at its eighth touch.
#[tokio::test(start_paused = true)]
async fn a_guarded_step_of_unknown_start_is_settled_by_its_signal() {
    use probecal::link::val2::{Command, LinkError, Target};
    for toward_plate in [true, false] {
        let dz = if toward_plate { -4.0 } else { 4.0 };
        let (mock, mut link, spoilt) = spoiling_on_the_z_plate(&Command::Moves(Target::Shift([0.0, 0.0, dz]))).await;
        assert!(link.probe_triggered().await.unwrap(), "the first pass ended on the plate");
        link.shift(0.0, 0.0, if toward_plate { 2.0 } else { 10.0 }).await.expect("the back-off runs");
        assert!(!link.probe_triggered().await.unwrap(), "backed off the plate");
        let before = mock.with_controller(|c| c.motions);
        let r = link.guarded_shift(0.0, 0.0, dz).await;
        assert_eq!(spoilt.load(std::sync::atomic::Ordering::SeqCst), 1, "the step's echo was spoilt");
        assert_eq!(mock.with_controller(|c| c.motions), before + 1, "the step ran once (toward the plate: {toward_plate})");
        if toward_plate {
            r.expect("settled by the signal");
            assert!(link.probe_triggered().await.unwrap(), "stopped on the plate");
            assert_eq!((link.stats().motions_confirmed_by_where, link.stats().motions_resent), (1, 0), "{:?}", link.stats());
        } else {
            assert!(matches!(r, Err(LinkError::MotionUnconfirmed { .. })), "{r:?}");
        }
    }
}

/// A guarded release (`DO REACTI -1001`, a step away from the plate) from a
/// guarded stop, its start neither reckoned nor read, whose echo's LF is
/// spoilt, and too short to let the probe go: the probe is still on, and
/// nothing tells whether the step ran. Either way the arm is still pressed
/// between the step's start and its end, as after a release that ran to its
/// end without the release, which the caller meets by going on away from
/// the plate: it is taken as over and not sent again (it ran once), and the
/// next release lets go. The guarded cycle on the 1 % dropping line of
/// seed 9 (`STRATEGY=guarded scripts/fault-campaign.sh`) stopped with
/// `MotionUnconfirmed` on such a release at its fourteenth touch.
#[tokio::test(start_paused = true)]
async fn a_release_of_unknown_start_with_the_probe_still_on_is_taken_as_over() {
    use probecal::link::val2::{Command, Target};
    let (mock, mut link, spoilt) = spoiling_on_the_z_plate(&Command::Moves(Target::Shift([0.0, 0.0, 0.01]))).await;
    assert!(link.probe_triggered().await.unwrap(), "the pass ended on the plate");
    let before = mock.with_controller(|c| c.motions);
    // 10 µm: less than the stop at SPEED 2 pressed the probe past its edge.
    link.guarded_shift_until(0.0, 0.0, 0.01, -1001).await.expect("taken as a release that ended pressed");
    assert_eq!(spoilt.load(std::sync::atomic::Ordering::SeqCst), 1, "the release's echo was spoilt");
    assert_eq!(mock.with_controller(|c| c.motions), before + 1, "the release ran once");
    assert_eq!((link.stats().motions_confirmed_by_where, link.stats().motions_resent), (1, 0), "{:?}", link.stats());
    assert!(link.probe_triggered().await.unwrap(), "still pressed");
    link.guarded_shift_until(0.0, 0.0, 3.0, -1001).await.expect("the next release runs");
    assert!(!link.probe_triggered().await.unwrap(), "released");
}

/// A back-off from a guarded stop on the plate (an ordinary shift, its start
/// neither reckoned nor read) whose echo's LF is spoilt. With the probe read
/// on before it (as the guarded cycle reads it after every pass) and off
/// after it, the arm moved: the back-off ran, is taken as done and not sent
/// again. Without that reading nothing tells, and the link stops with
/// `MotionUnconfirmed` as before. The guarded cycle on the 0.5 % dropping
/// line of seed 3 (`STRATEGY=guarded scripts/fault-campaign.sh`) stopped on
/// the first case at its twentieth touch.
#[tokio::test(start_paused = true)]
async fn a_back_off_of_unknown_start_is_settled_by_the_probe_going_off() {
    use probecal::link::val2::{Command, LinkError, Target};
    for read_before in [true, false] {
        let (mock, mut link, spoilt) = spoiling_on_the_z_plate(&Command::Moves(Target::Shift([0.0, 0.0, 3.0]))).await;
        if read_before {
            assert!(link.probe_triggered().await.unwrap(), "the pass ended on the plate");
        }
        let before = mock.with_controller(|c| c.motions);
        let r = link.shift(0.0, 0.0, 3.0).await;
        assert_eq!(spoilt.load(std::sync::atomic::Ordering::SeqCst), 1, "the back-off's echo was spoilt");
        assert_eq!(mock.with_controller(|c| c.motions), before + 1, "the back-off ran once (read before: {read_before})");
        if read_before {
            r.expect("settled by the probe going off");
            assert!(!link.probe_triggered().await.unwrap(), "backed off the plate");
            assert_eq!((link.stats().motions_confirmed_by_where, link.stats().motions_resent), (1, 0), "{:?}", link.stats());
        } else {
            assert!(matches!(r, Err(LinkError::MotionUnconfirmed { .. })), "{r:?}");
        }
    }
}

/// The 0.5 % drop run in wall time, the mock at time scale 0 (it waits for
/// nothing, so the wall time is the link's own waiting plus computing): under
/// 60 s (the issue measured 6–12 minutes before the waits were paced).
#[tokio::test]
async fn half_a_percent_dropped_takes_under_a_minute_at_time_scale_0() {
    let r = campaign_run(LineFaults::Drop(0.005), 5, 0.0).await;
    println!("drop 0.5 %, seed 5, time scale 0: {:.1} s wall, {:?}, {:?}", r.wall.as_secs_f64(), r.ended, r.stats);
    let problems = campaign_problems("Drop(0.005) seed 5, time scale 0", &r);
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    assert!(r.wall < std::time::Duration::from_secs(60), "{:.1} s", r.wall.as_secs_f64());
}
