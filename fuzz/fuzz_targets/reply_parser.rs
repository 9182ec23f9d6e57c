//! Fuzzes the host's incremental reply parser: it must never panic, and it must
//! give the same replies whatever the chunking (the first byte picks the chunk
//! size). The property is `probecal::fuzz::reply_parser`, which the ordinary test
//! suite also runs over seeded random bytes (`tests/it/fuzz_bodies.rs`).
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Err(broken) = probecal::fuzz::reply_parser(data) {
        panic!("{broken}");
    }
});
