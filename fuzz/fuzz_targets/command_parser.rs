//! Fuzzes the controller-side command parser: it must never panic, and what it
//! accepts must encode to a line that parses back to a command encoding the
//! same (numbers are sent with 4 decimals, so the values may round once).
#![no_main]

use libfuzzer_sys::fuzz_target;
use probecal::link::dialect::Command;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(c) = Command::parse(&text) {
        let line = c.encode().expect("a parsed command encodes");
        let again = Command::parse(&line).expect("an encoded line parses");
        assert_eq!(again.encode(), Ok(line));
    }
});
