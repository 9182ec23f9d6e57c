//! Property tests of the VAL II dialect (`protocols/val2/spec.md`): commands
//! round-trip through encode and parse; replies round-trip through format and
//! the incremental parser; a reply fed one byte at a time parses as the whole;
//! and neither parser panics on arbitrary input.

use probecal::link::val2::dialect::*;
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

fn runner(cases: u32) -> TestRunner {
    // A fixed seed: CI runs what a developer ran.
    TestRunner::new_with_rng(Config { cases, failure_persistence: None, ..Config::default() }, TestRng::from_seed(RngAlgorithm::ChaCha, &[11; 32]))
}

/// A value on the grid of `decimals` decimals, so that printing at that
/// resolution and reading back gives the same f64.
fn grid(range: i64, decimals: u32) -> impl Strategy<Value = f64> {
    let scale = 10f64.powi(decimals as i32);
    (-range..=range).prop_map(move |k| k as f64 / scale)
}

fn name() -> impl Strategy<Value = String> {
    ("[a-z][a-z0-9._]{0,14}", prop::option::of(0u32..=9999)).prop_map(|(n, i)| match i {
        Some(i) => format!("{n}[{i}]"),
        None => n,
    })
}

fn location_name() -> impl Strategy<Value = LocationName> {
    (name(), any::<bool>()).prop_map(|(n, p)| if p { LocationName::PrecisionPoint(n) } else { LocationName::Transformation(n) })
}

fn six(decimals: u32) -> impl Strategy<Value = [f64; 6]> {
    prop::array::uniform6(grid(20_000_000, decimals))
}

fn target() -> impl Strategy<Value = Target> {
    prop_oneof![
        location_name().prop_map(Target::Named),
        six(4).prop_map(Target::Trans),
        prop::array::uniform3(grid(10_000_000, 4)).prop_map(Target::Shift),
    ]
}

fn command() -> impl Strategy<Value = Command> {
    prop_oneof![
        Just(Command::Blank),
        Just(Command::Where),
        location_name().prop_map(Command::Here),
        target().prop_map(Command::Move),
        target().prop_map(Command::Moves),
        ((1i64..=10000).prop_map(|k| k as f64 / 100.0), any::<bool>()).prop_map(|(percent, always)| Command::Speed { percent, always }),
        Just(Command::ShowTool),
        six(4).prop_map(|v| Command::SetTool(ToolSource::Trans(v))),
        name().prop_map(|n| Command::SetTool(ToolSource::Named(n))),
        any::<bool>().prop_map(|always| Command::Fine { always }),
        any::<bool>().prop_map(|always| Command::Coarse { always }),
        (1001i32..=1032, any::<bool>()).prop_map(|(n, neg)| Command::TypeSignal(if neg { -n } else { n })),
        prop::collection::vec(location_name(), 0..4).prop_map(Command::ListL),
        (name(), name(), any::<bool>()).prop_map(|(a, b, p)| if p {
            Command::Point { to: LocationName::PrecisionPoint(a), from: LocationName::PrecisionPoint(b) }
        } else {
            Command::Point { to: LocationName::Transformation(a), from: LocationName::Transformation(b) }
        }),
        Just(Command::EnablePower),
        Just(Command::DisablePower),
        Just(Command::Calibrate),
        Just(Command::Status),
        Just(Command::Abort),
        (0i64..=600).prop_map(|k| Command::Delay(k as f64 / 10.0)),
        (1001i32..=1032, any::<bool>()).prop_map(|(n, on)| Command::ReactI(if on { n } else { -n })),
    ]
}

fn reply() -> impl Strategy<Value = Reply> {
    let tr = || (prop::array::uniform3(grid(500_000, 2)), prop::array::uniform3(grid(360_000, 3))).prop_map(|(a, b)| [a[0], a[1], a[2], b[0], b[1], b[2]]);
    let jt = || prop::array::uniform6(grid(400_000, 3));
    prop_oneof![
        Just(Reply::Ok),
        (0..15usize).prop_map(|k| Reply::Error(ControllerError::all().nth(k).unwrap())),
        "[A-Za-z][A-Za-z ]{0,20}[A-Za-z]".prop_map(|t| Reply::Error(ControllerError::from_text(&t))),
        (tr(), jt()).prop_map(|(location, joints)| Reply::Where { location, joints }),
        tr().prop_map(Reply::Tool),
        any::<bool>().prop_map(Reply::Signal),
        prop::collection::vec((location_name(), tr(), jt()), 0..6)
            .prop_map(|v| Reply::Listing(v.into_iter().map(|(name, t, j)| ListedLocation { values: if name.is_precision_point() { j } else { t }, name }).collect())),
        (any::<bool>(), any::<bool>(), (1i64..=10000).prop_map(|k| k as f64 / 100.0), any::<bool>(), tr(), 0..3usize, prop::option::of(0..15usize), prop::option::of((0i64..10_000_000).prop_map(|k| k as f64 / 1000.0))).prop_map(
            |(power, calibrated, speed, fine, tool, probe, err, clock_s)| Reply::Status(Status {
                power,
                calibrated,
                speed,
                accuracy: if fine { Accuracy::Fine } else { Accuracy::Coarse },
                tool,
                probe: [ProbeState::Off, ProbeState::On, ProbeState::Damaged][probe],
                last_error: err.map(|k| ControllerError::all().nth(k).unwrap()),
                clock_s,
            })
        ),
    ]
}

/// Feeds `bytes` in the given chunk sizes (cycled), collecting every complete
/// reply; a parser must give the same whatever the chunking.
fn replies_in_chunks(bytes: &[u8], chunks: &[usize]) -> Vec<Result<Reply, ReplyError>> {
    let mut p = ReplyParser::new();
    let mut out = Vec::new();
    let mut rest = bytes;
    let mut k = 0;
    while !rest.is_empty() {
        let n = chunks[k % chunks.len()].clamp(1, rest.len());
        k += 1;
        let mut chunk = &rest[..n];
        rest = &rest[n..];
        while let Progress::Complete { consumed, reply } = p.feed(chunk) {
            out.push(reply);
            chunk = &chunk[consumed..];
        }
    }
    out
}

#[test]
fn commands_round_trip_through_encode_and_parse() {
    runner(2000)
        .run(&command(), |c| {
            let line = c.encode().map_err(|e| TestCaseError::fail(format!("{c:?}: {e}")))?;
            prop_assert!(line.len() <= MAX_LINE);
            prop_assert_eq!(Command::parse(&line), Ok(c.clone()), "line `{}`", line);
            // Case does not matter to the controller.
            prop_assert_eq!(Command::parse(&line.to_ascii_lowercase()), Ok(c), "line `{}`", line.to_ascii_lowercase());
            Ok(())
        })
        .unwrap();
}

#[test]
fn replies_round_trip_through_format_and_parse_whatever_the_chunking() {
    runner(2000)
        .run(&(reply(), prop::collection::vec(1usize..40, 1..5)), |(r, chunks)| {
            let text = r.format();
            prop_assert!(!text.split("\r\n").any(|l| l.starts_with('.') && l.len() > 1), "an output line starts with `.`: {:?}", text);
            prop_assert_eq!(Reply::parse(text.as_bytes()), Ok(r.clone()), "{}", text);
            prop_assert_eq!(replies_in_chunks(text.as_bytes(), &[1]), vec![Ok(r.clone())]);
            prop_assert_eq!(replies_in_chunks(text.as_bytes(), &chunks), vec![Ok(r)]);
            Ok(())
        })
        .unwrap();
}

#[test]
fn the_reply_parser_never_panics_and_is_chunking_independent_on_arbitrary_bytes() {
    // Bytes biased toward the dialect's own alphabet, so that the parser gets
    // deep into its content rules, not only its framing.
    let byte = prop_oneof![any::<u8>(), prop::sample::select(b"\r\n. *-0123456789XYZOATJ:/#Tool".to_vec())];
    runner(3000)
        .run(&(prop::collection::vec(byte, 0..400), prop::collection::vec(1usize..50, 1..4)), |(bytes, chunks)| {
            let whole = replies_in_chunks(&bytes, &[bytes.len().max(1)]);
            prop_assert_eq!(&replies_in_chunks(&bytes, &[1]), &whole);
            prop_assert_eq!(&replies_in_chunks(&bytes, &chunks), &whole);
            let _ = Reply::parse(&bytes);
            Ok(())
        })
        .unwrap();
}

#[test]
fn the_command_parser_never_panics_on_arbitrary_text() {
    let text = prop_oneof!["\\PC{0,140}", "(DO |MOVES? |TRANS\\(|SHIFT\\(HERE BY |SIG\\(|#|[a-z]|[-0-9.,= ()\\[\\]]){0,40}"];
    runner(3000)
        .run(&text, |t| {
            if let Ok(c) = Command::parse(&t) {
                // Whatever parses encodes to a line that parses back to the same
                // line (values may round once to the line's 4 decimals).
                // Re-spelled with the canonical spaces a crammed line may not
                // fit in 127 characters; refusing it is right.
                let line = match c.encode() {
                    Ok(line) => line,
                    Err(EncodeError::TooLong { .. }) => return Ok(()),
                    Err(e) => return Err(TestCaseError::fail(format!("`{t}` parsed to {c:?}, which does not encode: {e}"))),
                };
                let again = Command::parse(&line).map_err(|e| TestCaseError::fail(format!("`{line}` (from `{t}`) does not parse: {e}")))?;
                prop_assert_eq!(again.encode(), Ok(line));
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn every_error_text_of_the_spec_is_read_back_as_itself() {
    for e in ControllerError::all() {
        assert_eq!(Reply::parse(Reply::Error(e.clone()).format().as_bytes()), Ok(Reply::Error(e.clone())));
        assert!(!matches!(e, ControllerError::Other(_)));
    }
    assert_eq!(Reply::parse(b"*Undefined program or variable name*\r\n."), Ok(Reply::Error(ControllerError::Other("Undefined program or variable name".into()))));
}

#[test]
fn the_spec_examples_parse_as_documented() {
    let listing = "           X/#Jt1    Y/#Jt2    Z/#Jt3    O/#Jt4    A/#Jt5    T/#Jt6\r\nloc[7]     604.19     56.15    570.73    42.991   104.348    51.261\r\n#loc[7]     0.000   -74.145   143.465    53.879    54.867    -0.005\r\n.";
    assert_eq!(
        Reply::parse(listing.as_bytes()),
        Ok(Reply::Listing(vec![
            ListedLocation { name: LocationName::Transformation("loc[7]".into()), values: [604.19, 56.15, 570.73, 42.991, 104.348, 51.261] },
            ListedLocation { name: LocationName::PrecisionPoint("loc[7]".into()), values: [0.0, -74.145, 143.465, 53.879, 54.867, -0.005] },
        ]))
    );
    let status = "Power: ON\r\nCalibrated: YES\r\nSpeed: 50\r\nAccuracy: FINE\r\nTool: 0.00 0.00 302.34 0.000 0.000 0.000\r\nProbe: OFF\r\nLast error: *Probe damaged*\r\n.";
    let Ok(Reply::Status(s)) = Reply::parse(status.as_bytes()) else { panic!("status did not parse") };
    assert_eq!((s.power, s.speed, s.tool[2], s.probe, s.last_error), (true, 50.0, 302.34, ProbeState::Off, Some(ControllerError::ProbeDamaged)));
    // V+ prints an extra Hand column; the host picks columns by their words.
    let vplus = "X Y Z O A T Hand\r\n1 2 3 4 5 6 0.000\r\nJ1 J2 J3 J4 J5 J6\r\n0 0 0 0 0 0\r\n.";
    assert_eq!(Reply::parse(vplus.as_bytes()), Ok(Reply::Where { location: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0], joints: [0.0; 6] }));
    // Sections in either order: found by header, not by line number.
    let swapped = "J1 J2 J3 J4 J5 J6\r\n0 0 0 0 0 1\r\nX Y Z O A T\r\n1 2 3 4 5 6\r\n.";
    assert_eq!(Reply::parse(swapped.as_bytes()), Ok(Reply::Where { location: [1.0, 2.0, 3.0, 4.0, 5.0, 6.0], joints: [0.0, 0.0, 0.0, 0.0, 0.0, 1.0] }));
}

#[test]
fn garbled_replies_are_errors_naming_the_line() {
    for (bytes, line) in [
        (&b"X Y Z O A T\r\n1 2 3 4 5 6\r\nJ1 J2 J3 J4 J5 J6\r\n0 0 0 0 0\r\n."[..], 4),
        (b"X Y Z O A T\r\n1 2 3 4 5 6\r\nJ1 J2 J3 J4 J5 J6\r\n0 0 0 0 0 1e3\r\n.", 4),
        (b"X Y Z O A T\r\n1 2 3 4 \xB5 6\r\nJ1 J2 J3 J4 J5 J6\r\n0 0 0 0 0 0\r\n.", 2),
        (b"-7\r\n.", 1),
        (b"*Probe damaged*\r\n-1\r\n.", 2),
        (b"Power: MAYBE\r\n.", 1),
    ] {
        match Reply::parse(bytes) {
            Err(ReplyError::Malformed { line: l, .. }) => assert_eq!(l, line, "{:?}", String::from_utf8_lossy(bytes)),
            other => panic!("{:?} gave {other:?}", String::from_utf8_lossy(bytes)),
        }
    }
}

#[test]
fn malformed_commands_get_the_error_lines_of_the_spec() {
    use ControllerError as E;
    for (line, want) in [
        ("MOVE p1", E::UnknownCommand),
        ("DO JUMP p1", E::UnknownCommand),
        ("C", E::AmbiguousCommand),
        ("SPEED", E::InvalidSyntax),
        ("SPEED 0", E::ValueOutOfRange),
        ("SPEED 101", E::ValueOutOfRange),
        ("DO TYPE SIG(7)", E::ValueOutOfRange),
        ("DO MOVES TRANS(1, 2, 3)", E::InvalidSyntax),
        ("DO MOVES SHIFT(p1 BY 0, 0, 1)", E::InvalidSyntax),
        ("POINT a = #b", E::InvalidSyntax),
        ("HERE 7up", E::InvalidSyntax),
        ("WHERE NOW", E::InvalidSyntax),
        ("DELAY 61", E::ValueOutOfRange),
        ("HERE p\u{e9}", E::InvalidCharacter),
    ] {
        assert_eq!(Command::parse(line).map_err(|e| e.controller_error()), Err(want), "`{line}`");
    }
    let long = format!("HERE {}", "a".repeat(MAX_LINE));
    assert_eq!(Command::parse(&long).map_err(|e| e.controller_error()), Err(E::LineTooLong));
}

#[test]
fn numbers_are_checked_as_they_go_on_the_line() {
    // 0.00001 % would be sent as `SPEED 0`, which the controller refuses.
    assert!(matches!(Command::Speed { percent: 0.00001, always: false }.encode(), Err(EncodeError::OutOfRange { .. })));
    let c = Command::parse("SPEED 0.00006").unwrap();
    assert_eq!(c.encode(), Ok("SPEED 0.0001".into()));
}

#[test]
fn the_host_refuses_to_encode_what_the_controller_would_misread() {
    assert!(matches!(Command::Moves(Target::Trans([f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0])).encode(), Err(EncodeError::NotFinite { .. })));
    assert!(matches!(Command::Here(LocationName::Transformation("Bad Name".into())).encode(), Err(EncodeError::BadName(_))));
    assert!(matches!(Command::Speed { percent: 0.0, always: false }.encode(), Err(EncodeError::OutOfRange { .. })));
    assert!(matches!(Command::Moves(Target::Trans([1e120; 6])).encode(), Err(EncodeError::TooLong { .. })));
}
