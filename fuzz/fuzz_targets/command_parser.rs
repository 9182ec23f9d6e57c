//! Fuzzes the controller-side command parser: it must never panic, and what it
//! accepts must encode to a line that parses back to a command encoding the
//! same (numbers are sent with 4 decimals, so the values may round once). The
//! property is `probecal::fuzz::command_parser`, which the ordinary test suite
//! also runs over seeded random text (`tests/it/fuzz_bodies.rs`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(broken) = probecal::fuzz::command_parser(data) {
        panic!("{broken}");
    }
});
