//! The agent against the mock controller, end to end through the real link code
//! over an in-memory stream, with tokio's paused time so that the simulated
//! duration of a session is a measurement.

use probecal::agent::collect::{CollectReport, Collection, Ended, TouchSink, collect};
use probecal::agent::plan::Plan;
use probecal::agent::reach::NominalReach;
use probecal::kinematics::presets::puma560_probe;
use probecal::link::val2::dialect::ControllerError;
use probecal::link::val2::{Link, LinkConfig, LinkError};
use probecal::touch::Touch;
use puma_mock::{Mock, Scenario};
use std::path::Path;
use std::sync::atomic::AtomicBool;

pub fn repo(path: &str) -> String {
    format!("{}/{path}", env!("CARGO_MANIFEST_DIR"))
}

/// Touches kept in memory, each with the mock's simulated clock when it was
/// recorded.
#[derive(Default)]
pub struct Memory {
    pub touches: Vec<Touch>,
    pub failures: Vec<u64>,
    /// Attempts that failed and were drawn again (their index), apart from
    /// the indices given up.
    pub redraws: Vec<u64>,
    pub clock: Option<Mock>,
    pub at_s: Vec<f64>,
}

impl Memory {
    pub fn timed(mock: &Mock) -> Self {
        Memory { clock: Some(mock.clone()), ..Memory::default() }
    }

    /// Simulated seconds per touch: the median interval between consecutive
    /// touches on the same plane (the locating of each plate and the moves
    /// between plates are not part of the cycle).
    pub fn seconds_per_touch(&self) -> f64 {
        let mut d: Vec<f64> = self.touches.windows(2).zip(self.at_s.windows(2)).filter(|(t, _)| t[0].plane == t[1].plane).map(|(_, a)| a[1] - a[0]).collect();
        d.sort_by(f64::total_cmp);
        d[d.len() / 2]
    }
}

impl TouchSink for Memory {
    fn record(&mut self, touch: &Touch) -> std::io::Result<()> {
        self.touches.push(touch.clone());
        if let Some(m) = &self.clock {
            self.at_s.push(m.clock().as_secs_f64());
        }
        Ok(())
    }
    fn record_failure(&mut self, index: u64, _: &str, _: &str) -> std::io::Result<()> {
        self.failures.push(index);
        Ok(())
    }
    fn record_redraw(&mut self, index: u64, _: &str, _: u32, _: &str) -> std::io::Result<()> {
        self.redraws.push(index);
        Ok(())
    }
}

/// Starts the mock on one end of a duplex stream and a link on the other, with
/// arm power on and the arm calibrated.
pub async fn connect(scenario: &str, seed: u64) -> (Mock, Link<tokio::io::DuplexStream>) {
    connect_with(scenario, seed, |_| {}).await.unwrap()
}

pub fn plan(name: &str, touches_per_plane: u32) -> Plan {
    let mut plan = Plan::load(Path::new(&repo(&format!("scripts/plans/{name}.toml")))).unwrap();
    plan.touches_per_plane = touches_per_plane;
    for p in &mut plan.planes {
        p.touches = p.touches.map(|n| n.min(touches_per_plane));
    }
    plan
}

pub async fn run(plan: &Plan, link: &mut Link<tokio::io::DuplexStream>, sink: &mut Memory) -> CollectReport {
    let reach = NominalReach::new(puma560_probe(), plan.tool, None);
    let stop = AtomicBool::new(false);
    collect(&Collection::new(plan, &reach, &stop), 0, link, sink).await.unwrap()
}

/// Both strategies on the thesis's three planes: every touch recorded, the
/// recorded ball centre within the strategy's edge resolution (plus the print
/// resolution and the probe's 1 µm repeatability) of where the true robot's
/// ball met the true plate, as the mock's own record of the trigger says.
///
/// The recorded location is the controller's nominal model's, millimetres
/// from the truth (the induced errors are the point of the calibration); what
/// the touch says about the true contact is its joints: through the TRUE
/// robot (no servo noise in thesis-small: the true joints are the readings),
/// they put the ball centre at most one bracket of the edge (`res`, the
/// touch's own) back from the nearest true trigger on that plate, plus what
/// rounding each joint to the 0.001° of its print moves the centre (up to
/// 0.0005° a joint, measured by stepping it), plus 1 µm of trigger
/// repeatability: about 0.02 mm for the edge search, against the 0.7 mm a
/// 0.05° joint bound allowed.
#[tokio::test(start_paused = true)]
async fn both_strategies_touch_all_three_planes() {
    for name in ["thesis-three-planes", "edge-search-three-planes"] {
        let (mock, mut link) = connect("mocks/scenarios/thesis-small.toml", 5).await;
        let plan = plan(name, 4);
        let mut sink = Memory::timed(&mock);
        let report = run(&plan, &mut link, &mut sink).await;
        assert_eq!(report.ended, Ended::Complete, "{name}: {report:?}");
        assert_eq!(sink.touches.len(), 12, "{name}: failures {:?}", report.failures);
        println!("{name}: {:.2} simulated s per touch, resolution {:?}", sink.seconds_per_touch(), report.resolutions_mm.iter().cloned().fold(0.0, f64::max));
        let truth = mock.true_touches();
        assert!(truth.len() >= 12, "the mock saw {} triggers", truth.len());
        assert_eq!(mock.with_world(|w| w.repeatability.joint_sigma_deg), 0.0, "thesis-small's true joints are its readings");
        let mut worst: f64 = 0.0;
        for (t, res) in sink.touches.iter().zip(&report.resolutions_mm) {
            // The thesis brackets the edge by one back-off step; the edge search by
            // its resolution, widened by half a step where noise flipped the off point.
            let bound = if name.starts_with("thesis") { plan.motion.probe_step_mm * plan.motion.retract_factor } else { plan.motion.edge_resolution_mm * 1.5 };
            assert!(*res <= bound + 1e-9, "{name}: bracket {res} > {bound}");
            let (centre, rounding) = mock.with_world(|w| {
                let at = |q: [f64; 6]| w.truth.fk(&q.map(f64::to_radians)).translation.vector;
                let centre = at(t.joints_deg);
                let rounding: f64 = (0..6)
                    .map(|k| {
                        let mut q = t.joints_deg;
                        q[k] += 0.0005;
                        (at(q) - centre).norm()
                    })
                    .sum();
                (centre, rounding)
            });
            let (d, nearest) = truth
                .iter()
                .filter(|tt| tt.touch.plane == t.plane)
                .map(|tt| ((nalgebra::Vector3::from(tt.touch.centre) - centre).norm(), tt))
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .unwrap();
            let allowed = res + rounding + 0.001;
            assert!(d <= allowed, "{name}: touch {} puts the true ball centre {:.4} mm from the true trigger at {:?} (allowed {allowed:.4} mm)", t.index, d, nearest.touch.centre);
            worst = worst.max(d);
        }
        println!("{name}: worst true ball centre {worst:.4} mm from its trigger");
    }
}

/// The guarded strategy on the realistic set-up (Table 5.6's errors, the
/// arm's 0.002° joint noise) through the real link and the mock's reaction
/// (trigger latency, braking, spec §3.1): every touch is recorded, and at
/// every recorded `WHERE` the TRUE ball was off the true trigger edge (its
/// last pass a release) by no more than the plan's
/// `reaction.reading_error_mm` (0.01 mm), never pressed past it — the mock's
/// own record of the truth at that reading, whatever
/// the servo's noise did to where the arm thought it was. The edge search's
/// readings on the same worlds lie up to 0.07 mm off the true edge
/// (`cargo bench --bench strategies`), its bisection deciding on positions
/// the noise moves.
#[tokio::test(start_paused = true)]
async fn guarded_readings_lie_within_the_reading_error_of_the_true_trigger_edge() {
    let mut plan = plan("realistic-step-plate", 4);
    plan.strategy = probecal::agent::plan::Strategy::Guarded;
    let (mock, mut link) = connect("mocks/scenarios/realistic.toml", 3).await;
    let mut sink = Memory::timed(&mock);
    let report = run(&plan, &mut link, &mut sink).await;
    assert_eq!(report.ended, Ended::Complete, "{report:?}");
    assert!(sink.touches.len() >= 18, "of 20: failures {:?}", report.failures);
    let error = plan.reaction.reading_error_mm;
    let truth = mock.true_readings();
    for (t, res) in sink.touches.iter().zip(&report.resolutions_mm) {
        assert!(*res <= error, "touch {}: {res} mm", t.index);
        let r = truth.iter().rev().find(|r| r.location == t.location).expect("a recorded location was a WHERE");
        let gap = r.edge_gap_mm.expect("at a surface");
        assert!((0.0..=error).contains(&gap), "touch {} on {}: the true ball was {gap:.4} mm from the trigger edge (past it: negative)", t.index, t.plane);
    }
    println!("guarded: {:.2} simulated s per touch", sink.seconds_per_touch());
}

/// The README's seconds a touch on the controller's clock (the plan bullet:
/// the guarded cycle 3.3 s against the edge search's 4.9 s, the thesis
/// cycle 9.8 s; `cargo bench --bench strategies`, world seeds 1–10, 12
/// touches a plate, gives 3.28, 4.86 and 9.81 median): on one of those worlds
/// (seed 3) with 4 touches a plate, each strategy's median interval between
/// touches on the same plate is within 10 % of the figure quoted, so the
/// guarded cycle is a third faster than the edge search and three times the
/// thesis cycle's pace.
#[tokio::test(start_paused = true)]
async fn each_strategy_takes_the_seconds_a_touch_the_readme_quotes() {
    use probecal::agent::plan::Strategy;
    for (strategy, quoted) in [(Strategy::Thesis, 9.8), (Strategy::EdgeSearch, 4.9), (Strategy::Guarded, 3.3)] {
        let mut plan = plan("realistic-step-plate", 4);
        plan.strategy = strategy;
        let (mock, mut link) = connect("mocks/scenarios/realistic.toml", 3).await;
        let mut sink = Memory::timed(&mock);
        let report = run(&plan, &mut link, &mut sink).await;
        assert_eq!(report.ended, Ended::Complete, "{strategy:?}: {report:?}");
        let s = sink.seconds_per_touch();
        println!("{strategy:?}: {s:.3} simulated s a touch");
        assert!((s - quoted).abs() <= 0.10 * quoted, "{strategy:?}: {s:.3} s a touch, the README quotes {quoted}");
    }
}

/// With single readings on, a touch is read once where the reading check passes it (the
/// location is the controller's forward kinematics of its joints, on a line
/// quiet since the last single reading: `agent::redundancy::Checked`), and
/// the touch log never holds a reading the controller did not print: on a
/// clean line and on lines that drop, garble or delay bytes (rates at which
/// most cycles are quiet, so that single readings are taken and some of them
/// spoilt), every recorded touch's location AND joints are exactly one
/// `WHERE` block the mock printed (its own record). Single readings are
/// counted from that record: a touch whose `WHERE` was not printed twice in a
/// row at the same place was read once.
#[tokio::test(start_paused = true)]
async fn a_touch_read_once_is_never_a_corrupted_reading() {
    let mut plan = plan("realistic-step-plate", 6);
    plan.strategy = probecal::agent::plan::Strategy::Guarded;
    for (what, seed, change) in [
        ("clean line", 3, Box::new(|_: &mut Scenario| {}) as Box<dyn FnOnce(&mut Scenario)>),
        ("dropped bytes", 3, Box::new(|s: &mut Scenario| s.faults.drop_rate = 0.0005)),
        ("garbled bytes", 3, Box::new(|s: &mut Scenario| s.faults.garble_rate = 0.0005)),
        ("garbled bytes", 4, Box::new(|s: &mut Scenario| s.faults.garble_rate = 0.0005)),
        // Late bytes within the dialect's timeouts (§7: 1 s between reply
        // bytes), so that a reply may come after the host has given up on
        // it: stale when the next command's answer is awaited.
        ("delayed bytes", 3, Box::new(|s: &mut Scenario| {
            s.faults.delay_rate = 0.002;
            s.faults.delay_ms = 900.0;
        })),
    ] {
        let (mock, mut link) = connect_with("mocks/scenarios/realistic.toml", seed, change).await.unwrap();
        let mut sink = Memory::default();
        let reach = NominalReach::new(puma560_probe(), plan.tool, None);
        let stop = AtomicBool::new(false);
        let report = collect(&Collection::new(&plan, &reach, &stop).with_single_readings(true), 0, &mut link, &mut sink).await.unwrap();
        assert_eq!(report.ended, Ended::Complete, "{what}: {report:?}");
        assert!(sink.touches.len() >= 27, "{what}: of 30: failures {:?}", report.failures);
        let truth = mock.true_readings();
        let mut single = 0;
        for t in &sink.touches {
            let k = truth.iter().rposition(|r| r.location == t.location && r.joints == t.joints_deg);
            let k = k.unwrap_or_else(|| panic!("{what}, seed {seed}: touch {} holds {:?} / {:?}, which the controller never printed", t.index, t.location, t.joints_deg));
            let twice = k > 0 && truth[k - 1].location == truth[k].location && truth[k - 1].joints == truth[k].joints;
            if !twice {
                single += 1;
            }
        }
        // WHEREs the host read once and then read again confirmed: a single
        // reading refused (spoilt), or offered on a line that had faulted.
        let wheres = truth.len();
        println!("{what}, seed {seed}: {} touches, {single} read once, {wheres} WHERE in all, {:?}", sink.touches.len(), link.stats());
        match what {
            "clean line" => assert_eq!(single, sink.touches.len(), "{what}: on a clean line every touch is read once"),
            "delayed bytes" => assert!(single > 0, "{what}: {single}"),
            _ => {
                assert!(link.stats().faults > 0, "{what}: the line was meant to be faulty");
                assert!(single > 0 && single < sink.touches.len(), "{what}: single readings while the line is quiet, confirmed ones after a fault: {single}");
            }
        }
    }
}

/// What the single reading's check lets through: 2000 readings of a standing
/// arm, each after a short move, through the reading check with single
/// readings on, over a line that garbles or drops one byte in 1000 (a
/// `WHERE` block is 256 bytes: about one in four is hit, and the shift
/// between two readings is short, so most are offered once on a quiet line).
/// Spoilt single readings that parse are met and refused by the check; a
/// reading returned that the mock never printed differs from the last one
/// it printed by a substituted digit that moves the tool point by no more
/// than `ReadingCheck::largest_passing_mm` (seed 7, garbled: one of them, a
/// last digit). This is the residual that keeps single readings off by
/// default: the touch log must never hold such a reading.
#[tokio::test(start_paused = true)]
async fn every_spoilt_single_reading_is_caught_and_read_again() {
    use probecal::agent::controller::Controller;
    use probecal::agent::redundancy::{Checked, ReadingCheck};
    for (what, change) in [
        ("garbled bytes", Box::new(|s: &mut Scenario| s.faults.garble_rate = 0.001) as Box<dyn FnOnce(&mut Scenario)>),
        ("dropped bytes", Box::new(|s: &mut Scenario| s.faults.drop_rate = 0.001)),
    ] {
        let (mock, mut link) = connect_with("mocks/scenarios/realistic.toml", 7, change).await.unwrap();
        let tool = Controller::tool(&mut link).await.unwrap().expect("the mock prints its TOOL");
        let check = ReadingCheck { single_readings: true, ..ReadingCheck::new(puma560_probe()).with_tool(tool) };
        let mut checked = Checked::new(&mut link, Some(check.clone()));
        let mut spoilt_kept = 0;
        for k in 0..2000 {
            let dz = if k % 2 == 0 { 0.5 } else { -0.5 };
            checked.move_straight_by([0.0, 0.0, dz]).await.unwrap();
            let r = checked.readings().await.unwrap();
            let truth = mock.true_readings();
            if !truth.iter().any(|t| t.location == r.location && t.joints == r.joints_deg) {
                spoilt_kept += 1;
                let printed = truth.last().unwrap();
                let fk = |q: &[f64; 6]| (puma560_probe().flange(&q.map(f64::to_radians)) * check.tool).translation.vector;
                let moved_joints = (fk(&r.joints_deg) - fk(&printed.joints)).norm();
                let moved_location = (0..3).map(|i| (r.location[i] - printed.location[i]).powi(2)).sum::<f64>().sqrt();
                let bound = check.largest_passing_mm(&printed.joints);
                println!("{what}: kept {r:?}, printed {:?} / {:?}: moves the point {moved_joints:.4} mm (joints), {moved_location:.4} mm (location), bound {bound:.4}", printed.location, printed.joints);
                assert!(moved_joints.max(moved_location) <= bound, "{what}: a spoilt reading beyond the check's bound was kept");
            }
        }
        println!("{what}: {} kept once, {} refused once and read confirmed, {spoilt_kept} spoilt kept", checked.single, checked.single_refused);
        assert!(spoilt_kept <= 2, "{what}: {spoilt_kept} spoilt readings kept");
        assert!(checked.single > 1000, "{what}: most readings are taken once ({})", checked.single);
        assert!(checked.single_refused > 0, "{what}: spoilt single readings that parsed were met and refused");
    }
}

/// A designed list of locations (thesis §5.4, footnote 5: "off-line
/// planning") is touched where it says, not where the plan's random draw
/// would have. The list is the plan's own draw under another seed, so that
/// its locations are reachable and tens of millimetres from the default ones.
/// Probing moves only along the normal, so across the plate the recorded ball
/// centre is the listed location within the arm's settling (the PUMA's
/// ±0.05 mm repeatability) and the 0.01 mm print resolution: 0.2 mm.
#[tokio::test(start_paused = true)]
async fn a_designed_list_is_touched_where_it_says() {
    use probecal::agent::locations::{Listed, Locations, RandomLocations};
    let plan = plan("edge-search-three-planes", 3);
    let mut other = plan.clone();
    other.seed += 1;
    let designed: Vec<Vec<[f64; 6]>> =
        (0..plan.planes.len()).map(|i| (0..u64::from(plan.touches_on(i))).map(|k| RandomLocations.location(&other, i, plan.first_index(i) + k, 0).unwrap()).collect()).collect();
    let listed = Listed::new(&plan, designed.clone()).unwrap();
    let (_mock, mut link) = connect("mocks/scenarios/thesis-small.toml", 5).await;
    let reach = NominalReach::new(puma560_probe(), plan.tool, None);
    let stop = AtomicBool::new(false);
    let mut sink = Memory::default();
    let report = collect(&Collection::new(&plan, &reach, &stop).with_locations(&listed), 0, &mut link, &mut sink).await.unwrap();
    assert_eq!(report.ended, Ended::Complete, "{report:?}");
    // A listed location the controller refuses is given up, not redrawn: a
    // design has no other location for that touch.
    assert_eq!(sink.touches.len() + sink.failures.len(), 9, "{report:?}");
    assert!(sink.touches.len() >= 7, "failures {:?}", report.failures);
    for (_, _, reason) in &report.failures {
        assert!(reason.contains("refused"), "{reason}");
    }
    for t in &sink.touches {
        let i = plan.planes.iter().position(|p| p.name == t.plane).unwrap();
        let want = designed[i][(t.index - plan.first_index(i)) as usize];
        let drawn = RandomLocations.location(&plan, i, t.index, 0).unwrap();
        let n = plan.planes[i].unit_normal();
        let across: Vec<usize> = (0..3).filter(|&k| n[k].abs() < 0.5).collect();
        for &k in &across {
            assert!((t.location[k] - want[k]).abs() < 0.2, "touch {}: recorded {:?}, listed {want:?}", t.index, t.location);
        }
        let from_drawn = across.iter().map(|&k| (t.location[k] - drawn[k]).abs()).fold(0.0, f64::max);
        assert!(from_drawn > 1.0, "touch {} is where the random draw would have put it", t.index);
    }
}

/// Like [`connect`], with the scenario changed before the mock starts.
pub async fn connect_with(scenario: &str, seed: u64, change: impl FnOnce(&mut Scenario)) -> Result<(Mock, Link<tokio::io::DuplexStream>), String> {
    let mut scenario = Scenario::load(repo(scenario)).unwrap();
    change(&mut scenario);
    let mock = Mock::new(&scenario, seed).unwrap();
    let (host, controller) = tokio::io::duplex(1 << 16);
    let served = mock.clone();
    tokio::spawn(async move { served.serve(controller).await });
    let mut link = Link::connect(host, "duplex", LinkConfig::default()).await.map_err(|e| e.to_string())?;
    link.enable_power().await.map_err(|e| e.to_string())?;
    link.calibrate().await.map_err(|e| e.to_string())?;
    Ok((mock, link))
}

/// Every fault the mock injects, against the edge-search plan (seed 5: a world
/// in which the plan's moves between the taught points clear the plates), with
/// no hang (paused
/// time would report a deadlock as a hang of the test), either a clean
/// recovery with every touch recorded or a clear stop with every touch so far
/// kept, and never a touch recorded twice.
#[tokio::test(start_paused = true)]
async fn every_injected_fault_recovers_or_stops_cleanly() {
    use probecal::agent::controller::Fault;
    use puma_mock::{ProbeFault, scenario::InjectedError};
    let plan = plan("edge-search-three-planes", 3);
    // Byte faults on the line: the link recovers, the collection completes.
    // A clean line first: the delayed bytes must make the session longer
    // (tokio's paused clock advances by every wait) without a fault.
    let mut clean_s = None;
    for (what, change) in [
        ("clean line", Box::new(|_: &mut Scenario| {}) as Box<dyn FnOnce(&mut Scenario)>),
        ("dropped bytes", Box::new(|s: &mut Scenario| s.faults.drop_rate = 0.002)),
        ("garbled bytes", Box::new(|s: &mut Scenario| s.faults.garble_rate = 0.002)),
        ("delayed bytes", Box::new(|s: &mut Scenario| {
            s.faults.delay_rate = 0.01;
            s.faults.delay_ms = 200.0;
        })),
    ] {
        let (_mock, mut link) = match connect_with("mocks/scenarios/thesis-small.toml", 5, change).await {
            Ok(c) => c,
            Err(e) => panic!("{what}: could not even connect: {e}"),
        };
        let mut sink = Memory::default();
        let started = tokio::time::Instant::now();
        let report = run(&plan, &mut link, &mut sink).await;
        let took_s = started.elapsed().as_secs_f64();
        // Every touch is made: a byte fault costs time, never a touch (a
        // run that stopped, or gave touches up, would pass with none).
        assert_eq!(report.ended, Ended::Complete, "{what}: {report:?}");
        assert_eq!(sink.touches.iter().map(|t| t.index).collect::<Vec<_>>(), (0..9).collect::<Vec<u64>>(), "{what}: failures {:?}", report.failures);
        println!("{what}: {took_s:.1} s, {:?}", link.stats());
        match what {
            "clean line" => {
                assert_eq!(link.stats().faults, 0, "{what}: {:?}", link.stats());
                clean_s = Some(took_s);
            }
            // 1 % of the controller's bytes 200 ms late: paced waits ride
            // through them, and the session is longer for them.
            "delayed bytes" => assert!(took_s > clean_s.unwrap() + 1.0, "{what}: {took_s:.1} s against the clean line's {clean_s:?}"),
            _ => assert!(link.stats().faults > 0, "{what}: the line was meant to be faulty: {:?}", link.stats()),
        }
        assert_eq!(sink.touches, report.touches, "{what}: the sink has exactly the report's touches");
        let mut idx: Vec<u64> = sink.touches.iter().map(|t| t.index).collect();
        idx.dedup();
        assert_eq!(idx.len(), sink.touches.len(), "{what}: a touch recorded twice");
    }
    // A plate that is not there: its touches fail, the others are made.
    let (_m, mut link) = connect_with("mocks/scenarios/thesis-small.toml", 5, |s| s.faults.no_plate = vec!["y".into()]).await.unwrap();
    let mut sink = Memory::default();
    let report = run(&plan, &mut link, &mut sink).await;
    assert_eq!(report.ended, Ended::Complete, "{report:?}");
    assert_eq!(sink.touches.len(), 6);
    assert_eq!(sink.failures, vec![3, 4, 5], "the y plate's indices are given up");
    // Faults after which nothing may move: the collection stops, keeps what it has.
    let cases: Vec<(&str, Box<dyn FnOnce(&mut Scenario)>, fn(&Fault) -> bool)> = vec![
        ("probe stuck on", Box::new(|s: &mut Scenario| s.faults.probe = ProbeFault::StuckOn), |f| matches!(f, Fault::Controller(w) if w.to_string().contains("stuck on") || w.to_string().contains("triggered"))),
        // A probe that never triggers is not a stop: every touch fails "no
        // contact" with the probe undamaged (`arm::a_probe_that_never_triggers_is_not_driven_into_the_plate`).
        // The controller's own error line is kept whole as the fault's source.
        ("power lost mid-move", Box::new(|s: &mut Scenario| s.faults.power_loss_at_motion = Some(40)), |f| {
            matches!(f, Fault::PowerOff(_)) && matches!(from_link(f).and_then(LinkError::controller_error), Some(ControllerError::PowerFailure | ControllerError::ArmPowerOff))
        }),
        ("dead line", Box::new(|s: &mut Scenario| s.faults.dead_after_bytes = Some(6000)), |f| matches!(f, Fault::Line(_)) && from_link(f).is_some()),
        ("collision reply", Box::new(|s: &mut Scenario| s.faults.error_replies = vec![InjectedError { command: 60, text: "Collision".into() }]), |f| matches!(f, Fault::Controller(_) | Fault::Line(_))),
    ];
    for (what, change, expected) in cases {
        let (mock, mut link) = connect_with("mocks/scenarios/thesis-small.toml", 5, change).await.unwrap();
        let mut sink = Memory::default();
        let report = run(&plan, &mut link, &mut sink).await;
        let Ended::Fault(f) = &report.ended else { panic!("{what}: expected a stop, got {report:?}") };
        assert!(expected(f), "{what}: {f:?}");
        assert_eq!(sink.touches, report.touches, "{what}: every touch made is recorded");
        println!("{what}: stopped after {} touches at simulated {:.1} s: {f}", sink.touches.len(), mock.clock().as_secs_f64());
    }
}

/// A stream that counts the bytes written to it: how many bytes the host sent
/// the controller, which is what the mock's `dead_after_bytes` cuts after.
struct Counted<S> {
    inner: S,
    sent: std::sync::Arc<std::sync::atomic::AtomicU64>,
}

impl<S: tokio::io::AsyncRead + Unpin> tokio::io::AsyncRead for Counted<S> {
    fn poll_read(mut self: std::pin::Pin<&mut Self>, cx: &mut std::task::Context<'_>, buf: &mut tokio::io::ReadBuf<'_>) -> std::task::Poll<std::io::Result<()>> {
        std::pin::Pin::new(&mut self.inner).poll_read(cx, buf)
    }
}

impl<S: tokio::io::AsyncWrite + Unpin> tokio::io::AsyncWrite for Counted<S> {
    fn poll_write(mut self: std::pin::Pin<&mut Self>, cx: &mut std::task::Context<'_>, buf: &[u8]) -> std::task::Poll<std::io::Result<usize>> {
        let r = std::pin::Pin::new(&mut self.inner).poll_write(cx, buf);
        if let std::task::Poll::Ready(Ok(n)) = &r {
            self.sent.fetch_add(*n as u64, std::sync::atomic::Ordering::SeqCst);
        }
        r
    }
    fn poll_flush(mut self: std::pin::Pin<&mut Self>, cx: &mut std::task::Context<'_>) -> std::task::Poll<std::io::Result<()>> {
        std::pin::Pin::new(&mut self.inner).poll_flush(cx)
    }
    fn poll_shutdown(mut self: std::pin::Pin<&mut Self>, cx: &mut std::task::Context<'_>) -> std::task::Poll<std::io::Result<()>> {
        std::pin::Pin::new(&mut self.inner).poll_shutdown(cx)
    }
}

/// Kill and resume at random points: a session cut off after a random number
/// of bytes (the process dying mid-command), with a torn line at the end of its
/// log, then resumed on the same controller, gives every touch index of the
/// plan exactly once, at the locations the uninterrupted session touched.
/// The cuts are drawn one in each quarter of the bytes the uninterrupted
/// session sent (counted on its stream), so that cuts after one and after
/// several touches are among them (asserted: a cut before the first touch
/// only shows that an empty log resumes), and every touch the cut session
/// made is in its log when it resumes.
#[tokio::test(start_paused = true)]
async fn kill_and_resume_loses_and_repeats_nothing() {
    use probecal::agent::collect::collect;
    use probecal::touch::log::{Source, TouchLogWriter, read_log};
    use rand::{Rng, SeedableRng};
    use std::io::Write;
    let plan = plan("edge-search-three-planes", 3);
    let reach = NominalReach::new(puma_probe(), plan.tool, None);
    let stop = AtomicBool::new(false);
    // The uninterrupted session, its bytes to the controller counted.
    let scenario = Scenario::load(repo("mocks/scenarios/thesis-small.toml")).unwrap();
    let mock = Mock::new(&scenario, 5).unwrap();
    let (host, controller) = tokio::io::duplex(1 << 16);
    let served = mock.clone();
    tokio::spawn(async move { served.serve(controller).await });
    let sent = std::sync::Arc::new(std::sync::atomic::AtomicU64::new(0));
    let mut link = Link::connect(Counted { inner: host, sent: sent.clone() }, "duplex", LinkConfig::default()).await.unwrap();
    link.enable_power().await.unwrap();
    link.calibrate().await.unwrap();
    let mut whole = Memory::default();
    let run = Collection::new(&plan, &reach, &stop);
    let full = collect(&run, 0, &mut link, &mut whole).await.unwrap();
    assert_eq!(full.ended, Ended::Complete);
    let total = sent.load(std::sync::atomic::Ordering::SeqCst);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2024);
    let mut made_before_cut = Vec::new();
    for trial in 0..4u64 {
        let quarter = total / 4;
        let cut = (trial * quarter + rng.random_range(0..quarter)).max(500);
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("touches.jsonl");
        let header = probecal::cli::collect::header(&plan, Source::Unrecorded);
        let mut log = TouchLogWriter::create(&path, &header).unwrap();
        // The same controller for both sessions: the arm is where the first left it.
        let (mock, mut link) = connect_with("mocks/scenarios/thesis-small.toml", 5, |s| s.faults.dead_after_bytes = Some(cut)).await.unwrap();
        let first = collect(&run, 0, &mut link, &mut log).await.unwrap();
        assert!(first.ended != Ended::Complete, "trial {trial}: a cut after {cut} of {total} bytes must stop the session");
        drop(log);
        // A kill in the middle of writing the next line.
        std::fs::OpenOptions::new().append(true).open(&path).unwrap().write_all(br#"{"kind":"touch","index":"#).unwrap();
        let (host, controller) = tokio::io::duplex(1 << 16);
        let served = mock.with_line_faults(Default::default());
        tokio::spawn(async move { served.serve(controller).await });
        let mut link = Link::connect(host, "duplex", LinkConfig::default()).await.unwrap();
        let (mut log, before) = TouchLogWriter::append::<probecal::agent::Plan>(&path).unwrap();
        assert_eq!(before.touches, first.touches, "trial {trial}: every touch the cut session made is in its log");
        let next = before.next_index();
        assert_eq!(next, first.next_index.max(before.touches.iter().map(|t| t.index + 1).max().unwrap_or(0)), "trial {trial}");
        let second = collect(&run, next, &mut link, &mut log).await.unwrap();
        assert_eq!(second.ended, Ended::Complete, "trial {trial} (cut after {cut} bytes, resumed at {next}): {second:?}");
        let after = read_log::<probecal::agent::Plan>(&path).unwrap();
        let indices: Vec<u64> = after.touches.iter().map(|t| t.index).chain(after.failures.iter().map(|f| f.index)).collect();
        let mut sorted = indices.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..plan.total_touches()).collect::<Vec<_>>(), "trial {trial}: every index exactly once");
        for t in &after.touches {
            let w = whole.touches.iter().find(|w| w.index == t.index).unwrap();
            let normal = plan.planes.iter().find(|p| p.name == t.plane).unwrap().unit_normal();
            for k in 0..3 {
                // Across the plate the locations are the same random draws; along
                // the normal they differ by what locating the plate again found.
                if normal[k].abs() < 0.5 {
                    assert!((t.location[k] - w.location[k]).abs() < 0.05, "trial {trial}, touch {}: {:?} vs {:?}", t.index, t.location, w.location);
                }
            }
        }
        println!("trial {trial}: cut after {cut} of {total} bytes, {} touches before, resumed at {next}", before.touches.len());
        made_before_cut.push(before.touches.len());
    }
    let total_touches = plan.total_touches() as usize;
    assert!(made_before_cut.iter().any(|&n| n >= 1 && n < total_touches), "no cut fell after a touch and before the end: {made_before_cut:?}");
    assert!(made_before_cut.iter().filter(|&&n| n >= 1).count() >= 2, "fewer than two cuts after a touch: {made_before_cut:?}");
}

/// The link's error a fault came from, if it came from the link.
fn from_link(f: &probecal::agent::controller::Fault) -> Option<&LinkError> {
    std::error::Error::source(f).and_then(|e| e.downcast_ref::<LinkError>())
}

fn puma_probe() -> probecal::kinematics::Robot {
    puma560_probe()
}

/// The joints the agent reckons between readings (`reach::Reckoned`: the last
/// reading, then each accepted motion followed with the nominal inverse as
/// the controller makes it) are where the controller has the arm: a whole
/// collection of the edge-search plan, every reading compared with the
/// reckoning just before it. The reach check before each approach starts from
/// the reckoning, so an error in it would let the controller refuse what the
/// check passed, or redraw what it would take; the check's margin is 1°.
#[tokio::test(start_paused = true)]
async fn reckoned_joints_are_where_the_controller_has_the_arm() {
    use probecal::agent::controller::{Controller, Fault, Layer, Readings};
    use probecal::agent::reach::Reckoned;
    use std::cell::Cell;
    /// Compares each reading with the reckoning below it.
    struct Watch<'a, 'b, C> {
        inner: &'a mut Reckoned<'b, C>,
        compared: Cell<u32>,
        worst_deg: Cell<f64>,
    }
    impl<'b, C: Controller> Layer for Watch<'_, 'b, C> {
        type Behind = Reckoned<'b, C>;
        fn behind(&mut self) -> &mut Reckoned<'b, C> {
            self.inner
        }
        async fn readings(&mut self) -> Result<Readings, Fault> {
            let before = Controller::joints_reckoned(self.inner);
            let r = Controller::readings(self.inner).await?;
            if let Some(q) = before {
                let d = q.iter().zip(r.joints_deg).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
                self.compared.set(self.compared.get() + 1);
                self.worst_deg.set(self.worst_deg.get().max(d));
            }
            Ok(r)
        }
    }
    let plan = plan("edge-search-three-planes", 4);
    let reach = NominalReach::new(puma_probe(), plan.tool, None);
    let (_mock, mut link) = connect_with("mocks/scenarios/thesis-small.toml", 5, |_| {}).await.unwrap();
    let robot = probecal::agent::cycle::Reachability::sweep_check(&reach, &plan).unwrap().robot;
    let mut reckoned = Reckoned::new(&mut link, Some(robot));
    let mut watch = Watch { inner: &mut reckoned, compared: Cell::new(0), worst_deg: Cell::new(0.0) };
    let stop = AtomicBool::new(false);
    let mut sink = Memory::default();
    let report = collect(&Collection::new(&plan, &reach, &stop), 0, &mut watch, &mut sink).await.unwrap();
    assert_eq!(report.ended, Ended::Complete, "{report:?}");
    let (compared, worst) = (watch.compared.get(), watch.worst_deg.get());
    eprintln!("{compared} readings compared with the reckoning, worst joint difference {worst:.4}°");
    assert!(compared >= 12, "only {compared} readings followed a reckoning");
    // Measured: 19 readings, worst 0.0005° — the reading's print resolution
    // (0.001°, `../shared/reference/val2.md`) and the servo's noise; held to
    // a hundredth of the check's 1° margin.
    assert!(worst <= 0.01, "the reckoning is {worst}° from a reading");
}
