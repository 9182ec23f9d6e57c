//! The error lines the controller prints (spec §4).

use std::fmt;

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
