//! The VAL II dialect of `protocols/val2/spec.md`, free of I/O and usable from
//! both ends of the line: the host encodes [`Command`]s and parses [`Reply`]s
//! with the incremental [`ReplyParser`]; the mock controller parses commands with
//! [`Command::parse`] and prints replies with [`Reply::format`].
//!
//! Values are the controller's own: X Y Z in mm, O A T and joints in degrees, as
//! plain `[f64; 6]`, so this module depends on nothing else of the crate;
//! conversion to the kinematic types happens at the edges.
//!
//! The parsers follow mini-redis's check-then-parse habit: framing first (a reply
//! is complete at the prompt), content second; "incomplete" is a normal state,
//! and no input, however garbled, makes them panic.
//!
//! One file per part of the spec: `location` (names and targets, §2),
//! `command` (the command lines and their encoding, §3, and the timeouts of
//! §7), `parse` (the controller's side: reading a command line), `scan` (the
//! line scanner both parsers use), `error` (the error lines, §4) and `reply`
//! (what the controller prints, §5).

mod command;
mod error;
mod location;
mod parse;
mod reply;
mod scan;

pub use command::{Command, CommandClass, EncodeError, Timeouts, byte_time};
pub use error::ControllerError;
pub use location::{LocationName, Target, ToolSource};
pub use reply::{Accuracy, ListedLocation, ProbeState, Progress, Reply, ReplyError, ReplyParser, Status};
pub use scan::ParseError;

/// Carriage return: ends every line the host sends.
pub const CR: u8 = 0x0D;
/// Line feed: follows CR in everything the controller prints.
pub const LF: u8 = 0x0A;
/// Ctrl-U: discards the line typed so far (spec §1), so a line whose echo did
/// not match is never executed.
pub const CTRL_U: u8 = 0x15;
/// The monitor prompt, at the start of a line, ends every reply.
pub const PROMPT: u8 = b'.';
/// The longest command line the controller accepts, in characters.
pub const MAX_LINE: usize = 127;
/// The input signal the trigger probe is wired to.
pub const PROBE_SIGNAL: i32 = 1001;
/// The longest reply the host buffers before calling it garbage: a listing of a
/// few thousand locations.
pub const MAX_REPLY: usize = 256 * 1024;

const MAX_NAME: usize = 15;
const MAX_INDEX: u32 = 9999;
const SIGNALS: std::ops::RangeInclusive<i32> = 1001..=1032;
const MAX_DELAY_S: f64 = 60.0;
