//! Capture and replay: a captured session replays to the same results; the
//! first divergence is reported with its offset; a truncated or corrupt capture
//! says where it breaks and what came before stays usable.

use probecal::link::capture::{CaptureFile, CaptureHeader, Capturing, Direction};
use probecal::link::val2::dialect::Reply;
use probecal::link::replay::{Pace, Replay};
use probecal::agent::Readings;
use probecal::link::SerialSettings;
use probecal::link::val2::{Link, LinkConfig, LinkError};

use super::fake::{exchange, exchange_raw, lost_reply, spawn, sync};

const A: Readings = Readings { location: [400.0, 150.0, -300.0, 0.0, 90.0, 0.0], joints_deg: [10.0, -40.0, 170.0, 0.0, 40.0, 10.0] };
const B: Readings = Readings { location: [400.0, 150.0, -300.5, 0.0, 90.0, 0.0], joints_deg: [10.0, -40.05, 170.09, 0.0, 40.04, 10.0] };

fn w(x: &Readings) -> Reply {
    Reply::Where { location: x.location, joints: x.joints_deg }
}

/// A short probing conversation with a garbled reply and a lost one in it, so
/// that the recovery is part of what is replayed.
fn script() -> Vec<super::fake::Step> {
    let mut garbled = w(&A).format().into_bytes();
    garbled[20] = 0xB5;
    [
        sync(),
        exchange("WHERE", &w(&A)),
        exchange("DO TYPE SIG(1001)", &Reply::Signal(false)),
        lost_reply("DO MOVES SHIFT(HERE BY 0,0,-0.5)"),
        sync(),
        // The lost reply is settled by WHERE read until two readings agree.
        exchange("WHERE", &w(&B)),
        exchange("WHERE", &w(&B)),
        exchange_raw("DO TYPE SIG(1001)", &garbled),
        sync(),
        exchange("DO TYPE SIG(1001)", &Reply::Signal(true)),
        exchange("WHERE", &w(&B)),
    ]
    .into_iter()
    .flatten()
    .collect()
}

/// What the agent would do with the link: the results it collects.
async fn session<S: probecal::link::Transport>(link: &mut Link<S>) -> Result<Vec<String>, LinkError> {
    let mut out = vec![format!("{:?}", link.where_().await?)];
    out.push(format!("{}", link.probe_triggered().await?));
    link.shift(0.0, 0.0, -0.5).await?;
    out.push(format!("{}", link.probe_triggered().await?));
    out.push(format!("{:?}", link.where_().await?));
    Ok(out)
}

async fn record(path: &std::path::Path) -> Vec<String> {
    let (io, fake) = spawn(script());
    let header = CaptureHeader::new("/dev/fake0", Some(SerialSettings::new("/dev/fake0")));
    let io = Capturing::create(io, path, &header).unwrap();
    let mut link = Link::connect(io, "/dev/fake0", LinkConfig::default()).await.unwrap();
    let results = session(&mut link).await.unwrap();
    drop(link);
    fake.await.unwrap().unwrap();
    results
}

#[tokio::test(start_paused = true)]
async fn a_captured_session_replays_to_the_same_results() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.capture");
    let original = record(&path).await;

    let capture = CaptureFile::load(&path).unwrap();
    assert_eq!(capture.damage, None);
    assert_eq!(capture.header.probecal, env!("CARGO_PKG_VERSION"));
    assert_eq!(capture.header.serial.as_ref().map(|s| (s.baud, s.data_bits, s.stop_bits)), Some((9600, 8, 1)));
    let host = String::from_utf8_lossy(&capture.stream(Direction::Host)).into_owned();
    assert_eq!(host.matches("DO MOVES SHIFT(HERE BY 0,0,-0.5)\r").count(), 1);
    // Offsets are kept: the lost reply cost the cold motion wait (10 s,
    // no motion measured yet).
    assert!(capture.records.last().unwrap().at >= std::time::Duration::from_secs(10));

    let (replay, handle) = Replay::new(&capture, Pace::AsFastAsPossible);
    let mut link = Link::connect(replay, "replay", LinkConfig::default()).await.unwrap();
    let replayed = session(&mut link).await.unwrap();
    assert_eq!(replayed, original);
    assert_eq!(handle.divergence(), None);
    assert!(handle.finished(), "{:?}", handle.host_progress());
}

#[tokio::test(start_paused = true)]
async fn the_first_divergence_is_reported_with_offset_expected_and_got() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.capture");
    record(&path).await;
    let capture = CaptureFile::load(&path).unwrap();
    let (replay, handle) = Replay::new(&capture, Pace::AsFastAsPossible);
    let mut link = Link::connect(replay, "replay", LinkConfig::default()).await.unwrap();
    link.where_().await.unwrap();
    // The recorded agent asked for the probe; this one asks for STATUS.
    let err = link.status().await.unwrap_err();
    let d = handle.divergence().expect("a divergence");
    let host = capture.stream(Direction::Host);
    let at = String::from_utf8_lossy(&host).find("DO TYPE").unwrap();
    assert_eq!(d.offset, at);
    assert!(d.expected.contains("DO TYPE") && d.got.starts_with("STATUS"), "{d}");
    assert!(err.to_string().contains("diverged at host byte"), "{err}");
}

#[tokio::test(start_paused = true)]
async fn a_truncated_capture_says_where_it_breaks_and_what_came_before_replays() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.capture");
    record(&path).await;
    let full = std::fs::read(&path).unwrap();
    // Cut in the middle of the line holding the second WHERE reply, as a kill
    // during a write would.
    let text = String::from_utf8_lossy(&full);
    let cut = text.match_indices("-300.50").next().unwrap().0;
    let lines_before = text[..cut].matches('\n').count();
    std::fs::write(&path, &full[..cut]).unwrap();

    let capture = CaptureFile::load(&path).unwrap();
    let damage = capture.damage.clone().expect("damage reported");
    assert_eq!(damage.line, lines_before + 1);
    assert!(damage.reason.contains("truncated"), "{damage}");
    assert!(damage.to_string().contains("session.capture"), "{damage}");

    // The session up to the cut replays; then the controller "hangs up".
    let (replay, _) = Replay::new(&capture, Pace::AsFastAsPossible);
    let mut link = Link::connect(replay, "replay", LinkConfig::default()).await.unwrap();
    assert_eq!(link.where_().await.unwrap(), A);
    assert!(!link.probe_triggered().await.unwrap());
    assert!(matches!(link.shift(0.0, 0.0, -0.5).await, Err(LinkError::Closed { .. })));
}

#[test]
fn a_corrupt_record_or_header_is_an_error_naming_the_line() {
    let header = serde_json::to_string(&CaptureHeader::new("p", None)).unwrap();
    let good = r#"{"t_us":5,"d":"h","b":"WHERE\r"}"#;
    let cases = [
        (format!("{header}\n{good}\n{{\"t_us\":9,\"d\":\"x\",\"b\":\"\"}}\n{good}\n"), 3, "corrupt"),
        (format!("{header}\n{good}\n{{\"t_us\":1,\"d\":\"c\",\"b\":\"\\u0100\"}}\n"), 3, "U+00FF"),
        (format!("{header}\n{good}\n{{\"t_us\":1,\"d\":\"c\",\"b\":\"x\"}}\n"), 3, "goes back"),
    ];
    for (text, line, why) in cases {
        let c = CaptureFile::read(text.as_bytes(), "t.capture").unwrap();
        let d = c.damage.expect("damage");
        assert_eq!((d.line, c.records.len()), (line, 1), "{d}");
        assert!(d.reason.contains(why), "{d}");
    }
    let e = CaptureFile::read(&b"{\"format\":\"pcap\"}\n"[..], "t.capture").unwrap_err();
    assert_eq!(e.line, 1);
    let e = CaptureFile::read(&b""[..], "t.capture").unwrap_err();
    assert!(e.reason.contains("no header"));
}

#[tokio::test]
async fn the_capture_is_on_disk_as_it_goes() {
    use tokio::io::AsyncWriteExt;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("live.capture");
    let (a, _b) = tokio::io::duplex(1024);
    let mut io = Capturing::create(a, &path, &CaptureHeader::new("p", None)).unwrap();
    io.write_all(b"WHERE\r").await.unwrap();
    // Still open, never flushed by us: a kill now would leave this on disk.
    let c = CaptureFile::read(std::fs::read(&path).unwrap().as_slice(), "live").unwrap();
    assert_eq!((c.damage.clone(), c.stream(Direction::Host)), (None, b"WHERE\r".to_vec()));
}

#[tokio::test(start_paused = true)]
async fn realtime_replay_keeps_the_recorded_pace() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("session.capture");
    let original = record(&path).await;
    let capture = CaptureFile::load(&path).unwrap();
    let last = capture.records.last().unwrap().at;
    let start = tokio::time::Instant::now();
    let (replay, handle) = Replay::new(&capture, Pace::Realtime);
    let mut link = Link::connect(replay, "replay", LinkConfig::default()).await.unwrap();
    assert_eq!(session(&mut link).await.unwrap(), original);
    assert!(handle.finished());
    // The last controller chunk came no earlier than it did in the recording.
    assert!(start.elapsed() >= last, "{:?} < {last:?}", start.elapsed());
}

#[tokio::test(start_paused = true)]
async fn open_names_the_port_it_cannot_open() {
    let settings = SerialSettings::new("/dev/probecal-no-such-port");
    let err = probecal::link::val2::open(&settings, LinkConfig::default(), None).await.err().expect("no such port");
    assert!(matches!(&err, LinkError::Open(e) if e.port == settings.path), "{err}");
    assert!(err.to_string().contains("/dev/probecal-no-such-port"));
}
