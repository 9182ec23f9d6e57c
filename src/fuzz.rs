//! The properties the fuzz targets check (`fuzz/fuzz_targets/`, `cargo fuzz run
//! NAME` on nightly), as library functions: the targets call them, and so does the
//! ordinary test suite over seeded random bytes (`tests/it/fuzz_bodies.rs`), so
//! what CI checks and what the fuzzer explores cannot drift apart. Each returns
//! the broken property as an error; the fuzz targets turn it into a panic.
//!
//! The parsers are those of the wire protocol, `protocols/val2/spec.md`.

use crate::link::val2::dialect::{Command, EncodeError, Progress, Reply, ReplyError, ReplyParser};

/// Every reply the incremental parser completes from `bytes` fed in chunks of
/// `chunk` bytes.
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

/// The host's reply parser on arbitrary bytes: it never panics, and it gives the
/// same replies whether the bytes come at once, one at a time, or in chunks of
/// 1 to 32 bytes (the first byte of `data` picks the size; the rest is the line).
pub fn reply_parser(data: &[u8]) -> Result<(), String> {
    let Some((&k, bytes)) = data.split_first() else { return Ok(()) };
    let whole = replies(bytes, bytes.len());
    for chunk in [1, usize::from(k % 32) + 1] {
        let got = replies(bytes, chunk);
        if got != whole {
            return Err(format!("{bytes:?} in chunks of {chunk} gave {got:?}, at once {whole:?}"));
        }
    }
    let _ = Reply::parse(bytes);
    Ok(())
}

/// The controller's command parser on arbitrary bytes (read as lossy UTF-8): it
/// never panics, and whatever it accepts encodes to a line that parses back to a
/// command encoding the same (numbers go out with 4 decimals, so a value may
/// round once). A crammed line re-spelled with the canonical spaces (`a, b`,
/// `a = b`) may exceed 127 characters: refusing to encode it is right, the host
/// never builds such a command.
pub fn command_parser(data: &[u8]) -> Result<(), String> {
    let text = String::from_utf8_lossy(data);
    let Ok(c) = Command::parse(&text) else { return Ok(()) };
    let line = match c.encode() {
        Ok(line) => line,
        Err(EncodeError::TooLong { .. }) => return Ok(()),
        Err(e) => return Err(format!("{text:?} parsed to {c:?}, which does not encode: {e}")),
    };
    let again = Command::parse(&line).map_err(|e| format!("{line:?} (from {text:?}) does not parse: {e}"))?;
    match again.encode() {
        Ok(l) if l == line => Ok(()),
        other => Err(format!("{line:?} (from {text:?}) parses to {again:?}, which encodes to {other:?}")),
    }
}
