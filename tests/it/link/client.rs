//! The link against the scripted fake controller, under tokio's paused clock:
//! every fault on the line ends in a clear error or a clean recovery, never a
//! hang, and no motion is executed twice.

use std::time::Duration;

use probecal::link::val2::dialect::{CR, ControllerError, Reply, Target};
use probecal::agent::Readings;
use probecal::link::val2::{LineFault, Link, LinkConfig, LinkError};

use super::fake::{Step, Transcript, exchange, exchange_raw, expect, lost_reply, send, spawn, sync};

const PORT: &str = "/dev/fake0";

const HOME: Readings = Readings { location: [400.0, 150.0, -300.0, 0.0, 90.0, 0.0], joints_deg: [10.0, -40.0, 170.0, 0.0, 40.0, 10.0] };
const BELOW: Readings = Readings { location: [400.0, 150.0, -300.5, 0.0, 90.0, 0.0], joints_deg: [10.0, -40.05, 170.09, 0.0, 40.04, 10.0] };

fn where_reply(w: &Readings) -> Reply {
    Reply::Where { location: w.location, joints: w.joints_deg }
}

/// Runs `body` against a fake playing `script` (sync first), then checks that
/// the host kept to the script.
async fn with_fake<T>(script: Vec<Step>, body: impl AsyncFnOnce(&mut Link<tokio::io::DuplexStream>) -> T) -> (T, Transcript) {
    let mut all = sync();
    all.extend(script);
    let (io, fake) = spawn(all);
    let mut link = Link::connect(io, PORT, LinkConfig::default()).await.expect("connect");
    let out = body(&mut link).await;
    drop(link);
    let transcript = fake.await.unwrap().unwrap_or_else(|e| panic!("the host left the script: {e}"));
    (out, transcript)
}

/// `WHERE` read twice with the same answer: what settles a motion whose reply
/// was lost (`Link::where_confirmed`).
fn confirmed(w: &Readings) -> Vec<Step> {
    concat(vec![exchange("WHERE", &where_reply(w)), exchange("WHERE", &where_reply(w))])
}

fn concat(parts: Vec<Vec<Step>>) -> Vec<Step> {
    parts.into_iter().flatten().collect()
}

#[tokio::test(start_paused = true)]
async fn where_parses_and_stale_input_on_connect_is_flushed() {
    // Output left over from before we connected: it must not be taken for a reply.
    let mut script = vec![send("*Aborted*\r\n.junk")];
    script.extend(sync());
    script.extend(exchange("WHERE", &where_reply(&HOME)));
    let (io, fake) = spawn(script);
    let mut link = Link::connect(io, PORT, LinkConfig::default()).await.unwrap();
    assert_eq!(link.where_().await.unwrap(), HOME);
    drop(link);
    fake.await.unwrap().unwrap();
}

#[tokio::test(start_paused = true)]
async fn the_typed_api_speaks_the_spec() {
    let status = probecal::link::val2::dialect::Status {
        power: true,
        calibrated: true,
        speed: 50.0,
        accuracy: probecal::link::val2::dialect::Accuracy::Fine,
        tool: [0.0, 0.0, 302.34, 0.0, 0.0, 0.0],
        probe: probecal::link::val2::dialect::ProbeState::Off,
        last_error: None,
        clock_s: None,
    };
    let script = concat(vec![
        exchange("ENABLE POWER", &Reply::Ok),
        exchange("CALIBRATE", &Reply::Ok),
        exchange("SPEED 50 ALWAYS", &Reply::Ok),
        exchange("TOOL TRANS(0,0,302.34,0,0,0)", &Reply::Ok),
        exchange("TOOL", &Reply::Tool([0.0, 0.0, 302.34, 0.0, 0.0, 0.0])),
        exchange("FINE ALWAYS", &Reply::Ok),
        exchange("DO MOVE #start", &Reply::Ok),
        exchange("DO TYPE SIG(1001)", &Reply::Signal(false)),
        exchange("DO MOVES SHIFT(HERE BY 0,0,-0.5)", &Reply::Ok),
        exchange("DO TYPE SIG(1001)", &Reply::Signal(true)),
        exchange("HERE #touch[0]", &Reply::Ok),
        exchange("STATUS", &Reply::Status(status.clone())),
        exchange("DELAY 0.5", &Reply::Ok),
    ]);
    let (r, t) = with_fake(script, async |l| {
        l.enable_power().await?;
        l.calibrate().await?;
        l.speed(50.0).await?;
        l.set_tool([0.0, 0.0, 302.34, 0.0, 0.0, 0.0]).await?;
        assert_eq!(l.tool().await?, [0.0, 0.0, 302.34, 0.0, 0.0, 0.0]);
        l.fine().await?;
        l.move_to(Target::Named(probecal::link::val2::LocationName::PrecisionPoint("start".into()))).await?;
        assert!(!l.probe_triggered().await?);
        l.shift(0.0, 0.0, -0.5).await?;
        assert!(l.probe_triggered().await?);
        l.here(probecal::link::val2::LocationName::PrecisionPoint("touch[0]".into())).await?;
        assert_eq!(l.status().await?, status);
        l.delay(0.5).await?;
        Ok::<_, LinkError>(())
    })
    .await;
    r.unwrap();
    assert_eq!(t.executed("DO MOVES SHIFT(HERE BY 0,0,-0.5)"), 1);
}

#[tokio::test(start_paused = true)]
async fn an_error_line_is_a_typed_error_naming_the_command_and_port_and_is_not_retried() {
    let line = "DO MOVES TRANS(2000,0,0,0,90,0)";
    let script = exchange(line, &Reply::Error(ControllerError::LocationOutOfRange));
    let (r, t) = with_fake(script, async |l| l.moves_to(Target::Trans([2000.0, 0.0, 0.0, 0.0, 90.0, 0.0])).await).await;
    let err = r.unwrap_err();
    assert_eq!(err.controller_error(), Some(&ControllerError::LocationOutOfRange));
    let msg = err.to_string();
    assert!(msg.contains(line) && msg.contains(PORT) && msg.contains("*Location out of range*"), "{msg}");
    assert_eq!(t.executed(line), 1);
}

#[tokio::test(start_paused = true)]
async fn a_garbled_query_reply_is_retried() {
    let mut garbled = where_reply(&HOME).format().into_bytes();
    let k = garbled.iter().position(|b| *b == b'4').unwrap();
    garbled[k] = 0xB5;
    let script = concat(vec![exchange_raw("WHERE", &garbled), sync(), exchange("WHERE", &where_reply(&HOME))]);
    let (r, _) = with_fake(script, async |l| l.where_().await).await;
    assert_eq!(r.unwrap(), HOME);
}

#[tokio::test(start_paused = true)]
async fn a_lost_query_reply_times_out_and_is_retried() {
    let start = tokio::time::Instant::now();
    let script = concat(vec![lost_reply("DO TYPE SIG(1001)"), sync(), exchange("DO TYPE SIG(1001)", &Reply::Signal(true))]);
    let (r, _) = with_fake(script, async |l| l.probe_triggered().await).await;
    assert!(r.unwrap());
    // The query timeout of the spec (2 s to the first byte), not a motion's.
    let waited = start.elapsed();
    assert!(waited >= Duration::from_secs(2) && waited < Duration::from_secs(10), "{waited:?}");
}

#[tokio::test(start_paused = true)]
async fn delayed_bytes_within_the_idle_timeout_are_not_a_fault() {
    let text = where_reply(&HOME).format().into_bytes();
    let (a, b) = text.split_at(text.len() / 2);
    let script = vec![
        expect("WHERE"),
        send("WH"),
        Step::Wait(Duration::from_millis(400)),
        send("ERE"),
        expect([CR]),
        send("\r\n"),
        Step::Wait(Duration::from_millis(1500)),
        send(a),
        Step::Wait(Duration::from_millis(900)),
        send(b),
    ];
    let (r, _) = with_fake(script, async |l| l.where_().await).await;
    assert_eq!(r.unwrap(), HOME);
}

#[tokio::test(start_paused = true)]
async fn a_reply_that_never_ends_is_given_up_on_after_the_retries() {
    let mut script = Vec::new();
    let attempts = LinkConfig::default().retries + 1;
    for _ in 0..attempts {
        script.extend(exchange_raw("WHERE", b"     X  Y"));
        script.extend(sync());
    }
    let (r, t) = with_fake(script, async |l| l.where_().await).await;
    match r.unwrap_err() {
        LinkError::Exhausted { command, port, attempts, fault: LineFault::ReplyTimeout { got, .. } } => {
            assert_eq!((command.as_str(), port.as_str()), ("WHERE", PORT));
            assert_eq!(attempts, LinkConfig::default().retries + 1);
            assert!(got.contains("X  Y"), "{got}");
        }
        e => panic!("{e}"),
    }
    assert_eq!(t.executed("WHERE"), attempts as usize);
}

#[tokio::test(start_paused = true)]
async fn a_dead_line_is_reported_naming_the_port_without_hanging() {
    let (io, fake) = spawn(vec![Step::Silent]);
    let start = tokio::time::Instant::now();
    let err = Link::connect(io, PORT, LinkConfig::default()).await.err().expect("a dead line must not connect");
    assert!(matches!(&err, LinkError::DeadLine { port, attempts: 5, .. } if port == PORT), "{err}");
    assert!(err.to_string().contains(PORT));
    assert!(start.elapsed() < Duration::from_secs(60));
    fake.await.unwrap().unwrap();
}

#[tokio::test(start_paused = true)]
async fn a_line_that_goes_dead_mid_session_is_reported() {
    let script = vec![expect("WHERE"), Step::Silent];
    let (r, _) = with_fake(script, async |l| l.where_().await).await;
    let err = r.unwrap_err();
    assert!(matches!(&err, LinkError::DeadLine { port, .. } if port == PORT), "{err}");
}

#[tokio::test(start_paused = true)]
async fn a_hangup_is_reported_as_a_closed_line() {
    let script = vec![expect("WHERE"), Step::Hangup];
    let (r, _) = with_fake(script, async |l| l.where_().await).await;
    assert!(matches!(r.unwrap_err(), LinkError::Closed { port } if port == PORT));
}

#[tokio::test(start_paused = true)]
async fn an_echo_mismatch_cancels_the_line_before_it_runs_and_sends_it_again() {
    let line = "DO MOVES SHIFT(HERE BY 0,0,-0.5)";
    // The controller got `-7.5`: its echo shows it, the host cancels with
    // Ctrl-U before the CR, so the wrong step is never executed.
    let script = concat(vec![vec![expect(line), send(line.replace("-0.5", "-7.5"))], sync(), exchange(line, &Reply::Ok)]);
    let (r, t) = with_fake(script, async |l| l.shift(0.0, 0.0, -0.5).await).await;
    r.unwrap();
    assert_eq!(t.executed(line), 1);
}

#[tokio::test(start_paused = true)]
async fn a_lost_motion_reply_is_settled_by_where_showing_the_target() {
    let target = BELOW.location;
    let line = "DO MOVES TRANS(400,150,-300.5,0,90,0)";
    let start = tokio::time::Instant::now();
    let script = concat(vec![lost_reply(line), sync(), confirmed(&BELOW)]);
    let (r, t) = with_fake(script, async |l| l.moves_to(Target::Trans(target)).await).await;
    r.unwrap();
    assert_eq!(t.executed(line), 1, "a motion whose reply was lost must not be sent again");
    // Before any motion is measured it waits the cold motion wait (10 s,
    // pace.rs), not the query's 2 s, before resynchronising; and not the
    // spec's 120 s, which cost a run two minutes for one lost prompt: the
    // resynchronisation, answered at once by an idle controller, found the
    // prompt lost rather than the arm still moving.
    let waited = start.elapsed();
    assert!(waited >= Duration::from_secs(10) && waited < Duration::from_secs(12), "waited {waited:?}");
}

#[tokio::test(start_paused = true)]
async fn a_motion_still_running_past_its_timeout_is_waited_for_not_resent() {
    let line = "DO MOVES TRANS(400,150,-300.5,0,90,0)";
    // The controller holds the host's Ctrl-U CR until the motion ends, then
    // prints the motion's prompt and answers them: the motion's own OK came,
    // late, so no WHERE is needed to settle it (and it is never sent again).
    let script = concat(vec![lost_reply(line), vec![Step::Wait(Duration::from_secs(125)), expect([probecal::link::val2::dialect::CTRL_U, CR]), send(".\r\n.\r\n.")]]);
    let (r, t) = with_fake(script, async |l| l.moves_to(Target::Trans(BELOW.location)).await).await;
    r.unwrap();
    assert_eq!(t.executed(line), 1);
}

/// A motion that outlasts more than one of the host's resynchronisation
/// attempts: the controller holds both Ctrl-U CRs until the arm stops, then
/// prints the motion's prompt and answers them in turn, the second a little
/// after the first. The motion counts as done (its OK came), and the next
/// command goes out only once the second answer is in, so it cannot read
/// that answer as its echo (the default `run --sim` stopped at its first y
/// touch on a late answer: "echo mismatch … echoed \r").
#[tokio::test(start_paused = true)]
async fn a_motion_outlasting_two_resync_attempts_leaves_no_late_answer_for_the_next_command() {
    let line = "DO MOVES TRANS(400,150,-300.5,0,90,0)";
    let script = concat(vec![
        lost_reply(line),
        vec![
            expect([probecal::link::val2::dialect::CTRL_U, CR]),
            // Longer than the wait for the first byte after a Ctrl-U CR: the
            // host writes a second one.
            Step::Wait(Duration::from_secs(130)),
            expect([probecal::link::val2::dialect::CTRL_U, CR]),
            send(".\r\n.\r\n."),
            Step::Wait(Duration::from_millis(20)),
            send("\r\n.\r\n."),
        ],
        exchange("WHERE", &where_reply(&BELOW)),
    ]);
    let (r, t) = with_fake(script, async |l| {
        l.moves_to(Target::Trans(BELOW.location)).await?;
        let w = l.where_().await?;
        Ok::<_, LinkError>((w, l.stats()))
    })
    .await;
    let (w, stats) = r.unwrap();
    assert_eq!(w.location, BELOW.location);
    assert_eq!(t.executed(line), 1);
    // One resynchronisation (the motion's), no fault: the WHERE after it read
    // its own echo, not the late answer (which it would have taken for a
    // line end in its echo, and resynchronised again).
    assert_eq!((stats.resyncs, stats.faults), (1, 0), "{stats:?}");
}

#[tokio::test(start_paused = true)]
async fn a_lost_motion_reply_with_the_arm_unmoved_is_sent_once_more() {
    let line = "DO MOVES SHIFT(HERE BY 0,0,-0.5)";
    let script = concat(vec![
        exchange("WHERE", &where_reply(&HOME)),
        lost_reply(line),
        sync(),
        confirmed(&HOME),
        exchange(line, &Reply::Ok),
    ]);
    let (r, t) = with_fake(script, async |l| {
        l.where_().await?;
        l.shift(0.0, 0.0, -0.5).await
    })
    .await;
    r.unwrap();
    assert_eq!(t.executed(line), 2, "sent again only after WHERE showed it had not run");
}

#[tokio::test(start_paused = true)]
async fn a_shift_whose_reply_was_lost_counts_as_done_when_where_shows_the_step() {
    let line = "DO MOVES SHIFT(HERE BY 0,0,-0.5)";
    let script = concat(vec![exchange("WHERE", &where_reply(&HOME)), lost_reply(line), sync(), confirmed(&BELOW)]);
    let (r, t) = with_fake(script, async |l| {
        l.where_().await?;
        l.shift(0.0, 0.0, -0.5).await
    })
    .await;
    r.unwrap();
    assert_eq!(t.executed(line), 1);
}

#[tokio::test(start_paused = true)]
async fn a_garbled_motion_reply_with_the_arm_elsewhere_is_unconfirmed_and_not_resent() {
    let line = "DO MOVES SHIFT(HERE BY 0,0,-0.5)";
    let halfway = Readings { location: [400.0, 150.0, -300.2, 0.0, 90.0, 0.0], joints_deg: [10.0, -40.01, 170.01, 0.0, 40.0, 10.0] };
    let script = concat(vec![
        exchange("WHERE", &where_reply(&HOME)),
        exchange_raw(line, b"*Pr\xB5be damaged*\r\n."),
        sync(),
        confirmed(&halfway),
    ]);
    let (r, t) = with_fake(script, async |l| {
        l.where_().await?;
        l.shift(0.0, 0.0, -0.5).await
    })
    .await;
    match r.unwrap_err() {
        LinkError::MotionUnconfirmed { command, port, now, fault: LineFault::Garbled(_) } => {
            assert_eq!((command.as_str(), port.as_str(), now), (line, PORT, halfway));
        }
        e => panic!("{e}"),
    }
    assert_eq!(t.executed(line), 1);
}

#[tokio::test(start_paused = true)]
async fn a_lost_reply_to_a_named_target_is_checked_against_its_listing() {
    let line = "DO MOVE #start";
    let listed = Reply::Listing(vec![probecal::link::val2::dialect::ListedLocation {
        name: probecal::link::val2::LocationName::PrecisionPoint("start".into()),
        values: HOME.joints_deg,
    }]);
    // The listing is read until two agree, as WHERE is: a spoilt digit in it
    // must not make a motion that ran look as if it had not.
    let script = concat(vec![lost_reply(line), sync(), confirmed(&HOME), exchange("LISTL #start", &listed), exchange("LISTL #start", &listed)]);
    let (r, t) = with_fake(script, async |l| l.move_to(Target::Named(probecal::link::val2::LocationName::PrecisionPoint("start".into()))).await).await;
    r.unwrap();
    assert_eq!(t.executed(line), 1);
}

#[tokio::test(start_paused = true)]
async fn an_echo_that_ends_the_line_early_is_treated_as_possibly_executed() {
    // A byte turned into CR: the controller ran a truncated line. The host must
    // not assume it did nothing.
    let line = "DO MOVE #start2";
    let script = concat(vec![
        vec![expect(line), send("DO MOVE #start\r\n*Undefined location*\r\n.")],
        sync(),
        confirmed(&BELOW),
        exchange("LISTL #start2", &Reply::Listing(vec![probecal::link::val2::dialect::ListedLocation {
            name: probecal::link::val2::LocationName::PrecisionPoint("start2".into()),
            values: HOME.joints_deg,
        }])),
        exchange("LISTL #start2", &Reply::Listing(vec![probecal::link::val2::dialect::ListedLocation {
            name: probecal::link::val2::LocationName::PrecisionPoint("start2".into()),
            values: HOME.joints_deg,
        }])),
    ]);
    let (r, _) = with_fake(script, async |l| l.move_to(Target::Named(probecal::link::val2::LocationName::PrecisionPoint("start2".into()))).await).await;
    assert!(matches!(r.unwrap_err(), LinkError::MotionUnconfirmed { fault: LineFault::EchoMismatch { .. }, .. }));
}

#[tokio::test(start_paused = true)]
async fn a_reply_of_the_wrong_kind_is_a_fault_not_an_answer() {
    let script = concat(vec![exchange("WHERE", &Reply::Signal(true)), sync(), exchange("WHERE", &where_reply(&HOME))]);
    let (r, _) = with_fake(script, async |l| l.where_().await).await;
    assert_eq!(r.unwrap(), HOME);
}

#[tokio::test(start_paused = true)]
async fn bad_arguments_are_refused_before_anything_is_sent() {
    let (r, t) = with_fake(vec![], async |l| l.shift(f64::NAN, 0.0, 0.0).await).await;
    assert!(matches!(r.unwrap_err(), LinkError::Encode { .. }));
    assert_eq!(t.host.iter().filter(|b| **b == b'D').count(), 0);
}

#[tokio::test(start_paused = true)]
async fn a_motion_dropped_by_the_caller_is_followed_by_resync_and_where() {
    let line = "DO MOVES SHIFT(HERE BY 0,0,-0.5)";
    let script = concat(vec![
        lost_reply(line),
        // The motion takes 10 s; the host's Ctrl-U CR is held until it ends.
        vec![Step::Wait(Duration::from_secs(10)), send("."), expect([probecal::link::val2::dialect::CTRL_U, CR]), send("\r\n.\r\n.")],
        exchange("WHERE", &where_reply(&BELOW)),
    ]);
    let (r, t) = with_fake(script, async |l| {
        // The caller gives up on the motion after a second (a shutdown, say).
        assert!(tokio::time::timeout(Duration::from_secs(1), l.shift(0.0, 0.0, -0.5)).await.is_err());
        l.resync().await?;
        l.where_().await
    })
    .await;
    assert_eq!(r.unwrap(), BELOW);
    assert_eq!(t.executed(line), 1);
}

/// A dropped digit still parses (`400.00` → `40.00`): a spoilt reading among
/// clean ones is outvoted (three clean against one: a margin of two), and two
/// readings spoilt the same way do not outvote the clean ones.
#[tokio::test(start_paused = true)]
async fn where_confirmed_outvotes_spoilt_readings_field_by_field() {
    let mut spoilt = HOME;
    spoilt.location[0] = 40.0;
    let script = concat(vec![exchange("WHERE", &where_reply(&HOME)), exchange("WHERE", &where_reply(&spoilt)), exchange("WHERE", &where_reply(&HOME)), exchange("WHERE", &where_reply(&HOME))]);
    let (r, t) = with_fake(script, async |l| l.where_confirmed().await).await;
    assert_eq!(r.unwrap(), HOME);
    assert_eq!(t.executed("WHERE"), 4);
    // Spoilt, clean, spoilt the same way: not yet; then two clean readings.
    let script = concat(vec![exchange("WHERE", &where_reply(&spoilt)), exchange("WHERE", &where_reply(&HOME)), exchange("WHERE", &where_reply(&spoilt))]);
    let script = concat(vec![script, exchange("WHERE", &where_reply(&HOME)), exchange("WHERE", &where_reply(&HOME)), exchange("WHERE", &where_reply(&HOME))]);
    let (r, t) = with_fake(script, async |l| l.where_confirmed().await).await;
    assert_eq!(r.unwrap(), HOME);
    assert_eq!(t.executed("WHERE"), 6, "4 clean against 2 spoilt");
}

/// Each field is voted on by itself: readings spoilt in different fields
/// confirm the clean values without any two of them being equal.
#[test]
fn consensus_is_taken_field_by_field() {
    use probecal::link::val2::consensus;
    let clean = [1.0, 2.0, 3.0];
    assert_eq!(consensus(&[clean, clean]), Some(clean));
    assert_eq!(consensus(&[clean]), None);
    let readings = [[9.0, 2.0, 3.0], [1.0, 9.0, 3.0], [1.0, 2.0, 9.0], [1.0, 2.0, 3.0], [1.0, 2.0, 3.0]];
    assert_eq!(consensus(&readings), Some(clean));
    assert_eq!(consensus(&readings[..3]), None, "each field 2 against 1: no margin of two");
}

/// A line on which no two readings ever agree is given up on after
/// `confirm_readings` attempts, with an error naming the port and the count.
#[tokio::test(start_paused = true)]
async fn where_readings_that_never_agree_stop_with_a_typed_error_naming_the_port() {
    let n = LinkConfig::default().confirm_readings;
    let script = (0..n)
        .flat_map(|k| {
            let mut w = HOME;
            w.location[0] += f64::from(k) * 0.01;
            exchange("WHERE", &where_reply(&w))
        })
        .collect();
    let (r, t) = with_fake(script, async |l| l.where_confirmed().await).await;
    match r.unwrap_err() {
        e @ LinkError::Unsteady { .. } => {
            let LinkError::Unsteady { ref port, attempts, readings, faults, .. } = e else { unreachable!() };
            assert_eq!((port.as_str(), attempts, readings, faults), (PORT, n, n, 0));
            assert!(e.to_string().contains(PORT), "{e}");
        }
        e => panic!("{e}"),
    }
    assert_eq!(t.executed("WHERE"), n as usize);
}

/// A shift's reply lost with no WHERE since the last motion: where the last
/// MOVES left the arm, plus the step, is what WHERE must show for the shift to
/// count as done, and it is not sent again.
#[tokio::test(start_paused = true)]
async fn a_lost_shift_reply_after_a_completed_moves_is_settled_by_the_reckoned_location() {
    let moves = "DO MOVES TRANS(400,150,-300,0,90,0)";
    let line = "DO MOVES SHIFT(HERE BY 0,0,-0.5)";
    let script = concat(vec![exchange(moves, &Reply::Ok), lost_reply(line), sync(), confirmed(&BELOW)]);
    let (r, t) = with_fake(script, async |l| {
        l.moves_to(Target::Trans(HOME.location)).await?;
        l.shift(0.0, 0.0, -0.5).await
    })
    .await;
    r.unwrap();
    assert_eq!(t.executed(line), 1);
}

/// A motion far longer than the session's recent ones: four 100 ms steps pace
/// the wait for a motion's reply to 0.44 s (40 ms + a byte + 4 × 100 ms), and
/// the resynchronisation that follows must outwait the arm, not give up after
/// its five paced attempts (5 s: the line was called dead while a 20 s motion
/// ran). Its waits double, 0.88 s (stretched by the reply's timeout), 1.8,
/// 3.5, 7.1 and 14.1 s, so five Ctrl-U CRs are written before the arm stops
/// at 20 s; the controller then prints the motion's prompt and answers each
/// in turn, and the motion counts as done on its own late prompt, sent once.
#[tokio::test(start_paused = true)]
async fn a_motion_far_longer_than_the_recent_ones_is_waited_for() {
    let short = "DO MOVES SHIFT(HERE BY 0,0,-0.5)";
    let long = "DO MOVES TRANS(400,150,-300.5,0,90,0)";
    let mut script = Vec::new();
    for _ in 0..4 {
        script.extend(vec![expect(short), send(short), expect([CR]), send("\r\n"), Step::Wait(Duration::from_millis(100)), send(".")]);
    }
    script.extend(vec![expect(long), send(long), expect([CR]), send("\r\n"), Step::Wait(Duration::from_secs(20))]);
    let answers = 5;
    script.extend((0..answers).map(|_| expect([probecal::link::val2::dialect::CTRL_U, CR])));
    script.push(send(format!(".{}", "\r\n.\r\n.".repeat(answers))));
    let start = tokio::time::Instant::now();
    let (r, t) = with_fake(script, async |l| {
        for _ in 0..4 {
            l.shift(0.0, 0.0, -0.5).await?;
        }
        let before = start.elapsed();
        l.moves_to(Target::Trans(BELOW.location)).await?;
        Ok::<_, LinkError>((before, start.elapsed(), l.stats()))
    })
    .await;
    let (before, after, stats) = r.unwrap();
    assert!(after - before >= Duration::from_secs(20), "the long motion took {:?}", after - before);
    assert_eq!(t.executed(long), 1);
    assert_eq!(t.executed(short), 4);
    assert_eq!(stats.resyncs, 1, "{stats:?}");
}
