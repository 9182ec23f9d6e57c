//! The controller's side of the dialect: reading a command line as VAL II
//! does (spec §3: unique-prefix abbreviations, one command a line), with the
//! error line that answers a line it refuses (spec §4). The mock controller
//! and the fuzz targets use it; the host only encodes.

use super::command::Command;
use super::location::{LocationName, Target, ToolSource};
use super::scan::{Cursor, ParseError};
use super::{MAX_DELAY_S, MAX_LINE, SIGNALS};

impl Command {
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
            "HERE" => Command::Here(LocationName::scan(&mut cur)?),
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
                    match LocationName::scan(&mut cur)? {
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
                    names.push(LocationName::scan(&mut cur)?);
                    while cur.eat(',') {
                        names.push(LocationName::scan(&mut cur)?);
                    }
                }
                Command::ListL(names)
            }
            "POINT" => {
                let to = LocationName::scan(&mut cur)?;
                if !cur.eat('=') {
                    return Err(ParseError::syntax("POINT needs `a = b`"));
                }
                let from = LocationName::scan(&mut cur)?;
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
            "DELAY" => delay(&mut cur)?,
            "DO" => {
                let word = cur.word().ok_or_else(|| ParseError::UnknownCommand(format!("DO {}", cur.rest().trim())))?;
                match resolve(&word, DO_WORDS)? {
                    "MOVE" => Command::Move(Target::scan(&mut cur)?),
                    "MOVES" => Command::Moves(Target::scan(&mut cur)?),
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
                    "DELAY" => delay(&mut cur)?,
                    // VAL II writes `REACTI signal, program`; the dialect's
                    // reaction only stops the motion (spec §3.1).
                    "REACTI" => {
                        let n = cur.number()?;
                        if n.fract() != 0.0 {
                            return Err(ParseError::syntax("a signal number is an integer"));
                        }
                        if !SIGNALS.contains(&(n.abs() as i32)) || n.abs() > 1032.0 {
                            return Err(ParseError::OutOfRange { what: "signal", value: n });
                        }
                        Command::ReactI(n as i32)
                    }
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
const DO_WORDS: &[&str] = &["DELAY", "MOVE", "MOVES", "REACTI", "TYPE"];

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

/// `DELAY s`, at most the dialect's 60 s.
fn delay(cur: &mut Cursor) -> Result<Command, ParseError> {
    let s = cur.number()?;
    if !(0.0..=MAX_DELAY_S).contains(&s) {
        return Err(ParseError::OutOfRange { what: "delay", value: s });
    }
    Ok(Command::Delay(s))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::val2::dialect::ControllerError;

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

