//! Tests of the mock controller over its byte streams: golden transcripts
//! (`protocols/val2/transcripts/`), a property test that no byte sequence makes
//! it panic or fall silent, physics checks against the TRUE world, the timing of
//! the thesis's probe cycle, every injected fault, and real pseudo-terminals
//! (opened with tokio-serial) and the binary.

use nalgebra::Vector3;
use probecal::kinematics::presets::PUMA560_LINKS;
use probecal::kinematics::val2::Location;
use probecal::kinematics::{JointLimits, Robot, inverse_nearest};
use probecal::link::val2::dialect::{Reply, Status};
use puma_mock::{Mock, ProbeFault, Scenario, ServeOptions};
use std::path::{Path, PathBuf};
use std::time::Duration;
use tokio::io::{AsyncRead, AsyncReadExt, AsyncWrite, AsyncWriteExt};

fn scenario(name: &str) -> Scenario {
    Scenario::load(Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(format!("{name}.toml"))).unwrap()
}

/// A scenario with the arm powered and calibrated, ready to move.
fn ready(name: &str) -> Scenario {
    let mut s = scenario(name);
    s.controller.power = true;
    s.controller.calibrated = true;
    s
}

/// A minimal host: sends a line, checks its echo, reads the reply to the prompt.
struct Host<S> {
    s: S,
    buf: Vec<u8>,
}

/// How long a host waits on the (simulated, under paused time) clock before it
/// calls the line dead: longer than any motion of these tests.
const PATIENCE: Duration = Duration::from_secs(300);

impl<S: AsyncRead + AsyncWrite + Unpin> Host<S> {
    fn new(s: S) -> Self {
        Host { s, buf: Vec::new() }
    }

    async fn read_more(&mut self) -> Option<()> {
        let mut b = [0u8; 256];
        match tokio::time::timeout(PATIENCE, self.s.read(&mut b)).await {
            Ok(Ok(n)) if n > 0 => {
                self.buf.extend_from_slice(&b[..n]);
                Some(())
            }
            _ => None,
        }
    }

    /// Reads until `n` bytes are buffered; takes them.
    async fn take(&mut self, n: usize) -> Option<Vec<u8>> {
        while self.buf.len() < n {
            self.read_more().await?;
        }
        Some(self.buf.drain(..n).collect())
    }

    /// Reads to the prompt (a `.` at the start of a line); returns the reply
    /// before it (its output lines with their CR LF).
    async fn reply(&mut self) -> Option<String> {
        loop {
            let pos = (0..self.buf.len()).find(|&i| self.buf[i] == b'.' && (i == 0 || self.buf[i - 1] == b'\n'));
            if let Some(i) = pos {
                let r: Vec<u8> = self.buf.drain(..=i).collect();
                return Some(String::from_utf8_lossy(&r[..i]).into_owned());
            }
            self.read_more().await?;
        }
    }

    async fn send(&mut self, bytes: &[u8]) {
        self.s.write_all(bytes).await.unwrap();
        self.s.flush().await.unwrap();
    }

    /// Sends `line` + CR; returns the reply (the echo must be `line` CR LF).
    async fn cmd(&mut self, line: &str) -> String {
        self.send(format!("{line}\r").as_bytes()).await;
        let echo = self.take(line.len() + 2).await.expect("echo");
        assert_eq!(String::from_utf8_lossy(&echo), format!("{line}\r\n"), "echo of {line:?}");
        self.reply().await.unwrap_or_else(|| panic!("no prompt after {line:?}"))
    }

    async fn parsed(&mut self, line: &str) -> Reply {
        let r = self.cmd(line).await;
        Reply::parse(format!("{r}.").as_bytes()).unwrap_or_else(|e| panic!("{line}: {e}: {r:?}"))
    }

    async fn where_(&mut self) -> ([f64; 6], [f64; 6]) {
        match self.parsed("WHERE").await {
            Reply::Where { location, joints } => (location, joints),
            r => panic!("WHERE gave {r:?}"),
        }
    }

    async fn status(&mut self) -> Status {
        match self.parsed("STATUS").await {
            Reply::Status(s) => s,
            r => panic!("STATUS gave {r:?}"),
        }
    }

    async fn signal(&mut self) -> bool {
        match self.parsed("DO TYPE SIG(1001)").await {
            Reply::Signal(on) => on,
            r => panic!("SIG gave {r:?}"),
        }
    }
}

/// A mock served on one end of an in-memory pipe, and a host on the other.
fn connect(scenario: &Scenario, seed: u64) -> (Mock, Host<tokio::io::DuplexStream>) {
    let mock = Mock::new(scenario, seed).unwrap();
    let (a, b) = tokio::io::duplex(1 << 16);
    let m = mock.clone();
    tokio::spawn(async move { m.serve(b).await });
    (mock, Host::new(a))
}

// ---------------------------------------------------------------------------
// Golden transcripts

/// A transcript: `# comment` lines, a `scenario: NAME seed: N [ready] [joints: J1
/// … J6]` line (`joints:` puts the arm there at power-up, degrees), then
/// exchanges: `> line` (sent with CR; `\xNN` escapes allowed) followed by `< `
/// lines, the expected reply lines, the prompt excluded. Echo is checked as the
/// spec says (the line, CR LF). `GOLDEN_UPDATE=1` rewrites the `<` lines from the
/// mock — only after checking the new output by hand.
///
/// A transcript with the line `source: hand-written` was written from the VAL II
/// facts of `../shared/reference/val2.md`, not from the mock's output: it is the
/// check of the mock against the reference, so `GOLDEN_UPDATE` never rewrites it
/// (it is checked as usual, and a mismatch fails), and its reply lines are
/// compared word by word, since column widths are not part of the dialect (spec
/// §2).
fn transcript_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../protocols/val2/transcripts")
}

fn unescape(s: &str) -> Vec<u8> {
    let b = s.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'\\' && i + 3 < b.len() && b.get(i + 1) == Some(&b'x') {
            if let Ok(v) = u8::from_str_radix(&s[i + 2..i + 4], 16) {
                out.push(v);
                i += 4;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    out
}

/// The marker of a transcript written by hand from the reference page.
const HAND_WRITTEN: &str = "source: hand-written";

fn is_hand_written(text: &str) -> bool {
    text.lines().any(|l| l.trim() == HAND_WRITTEN)
}

/// Runs one transcript against a fresh mock; with `update` (and unless it is
/// hand-written) rewrites its reply lines from the mock instead of checking them.
async fn run_transcript(path: &Path, update: bool) {
    let text = std::fs::read_to_string(path).unwrap();
    let header = text.lines().find(|l| l.starts_with("scenario:")).unwrap_or_else(|| panic!("{}: no scenario line", path.display()));
    let words: Vec<&str> = header.split_whitespace().collect();
    let mut sc = scenario(words[1]);
    let seed: u64 = words.iter().position(|w| *w == "seed:").map(|i| words[i + 1].parse().unwrap()).unwrap_or(sc.seed);
    if words.contains(&"ready") {
        sc.controller.power = true;
        sc.controller.calibrated = true;
    }
    if let Some(i) = words.iter().position(|w| *w == "joints:") {
        let j: Vec<f64> = words[i + 1..].iter().take(6).map(|v| v.parse().unwrap_or_else(|_| panic!("{}: joints: {v:?} is not a number", path.display()))).collect();
        sc.controller.joints_deg = j.try_into().unwrap_or_else(|_| panic!("{}: joints: needs six values", path.display()));
    }
    let hand_written = is_hand_written(&text);
    let update = update && !hand_written;
    // Hand-written replies are compared word by word (widths are the mock's).
    let words_of = |lines: &[String]| -> Vec<String> { lines.iter().map(|l| if hand_written { l.split_whitespace().collect::<Vec<_>>().join(" ") } else { l.clone() }).collect() };
    let (_mock, mut host) = connect(&sc, seed);
    let mut rewritten = String::new();
    let mut lines = text.lines().peekable();
    while let Some(l) = lines.next() {
        if let Some(cmd) = l.strip_prefix("> ") {
            rewritten.push_str(l);
            rewritten.push('\n');
            let mut expected = Vec::new();
            while let Some(n) = lines.peek() {
                if let Some(e) = n.strip_prefix("< ").or_else(|| (*n == "<").then_some("")) {
                    expected.push(e.to_string());
                    lines.next();
                } else {
                    break;
                }
            }
            let bytes = unescape(cmd);
            host.send(&bytes).await;
            host.send(b"\r").await;
            // The echo: every byte but LF as sent, CR as CR LF, Ctrl-U as CR LF and a prompt.
            let mut echo = Vec::new();
            for &b in &bytes {
                match b {
                    b'\n' => {}
                    0x15 => echo.extend_from_slice(b"\r\n."),
                    _ => echo.push(b),
                }
            }
            echo.extend_from_slice(b"\r\n");
            let got_echo = host.take(echo.len()).await.expect("echo");
            assert_eq!(got_echo, echo, "{}: echo of {cmd:?}", path.display());
            let reply = host.reply().await.unwrap_or_else(|| panic!("{}: no prompt after {cmd:?}", path.display()));
            let got: Vec<String> = reply.split("\r\n").filter(|_| !reply.is_empty()).map(str::to_string).collect();
            let got: Vec<String> = if got.last().is_some_and(|l| l.is_empty()) { got[..got.len() - 1].to_vec() } else { got };
            for g in &got {
                rewritten.push_str(&format!("< {g}\n"));
            }
            if !update {
                assert_eq!(words_of(&got), words_of(&expected), "{}: reply to {cmd:?}", path.display());
            }
        } else if !l.starts_with('<') {
            rewritten.push_str(l);
            rewritten.push('\n');
        }
    }
    if update {
        std::fs::write(path, rewritten).unwrap();
    }
}

fn transcripts() -> Vec<PathBuf> {
    let mut paths: Vec<PathBuf> = std::fs::read_dir(transcript_dir()).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|e| e == "txt")).collect();
    paths.sort();
    paths
}

#[tokio::test(start_paused = true)]
async fn golden_transcripts() {
    let update = std::env::var_os("GOLDEN_UPDATE").is_some();
    let paths = transcripts();
    for p in &paths {
        run_transcript(p, update).await;
    }
    assert!(paths.len() >= 6, "{} transcripts", paths.len());
    let hand = paths.iter().filter(|p| is_hand_written(&std::fs::read_to_string(p).unwrap())).count();
    assert!(hand >= 2, "{hand} hand-written transcripts: the mock is checked against the reference page by them");
}

/// `GOLDEN_UPDATE` cannot rewrite a hand-written transcript: run in update mode
/// on a copy whose expected reply was spoilt, it still fails on the mismatch and
/// leaves the file as it was; the same copy without the marker is rewritten.
#[tokio::test(start_paused = true)]
async fn golden_update_never_rewrites_a_hand_written_transcript() {
    let text = "# spoilt: the TOOL line is not what the controller prints\nscenario: thesis-small seed: 1\nsource: hand-written\n> TOOL\n< Tool X Y Z O A T\n< 1.00 2.00 3.00 4.000 5.000 6.000\n";
    let path = std::env::temp_dir().join(format!("probecal-golden-spoilt-{}.txt", std::process::id()));
    std::fs::write(&path, text).unwrap();
    let p = path.clone();
    let outcome = tokio::spawn(async move { run_transcript(&p, true).await }).await;
    assert!(outcome.is_err_and(|e| e.is_panic()), "a spoilt hand-written transcript passed in update mode");
    assert_eq!(std::fs::read_to_string(&path).unwrap(), text, "update mode rewrote a hand-written transcript");
    // Without the marker, update mode rewrites the reply from the mock.
    std::fs::write(&path, text.replace("source: hand-written\n", "")).unwrap();
    run_transcript(&path, true).await;
    let rewritten = std::fs::read_to_string(&path).unwrap();
    let _ = std::fs::remove_file(&path);
    assert!(rewritten.contains("302.34"), "an ordinary transcript is rewritten in update mode: {rewritten}");
}

// ---------------------------------------------------------------------------
// Robustness

mod robustness {
    use super::*;
    use proptest::prelude::*;
    use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

    /// Arbitrary bytes, with CRs sprinkled in so that many lines execute: the mock
    /// never panics and answers every CR with a prompt (counted: the number of
    /// prompts at line starts after the last byte is at least the number of CRs,
    /// Ctrl-Us adding their own).
    #[test]
    fn arbitrary_bytes_never_break_the_mock() {
        let mut runner = TestRunner::new_with_rng(Config { cases: 64, failure_persistence: None, ..Config::default() }, TestRng::from_seed(RngAlgorithm::ChaCha, &[3; 32]));
        let bytes = prop::collection::vec(prop_oneof![4 => any::<u8>(), 1 => Just(b'\r'), 1 => prop::sample::select(b"DOMVESHIFT(,)WHR#SIG1001 .-9".to_vec())], 0..400);
        runner
            .run(&bytes, |input| {
                let rt = tokio::runtime::Builder::new_current_thread().enable_all().start_paused(true).build().unwrap();
                let answered = rt.block_on(async {
                    let (mock, mut host) = connect(&ready("thesis-small"), 1);
                    host.send(&input).await;
                    // Send a final CR and wait for everything to be answered.
                    host.send(b"\r").await;
                    let crs = input.iter().filter(|&&b| b == b'\r').count() + 1;
                    let mut prompts = 0;
                    while prompts < crs {
                        if host.read_more().await.is_none() {
                            break;
                        }
                        prompts = count_prompts(&host.buf);
                    }
                    drop(mock);
                    prompts >= crs
                });
                prop_assert!(answered, "not every line was answered");
                Ok(())
            })
            .unwrap();
    }

    /// Prompts: a `.` right after CR LF (or at the start) that ends the buffer or
    /// is followed by what the host typed next.
    fn count_prompts(b: &[u8]) -> usize {
        (0..b.len()).filter(|&i| b[i] == b'.' && (i == 0 || b[i - 1] == b'\n')).count()
    }
}

// ---------------------------------------------------------------------------
// Physics

/// Steps a straight-line approach along `dir` in `step` mm moves until input
/// 1001 comes on (at most `max` steps), as the thesis's probe program does.
async fn approach<S: AsyncRead + AsyncWrite + Unpin>(host: &mut Host<S>, dir: [f64; 3], step: f64, max: usize) -> usize {
    for k in 0..max {
        if host.signal().await {
            return k;
        }
        let r = host.cmd(&format!("DO MOVES SHIFT(HERE BY {:.4}, {:.4}, {:.4})", dir[0] * step, dir[1] * step, dir[2] * step)).await;
        assert_eq!(r, "", "step {k}");
    }
    panic!("no touch in {max} steps");
}

/// The issue's first physics test: a touch the mock reports lies on the TRUE
/// plane within the probe's repeatability (§5.4: 1 µm). The touch is the mock's
/// record of the trigger; its ball centre is one ball radius from the true
/// surface, pressed in by at most the repeatability. The controller's reading
/// at the trigger, put through the TRUE model, gives that same centre — the
/// reading carries the touch.
#[tokio::test(start_paused = true)]
async fn touches_lie_on_the_true_plane() {
    for (name, start, plane, dir) in [
        ("thesis-large", "z", "z", [0.0, 0.0, -1.0]),
        ("thesis-large", "x", "x", [-1.0, 0.0, 0.0]),
        ("realistic", "y", "y", [0.0, 1.0, 0.0]),
        // The step plate's lower face: the length reference of the realistic case.
        ("realistic", "step", "step.low", [0.0, 0.0, -1.0]),
    ] {
        // Parked at the plate's start: a joint-interpolated move there from the
        // z start sweeps the ball through the other plates.
        let mut sc = ready(name);
        sc.controller.joints_deg = sc.controller.precision_points[&format!("start.{start}")];
        let (mock, mut host) = connect(&sc, 3);
        let before = mock.true_touches().len();
        approach(&mut host, dir, 0.5, 80).await;
        let touches = mock.true_touches()[before..].to_vec();
        assert_eq!(touches.len(), 1, "{name}/{plane}");
        let t = &touches[0].touch;
        assert_eq!(t.plane, plane);
        mock.with_world(|w| {
            let p = &w.planes[w.plane_index(plane).unwrap()];
            let gap = p.distance(&Vector3::from(t.centre)) - w.probe.ball_radius_mm;
            assert!(gap <= 1e-6 && gap >= -w.probe.repeatability_mm - 1e-6, "{name}/{plane}: ball centre {gap:e} mm from contact");
            // Without repeatability noise the readings carry the touch exactly.
            if w.repeatability.joint_sigma_deg == 0.0 {
                let c = w.truth.fk(&t.reading).translation.vector;
                assert!((c - Vector3::from(t.centre)).norm() < 1e-9);
            }
        });
    }
}

/// The issue's second physics test: commanding a nominal Cartesian target puts
/// the TRUE tip where the TRUE model says for the joints the NOMINAL inverse
/// gives — computed here independently with kin's inverse — while WHERE reports
/// the nominal target (to its 0.01 mm print resolution).
#[tokio::test(start_paused = true)]
async fn nominal_target_true_tip() {
    let sc = ready("thesis-large");
    let (mock, mut host) = connect(&sc, 5);
    let target = [-420.0, 80.0, -300.0, 15.0, 80.0, -10.0];
    assert_eq!(host.cmd("DO MOVE TRANS(-420, 80, -300, 15, 80, -10)").await, "");
    let (loc, joints) = host.where_().await;
    for i in 0..3 {
        assert!((loc[i] - target[i]).abs() <= 0.005 + 1e-9, "{loc:?}");
    }
    let tool = Location::new(5.0, 0.0, 302.34, 90.0, -90.0, 0.0).to_pose();
    let nominal = Robot::new(PUMA560_LINKS);
    let start = sc.controller.joints_deg.map(f64::to_radians);
    let flange = Location::new(target[0], target[1], target[2], target[3], target[4], target[5]).to_pose() * tool.inverse();
    let q = inverse_nearest(&nominal, &flange, &start, &JointLimits::PUMA560).unwrap();
    for i in 0..6 {
        assert!((joints[i] - q[i].to_degrees()).abs() <= 0.0005 + 1e-9, "J{}: {joints:?} vs {q:?}", i + 1);
    }
    mock.with_world(|w| {
        let expect = w.truth.fk(&q).translation.vector;
        let got = w.true_tool().translation.vector;
        assert!((got - expect).norm() < 1e-9, "{got} vs {expect}");
        // And the errors of Table 5.4's size do put it millimetres off the target.
        let off = (got - Vector3::new(target[0], target[1], target[2])).norm();
        assert!(off > 0.5, "true tip only {off} mm from the nominal target");
    });
}

/// The issue's third: over-travel detected at the documented limits (§5.4:
/// 6.5 mm along the stylus). After the trigger the arm is driven on along the
/// stylus: to 6.3 mm past the trigger is safe, to 6.7 mm damages the probe, the
/// motion stops with `*Probe damaged*`, STATUS says DAMAGED, and every later
/// motion is refused. (The margin of 0.2 mm covers the true stylus axis being
/// tilted from the nominal line by the induced errors: with angular errors of
/// 0.015 rad the axial share of the push changes by under 0.1 %, 7 µm here.)
#[tokio::test(start_paused = true)]
async fn overtravel_at_the_documented_limit() {
    for (past, damaged) in [(6.3, false), (6.7, true)] {
        let (mock, mut host) = connect(&ready("thesis-small"), 7);
        host.cmd("DO MOVE start.z").await;
        approach(&mut host, [0.0, 0.0, -1.0], 0.05, 2000).await;
        // The trigger came during the last step; drive on from where it was.
        let over = mock.with_world(|w| {
            let t = &w.touches()[0];
            let p = &w.planes[w.plane_index("z").unwrap()];
            p.distance(&w.true_tool().translation.vector) - p.distance(&Vector3::from(t.centre))
        });
        let r = host.cmd(&format!("DO MOVES SHIFT(HERE BY 0, 0, {:.4})", -(past + over))).await;
        let status = host.status().await;
        if damaged {
            assert_eq!(r, "*Probe damaged*\r\n");
            assert_eq!(status.probe, probecal::link::val2::dialect::ProbeState::Damaged);
            assert_eq!(host.cmd("DO MOVES SHIFT(HERE BY 0, 0, 10)").await, "*Probe damaged*\r\n");
            let pen = mock.with_world(|w| {
                let p = &w.planes[w.plane_index("z").unwrap()];
                w.probe.ball_radius_mm - p.distance(&w.true_tool().translation.vector)
            });
            assert!((pen - 6.5).abs() < 0.01, "the arm stopped at {pen} mm of over-travel");
        } else {
            assert_eq!(r, "");
            assert_eq!(status.probe, probecal::link::val2::dialect::ProbeState::On);
        }
    }
}

/// A reaction (spec §3.1) stops a motion past the TRUE trigger by what the
/// latency and the braking carry the arm: at SPEED 5 (25 mm/s of the 500 mm/s
/// a straight line makes at SPEED 100, spec §7.1) from v²/2a = 25²/2000 =
/// 0.3125 mm (no latency) to 0.3125 + 25·0.028 = 1.0125 mm (a whole 28 ms
/// trajectory cycle). The reaction lasts that one motion: the next goes its
/// whole way. Armed with the signal already on, the motion does not move.
#[tokio::test(start_paused = true)]
async fn a_reaction_stops_the_motion_past_the_trigger_by_latency_and_braking() {
    let mut spans = Vec::new();
    for seed in 1..=10 {
        let (mock, mut host) = connect(&ready("thesis-small"), seed);
        host.cmd("DO MOVE start.z").await;
        assert!(!host.signal().await);
        assert_eq!(host.cmd("SPEED 5").await, "");
        assert_eq!(host.cmd("DO REACTI 1001").await, "");
        let (before, _) = host.where_().await;
        assert_eq!(host.cmd("DO MOVES SHIFT(HERE BY 0, 0, -40)").await, "", "a reaction's stop is not an error");
        assert!(host.signal().await, "seed {seed}: stopped on the trigger");
        let (after, _) = host.where_().await;
        assert!(before[2] - after[2] < 40.0 - 1.0, "seed {seed}: stopped short of the target: {before:?} → {after:?}");
        let past = mock.with_world(|w| {
            let t = w.touches().last().expect("a trigger");
            let p = &w.planes[w.plane_index("z").unwrap()];
            p.distance(&Vector3::from(t.centre)) - p.distance(&w.true_tool().translation.vector)
        });
        assert!((0.3125 - 1e-6..=1.0125 + 1e-6).contains(&past), "seed {seed}: stopped {past} mm past the trigger");
        spans.push(past);
        // The reaction is spent: a step back up goes its whole 5 mm.
        assert_eq!(host.cmd("DO MOVES SHIFT(HERE BY 0, 0, 5)").await, "");
        let (up, _) = host.where_().await;
        assert!((up[2] - after[2] - 5.0).abs() <= 0.01 + 1e-9, "{after:?} → {up:?}");
        // Armed with the signal on (pressed back down), nothing moves.
        assert_eq!(host.cmd("DO MOVES SHIFT(HERE BY 0, 0, -5)").await, "");
        assert!(host.signal().await);
        let (pressed, _) = host.where_().await;
        assert_eq!(host.cmd("DO REACTI 1001").await, "");
        assert_eq!(host.cmd("DO MOVES SHIFT(HERE BY 0, 0, -1)").await, "");
        assert_eq!(host.where_().await.0, pressed, "armed with the trigger on, the arm stays");
    }
    // The latency is drawn: the stops spread over the cycle.
    let (lo, hi) = spans.iter().fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(*x), b.max(*x)));
    assert!(hi - lo > 0.2, "stops {spans:?}");
}

/// A reaction on the signal going off (`DO REACTI -1001`, spec §3.1) stops a
/// motion away from the plate past the TRUE release by what the latency and
/// the braking carry the arm, the same v²/2a … v²/2a + v·0.028 as a trigger's
/// (SPEED 5: 0.3125 to 1.0125 mm); armed with the signal already off, the
/// motion does not move.
#[tokio::test(start_paused = true)]
async fn a_release_reaction_stops_the_motion_past_the_release_by_latency_and_braking() {
    let mut spans = Vec::new();
    for seed in 1..=10 {
        let (mock, mut host) = connect(&ready("thesis-small"), seed);
        host.cmd("DO MOVE start.z").await;
        assert_eq!(host.cmd("SPEED 5").await, "");
        // Pressed 2 mm past the trigger: a reaction on it stops there.
        assert_eq!(host.cmd("DO REACTI 1001").await, "");
        assert_eq!(host.cmd("DO MOVES SHIFT(HERE BY 0, 0, -40)").await, "");
        assert!(host.signal().await, "seed {seed}: on the plate");
        let (pressed, _) = host.where_().await;
        assert_eq!(host.cmd("DO REACTI -1001").await, "");
        assert_eq!(host.cmd("DO MOVES SHIFT(HERE BY 0, 0, 5)").await, "", "a reaction's stop is not an error");
        assert!(!host.signal().await, "seed {seed}: released");
        let (after, _) = host.where_().await;
        assert!(after[2] - pressed[2] < 5.0 - 1.0, "seed {seed}: stopped short of the target: {pressed:?} → {after:?}");
        let off = mock.with_world(|w| {
            let p = &w.planes[w.plane_index("z").unwrap()];
            let ball = p.distance(&w.true_tool().translation.vector) - w.probe.ball_radius_mm;
            ball + w.probe_state().threshold_mm
        });
        // The release is at the trigger threshold (≤ 1 µm into the plate): the
        // ball stopped that far above it, less the threshold's 1 µm.
        assert!((0.3125 - 1e-3..=1.0125 + 1e-3).contains(&off), "seed {seed}: stopped {off} mm past the release");
        spans.push(off);
        // Armed with the signal already off, nothing moves.
        assert_eq!(host.cmd("DO REACTI -1001").await, "");
        assert_eq!(host.cmd("DO MOVES SHIFT(HERE BY 0, 0, 5)").await, "");
        assert_eq!(host.where_().await.0, after, "armed with the trigger off, the arm stays");
    }
    let (lo, hi) = spans.iter().fold((f64::INFINITY, 0.0f64), |(a, b), x| (a.min(*x), b.max(*x)));
    assert!(hi - lo > 0.2, "stops {spans:?}");
}

// ---------------------------------------------------------------------------
// Timing

/// Thesis Appendix 5's cycle at SPEED 50, driven over the line as DO commands:
/// MOVE to a random pose above the plate (the `random` program's ranges), DELAY
/// 0.5, step down COARSE in 1 mm steps until SIG(1001), FINE, step back 0.1 mm
/// until it is off, DELAY 0.2, record (HERE twice, three DELAY 0.5), retract
/// 50 mm, MOVE back to the start, and `random`'s DELAY 0.5. §5.5.2: "it took about
/// five seconds to collect one data point". The test prints the measured figure.
#[tokio::test(start_paused = true)]
async fn thesis_cycle_takes_about_five_seconds() {
    use rand::{Rng, SeedableRng};
    let (mock, mut host) = connect(&ready("thesis-small"), 11);
    host.cmd("SPEED 50 ALWAYS").await;
    host.cmd("FINE ALWAYS").await;
    // The start (and so every random pose, whose z offset is 0 in the `random`
    // program) 10 mm above the plate's nominal contact height, z = −447.
    host.cmd("DO MOVE start.z").await;
    assert_eq!(host.cmd("DO MOVES SHIFT(HERE BY 0, 0, -10)").await, "");
    host.cmd("HERE #start").await;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let n = 10;
    let (t0, l0) = (mock.clock(), mock.line_clock());
    let mut steps = 0;
    for i in 0..n {
        // random: x in [-200, 0] (xmax=200, xmin=0, x = −x), y in ±200 about the
        // start — the thesis's ranges, narrowed here to the plate (x −650…−250,
        // y −400…−100 about start.z at (−450, −250)); orientation ±(25…45)°
        // narrowed to ±10°.
        let (x, y) = (-rng.random_range(0.0..150.0), rng.random_range(-120.0..120.0));
        let (o, a, t) = (rng.random_range(-10.0..10.0), rng.random_range(-10.0..10.0), rng.random_range(-10.0..10.0));
        host.cmd("DELAY 0.5").await;
        let r = host.cmd(&format!("DO MOVE TRANS({:.2}, {:.2}, -437, {o:.2}, {:.2}, {t:.2})", -450.0 + x, -250.0 + y, 90.0 + a)).await;
        assert_eq!(r, "", "touch {i}");
        host.cmd("DELAY 0.5").await;
        host.cmd("COARSE ALWAYS").await;
        let mut k = 0;
        while !host.signal().await {
            let r = host.cmd("DO MOVE SHIFT(HERE BY 0, 0, -1)").await;
            if !(r.is_empty() && k < 60) {
                let w = host.where_().await;
                let (tip, st) = mock.with_world(|w| (w.true_tool().translation.vector, w.probe_state()));
                panic!("touch {i}, step {k}: {r:?} at {w:?}, true tip {tip}, {st:?}, x {x} y {y}");
            }
            steps += 1;
            k += 1;
        }
        host.cmd("FINE ALWAYS").await;
        let mut k = 0;
        while host.signal().await {
            let r = host.cmd("DO MOVE SHIFT(HERE BY 0, 0, 0.1)").await;
            assert!(r.is_empty() && k < 30, "touch {i}, back-off {k}: {r:?}");
            k += 1;
        }
        host.cmd("DELAY 0.2").await;
        host.cmd("DELAY 0.5").await;
        host.cmd(&format!("HERE loc[{i}]")).await;
        host.cmd("DELAY 0.5").await;
        host.cmd(&format!("HERE #loc[{i}]")).await;
        host.cmd("DELAY 0.5").await;
        host.cmd("DO MOVE SHIFT(HERE BY 0, 0, 50)").await;
        host.cmd("DO MOVE #start").await;
    }
    let per = (mock.clock() - t0).as_secs_f64() / n as f64;
    let line = (mock.line_clock() - l0).as_secs_f64() / n as f64;
    let triggers = mock.true_touches().len();
    println!(
        "thesis cycle: {per:.2} simulated s a touch over {n} touches, of which {line:.2} s on the 9600-baud line and {:.2} s the controller's own ({:.1} 1-mm steps a touch, {triggers} triggers)",
        per - line,
        steps as f64 / n as f64
    );
    // One trigger per approach, and possibly a brush of the plate on a
    // joint-interpolated transfer (the thesis's MOVE random.loc is one too).
    assert!(triggers >= n, "{triggers} triggers for {n} touches");
    assert!(!mock.with_world(|w| w.damaged()));
    // The thesis ran the program on the controller: its 5 s are the controller's
    // share; driving it over the line adds the bytes.
    assert!((4.0..=6.0).contains(&(per - line)), "{} s a touch on the controller; the thesis says about 5", per - line);
    assert!(per < 8.0, "{per} s a touch over the line");
}

/// At 9600 baud a byte costs 1/960 s. `WHERE` CR is 6 bytes in; its echo goes out
/// while they come in (full duplex), adding only the LF of CR LF; then the
/// 4-line reply and the prompt. The clock charges exactly those bytes.
#[tokio::test(start_paused = true)]
async fn bytes_cost_their_transmission_time() {
    let (mock, mut host) = connect(&ready("thesis-small"), 1);
    let t0 = mock.clock();
    let r = host.cmd("WHERE").await;
    let bytes = 6 + 1 + r.len() + 1;
    let got = (mock.clock() - t0).as_secs_f64();
    assert!((got - bytes as f64 / 960.0).abs() < 1e-9, "{got} s for {bytes} bytes");
}

// ---------------------------------------------------------------------------
// Faults

#[tokio::test(start_paused = true)]
async fn power_off_refuses_motion_and_power_loss_stops_it() {
    let (_m, mut host) = connect(&scenario("thesis-small"), 1);
    assert_eq!(host.cmd("DO MOVE start.z").await, "*Arm power is off*\r\n");
    host.cmd("ENABLE POWER").await;
    assert_eq!(host.cmd("DO MOVE start.z").await, "*Robot not calibrated*\r\n");
    assert_eq!(host.cmd("CALIBRATE").await, "");
    assert_eq!(host.cmd("DO MOVE start.z").await, "");

    let mut sc = ready("thesis-small");
    sc.faults.power_loss_at_motion = Some(2);
    let (_m, mut host) = connect(&sc, 1);
    host.cmd("DO MOVE start.z").await;
    let before = host.where_().await.1;
    assert_eq!(host.cmd("DO MOVE #start.x").await, "*Power failure*\r\n");
    let s = host.status().await;
    assert!(!s.power && s.last_error == Some(probecal::link::val2::dialect::ControllerError::PowerFailure), "{s:?}");
    let mid = host.where_().await.1;
    assert!(mid != before, "the arm moved part-way before it stopped");
    assert_eq!(host.cmd("DO MOVE #start.x").await, "*Arm power is off*\r\n");
}

/// The riser of scenario realistic-gauge (150 × 100 × 300 mm on the table at
/// (−450, 0), top at z = −170.558) is a solid: a probe tilted 45° whose ball
/// goes down 15 mm outside the block's +y wall (y = 50), its shaft leaning
/// back over the block, meets the top edge with the shaft (not the ball) once the ball
/// is 15 mm below the top (45°: as far below as it is outside), and the arm
/// stops there with `*Collision*`; the same descent ended 10 mm above the top
/// goes through. The ball touches nothing.
#[tokio::test(start_paused = true)]
async fn a_probe_driven_into_the_riser_stops_with_a_collision() {
    use probecal::kinematics::val2::Location;
    // The O A T whose probe axis points down and toward +y at 45° (the
    // flange up and toward −y, over the block).
    let want = nalgebra::Vector3::new(0.0, 1.0, -1.0).normalize();
    let (o, a) = [0.0, 90.0, 180.0, -90.0]
        .into_iter()
        .flat_map(|o| [45.0, 135.0].map(|a| (o, a)))
        .find(|(o, a)| (Location::from_values([0.0, 0.0, 0.0, *o, *a, 0.0]).to_pose().rotation * nalgebra::Vector3::z() - want).norm() < 1e-9)
        .expect("one of them");
    let z_top = -170.558;
    for (end_z, collides) in [(z_top + 10.0, false), (z_top - 30.0, true)] {
        let (mock, mut host) = connect(&ready("realistic-gauge"), 1);
        assert_eq!(host.cmd("DO MOVE #clear.riser").await, "");
        assert_eq!(host.cmd(&format!("DO MOVE TRANS(-450, 65, {:.3}, {o}, {a}, 0)", z_top + 70.0)).await, "", "70 mm over the top, 15 mm outside the wall");
        let reply = host.cmd(&format!("DO MOVES TRANS(-450, 65, {end_z:.3}, {o}, {a}, 0)")).await;
        let (ball, signal, inside) = mock.with_world(|w| {
            let q = w.true_joints();
            let (flange, tip) = (w.truth.flange(&q).translation.vector, w.truth.fk(&q).translation.vector);
            (tip, w.signal(), w.blocks[0].body_inside(&flange, &tip, w.probe.ball_radius_mm))
        });
        assert!(!signal && mock.true_touches().is_empty(), "the ball touched nothing");
        if collides {
            assert_eq!(reply, "*Collision*\r\n");
            // Stopped where the shaft met the top's edge: the body just in,
            // the ball about 15 mm below the top (the true robot is a few mm
            // off the nominal line, Table 5.6's errors over the 358 mm probe).
            assert!(inside, "the body is in the block where it stopped");
            assert!((ball.z - (z_top - 15.0)).abs() < 5.0, "stopped with the ball at z = {:.2}", ball.z);
            let s = host.status().await;
            assert_eq!(s.last_error, Some(probecal::link::val2::dialect::ControllerError::Collision), "{s:?}");
        } else {
            assert_eq!(reply, "", "over the top the shaft is clear");
            assert!(!inside && (ball.z - end_z).abs() < 5.0, "{}", ball.z);
        }
    }
}

#[tokio::test(start_paused = true)]
async fn probe_faults() {
    let mut sc = ready("thesis-small");
    sc.faults.probe = ProbeFault::StuckOn;
    let (_m, mut host) = connect(&sc, 1);
    assert!(host.signal().await, "stuck on at rest");
    assert_eq!(host.cmd("DO TYPE SIG(-1001)").await, "0\r\n");

    // Never triggers: the arm goes into the plate and the host cannot tell —
    // until the stylus is damaged.
    let mut sc = ready("thesis-small");
    sc.faults.probe = ProbeFault::NeverTriggers;
    let (mock, mut host) = connect(&sc, 1);
    host.cmd("DO MOVE start.z").await;
    // The signal comes on 24 mm down in this world (transcript 04-probe); 26 mm
    // presses the stylus in by about 2 mm, inside its 6.5 mm over-travel.
    host.cmd("DO MOVES SHIFT(HERE BY 0, 0, -26)").await;
    assert!(!host.signal().await);
    assert!(mock.with_world(|w| w.signal()), "the true probe is pressed in");

    // No plate: nothing is there to touch.
    let mut sc = ready("thesis-small");
    sc.faults.no_plate = vec!["z".into()];
    let (mock, mut host) = connect(&sc, 1);
    host.cmd("DO MOVE start.z").await;
    assert_eq!(host.cmd("DO MOVES SHIFT(HERE BY 0, 0, -40)").await, "");
    assert!(!host.signal().await && mock.true_touches().is_empty());
}

#[tokio::test(start_paused = true)]
async fn line_faults() {
    // Every byte to the host lost: the host hears nothing at all.
    let mut sc = ready("thesis-small");
    sc.faults.drop_rate = 1.0;
    let (_m, mut host) = connect(&sc, 1);
    host.send(b"WHERE\r").await;
    assert!(host.read_more().await.is_none());

    // Garbled: the same number of bytes, not the same bytes.
    let mut sc = ready("thesis-small");
    sc.faults.garble_rate = 1.0;
    let (_m, mut host) = connect(&sc, 1);
    host.send(b"STATUS\r").await;
    let got = host.take(8).await.unwrap();
    assert!(got.iter().zip(b"STATUS\r\n").all(|(a, b)| a != b), "{got:?}");

    // Delayed: every byte held back 100 ms, so the 8-byte echo takes 0.8 s more.
    let mut sc = ready("thesis-small");
    sc.faults.delay_rate = 1.0;
    sc.faults.delay_ms = 100.0;
    let (mock, mut host) = connect(&sc, 1);
    let t0 = mock.clock();
    host.cmd("STATUS").await;
    assert!(mock.clock() - t0 >= Duration::from_millis(800), "{:?}", mock.clock() - t0);

    // A dead line: after 10 bytes nothing more is echoed or answered.
    let mut sc = ready("thesis-small");
    sc.faults.dead_after_bytes = Some(10);
    let (_m, mut host) = connect(&sc, 1);
    host.cmd("WHERE").await;
    host.send(b"WHERE\r").await;
    let got = host.take(7).await;
    assert!(got.is_none() || got.as_deref() != Some(b"WHERE\r\n".as_slice()), "{got:?}");

    // An injected error reply, in place of command 2.
    let mut sc = ready("thesis-small");
    sc.faults.error_replies = vec![puma_mock::scenario::InjectedError { command: 2, text: "Collision".into() }];
    let (_m, mut host) = connect(&sc, 1);
    assert_eq!(host.cmd("WHERE").await.lines().count(), 4);
    assert_eq!(host.cmd("DO MOVE start.z").await, "*Collision*\r\n");
    assert_eq!(host.cmd("WHERE").await.lines().count(), 4);
}

/// Spec §1: a complete ABORT line during a motion stops it at once; the motion
/// answers `*Aborted*`, then the held ABORT is echoed and answered.
#[tokio::test(start_paused = true)]
async fn abort_stops_a_motion() {
    let (_m, mut host) = connect(&ready("thesis-small"), 1);
    host.cmd("SPEED 10").await;
    host.send(b"DO MOVE #start.x\r").await;
    assert_eq!(host.take(18).await.unwrap(), b"DO MOVE #start.x\r\n");
    tokio::time::sleep(Duration::from_millis(300)).await;
    host.send(b"ABORT\r").await;
    assert_eq!(host.reply().await.unwrap(), "*Aborted*\r\n");
    assert_eq!(host.take(7).await.unwrap(), b"ABORT\r\n");
    assert_eq!(host.reply().await.unwrap(), "");
}

// ---------------------------------------------------------------------------
// Pseudo-terminals and the binary

/// The mock on a real pseudo-terminal, opened by tokio-serial as a serial port
/// (what the link and the demo do).
#[tokio::test]
async fn over_a_pseudo_terminal_with_tokio_serial() {
    use tokio_serial::SerialPortBuilderExt;
    let mock = Mock::new(&ready("thesis-small"), 1).unwrap();
    let (path, task) = puma_mock::spawn_pty(mock.clone(), ServeOptions { time_scale: 0.0 }).unwrap();
    let port = tokio_serial::new(path.to_string_lossy(), 9600).open_native_async().unwrap();
    let mut host = Host::new(port);
    assert_eq!(host.cmd("").await, "");
    assert_eq!(host.cmd("DO MOVE start.z").await, "");
    let (loc, _) = host.where_().await;
    // The nominal inverse and forward models round-trip: WHERE prints the target
    // (-450, -250, -420) to its 0.01 mm resolution.
    for (got, want) in loc.iter().zip([-450.0, -250.0, -420.0]) {
        assert!((got - want).abs() <= 0.005 + 1e-9, "{loc:?}");
    }
    assert_eq!(host.cmd("DO MOVE #start.x").await, "");
    assert!(mock.clock() > Duration::from_millis(100));
    task.abort();
}

#[test]
fn the_binary_serves_a_pty_and_tcp() {
    use std::io::{BufRead, BufReader, Read, Write};
    use std::process::{Command, Stdio};
    let exe = env!("CARGO_BIN_EXE_puma-mock");
    let file = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/thesis-small.toml");

    let mut child = Command::new(exe).args(["--scenario", file.to_str().unwrap(), "--tcp", "127.0.0.1:0", "--time-scale", "0"]).stdout(Stdio::piped()).spawn().unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut first).unwrap();
    let mut sock = std::net::TcpStream::connect(first.trim()).unwrap();
    sock.set_read_timeout(Some(Duration::from_secs(20))).unwrap();
    sock.write_all(b"STATUS\r").unwrap();
    let mut got = Vec::new();
    let mut b = [0u8; 256];
    while !got.ends_with(b"\r\n.") {
        let n = sock.read(&mut b).unwrap();
        assert!(n > 0);
        got.extend_from_slice(&b[..n]);
    }
    let text = String::from_utf8_lossy(&got);
    assert!(text.starts_with("STATUS\r\nPower: OFF\r\n"), "{text}");
    child.kill().unwrap();
    child.wait().unwrap();

    let mut child = Command::new(exe).args(["--scenario", file.to_str().unwrap(), "--time-scale", "0"]).stdout(Stdio::piped()).spawn().unwrap();
    let mut first = String::new();
    BufReader::new(child.stdout.take().unwrap()).read_line(&mut first).unwrap();
    let path = first.trim();
    assert!(path.starts_with("/dev/"), "{path}");
    use std::os::unix::fs::OpenOptionsExt;
    // O_NOCTTY: the test process must not adopt the pty as its controlling terminal.
    let mut tty = std::fs::OpenOptions::new().read(true).write(true).custom_flags(nix::libc::O_NOCTTY).open(path).unwrap();
    tty.write_all(b"\r").unwrap();
    let mut got = Vec::new();
    while !got.ends_with(b"\r\n.") {
        let n = tty.read(&mut b).unwrap();
        got.extend_from_slice(&b[..n]);
    }
    assert_eq!(got, b"\r\n.");
    child.kill().unwrap();
    child.wait().unwrap();

    let out = Command::new(exe).args(["--scenario", "/nonexistent.toml"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent.toml"));
}
