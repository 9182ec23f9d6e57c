//! The fuzz targets' bodies (`probecal::fuzz`) as property tests over seeded
//! random bytes: the fuzz crate (`fuzz/`, nightly and libFuzzer, outside the
//! workspace) is not built by CI, but what its targets check runs here on every
//! test run. The inputs lean toward the dialect's own alphabet so that the
//! parsers get past their framing into their content rules.

use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use std::path::Path;

fn runner(cases: u32) -> TestRunner {
    // A fixed seed: CI runs what a developer ran.
    TestRunner::new_with_rng(Config { cases, failure_persistence: None, ..Config::default() }, TestRng::from_seed(RngAlgorithm::ChaCha, &[19; 32]))
}

/// Reply bytes: any byte, or one of the characters replies are made of (CR, LF,
/// the prompt, error asterisks, digits and the header words' letters).
fn reply_bytes() -> impl Strategy<Value = Vec<u8>> {
    let byte = prop_oneof![any::<u8>(), prop::sample::select(b"\r\n. *-0123456789XYZOATJ:/#Tool".to_vec())];
    prop::collection::vec(byte, 0..400)
}

fn regex(pattern: &str) -> proptest::string::RegexGeneratorStrategy<String> {
    proptest::string::string_regex(pattern).unwrap()
}

/// Command text: arbitrary printable text, or fragments of the dialect's words
/// and punctuation run together.
fn command_text() -> impl Strategy<Value = String> {
    // The command words of spec §3 (and the instruction and keyword words).
    let word = "(ABORT|CALIBRATE|COARSE|DELAY|DISABLE|DO|ENABLE|FINE|HERE|LISTL|POINT|SPEED|STATUS|TOOL|WHERE|MOVES?|TYPE|POWER|ALWAYS) ";
    prop_oneof![
        regex("\\PC{0,140}"),
        regex(&format!("({word}|TRANS\\(|SHIFT\\(HERE BY |SIG\\(|#|[a-z]|[-0-9.,= ()\\[\\]]){{0,40}}")),
        // A word, then arguments: the lines a parser most often accepts.
        regex(&format!("{word}(TRANS\\(|SHIFT\\(HERE BY |SIG\\(|#|[a-z]|[-0-9.,= ()\\[\\]]){{0,30}}")),
    ]
}

#[test]
fn reply_parser_fuzz_body_holds_on_random_bytes() {
    runner(3000)
        .run(&(any::<u8>(), reply_bytes()), |(k, bytes)| {
            let mut data = vec![k];
            data.extend_from_slice(&bytes);
            probecal::fuzz::reply_parser(&data).map_err(TestCaseError::fail)
        })
        .unwrap();
}

#[test]
fn command_parser_fuzz_body_holds_on_random_text() {
    runner(3000).run(&command_text(), |t| probecal::fuzz::command_parser(t.as_bytes()).map_err(TestCaseError::fail)).unwrap();
    // And on raw bytes, invalid UTF-8 included.
    runner(1000).run(&prop::collection::vec(any::<u8>(), 0..160), |b| probecal::fuzz::command_parser(&b).map_err(TestCaseError::fail)).unwrap();
}

/// Each fuzz target is a shim over its body here, so the two cannot drift: the
/// target file calls `probecal::fuzz::NAME(data)` and the fuzz crate declares it.
#[test]
fn fuzz_targets_call_the_shared_bodies() {
    let fuzz = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz");
    let manifest = std::fs::read_to_string(fuzz.join("Cargo.toml")).unwrap();
    let mut targets: Vec<String> = std::fs::read_dir(fuzz.join("fuzz_targets"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "rs"))
        .map(|p| p.file_stem().unwrap().to_string_lossy().into_owned())
        .collect();
    targets.sort();
    assert_eq!(targets, ["command_parser", "reply_parser"], "a new fuzz target needs its body in probecal::fuzz and a test here");
    for name in &targets {
        let source = std::fs::read_to_string(fuzz.join("fuzz_targets").join(format!("{name}.rs"))).unwrap();
        assert!(source.contains(&format!("probecal::fuzz::{name}(data)")), "fuzz_targets/{name}.rs does not call probecal::fuzz::{name}");
        assert!(manifest.contains(&format!("path = \"fuzz_targets/{name}.rs\"")), "fuzz/Cargo.toml does not declare {name}");
    }
}
