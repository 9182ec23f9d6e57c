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
    /// The agent refused to send a motion: its nominal path comes too close to
    /// a plate. Nothing was sent; the collection stops, since the way on is not
    /// safe.
    #[error("the agent refused an unsafe motion: {0}")]
    Unsafe(String),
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
    /// A joint-interpolated move to a precision point taught on the controller
    /// (`MOVE #name`).
    async fn move_to_point(&mut self, name: &str) -> Result<(), Fault>;
    /// The joints (degrees) of a precision point taught on the controller
    /// (`LISTL #name`).
    async fn precision_point(&mut self, name: &str) -> Result<[f64; 6], Fault>;
    /// A straight-line move to a location X Y Z O A T (`MOVES TRANS(…)`).
    async fn move_straight_to(&mut self, location: [f64; 6]) -> Result<(), Fault>;
    /// A straight-line move by a displacement in base axes
    /// (`MOVES SHIFT(HERE BY dx, dy, dz)`).
    async fn move_straight_by(&mut self, displacement: [f64; 3]) -> Result<(), Fault>;
    /// `SPEED n ALWAYS`.
    async fn set_speed(&mut self, percent: f64) -> Result<(), Fault>;
    /// `FINE ALWAYS` (true) or `COARSE ALWAYS` (false): the servo's end-of-motion
    /// tolerance, and with it the settling time.
    async fn set_fine(&mut self, fine: bool) -> Result<(), Fault>;
    /// `DELAY s`, on the controller's clock.
    async fn delay(&mut self, seconds: f64) -> Result<(), Fault>;
    /// Sets the TOOL translation (frame-6 axes, mm).
    async fn set_tool(&mut self, offset: [f64; 3]) -> Result<(), Fault>;
}

/// A controller that skips settings it already has: `SPEED` and `FINE`/`COARSE`
/// cost a command and its echo on a 9600-baud line each, and the cycle asks for
/// them before every phase. The first request of each is always sent.
pub struct Memo<'a, C> {
    inner: &'a mut C,
    speed: Option<f64>,
    fine: Option<bool>,
}

impl<'a, C> Memo<'a, C> {
    pub fn new(inner: &'a mut C) -> Self {
        Memo { inner, speed: None, fine: None }
    }

    /// Forgets the settings (after a fault the controller's state is unknown).
    pub fn forget(&mut self) {
        self.speed = None;
        self.fine = None;
    }
}

impl<C: Controller> Controller for Memo<'_, C> {
    async fn readings(&mut self) -> Result<Readings, Fault> {
        self.inner.readings().await
    }
    async fn trigger(&mut self) -> Result<bool, Fault> {
        self.inner.trigger().await
    }
    async fn move_to(&mut self, location: [f64; 6]) -> Result<(), Fault> {
        self.inner.move_to(location).await
    }
    async fn move_to_point(&mut self, name: &str) -> Result<(), Fault> {
        self.inner.move_to_point(name).await
    }
    async fn precision_point(&mut self, name: &str) -> Result<[f64; 6], Fault> {
        self.inner.precision_point(name).await
    }
    async fn move_straight_to(&mut self, location: [f64; 6]) -> Result<(), Fault> {
        self.inner.move_straight_to(location).await
    }
    async fn move_straight_by(&mut self, displacement: [f64; 3]) -> Result<(), Fault> {
        self.inner.move_straight_by(displacement).await
    }
    async fn set_speed(&mut self, percent: f64) -> Result<(), Fault> {
        if self.speed != Some(percent) {
            self.speed = None;
            self.inner.set_speed(percent).await?;
            self.speed = Some(percent);
        }
        Ok(())
    }
    async fn set_fine(&mut self, fine: bool) -> Result<(), Fault> {
        if self.fine != Some(fine) {
            self.fine = None;
            self.inner.set_fine(fine).await?;
            self.fine = Some(fine);
        }
        Ok(())
    }
    async fn delay(&mut self, seconds: f64) -> Result<(), Fault> {
        self.inner.delay(seconds).await
    }
    async fn set_tool(&mut self, offset: [f64; 3]) -> Result<(), Fault> {
        self.inner.set_tool(offset).await
    }
}
