//! Fuzzes the host's incremental reply parser: it must never panic, and it must
//! give the same replies whatever the chunking (the first byte picks the chunk
//! size).
#![no_main]

use libfuzzer_sys::fuzz_target;
use probecal::link::val2::dialect::{Progress, Reply, ReplyError, ReplyParser};

fn replies(bytes: &[u8], chunk: usize) -> Vec<Result<Reply, ReplyError>> {
    let mut p = ReplyParser::new();
    let mut out = Vec::new();
    for mut piece in bytes.chunks(chunk.max(1)) {
        while let Progress::Complete { consumed, reply } = p.feed(piece) {
            out.push(reply);
            piece = &piece[consumed..];
        }
    }
    out
}

fuzz_target!(|data: &[u8]| {
    let Some((&k, bytes)) = data.split_first() else { return };
    let whole = replies(bytes, bytes.len());
    assert_eq!(replies(bytes, 1), whole);
    assert_eq!(replies(bytes, usize::from(k % 32) + 1), whole);
    let _ = Reply::parse(bytes);
});
