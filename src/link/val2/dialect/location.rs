//! Locations and targets (spec §2): the names of stored locations and where a
//! motion goes.

use std::fmt;

use super::scan::{Cursor, ParseError};
use super::{MAX_INDEX, MAX_NAME};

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
        let name = LocationName::scan(&mut cur)?;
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

    /// Whether the controller reads the name back as itself.
    pub(super) fn is_encodable(&self) -> bool {
        LocationName::parse(&self.to_string()).is_ok_and(|n| n == *self)
    }

    /// A name as the grammar has it: `#` for a precision point, a letter, up
    /// to 15 letters, digits, `.` or `_`, and an optional `[index]`.
    pub(super) fn scan(cur: &mut Cursor) -> Result<Self, ParseError> {
        cur.skip_ws();
        let precision = cur.peek() == Some(b'#');
        if precision {
            cur.i += 1;
        }
        let start = cur.i;
        if !cur.peek().is_some_and(|b| b.is_ascii_alphabetic()) {
            return Err(ParseError::syntax(format!("expected a location name at column {}", start + 1)));
        }
        while cur.peek().is_some_and(|b| b.is_ascii_alphanumeric() || b == b'.' || b == b'_') {
            cur.i += 1;
        }
        if cur.i - start > MAX_NAME {
            return Err(ParseError::syntax(format!("location name longer than {MAX_NAME} characters")));
        }
        let mut name = cur.rest_from(start).to_ascii_lowercase();
        if cur.peek() == Some(b'[') {
            cur.i += 1;
            let istart = cur.i;
            while cur.peek().is_some_and(|b| b.is_ascii_digit()) {
                cur.i += 1;
            }
            let index: u32 = cur.rest_from(istart).parse().ok().filter(|n| *n <= MAX_INDEX).ok_or_else(|| ParseError::syntax("bad location index"))?;
            if cur.peek() != Some(b']') {
                return Err(ParseError::syntax("expected `]`"));
            }
            cur.i += 1;
            name = format!("{name}[{index}]");
        }
        Ok(if precision { LocationName::PrecisionPoint(name) } else { LocationName::Transformation(name) })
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

impl Target {
    /// `TRANS(…)`, `SHIFT(HERE BY …)` or a location name.
    pub(super) fn scan(cur: &mut Cursor) -> Result<Self, ParseError> {
        if cur.peek_call("TRANS") {
            return Ok(Target::Trans(cur.trans()?));
        }
        if cur.peek_call("SHIFT") {
            cur.call_open("SHIFT")?;
            match cur.word() {
                Some(w) if w.eq_ignore_ascii_case("HERE") => {}
                _ => return Err(ParseError::syntax("the dialect shifts only HERE: SHIFT(HERE BY dx, dy, dz)")),
            }
            match cur.word() {
                Some(w) if w.eq_ignore_ascii_case("BY") => {}
                _ => return Err(ParseError::syntax("expected BY")),
            }
            let d = cur.numbers::<3>()?;
            cur.close()?;
            return Ok(Target::Shift(d));
        }
        Ok(Target::Named(LocationName::scan(cur)?))
    }
}

/// What `TOOL …` sets the tool from.
#[derive(Debug, Clone, PartialEq)]
pub enum ToolSource {
    Trans([f64; 6]),
    /// A stored transformation.
    Named(String),
}
