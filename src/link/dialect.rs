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

use std::fmt;
use std::time::Duration;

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

// ---------------------------------------------------------------------------
// Locations and targets

/// The name of a stored location: a transformation (`name`) or a precision
/// point (`#name`). Names are kept in lower case, as the controller lists them.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum LocationName {
    Transformation(String),
    PrecisionPoint(String),
}

impl LocationName {
    /// Parses `name`, `#name` or `loc[7]`, checking the spec's name grammar.
    pub fn parse(text: &str) -> Result<Self, ParseError> {
        let mut cur = Cursor::new(text);
        let name = cur.location_name()?;
        cur.end()?;
        Ok(name)
    }

    /// The bare name, without `#`.
    pub fn name(&self) -> &str {
        match self {
            LocationName::Transformation(n) | LocationName::PrecisionPoint(n) => n,
        }
    }

    pub fn is_precision_point(&self) -> bool {
        matches!(self, LocationName::PrecisionPoint(_))
    }

    fn check(&self) -> Result<(), EncodeError> {
        let ok = LocationName::parse(&self.to_string()).map(|n| n == *self).unwrap_or(false);
        if ok { Ok(()) } else { Err(EncodeError::BadName(self.to_string())) }
    }
}

impl fmt::Display for LocationName {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            LocationName::Transformation(n) => f.write_str(n),
            LocationName::PrecisionPoint(n) => write!(f, "#{n}"),
        }
    }
}

/// Where a motion goes (spec §2).
#[derive(Debug, Clone, PartialEq)]
pub enum Target {
    /// A stored transformation or precision point.
    Named(LocationName),
    /// `TRANS(x, y, z, o, a, t)`: mm and degrees.
    Trans([f64; 6]),
    /// `SHIFT(HERE BY dx, dy, dz)`: the current location moved by mm in world axes.
    Shift([f64; 3]),
}

/// What `TOOL …` sets the tool from.
#[derive(Debug, Clone, PartialEq)]
pub enum ToolSource {
    Trans([f64; 6]),
    /// A stored transformation.
    Named(String),
}

// ---------------------------------------------------------------------------
// Commands

/// One command line of the dialect (spec §3), without its CR.
#[derive(Debug, Clone, PartialEq)]
pub enum Command {
    /// The empty line: answered by the prompt alone; used to synchronise.
    Blank,
    Where,
    /// `HERE name` / `HERE #name`.
    Here(LocationName),
    /// `DO MOVE target`: joint-interpolated.
    Move(Target),
    /// `DO MOVES target`: straight line.
    Moves(Target),
    /// `SPEED n [ALWAYS]`, n in percent.
    Speed { percent: f64, always: bool },
    /// Bare `TOOL`: prints the tool.
    ShowTool,
    /// `TOOL TRANS(…)` / `TOOL name`.
    SetTool(ToolSource),
    Fine { always: bool },
    Coarse { always: bool },
    /// `DO TYPE SIG(n)`: n negative asks whether input −n is off.
    TypeSignal(i32),
    /// `LISTL [names]`: every location when empty.
    ListL(Vec<LocationName>),
    /// `POINT to = from`.
    Point { to: LocationName, from: LocationName },
    EnablePower,
    DisablePower,
    Calibrate,
    Status,
    Abort,
    /// `DELAY s` (also accepted as `DO DELAY s`).
    Delay(f64),
}

/// How long the controller may take over a command: decides the host's timeouts
/// (spec §7). Defined here, in the protocol layer, so that no caller invents its
/// own.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CommandClass {
    /// Prints something; no motion.
    Query,
    /// Changes controller state; no motion.
    Setting,
    /// `DO MOVE`, `DO MOVES`: the reply comes when the motion has completed.
    Motion,
    Calibration,
    /// `DELAY s`.
    Delay(f64),
}

/// The timeouts of one command class.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Timeouts {
    /// Allowed beyond the line's own transmission time for its echo to come back.
    pub echo_margin: Duration,
    /// From the end of the echo to the first byte of the reply.
    pub first_byte: Duration,
    /// Between two bytes of a reply once it has started.
    pub idle: Duration,
}

impl Timeouts {
    /// How long the echo of `len` bytes may take at `baud` (10 bits a byte).
    pub fn echo(&self, len: usize, baud: u32) -> Duration {
        self.echo_margin + byte_time(baud) * (len as u32)
    }
}

/// The time one byte takes on the line at `baud`: 10 bits (start, 8 data, stop).
pub fn byte_time(baud: u32) -> Duration {
    Duration::from_secs_f64(10.0 / f64::from(baud.max(1)))
}

impl CommandClass {
    pub fn timeouts(self) -> Timeouts {
        let first_byte = match self {
            CommandClass::Query | CommandClass::Setting => Duration::from_secs(2),
            CommandClass::Motion => Duration::from_secs(120),
            CommandClass::Calibration => Duration::from_secs(300),
            CommandClass::Delay(s) => Duration::from_secs_f64(s.clamp(0.0, MAX_DELAY_S)) + Duration::from_secs(2),
        };
        Timeouts { echo_margin: Duration::from_secs(1), first_byte, idle: Duration::from_secs(1) }
    }
}

/// Why a command could not be encoded: the host refuses to send a line the
/// controller would reject or misread.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EncodeError {
    #[error("{what} is not a finite number ({value})")]
    NotFinite { what: &'static str, value: f64 },
    #[error("{what} = {value} is out of range ({range})")]
    OutOfRange { what: &'static str, value: f64, range: &'static str },
    #[error("`{0}` is not a valid location name (a letter, up to 15 letters, digits, `.` or `_`, optional [index])")]
    BadName(String),
    #[error("POINT needs locations of the same kind, got {to} = {from}")]
    MixedPoint { to: String, from: String },
    #[error("the command line would be {len} characters, more than the controller's {MAX_LINE}")]
    TooLong { len: usize },
}

impl Command {
    /// The command's line as the host sends it, without the CR.
    pub fn encode(&self) -> Result<String, EncodeError> {
        let line = match self {
            Command::Blank => String::new(),
            Command::Where => "WHERE".into(),
            Command::Here(n) => {
                n.check()?;
                format!("HERE {n}")
            }
            Command::Move(t) => format!("DO MOVE {}", encode_target(t)?),
            Command::Moves(t) => format!("DO MOVES {}", encode_target(t)?),
            Command::Speed { percent, always } => {
                // Checked as sent, after rounding to the 4 decimals of the line:
                // a speed of 0.00001 would go out as `SPEED 0`.
                let p = round4(finite("speed", *percent)?);
                if !(p > 0.0 && p <= 100.0) {
                    return Err(EncodeError::OutOfRange { what: "speed", value: p, range: "0 < n <= 100" });
                }
                format!("SPEED {}{}", num(p), if *always { " ALWAYS" } else { "" })
            }
            Command::ShowTool => "TOOL".into(),
            Command::SetTool(ToolSource::Trans(v)) => format!("TOOL {}", encode_trans(v)?),
            Command::SetTool(ToolSource::Named(n)) => {
                let name = LocationName::Transformation(n.clone());
                name.check()?;
                format!("TOOL {name}")
            }
            Command::Fine { always } => format!("FINE{}", if *always { " ALWAYS" } else { "" }),
            Command::Coarse { always } => format!("COARSE{}", if *always { " ALWAYS" } else { "" }),
            Command::TypeSignal(n) => {
                if !SIGNALS.contains(&n.saturating_abs()) {
                    return Err(EncodeError::OutOfRange { what: "signal", value: f64::from(*n), range: "±1001 … ±1032" });
                }
                format!("DO TYPE SIG({n})")
            }
            Command::ListL(names) => {
                for n in names {
                    n.check()?;
                }
                let list: Vec<String> = names.iter().map(ToString::to_string).collect();
                if list.is_empty() { "LISTL".into() } else { format!("LISTL {}", list.join(", ")) }
            }
            Command::Point { to, from } => {
                to.check()?;
                from.check()?;
                if to.is_precision_point() != from.is_precision_point() {
                    return Err(EncodeError::MixedPoint { to: to.to_string(), from: from.to_string() });
                }
                format!("POINT {to} = {from}")
            }
            Command::EnablePower => "ENABLE POWER".into(),
            Command::DisablePower => "DISABLE POWER".into(),
            Command::Calibrate => "CALIBRATE".into(),
            Command::Status => "STATUS".into(),
            Command::Abort => "ABORT".into(),
            Command::Delay(s) => {
                let s = round4(finite("delay", *s)?);
                if !(0.0..=MAX_DELAY_S).contains(&s) {
                    return Err(EncodeError::OutOfRange { what: "delay", value: s, range: "0 <= s <= 60" });
                }
                format!("DELAY {}", num(s))
            }
        };
        if line.len() > MAX_LINE {
            return Err(EncodeError::TooLong { len: line.len() });
        }
        Ok(line)
    }

    /// The class that decides this command's timeouts.
    pub fn class(&self) -> CommandClass {
        match self {
            Command::Blank | Command::Where | Command::ShowTool | Command::TypeSignal(_) | Command::ListL(_) | Command::Status => CommandClass::Query,
            Command::Move(_) | Command::Moves(_) => CommandClass::Motion,
            Command::Calibrate => CommandClass::Calibration,
            Command::Delay(s) => CommandClass::Delay(*s),
            Command::Here(_)
            | Command::Speed { .. }
            | Command::SetTool(_)
            | Command::Fine { .. }
            | Command::Coarse { .. }
            | Command::Point { .. }
            | Command::EnablePower
            | Command::DisablePower
            | Command::Abort => CommandClass::Setting,
        }
    }

    /// Whether the command can move the arm. (`CALIBRATE` moves the joints a
    /// little too, but it is not a positioning motion and is never re-sent.)
    pub fn is_motion(&self) -> bool {
        matches!(self, Command::Move(_) | Command::Moves(_))
    }

    /// Parses one command line (without its CR), as the controller does. The
    /// error says which controller error line answers it.
    pub fn parse(line: &str) -> Result<Command, ParseError> {
        if line.chars().count() > MAX_LINE {
            return Err(ParseError::LineTooLong { len: line.chars().count() });
        }
        if let Some(c) = line.chars().find(|c| !(' '..='~').contains(c)) {
            return Err(ParseError::InvalidCharacter(c));
        }
        let mut cur = Cursor::new(line);
        cur.skip_ws();
        if cur.at_end() {
            return Ok(Command::Blank);
        }
        let word = cur.word().ok_or_else(|| ParseError::UnknownCommand(cur.rest().to_string()))?;
        let command = match resolve(&word, MONITOR_WORDS)? {
            "WHERE" => Command::Where,
            "HERE" => Command::Here(cur.location_name()?),
            "SPEED" => {
                let percent = cur.number()?;
                if !(percent > 0.0 && percent <= 100.0) {
                    return Err(ParseError::OutOfRange { what: "speed", value: percent });
                }
                Command::Speed { percent, always: cur.optional_keyword("ALWAYS")? }
            }
            "TOOL" => {
                cur.skip_ws();
                if cur.at_end() {
                    Command::ShowTool
                } else if cur.peek_call("TRANS") {
                    Command::SetTool(ToolSource::Trans(cur.trans()?))
                } else {
                    match cur.location_name()? {
                        LocationName::Transformation(n) => Command::SetTool(ToolSource::Named(n)),
                        LocationName::PrecisionPoint(_) => return Err(ParseError::syntax("TOOL needs a transformation, not a precision point")),
                    }
                }
            }
            "FINE" => Command::Fine { always: cur.optional_keyword("ALWAYS")? },
            "COARSE" => Command::Coarse { always: cur.optional_keyword("ALWAYS")? },
            "LISTL" => {
                let mut names = Vec::new();
                cur.skip_ws();
                if !cur.at_end() {
                    names.push(cur.location_name()?);
                    while cur.eat(',') {
                        names.push(cur.location_name()?);
                    }
                }
                Command::ListL(names)
            }
            "POINT" => {
                let to = cur.location_name()?;
                if !cur.eat('=') {
                    return Err(ParseError::syntax("POINT needs `a = b`"));
                }
                let from = cur.location_name()?;
                if to.is_precision_point() != from.is_precision_point() {
                    return Err(ParseError::syntax("POINT needs locations of the same kind"));
                }
                Command::Point { to, from }
            }
            "ENABLE" => {
                cur.keyword("POWER")?;
                Command::EnablePower
            }
            "DISABLE" => {
                cur.keyword("POWER")?;
                Command::DisablePower
            }
            "CALIBRATE" => Command::Calibrate,
            "STATUS" => Command::Status,
            "ABORT" => Command::Abort,
            "DELAY" => cur.delay()?,
            "DO" => {
                let word = cur.word().ok_or_else(|| ParseError::UnknownCommand(format!("DO {}", cur.rest().trim())))?;
                match resolve(&word, DO_WORDS)? {
                    "MOVE" => Command::Move(cur.target()?),
                    "MOVES" => Command::Moves(cur.target()?),
                    "TYPE" => {
                        cur.call_open("SIG")?;
                        let n = cur.number()?;
                        if n.fract() != 0.0 {
                            return Err(ParseError::syntax("a signal number is an integer"));
                        }
                        cur.close()?;
                        if !SIGNALS.contains(&(n.abs() as i32)) || n.abs() > 1032.0 {
                            return Err(ParseError::OutOfRange { what: "signal", value: n });
                        }
                        Command::TypeSignal(n as i32)
                    }
                    "DELAY" => cur.delay()?,
                    _ => unreachable!("resolve returns one of DO_WORDS"),
                }
            }
            _ => unreachable!("resolve returns one of MONITOR_WORDS"),
        };
        cur.end()?;
        Ok(command)
    }
}

const MONITOR_WORDS: &[&str] =
    &["ABORT", "CALIBRATE", "COARSE", "DELAY", "DISABLE", "DO", "ENABLE", "FINE", "HERE", "LISTL", "POINT", "SPEED", "STATUS", "TOOL", "WHERE"];
const DO_WORDS: &[&str] = &["DELAY", "MOVE", "MOVES", "TYPE"];

/// Unique-prefix abbreviation: an exact word wins, else the only word the
/// prefix starts.
fn resolve(word: &str, words: &'static [&'static str]) -> Result<&'static str, ParseError> {
    let upper = word.to_ascii_uppercase();
    if let Some(w) = words.iter().find(|w| **w == upper) {
        return Ok(w);
    }
    let mut hits = words.iter().filter(|w| w.starts_with(&upper));
    match (hits.next(), hits.next()) {
        (Some(w), None) => Ok(w),
        (Some(_), Some(_)) => Err(ParseError::AmbiguousCommand(word.to_string())),
        _ => Err(ParseError::UnknownCommand(word.to_string())),
    }
}

fn finite(what: &'static str, v: f64) -> Result<f64, EncodeError> {
    if v.is_finite() { Ok(v) } else { Err(EncodeError::NotFinite { what, value: v }) }
}

fn round4(v: f64) -> f64 {
    num(v).parse().unwrap_or(v)
}

/// A command number: at most 4 decimals (spec §2), trailing zeros dropped.
fn num(v: f64) -> String {
    let s = format!("{v:.4}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s == "-0" { "0".into() } else { s.to_string() }
}

fn encode_trans(v: &[f64; 6]) -> Result<String, EncodeError> {
    for x in v {
        finite("a TRANS value", *x)?;
    }
    Ok(format!("TRANS({})", v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(", ")))
}

fn encode_target(t: &Target) -> Result<String, EncodeError> {
    match t {
        Target::Named(n) => {
            n.check()?;
            Ok(n.to_string())
        }
        Target::Trans(v) => encode_trans(v),
        Target::Shift(d) => {
            for x in d {
                finite("a SHIFT value", *x)?;
            }
            Ok(format!("SHIFT(HERE BY {})", d.iter().map(|x| num(*x)).collect::<Vec<_>>().join(", ")))
        }
    }
}

/// Why a command line was refused; [`ParseError::controller_error`] is the error
/// line the controller answers with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParseError {
    #[error("unknown command `{0}`")]
    UnknownCommand(String),
    #[error("ambiguous command `{0}`")]
    AmbiguousCommand(String),
    #[error("invalid syntax: {0}")]
    InvalidSyntax(String),
    #[error("invalid character {0:?}")]
    InvalidCharacter(char),
    #[error("line of {len} characters is longer than {MAX_LINE}")]
    LineTooLong { len: usize },
    #[error("{what} {value} is out of range")]
    OutOfRange { what: &'static str, value: f64 },
}

impl ParseError {
    fn syntax(why: impl Into<String>) -> Self {
        ParseError::InvalidSyntax(why.into())
    }

    /// The error line that answers this command.
    pub fn controller_error(&self) -> ControllerError {
        match self {
            ParseError::UnknownCommand(_) => ControllerError::UnknownCommand,
            ParseError::AmbiguousCommand(_) => ControllerError::AmbiguousCommand,
            ParseError::InvalidSyntax(_) => ControllerError::InvalidSyntax,
            ParseError::InvalidCharacter(_) => ControllerError::InvalidCharacter,
            ParseError::LineTooLong { .. } => ControllerError::LineTooLong,
            ParseError::OutOfRange { .. } => ControllerError::ValueOutOfRange,
        }
    }
}

/// A hand-written scanner over one ASCII line; every method fails with a
/// syntax error rather than panicking.
struct Cursor<'a> {
    s: &'a [u8],
    i: usize,
}

impl<'a> Cursor<'a> {
    fn new(s: &'a str) -> Self {
        Cursor { s: s.as_bytes(), i: 0 }
    }

    fn skip_ws(&mut self) {
        while self.s.get(self.i).is_some_and(|b| *b == b' ' || *b == b'\t') {
            self.i += 1;
        }
    }

    fn at_end(&self) -> bool {
        self.i >= self.s.len()
    }

    fn rest(&self) -> &'a str {
        std::str::from_utf8(self.s.get(self.i..).unwrap_or(&[])).unwrap_or("")
    }

    fn peek(&self) -> Option<u8> {
        self.s.get(self.i).copied()
    }

    /// A run of letters (a command word or keyword).
    fn word(&mut self) -> Option<String> {
        self.skip_ws();
        let start = self.i;
        while self.peek().is_some_and(|b| b.is_ascii_alphabetic()) {
            self.i += 1;
        }
        (self.i > start).then(|| self.rest_from(start))
    }

    fn rest_from(&self, start: usize) -> String {
        String::from_utf8_lossy(&self.s[start..self.i]).into_owned()
    }

    fn eat(&mut self, c: char) -> bool {
        self.skip_ws();
        if self.peek() == Some(c as u8) {
            self.i += 1;
            true
        } else {
            false
        }
    }

    fn expect(&mut self, c: char) -> Result<(), ParseError> {
        if self.eat(c) { Ok(()) } else { Err(ParseError::syntax(format!("expected `{c}` at column {}", self.i + 1))) }
    }

    fn close(&mut self) -> Result<(), ParseError> {
        self.expect(')')
    }

    fn end(&mut self) -> Result<(), ParseError> {
        self.skip_ws();
        if self.at_end() { Ok(()) } else { Err(ParseError::syntax(format!("unexpected `{}`", self.rest()))) }
    }

    /// A keyword that may be abbreviated to any prefix.
    fn keyword(&mut self, kw: &'static str) -> Result<(), ParseError> {
        match self.word() {
            Some(w) if kw.starts_with(&w.to_ascii_uppercase()) => Ok(()),
            _ => Err(ParseError::syntax(format!("expected {kw}"))),
        }
    }

    fn optional_keyword(&mut self, kw: &'static str) -> Result<bool, ParseError> {
        self.skip_ws();
        if self.at_end() {
            return Ok(false);
        }
        self.keyword(kw).map(|_| true)
    }

    /// Whether a full word `kw` followed by `(` comes next (without consuming).
    fn peek_call(&mut self, kw: &str) -> bool {
        let save = self.i;
        let hit = self.word().is_some_and(|w| w.eq_ignore_ascii_case(kw)) && self.eat('(');
        self.i = save;
        hit
    }

    /// `KW(` with KW written in full.
    fn call_open(&mut self, kw: &str) -> Result<(), ParseError> {
        match self.word() {
            Some(w) if w.eq_ignore_ascii_case(kw) => self.expect('('),
            _ => Err(ParseError::syntax(format!("expected {kw}("))),
        }
    }

    fn number(&mut self) -> Result<f64, ParseError> {
        self.skip_ws();
        let start = self.i;
        if matches!(self.peek(), Some(b'+' | b'-')) {
            self.i += 1;
        }
        let mut digits = 0;
        while self.peek().is_some_and(|b| b.is_ascii_digit()) {
            self.i += 1;
            digits += 1;
        }
        if self.peek() == Some(b'.') {
            self.i += 1;
            while self.peek().is_some_and(|b| b.is_ascii_digit()) {
                self.i += 1;
                digits += 1;
            }
        }
        let text = self.rest_from(start);
        if digits == 0 {
            return Err(ParseError::syntax(format!("expected a number at column {}", start + 1)));
        }
        // The grammar above admits only what f64's parser accepts; the check is
        // for a number too long to be finite.
        text.parse::<f64>().ok().filter(|v| v.is_finite()).ok_or_else(|| ParseError::syntax(format!("bad number `{text}`")))
    }

    fn numbers<const N: usize>(&mut self) -> Result<[f64; N], ParseError> {
        let mut out = [0.0; N];
        for (k, v) in out.iter_mut().enumerate() {
            if k > 0 {
                self.expect(',')?;
            }
            *v = self.number()?;
        }
        Ok(out)
    }

    fn trans(&mut self) -> Result<[f64; 6], ParseError> {
        self.call_open("TRANS")?;
        let v = self.numbers::<6>()?;
        self.close()?;
        Ok(v)
    }

    fn location_name(&mut self) -> Result<LocationName, ParseError> {
        self.skip_ws();
        let precision = self.peek() == Some(b'#');
        if precision {
            self.i += 1;
        }
        let start = self.i;
        if !self.peek().is_some_and(|b| b.is_ascii_alphabetic()) {
            return Err(ParseError::syntax(format!("expected a location name at column {}", start + 1)));
        }
        while self.peek().is_some_and(|b| b.is_ascii_alphanumeric() || b == b'.' || b == b'_') {
            self.i += 1;
        }
        if self.i - start > MAX_NAME {
            return Err(ParseError::syntax(format!("location name longer than {MAX_NAME} characters")));
        }
        let mut name = self.rest_from(start).to_ascii_lowercase();
        if self.peek() == Some(b'[') {
            self.i += 1;
            let istart = self.i;
            while self.peek().is_some_and(|b| b.is_ascii_digit()) {
                self.i += 1;
            }
            let index: u32 = self.rest_from(istart).parse().ok().filter(|n| *n <= MAX_INDEX).ok_or_else(|| ParseError::syntax("bad location index"))?;
            if self.peek() != Some(b']') {
                return Err(ParseError::syntax("expected `]`"));
            }
            self.i += 1;
            name = format!("{name}[{index}]");
        }
        Ok(if precision { LocationName::PrecisionPoint(name) } else { LocationName::Transformation(name) })
    }

    fn target(&mut self) -> Result<Target, ParseError> {
        if self.peek_call("TRANS") {
            return Ok(Target::Trans(self.trans()?));
        }
        if self.peek_call("SHIFT") {
            self.call_open("SHIFT")?;
            match self.word() {
                Some(w) if w.eq_ignore_ascii_case("HERE") => {}
                _ => return Err(ParseError::syntax("the dialect shifts only HERE: SHIFT(HERE BY dx, dy, dz)")),
            }
            match self.word() {
                Some(w) if w.eq_ignore_ascii_case("BY") => {}
                _ => return Err(ParseError::syntax("expected BY")),
            }
            let d = self.numbers::<3>()?;
            self.close()?;
            return Ok(Target::Shift(d));
        }
        Ok(Target::Named(self.location_name()?))
    }

    fn delay(&mut self) -> Result<Command, ParseError> {
        let s = self.number()?;
        if !(0.0..=MAX_DELAY_S).contains(&s) {
            return Err(ParseError::OutOfRange { what: "delay", value: s });
        }
        Ok(Command::Delay(s))
    }
}

// ---------------------------------------------------------------------------
// Errors the controller prints

/// An error line `*…*` (spec §4).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub enum ControllerError {
    UnknownCommand,
    AmbiguousCommand,
    InvalidSyntax,
    InvalidCharacter,
    LineTooLong,
    ValueOutOfRange,
    UndefinedLocation,
    LocationOutOfRange,
    JointLimit,
    ArmPowerOff,
    NotCalibrated,
    PowerFailure,
    ProbeDamaged,
    Collision,
    Aborted,
    /// A text the dialect does not define: an error all the same.
    Other(String),
}

const ERROR_TEXTS: &[(ControllerError, &str)] = &[
    (ControllerError::UnknownCommand, "Unknown command"),
    (ControllerError::AmbiguousCommand, "Ambiguous command"),
    (ControllerError::InvalidSyntax, "Invalid syntax"),
    (ControllerError::InvalidCharacter, "Invalid character"),
    (ControllerError::LineTooLong, "Line too long"),
    (ControllerError::ValueOutOfRange, "Value out of range"),
    (ControllerError::UndefinedLocation, "Undefined location"),
    (ControllerError::LocationOutOfRange, "Location out of range"),
    (ControllerError::JointLimit, "Joint limit"),
    (ControllerError::ArmPowerOff, "Arm power is off"),
    (ControllerError::NotCalibrated, "Robot not calibrated"),
    (ControllerError::PowerFailure, "Power failure"),
    (ControllerError::ProbeDamaged, "Probe damaged"),
    (ControllerError::Collision, "Collision"),
    (ControllerError::Aborted, "Aborted"),
];

impl ControllerError {
    /// Every error the dialect defines, in the spec's order.
    pub fn all() -> impl Iterator<Item = ControllerError> {
        ERROR_TEXTS.iter().map(|(e, _)| e.clone())
    }

    /// The text between the asterisks.
    pub fn text(&self) -> &str {
        match self {
            ControllerError::Other(t) => t,
            e => ERROR_TEXTS.iter().find(|(k, _)| k == e).map(|(_, t)| *t).unwrap_or("?"),
        }
    }

    /// From the text between the asterisks; matching ignores case and surrounding
    /// spaces.
    pub fn from_text(text: &str) -> ControllerError {
        let t = text.trim();
        ERROR_TEXTS.iter().find(|(_, s)| s.eq_ignore_ascii_case(t)).map(|(e, _)| e.clone()).unwrap_or_else(|| ControllerError::Other(t.to_string()))
    }

    /// From a whole error line `*text*`, if it is one.
    pub fn from_line(line: &str) -> Option<ControllerError> {
        let t = line.trim();
        (t.len() >= 2 && t.starts_with('*') && t.ends_with('*')).then(|| ControllerError::from_text(&t[1..t.len() - 1]))
    }

    /// Whether the arm may have moved before the error stopped it, so that its
    /// location is now unknown to the host.
    pub fn stopped_mid_motion(&self) -> bool {
        matches!(self, ControllerError::PowerFailure | ControllerError::ProbeDamaged | ControllerError::Collision | ControllerError::Aborted | ControllerError::Other(_))
    }
}

impl fmt::Display for ControllerError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "*{}*", self.text())
    }
}

// ---------------------------------------------------------------------------
// Replies

/// A location of a listing.
#[derive(Debug, Clone, PartialEq)]
pub struct ListedLocation {
    pub name: LocationName,
    /// X Y Z O A T for a transformation, J1 … J6 for a precision point.
    pub values: [f64; 6],
}

/// Fine or coarse positioning.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Accuracy {
    Fine,
    Coarse,
}

/// The probe as the controller sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProbeState {
    /// Not triggered.
    Off,
    /// Triggered: the stylus is deflected.
    On,
    Damaged,
}

/// The STATUS block (spec §5.4).
#[derive(Debug, Clone, PartialEq)]
pub struct Status {
    pub power: bool,
    pub calibrated: bool,
    pub speed: f64,
    pub accuracy: Accuracy,
    pub tool: [f64; 6],
    pub probe: ProbeState,
    pub last_error: Option<ControllerError>,
}

/// What the controller answers, between the echo and the prompt.
#[derive(Debug, Clone, PartialEq)]
pub enum Reply {
    /// No output: the command was done.
    Ok,
    Error(ControllerError),
    /// WHERE: X Y Z O A T and J1 … J6.
    Where { location: [f64; 6], joints: [f64; 6] },
    /// Bare TOOL: the tool transformation.
    Tool([f64; 6]),
    /// DO TYPE SIG(n).
    Signal(bool),
    Listing(Vec<ListedLocation>),
    Status(Status),
}

/// Why a complete reply could not be read; the text is kept so that an error
/// message can show what came.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReplyError {
    #[error("reply line {line} `{text}`: {reason}")]
    Malformed { line: usize, text: String, reason: String },
    #[error("reply longer than {limit} bytes without a prompt")]
    TooLong { limit: usize },
}

fn malformed(line: usize, text: &str, reason: impl Into<String>) -> ReplyError {
    ReplyError::Malformed { line, text: text.to_string(), reason: reason.into() }
}

const XYZOAT: [&str; 6] = ["X", "Y", "Z", "O", "A", "T"];
const JOINTS: [&str; 6] = ["J1", "J2", "J3", "J4", "J5", "J6"];
const LISTING_HEADER: [&str; 6] = ["X/#Jt1", "Y/#Jt2", "Z/#Jt3", "O/#Jt4", "A/#Jt5", "T/#Jt6"];

/// One column of printed values: a leading space always separates it from the
/// previous one, however wide the number.
fn col(s: &str) -> String {
    format!(" {s:>9}")
}

fn transformation_values(v: &[f64; 6]) -> String {
    v.iter().enumerate().map(|(k, x)| col(&if k < 3 { format!("{x:.2}") } else { format!("{x:.3}") })).collect()
}

fn joint_values(v: &[f64; 6]) -> String {
    v.iter().map(|x| col(&format!("{x:.3}"))).collect()
}

fn header(words: &[&str]) -> String {
    words.iter().map(|w| col(w)).collect()
}

fn trimmed(v: f64, decimals: usize) -> String {
    let s = format!("{v:.decimals$}");
    if s.contains('.') { s.trim_end_matches('0').trim_end_matches('.').to_string() } else { s }
}

impl Reply {
    /// The reply's output lines, each ended CR LF, and the prompt: the bytes a
    /// controller sends after the echo.
    pub fn format(&self) -> String {
        let lines: Vec<String> = match self {
            Reply::Ok => vec![],
            Reply::Error(e) => vec![e.to_string()],
            Reply::Where { location, joints } => vec![header(&XYZOAT), transformation_values(location), header(&JOINTS), joint_values(joints)],
            Reply::Tool(v) => vec![format!("Tool{}", header(&XYZOAT)), format!("    {}", transformation_values(v))],
            Reply::Signal(on) => vec![if *on { "-1".into() } else { "0".into() }],
            Reply::Listing(items) => {
                let mut out = vec![format!("{:10}{}", "", header(&LISTING_HEADER))];
                for item in items {
                    let values = if item.name.is_precision_point() { joint_values(&item.values) } else { transformation_values(&item.values) };
                    out.push(format!("{:<10}{values}", item.name.to_string()));
                }
                out
            }
            Reply::Status(s) => vec![
                format!("Power: {}", if s.power { "ON" } else { "OFF" }),
                format!("Calibrated: {}", if s.calibrated { "YES" } else { "NO" }),
                format!("Speed: {}", trimmed(s.speed, 2)),
                format!("Accuracy: {}", match s.accuracy {
                    Accuracy::Fine => "FINE",
                    Accuracy::Coarse => "COARSE",
                }),
                format!("Tool:{}", transformation_values(&s.tool).split_whitespace().fold(String::new(), |a, w| a + " " + w)),
                format!("Probe: {}", match s.probe {
                    ProbeState::Off => "OFF",
                    ProbeState::On => "ON",
                    ProbeState::Damaged => "DAMAGED",
                }),
                format!("Last error: {}", s.last_error.as_ref().map(ToString::to_string).unwrap_or_else(|| "none".into())),
            ],
        };
        let mut out = String::new();
        for l in lines {
            out.push_str(&l);
            out.push_str("\r\n");
        }
        out.push(PROMPT as char);
        out
    }

    /// Parses a complete reply given as bytes up to and including the prompt
    /// (or without it). Bytes after the prompt are an error: a reply ends there.
    pub fn parse(bytes: &[u8]) -> Result<Reply, ReplyError> {
        let mut p = ReplyParser::new();
        match p.feed(bytes) {
            Progress::Complete { consumed, reply } if consumed == bytes.len() => reply,
            Progress::Complete { consumed, .. } => Err(malformed(0, &String::from_utf8_lossy(&bytes[consumed..]), "bytes after the prompt")),
            Progress::Incomplete => parse_output(bytes),
        }
    }
}

/// The incremental, host-side reply parser: feed it the bytes that follow the
/// echo as they arrive; it answers [`Progress::Incomplete`] until the prompt.
/// Fed one byte at a time it gives what it gives for the whole reply.
#[derive(Debug, Clone)]
pub struct ReplyParser {
    buf: Vec<u8>,
    line_start: bool,
    limit: usize,
}

/// The state of a reply being read.
#[derive(Debug, Clone, PartialEq)]
pub enum Progress {
    /// No prompt yet; every byte fed was kept.
    Incomplete,
    /// The prompt came after `consumed` bytes of the last slice fed (the rest
    /// was not looked at); `reply` is what the output said.
    Complete { consumed: usize, reply: Result<Reply, ReplyError> },
}

impl Default for ReplyParser {
    fn default() -> Self {
        Self::new()
    }
}

impl ReplyParser {
    pub fn new() -> Self {
        Self::with_limit(MAX_REPLY)
    }

    /// A parser that gives up on a reply longer than `limit` bytes.
    pub fn with_limit(limit: usize) -> Self {
        ReplyParser { buf: Vec::new(), line_start: true, limit }
    }

    /// The bytes of the reply so far (for error messages).
    pub fn buffered(&self) -> &[u8] {
        &self.buf
    }

    /// Forgets a partial reply.
    pub fn reset(&mut self) {
        self.buf.clear();
        self.line_start = true;
    }

    pub fn feed(&mut self, bytes: &[u8]) -> Progress {
        for (k, &b) in bytes.iter().enumerate() {
            if self.line_start && b == PROMPT {
                let reply = parse_output(&self.buf);
                self.reset();
                return Progress::Complete { consumed: k + 1, reply };
            }
            if self.buf.len() >= self.limit {
                self.reset();
                return Progress::Complete { consumed: k + 1, reply: Err(ReplyError::TooLong { limit: self.limit }) };
            }
            self.buf.push(b);
            self.line_start = b == LF;
        }
        Progress::Incomplete
    }
}

/// Content parsing of the output lines (everything before the prompt).
fn parse_output(bytes: &[u8]) -> Result<Reply, ReplyError> {
    let mut lines: Vec<(usize, String)> = Vec::new();
    let mut pieces: Vec<&[u8]> = bytes.split(|b| *b == LF).collect();
    // Output ends with CR LF before the prompt, so the last piece is empty; an
    // unterminated last line is garbage the check below reports.
    if pieces.last().is_some_and(|p| p.is_empty()) {
        pieces.pop();
    }
    for (k, raw) in pieces.iter().enumerate() {
        let n = k + 1;
        let Some(body) = raw.strip_suffix(b"\r") else {
            return Err(malformed(n, &String::from_utf8_lossy(raw), "line not ended by CR LF"));
        };
        if let Some(b) = body.iter().find(|b| !(0x20..=0x7E).contains(*b) && **b != b'\t') {
            return Err(malformed(n, &String::from_utf8_lossy(body), format!("byte 0x{b:02X} is not printable ASCII")));
        }
        let text = String::from_utf8_lossy(body).trim().to_string();
        if !text.is_empty() {
            lines.push((n, text));
        }
    }
    let Some((n0, first)) = lines.first().cloned() else {
        return Ok(Reply::Ok);
    };
    let words0: Vec<&str> = first.split_whitespace().collect();
    if let Some(e) = ControllerError::from_line(&first) {
        if lines.len() > 1 {
            return Err(malformed(lines[1].0, &lines[1].1, "output after an error line"));
        }
        return Ok(Reply::Error(e));
    }
    if words0.first().is_some_and(|w| w.eq_ignore_ascii_case("Tool")) && words0.len() > 1 && !first.contains(':') {
        if lines.len() != 2 {
            return Err(malformed(n0, &first, "a TOOL block is a header and one value line"));
        }
        return section(&lines, 0, 1, &XYZOAT).map(Reply::Tool);
    }
    if words0.first() == Some(&LISTING_HEADER[0]) {
        return parse_listing(&lines);
    }
    if first.contains(':') {
        return parse_status(&lines).map(Reply::Status);
    }
    if lines.len() == 1 && words0.len() == 1 {
        return match words0[0] {
            "-1" => Ok(Reply::Signal(true)),
            "0" => Ok(Reply::Signal(false)),
            _ => Err(malformed(n0, &first, "a signal reads -1 or 0")),
        };
    }
    parse_where(&lines)
}

/// Values of a block whose header is `lines[h]` (after `skip` label words) and
/// whose values are on the next line, picked by the header's words.
fn section(lines: &[(usize, String)], h: usize, skip: usize, want: &[&str; 6]) -> Result<[f64; 6], ReplyError> {
    let (hn, htext) = &lines[h];
    let words: Vec<&str> = htext.split_whitespace().skip(skip).collect();
    let Some((vn, vtext)) = lines.get(h + 1) else {
        return Err(malformed(*hn, htext, "header without a value line"));
    };
    let values: Vec<&str> = vtext.split_whitespace().collect();
    if values.len() != words.len() {
        return Err(malformed(*vn, vtext, format!("{} values under {} header words", values.len(), words.len())));
    }
    let mut out = [0.0; 6];
    for (slot, w) in out.iter_mut().zip(want) {
        let k = words.iter().position(|x| x.eq_ignore_ascii_case(w)).ok_or_else(|| malformed(*hn, htext, format!("no column {w}")))?;
        *slot = reply_number(values[k]).ok_or_else(|| malformed(*vn, vtext, format!("column {w}: `{}` is not a number", values[k])))?;
    }
    Ok(out)
}

/// A printed number: the command grammar (sign, digits, decimals), nothing else;
/// f64's parser alone would also take `inf` and exponents.
fn reply_number(text: &str) -> Option<f64> {
    let mut cur = Cursor::new(text);
    let v = cur.number().ok()?;
    cur.at_end().then_some(v)
}

fn is_header(text: &str, want: &[&str; 6]) -> bool {
    let words: Vec<&str> = text.split_whitespace().collect();
    want.iter().all(|w| words.iter().any(|x| x.eq_ignore_ascii_case(w)))
}

fn parse_where(lines: &[(usize, String)]) -> Result<Reply, ReplyError> {
    let find = |want: &[&str; 6]| lines.iter().position(|(_, t)| is_header(t, want));
    let (Some(h1), Some(h2)) = (find(&XYZOAT), find(&JOINTS)) else {
        let (n, t) = &lines[0];
        return Err(malformed(*n, t, "not a reply the dialect defines (no X Y Z O A T and J1 … J6 headers)"));
    };
    if lines.len() != 4 {
        return Err(malformed(lines[0].0, &lines[0].1, format!("a WHERE block has 4 lines, got {}", lines.len())));
    }
    let location = section(lines, h1, 0, &XYZOAT)?;
    let joints = section(lines, h2, 0, &JOINTS)?;
    if h1 + 1 == h2 || h2 + 1 == h1 {
        return Err(malformed(lines[h1.max(h2)].0, &lines[h1.max(h2)].1, "header where a value line belongs"));
    }
    Ok(Reply::Where { location, joints })
}

fn parse_listing(lines: &[(usize, String)]) -> Result<Reply, ReplyError> {
    let (hn, htext) = &lines[0];
    if htext.split_whitespace().ne(LISTING_HEADER.iter().copied()) {
        return Err(malformed(*hn, htext, "listing header is not X/#Jt1 … T/#Jt6"));
    }
    let mut out = Vec::new();
    for (n, text) in &lines[1..] {
        let words: Vec<&str> = text.split_whitespace().collect();
        if words.len() != 7 {
            return Err(malformed(*n, text, "a listing line is a name and six values"));
        }
        let name = LocationName::parse(words[0]).map_err(|e| malformed(*n, text, e.to_string()))?;
        let mut values = [0.0; 6];
        for (slot, w) in values.iter_mut().zip(&words[1..]) {
            *slot = reply_number(w).ok_or_else(|| malformed(*n, text, format!("`{w}` is not a number")))?;
        }
        out.push(ListedLocation { name, values });
    }
    Ok(Reply::Listing(out))
}

fn parse_status(lines: &[(usize, String)]) -> Result<Status, ReplyError> {
    let mut power = None;
    let mut calibrated = None;
    let mut speed = None;
    let mut accuracy = None;
    let mut tool = None;
    let mut probe = None;
    let mut last_error = None;
    for (n, text) in lines {
        let Some((key, value)) = text.split_once(':') else {
            return Err(malformed(*n, text, "a STATUS line is `Key: value`"));
        };
        let value = value.trim();
        let bad = |what: &str| malformed(*n, text, format!("bad {what}"));
        let upper = value.to_ascii_uppercase();
        match key.trim().to_ascii_lowercase().as_str() {
            "power" => power = Some(yes_no(&upper, "ON", "OFF").ok_or_else(|| bad("power"))?),
            "calibrated" => calibrated = Some(yes_no(&upper, "YES", "NO").ok_or_else(|| bad("calibrated"))?),
            "speed" => speed = Some(reply_number(value).ok_or_else(|| bad("speed"))?),
            "accuracy" => {
                accuracy = Some(match upper.as_str() {
                    "FINE" => Accuracy::Fine,
                    "COARSE" => Accuracy::Coarse,
                    _ => return Err(bad("accuracy")),
                })
            }
            "tool" => {
                let words: Vec<f64> = value.split_whitespace().map(reply_number).collect::<Option<_>>().ok_or_else(|| bad("tool"))?;
                tool = Some(<[f64; 6]>::try_from(words).map_err(|_| bad("tool (six values)"))?);
            }
            "probe" => {
                probe = Some(match upper.as_str() {
                    "OFF" => ProbeState::Off,
                    "ON" => ProbeState::On,
                    "DAMAGED" => ProbeState::Damaged,
                    _ => return Err(bad("probe state")),
                })
            }
            "last error" => {
                last_error = Some(if upper == "NONE" { None } else { Some(ControllerError::from_line(value).ok_or_else(|| bad("last error"))?) });
            }
            // Forward compatible: a controller may report more.
            _ => {}
        }
    }
    let missing = |k: &str| malformed(lines[0].0, &lines[0].1, format!("STATUS without `{k}`"));
    Ok(Status {
        power: power.ok_or_else(|| missing("Power"))?,
        calibrated: calibrated.ok_or_else(|| missing("Calibrated"))?,
        speed: speed.ok_or_else(|| missing("Speed"))?,
        accuracy: accuracy.ok_or_else(|| missing("Accuracy"))?,
        tool: tool.ok_or_else(|| missing("Tool"))?,
        probe: probe.ok_or_else(|| missing("Probe"))?,
        last_error: last_error.ok_or_else(|| missing("Last error"))?,
    })
}

fn yes_no(v: &str, yes: &str, no: &str) -> Option<bool> {
    if v == yes {
        Some(true)
    } else if v == no {
        Some(false)
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn where_block_of_the_spec_parses() {
        let text = "     X         Y         Z         O         A         T\r\n   604.19     56.15    570.73    42.991   104.348    51.261\r\n    J1        J2        J3        J4        J5        J6\r\n    0.000   -74.145   143.465    53.879    54.867    -0.005\r\n.";
        let r = Reply::parse(text.as_bytes()).unwrap();
        assert_eq!(r, Reply::Where { location: [604.19, 56.15, 570.73, 42.991, 104.348, 51.261], joints: [0.0, -74.145, 143.465, 53.879, 54.867, -0.005] });
    }

    #[test]
    fn abbreviations_resolve_uniquely() {
        assert_eq!(Command::parse("wh").unwrap(), Command::Where);
        assert_eq!(Command::parse("en po").unwrap(), Command::EnablePower);
        assert_eq!(Command::parse("do move #p1").unwrap(), Command::Move(Target::Named(LocationName::PrecisionPoint("p1".into()))));
        assert_eq!(Command::parse("S 50").unwrap_err().controller_error(), ControllerError::AmbiguousCommand);
        assert_eq!(Command::parse("DO MO p").unwrap_err().controller_error(), ControllerError::AmbiguousCommand);
        assert_eq!(Command::parse("frobnicate").unwrap_err().controller_error(), ControllerError::UnknownCommand);
    }
}
