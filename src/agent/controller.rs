//! What the agent needs from a controller, in the agent's own terms: a few
//! motions, the trigger signal and the readings. The link implements it over
//! the serial line ([`crate::link`]); the agent never sees a byte.
//!
//! Faults are classified by what the agent must do about them: a fault that
//! makes further motion unsafe stops the collection, keeping every touch so
//! far; a refused motion fails only the touch.

use serde::{Deserialize, Serialize};

/// The controller's readings at the current location, as `WHERE` prints them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Readings {
    /// X, Y, Z (mm), O, A, T (degrees) of the TOOL point.
    pub location: [f64; 6],
    /// J1 … J6, degrees.
    pub joints_deg: [f64; 6],
}

/// A controller fault, by consequence.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Fault {
    /// The controller refused a motion it cannot make (out of reach, joint
    /// limit). The robot has not moved; the touch fails, the collection can
    /// go on.
    #[error("the controller refused the motion: {0}")]
    Refused(String),
    /// Arm power is off (or was lost mid-move): nothing may move.
    #[error("arm power is off: {0}")]
    PowerOff(String),
    /// The probe reports damage (over-travel exceeded).
    #[error("the probe is damaged: {0}")]
    ProbeDamaged(String),
    /// The serial line is dead or the controller stopped answering.
    #[error("the serial line failed: {0}")]
    Line(String),
    /// Any other error the controller reported.
    #[error("the controller reported an error: {0}")]
    Controller(String),
}

impl Fault {
    /// Whether the collection must stop (everything but a refused motion).
    pub fn is_fatal(&self) -> bool {
        !matches!(self, Fault::Refused(_))
    }
}

/// The controller operations the probe cycle uses. Distances in mm, angles in
/// degrees, speeds in percent of the monitor speed, as the controller takes them.
#[allow(async_fn_in_trait)]
pub trait Controller {
    /// `WHERE`.
    async fn readings(&mut self) -> Result<Readings, Fault>;
    /// Whether the probe's trigger signal is on.
    async fn trigger(&mut self) -> Result<bool, Fault>;
    /// A joint-interpolated move to a location X Y Z O A T (`MOVE TRANS(…)`).
    async fn move_to(&mut self, location: [f64; 6]) -> Result<(), Fault>;
    /// A straight-line move by a displacement in base axes
    /// (`MOVES SHIFT(HERE BY dx, dy, dz)`).
    async fn move_straight_by(&mut self, displacement: [f64; 3]) -> Result<(), Fault>;
    /// `SPEED n ALWAYS`.
    async fn set_speed(&mut self, percent: f64) -> Result<(), Fault>;
    /// `DELAY s`, on the controller's clock.
    async fn delay(&mut self, seconds: f64) -> Result<(), Fault>;
    /// Sets the TOOL translation (frame-6 axes, mm).
    async fn set_tool(&mut self, offset: [f64; 3]) -> Result<(), Fault>;
}
