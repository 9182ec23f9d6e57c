//! Fuzzes the controller-side command parser: it must never panic, and what it
//! accepts must encode to a line that parses back to a command encoding the
//! same (numbers are sent with 4 decimals, so the values may round once).
#![no_main]

use libfuzzer_sys::fuzz_target;
use probecal::link::val2::dialect::Command;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    if let Ok(c) = Command::parse(&text) {
        // The canonical line spaces its lists (`a, b`, `a = b`), so a crammed
        // 127-character line may not fit once re-spelled; the host never
        // builds such a command, and refusing it is the right answer.
        let line = match c.encode() {
            Ok(line) => line,
            Err(probecal::link::val2::dialect::EncodeError::TooLong { .. }) => return,
            Err(e) => panic!("{c:?} parsed but does not encode: {e}"),
        };
        let again = Command::parse(&line).expect("an encoded line parses");
        assert_eq!(again.encode(), Ok(line));
    }
});
