//! The hand-written scanner over one ASCII line that the command parser and
//! the reply parser share (spec §2–§3: words, keywords abbreviated to any
//! prefix, numbers of the grammar's form, `NAME(…)` calls), and why a line was
//! refused. Every method fails with a syntax error rather than panicking.

use super::MAX_LINE;
use super::error::ControllerError;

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
    pub(super) fn syntax(why: impl Into<String>) -> Self {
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
pub(super) struct Cursor<'a> {
    pub(super) s: &'a [u8],
    pub(super) i: usize,
}

impl<'a> Cursor<'a> {
    pub(super) fn new(s: &'a str) -> Self {
        Cursor { s: s.as_bytes(), i: 0 }
    }

    pub(super) fn skip_ws(&mut self) {
        while self.s.get(self.i).is_some_and(|b| *b == b' ' || *b == b'\t') {
            self.i += 1;
        }
    }

    pub(super) fn at_end(&self) -> bool {
        self.i >= self.s.len()
    }

    pub(super) fn rest(&self) -> &'a str {
        std::str::from_utf8(self.s.get(self.i..).unwrap_or(&[])).unwrap_or("")
    }

    pub(super) fn peek(&self) -> Option<u8> {
        self.s.get(self.i).copied()
    }

    /// A run of letters (a command word or keyword).
    pub(super) fn word(&mut self) -> Option<String> {
        self.skip_ws();
        let start = self.i;
        while self.peek().is_some_and(|b| b.is_ascii_alphabetic()) {
            self.i += 1;
        }
        (self.i > start).then(|| self.rest_from(start))
    }

    pub(super) fn rest_from(&self, start: usize) -> String {
        String::from_utf8_lossy(&self.s[start..self.i]).into_owned()
    }

    pub(super) fn eat(&mut self, c: char) -> bool {
        self.skip_ws();
        if self.peek() == Some(c as u8) {
            self.i += 1;
            true
        } else {
            false
        }
    }

    pub(super) fn expect(&mut self, c: char) -> Result<(), ParseError> {
        if self.eat(c) { Ok(()) } else { Err(ParseError::syntax(format!("expected `{c}` at column {}", self.i + 1))) }
    }

    pub(super) fn close(&mut self) -> Result<(), ParseError> {
        self.expect(')')
    }

    pub(super) fn end(&mut self) -> Result<(), ParseError> {
        self.skip_ws();
        if self.at_end() { Ok(()) } else { Err(ParseError::syntax(format!("unexpected `{}`", self.rest()))) }
    }

    /// A keyword that may be abbreviated to any prefix.
    pub(super) fn keyword(&mut self, kw: &'static str) -> Result<(), ParseError> {
        match self.word() {
            Some(w) if kw.starts_with(&w.to_ascii_uppercase()) => Ok(()),
            _ => Err(ParseError::syntax(format!("expected {kw}"))),
        }
    }

    pub(super) fn optional_keyword(&mut self, kw: &'static str) -> Result<bool, ParseError> {
        self.skip_ws();
        if self.at_end() {
            return Ok(false);
        }
        self.keyword(kw).map(|_| true)
    }

    /// Whether a full word `kw` followed by `(` comes next (without consuming).
    pub(super) fn peek_call(&mut self, kw: &str) -> bool {
        let save = self.i;
        let hit = self.word().is_some_and(|w| w.eq_ignore_ascii_case(kw)) && self.eat('(');
        self.i = save;
        hit
    }

    /// `KW(` with KW written in full.
    pub(super) fn call_open(&mut self, kw: &str) -> Result<(), ParseError> {
        match self.word() {
            Some(w) if w.eq_ignore_ascii_case(kw) => self.expect('('),
            _ => Err(ParseError::syntax(format!("expected {kw}("))),
        }
    }

    pub(super) fn number(&mut self) -> Result<f64, ParseError> {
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

    pub(super) fn numbers<const N: usize>(&mut self) -> Result<[f64; N], ParseError> {
        let mut out = [0.0; N];
        for (k, v) in out.iter_mut().enumerate() {
            if k > 0 {
                self.expect(',')?;
            }
            *v = self.number()?;
        }
        Ok(out)
    }

    pub(super) fn trans(&mut self) -> Result<[f64; 6], ParseError> {
        self.call_open("TRANS")?;
        let v = self.numbers::<6>()?;
        self.close()?;
        Ok(v)
    }
}
