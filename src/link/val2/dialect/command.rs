//! The command lines of the dialect (spec §3) and their encoding on the host's
//! side, with the timeouts of each command class (spec §7).

use std::time::Duration;

use super::location::{LocationName, Target, ToolSource};
use super::{MAX_DELAY_S, MAX_LINE, SIGNALS};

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
    /// `DO REACTI n`: the next motion stops as soon as the controller sees
    /// input n on (n negative: input −n off), spec §3 and §3.1; guarded
    /// motion.
    ReactI(i32),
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
                check(n)?;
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
                check(&name)?;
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
            Command::ReactI(n) => {
                if !SIGNALS.contains(&n.saturating_abs()) {
                    return Err(EncodeError::OutOfRange { what: "signal", value: f64::from(*n), range: "±1001 … ±1032" });
                }
                format!("DO REACTI {n}")
            }
            Command::ListL(names) => {
                for n in names {
                    check(n)?;
                }
                let list: Vec<String> = names.iter().map(ToString::to_string).collect();
                if list.is_empty() { "LISTL".into() } else { format!("LISTL {}", list.join(", ")) }
            }
            Command::Point { to, from } => {
                check(to)?;
                check(from)?;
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
            | Command::ReactI(_)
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
}

/// A name the controller would not read back as itself is not sent.
fn check(name: &LocationName) -> Result<(), EncodeError> {
    if name.is_encodable() { Ok(()) } else { Err(EncodeError::BadName(name.to_string())) }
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
    // No spaces after the commas (§3: optional): every byte of a line costs
    // its time on the 9600-baud line, twice with its echo's wait.
    Ok(format!("TRANS({})", v.iter().map(|x| num(*x)).collect::<Vec<_>>().join(",")))
}

fn encode_target(t: &Target) -> Result<String, EncodeError> {
    match t {
        Target::Named(n) => {
            check(n)?;
            Ok(n.to_string())
        }
        Target::Trans(v) => encode_trans(v),
        Target::Shift(d) => {
            for x in d {
                finite("a SHIFT value", *x)?;
            }
            Ok(format!("SHIFT(HERE BY {})", d.iter().map(|x| num(*x)).collect::<Vec<_>>().join(",")))
        }
    }
}

