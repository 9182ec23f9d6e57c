//! The link against the real mock controller (`puma-mock`), over tokio duplex
//! under paused time and over a pseudo-terminal opened as a serial port: the
//! thesis's probe cycle (step toward the plate until the probe triggers, step
//! back until it releases, read WHERE, retract), clean and with every fault the
//! faulty scenario injects.

use probecal::link::capture::{CaptureFile, CaptureHeader, Capturing, Direction};
use probecal::link::val2::dialect::{ControllerError, LocationName, Target};
use probecal::agent::Readings;
use probecal::link::Transport;
use probecal::link::val2::{Link, LinkConfig, LinkError};
use puma_mock::{Mock, Scenario};

fn scenario(name: &str) -> Scenario {
    Scenario::load(format!("{}/mocks/scenarios/{name}.toml", env!("CARGO_MANIFEST_DIR"))).unwrap()
}

/// Counts the motion calls the test makes, to compare with what went on the wire.
struct Agent<S> {
    link: Link<S>,
    motions: u64,
    /// When given, every touch read is checked against what the mock printed.
    mock: Option<Mock>,
}

impl<S: Transport> Agent<S> {
    async fn shift(&mut self, dz: f64) -> Result<(), LinkError> {
        self.step(0.0, 0.0, dz).await
    }

    async fn step(&mut self, dx: f64, dy: f64, dz: f64) -> Result<(), LinkError> {
        self.motions += 1;
        self.link.shift(dx, dy, dz).await
    }

    async fn move_to(&mut self, t: Target) -> Result<(), LinkError> {
        self.motions += 1;
        self.link.move_to(t).await
    }

    /// One touch of the plate below, Appendix 5's way, with 1 mm steps down and
    /// 0.1 mm steps back; the touch is read where the probe releases.
    async fn touch(&mut self) -> Result<Readings, LinkError> {
        let mut steps = 0;
        while !self.link.probe_triggered().await? {
            self.shift(-1.0).await?;
            steps += 1;
            assert!(steps < 80, "no trigger in 80 mm");
        }
        while self.link.probe_triggered().await? {
            self.shift(0.1).await?;
            steps += 1;
            assert!(steps < 200, "the probe does not release");
        }
        let w = self.link.where_confirmed().await?;
        if let Some(mock) = &self.mock {
            // The joints the host read are the ones the controller printed
            // (0.001° resolution), faults on the line or not.
            let printed = mock_reading_deg(mock);
            for i in 0..6 {
                assert!((w.joints_deg[i] - printed[i]).abs() <= 0.0005 + 1e-9, "J{}: read {} but the controller printed {}", i + 1, w.joints_deg[i], printed[i]);
            }
        }
        self.shift(20.0).await?;
        Ok(w)
    }
}

/// Motion lines the controller executed, read from the host side of a
/// capture: at each CR the controller runs what came after the last Ctrl-U
/// (spec §1), so a line cancelled by Ctrl-U does not count.
fn executed_motions(path: &std::path::Path) -> u64 {
    let c = CaptureFile::load(path).unwrap();
    assert_eq!(c.damage, None);
    let host = c.stream(Direction::Host);
    let mut lines: Vec<&[u8]> = host.split(|b| *b == b'\r').collect();
    // What follows the last CR was never executed.
    lines.pop();
    lines.iter().map(|l| l.rsplit(|b| *b == 0x15).next().unwrap_or(&[])).filter(|l| l.starts_with(b"DO MOVE")).count() as u64
}

fn mock_reading_deg(mock: &Mock) -> [f64; 6] {
    mock.with_world(|w| w.reading()).map(f64::to_degrees)
}

#[tokio::test(start_paused = true)]
async fn the_probe_cycle_runs_against_the_mock_over_duplex() {
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("mock.capture");
    // The z plate only: the joint-interpolated swing down from READY would
    // sweep the stylus through the x plate (the mock damages the probe, as it
    // should), and this test is about the link, not path planning.
    let mut sc = scenario("thesis-small");
    sc.world.planes.retain(|p| p.name == "z");
    let mock = Mock::new(&sc, 1).unwrap();
    let (host, ctl) = tokio::io::duplex(4096);
    let server = {
        let mock = mock.clone();
        tokio::spawn(async move { mock.serve(ctl).await })
    };
    let io = Capturing::create(host, &cap, &CaptureHeader::new("duplex", None)).unwrap();
    let mut agent = Agent { link: Link::connect(io, "duplex", LinkConfig::default()).await.unwrap(), motions: 0, mock: Some(mock.clone()) };
    // thesis-small starts with power off and the arm uncalibrated.
    let refused = agent.move_to(Target::Trans([-350.0, 0.0, -420.0, 0.0, 90.0, 0.0])).await.unwrap_err();
    assert_eq!(refused.controller_error(), Some(&ControllerError::ArmPowerOff), "{refused}");
    agent.link.enable_power().await.unwrap();
    agent.link.calibrate().await.unwrap();
    agent.link.speed(50.0).await.unwrap();
    let status = agent.link.status().await.unwrap();
    assert!(status.power && status.calibrated && status.speed == 50.0, "{status:?}");
    agent.move_to(Target::Named(LocationName::Transformation("start.z".into()))).await.unwrap();
    for k in 0..3 {
        if k > 0 {
            // Straight across to the next spot, away from J3's −45° limit
            // (start.z has J3 ≈ −43°).
            agent.step(-20.0, 15.0, 0.0).await.unwrap();
        }
        let w = agent.touch().await.unwrap();
        let truth = mock.true_touches().last().cloned().expect("the mock saw a trigger");
        // The nominal location of the release point is within the induced
        // errors (±0.15 mm, ±0.015 rad over the arm) of the true trigger's ball
        // centre, and 0.1 mm steps from it: a few mm at most, column by column.
        for i in 0..3 {
            assert!((w.location[i] - truth.touch.centre[i]).abs() < 10.0, "axis {i}: WHERE {:?} vs true centre {:?}", w.location, truth.touch.centre);
        }
    }
    assert!(mock.true_touches().len() >= 3);
    let stats = agent.link.stats();
    assert_eq!(stats.faults, 0, "{stats:?}");
    let agent_motions = agent.motions;
    drop(agent);
    server.await.unwrap().unwrap();
    // Every motion call went out once (the refused one included), none twice.
    let executed = executed_motions(&cap);
    assert_eq!(executed, agent_motions + stats.motions_resent);
    assert_eq!(stats.motions_resent, 0);
    // The mock counts the motions it started; the refused one never started.
    assert_eq!(mock.with_controller(|c| c.motions), executed - 1);
}

#[tokio::test(start_paused = true)]
async fn the_probe_cycle_survives_every_fault_of_the_faulty_scenario_without_a_motion_sent_twice() {
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("faulty.capture");
    let sc = scenario("faulty");
    let mock = Mock::new(&sc, sc.seed).unwrap();
    let (host, ctl) = tokio::io::duplex(4096);
    let server = {
        let mock = mock.clone();
        tokio::spawn(async move { mock.serve(ctl).await })
    };
    let io = Capturing::create(host, &cap, &CaptureHeader::new("duplex", None)).unwrap();
    let mut agent = Agent { link: Link::connect(io, "duplex", LinkConfig::default()).await.unwrap(), motions: 0, mock: Some(mock.clone()) };
    let mut controller_errors = Vec::new();
    let mut unconfirmed = 0;
    let mut touches = 0;
    let mut rounds = 0;
    // An agent's outer loop, reduced: get the arm ready, touch, and after any
    // error that leaves the arm somewhere unknown, ask where it is and go on.
    while touches < 6 {
        rounds += 1;
        assert!(rounds < 40, "no progress: {controller_errors:?}");
        let r: Result<(), LinkError> = async {
            let st = agent.link.status().await?;
            if !st.power {
                agent.link.enable_power().await?;
            }
            if !st.calibrated {
                agent.link.calibrate().await?;
            }
            if touches == 0 && rounds == 1 {
                agent.link.speed(50.0).await?;
                agent.move_to(Target::Named(LocationName::Transformation("start.z".into()))).await?;
            }
            agent.touch().await?;
            touches += 1;
            Ok(())
        }
        .await;
        match r {
            Ok(()) => {}
            Err(LinkError::Controller { error, .. }) => controller_errors.push(error),
            Err(LinkError::MotionUnconfirmed { .. }) => unconfirmed += 1,
            Err(e) => panic!("the link failed where it should have recovered: {e}"),
        }
    }
    let stats = agent.link.stats();
    let agent_motions = agent.motions;
    drop(agent);
    server.await.unwrap().unwrap();
    // The faults happened, so recovery was exercised …
    assert!(stats.faults > 0, "{stats:?}");
    assert!(controller_errors.contains(&ControllerError::PowerFailure), "{controller_errors:?}");
    assert!(controller_errors.contains(&ControllerError::Collision), "{controller_errors:?}");
    // … and no motion went out more often than the agent asked, except those
    // WHERE showed had not run.
    let executed = executed_motions(&cap);
    assert_eq!(executed, agent_motions + stats.motions_resent, "{stats:?}, {unconfirmed} unconfirmed");
    assert!(mock.with_controller(|c| c.motions) <= executed);
}

#[tokio::test]
async fn the_link_drives_the_mock_through_a_pseudo_terminal_opened_as_a_serial_port() {
    let mut sc = scenario("thesis-small");
    sc.world.planes.retain(|p| p.name == "z");
    let mock = Mock::new(&sc, 3).unwrap();
    // Simulated time is not waited for: the pty's own pace is the test's.
    let (path, server) = puma_mock::spawn_pty(mock.clone(), puma_mock::ServeOptions { time_scale: 0.0 }).unwrap();
    let settings = probecal::link::SerialSettings::new(path.to_string_lossy());
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("pty.capture");
    let link = probecal::link::val2::open(&settings, LinkConfig::default(), Some(&cap)).await.unwrap();
    let mut agent = Agent { link, motions: 0, mock: Some(mock.clone()) };
    agent.link.enable_power().await.unwrap();
    agent.link.calibrate().await.unwrap();
    agent.move_to(Target::Named(LocationName::Transformation("start.z".into()))).await.unwrap();
    let w = agent.touch().await.unwrap();
    assert!(w.location[2] < -400.0, "{w:?}");
    assert_eq!(agent.link.stats().faults, 0);
    // A second client cannot open the port while we hold it.
    let second = settings.open();
    assert!(second.is_err(), "exclusive access was not enforced");
    assert!(second.unwrap_err().to_string().contains(&settings.path));
    drop(agent);
    server.abort();
    // The capture names the port and its settings, and holds the session.
    let c = CaptureFile::load(&cap).unwrap();
    assert_eq!(c.header.serial.as_ref(), Some(&settings));
    assert_eq!(executed_motions(&cap), 1 + c.stream(Direction::Host).windows(5).filter(|w| *w == b"SHIFT").count() as u64);
}

/// The replay bound: a capture of a 100-touch simulated session replays
/// to the same touches in under a second of wall time.
#[tokio::test(start_paused = true)]
async fn a_captured_100_touch_session_replays_identically_in_under_a_second() {
    use probecal::link::replay::{Pace, Replay};
    let dir = tempfile::tempdir().unwrap();
    let cap = dir.path().join("hundred.capture");
    let mut sc = scenario("thesis-small");
    sc.world.planes.retain(|p| p.name == "z");
    let mock = Mock::new(&sc, 5).unwrap();
    let (host, ctl) = tokio::io::duplex(4096);
    let server = {
        let mock = mock.clone();
        tokio::spawn(async move { mock.serve(ctl).await })
    };

    /// The session: the same calls live and in replay.
    async fn hundred<S: Transport>(agent: &mut Agent<S>) -> Vec<Readings> {
        agent.link.enable_power().await.unwrap();
        agent.link.calibrate().await.unwrap();
        agent.link.speed(50.0).await.unwrap();
        agent.move_to(Target::Named(LocationName::Transformation("start.z".into()))).await.unwrap();
        let mut touches = Vec::new();
        for k in 0..100 {
            // A small square walk, away from J3's limit, so the spots differ.
            let d = [(-2.0, 0.0), (0.0, 2.0), (2.0, 0.0), (0.0, -2.0)][k % 4];
            agent.step(d.0, d.1, 0.0).await.unwrap();
            touches.push(agent.touch().await.unwrap());
        }
        touches
    }

    let io = Capturing::create(host, &cap, &CaptureHeader::new("duplex", None)).unwrap();
    let mut agent = Agent { link: Link::connect(io, "duplex", LinkConfig::default()).await.unwrap(), motions: 0, mock: None };
    let live = hundred(&mut agent).await;
    drop(agent);
    server.await.unwrap().unwrap();
    assert!(mock.true_touches().len() >= 100);

    let capture = CaptureFile::load(&cap).unwrap();
    let wall = std::time::Instant::now();
    let (replay, handle) = Replay::new(&capture, Pace::AsFastAsPossible);
    let mut agent = Agent { link: Link::connect(replay, "replay", LinkConfig::default()).await.unwrap(), motions: 0, mock: None };
    let replayed = hundred(&mut agent).await;
    let took = wall.elapsed();
    assert_eq!(replayed, live);
    assert!(handle.finished() && handle.divergence().is_none());
    assert!(took < std::time::Duration::from_secs(1), "replay took {took:?}");
}
