//! What the agent needs from a controller, in the agent's own terms: a few
//! motions, the trigger signal and the readings. This is the seam a controller
//! family implements (VAL II's is [`crate::link::val2`]); the agent never sees
//! a byte.
//!
//! Faults are classified by what the agent must do about them: a fault that
//! makes further motion unsafe stops the collection, keeping every touch so
//! far; a refused motion fails only the touch.

use std::error::Error;
use std::fmt;
use std::sync::Arc;

use serde::{Deserialize, Serialize};

/// The controller's readings at the current location, as `WHERE` prints them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Readings {
    /// X, Y, Z (mm), O, A, T (degrees) of the TOOL point.
    pub location: [f64; 6],
    /// J1 … J6, degrees.
    pub joints_deg: [f64; 6],
}

/// A controller fault, by consequence. Its message is the whole account (what
/// the agent was doing, and what the controller's link reported), so that one
/// line names the command and the port; the link's own error is kept whole as
/// the fault's [`source`](Error::source), for a caller that must act on it.
#[derive(Debug, Clone, PartialEq)]
pub enum Fault {
    /// The controller refused a motion it cannot make (out of reach, joint
    /// limit). The robot has not moved; the touch fails, the collection can
    /// go on.
    Refused(Why),
    /// Arm power is off (or was lost mid-move): nothing may move.
    PowerOff(Why),
    /// The probe reports damage (over-travel exceeded).
    ProbeDamaged(Why),
    /// The serial line is dead or the controller stopped answering.
    Line(Why),
    /// The agent refused to send a motion: its nominal path comes too close to
    /// a plate. Nothing was sent; the collection stops, since the way on is not
    /// safe.
    Unsafe(String),
    /// The controller's readings disagree with themselves (the joints' forward
    /// kinematics with its model are not the location it shows), however often
    /// they are read: they are never recorded, and no motion is checked with
    /// them ([`super::redundancy`]).
    Unreadable(String),
    /// Any other error the controller reported, or a signal the agent cannot
    /// trust (a trigger stuck on).
    Controller(Why),
}

impl Fault {
    /// Whether the collection must stop (everything but a refused motion).
    pub fn is_fatal(&self) -> bool {
        !matches!(self, Fault::Refused(_))
    }

    fn why(&self) -> Option<&Why> {
        match self {
            Fault::Refused(w) | Fault::PowerOff(w) | Fault::ProbeDamaged(w) | Fault::Line(w) | Fault::Controller(w) => Some(w),
            Fault::Unsafe(_) | Fault::Unreadable(_) => None,
        }
    }
}

impl fmt::Display for Fault {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Fault::Refused(w) => write!(f, "the controller refused the motion: {w}"),
            Fault::PowerOff(w) => write!(f, "arm power is off: {w}"),
            Fault::ProbeDamaged(w) => write!(f, "the probe is damaged: {w}"),
            Fault::Line(w) => write!(f, "the serial line failed: {w}"),
            Fault::Unsafe(w) => write!(f, "the agent refused an unsafe motion: {w}"),
            Fault::Unreadable(w) => write!(f, "the controller's readings cannot be trusted: {w}"),
            Fault::Controller(w) => write!(f, "the controller reported an error: {w}"),
        }
    }
}

impl Error for Fault {
    /// The error the controller's link reported, when the fault came from it.
    fn source(&self) -> Option<&(dyn Error + 'static)> {
        self.why().and_then(|w| w.link.as_deref()).map(|e| e as &(dyn Error + 'static))
    }
}

/// Why a fault happened: what the agent says about it, the error the
/// controller's link reported, or both (the agent's context first).
#[derive(Debug, Clone, Default)]
pub struct Why {
    said: String,
    link: Option<Arc<dyn Error + Send + Sync>>,
}

impl Why {
    /// A cause in the agent's own words.
    pub fn said(text: impl Into<String>) -> Self {
        Why { said: text.into(), link: None }
    }

    /// The error a controller's link reported, kept whole.
    pub fn link(error: impl Error + Send + Sync + 'static) -> Self {
        Why { said: String::new(), link: Some(Arc::new(error)) }
    }

    /// The same cause, with what the agent was doing put in front of it.
    pub fn context(self, doing: impl fmt::Display) -> Self {
        let said = if self.said.is_empty() { doing.to_string() } else { format!("{doing}: {}", self.said) };
        Why { said, ..self }
    }
}

impl fmt::Display for Why {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.link, self.said.is_empty()) {
            (None, _) => f.write_str(&self.said),
            (Some(e), true) => write!(f, "{e}"),
            (Some(e), false) => write!(f, "{}: {e}", self.said),
        }
    }
}

/// Two causes are the same when they say the same.
impl PartialEq for Why {
    fn eq(&self, other: &Self) -> bool {
        self.to_string() == other.to_string()
    }
}

impl From<String> for Why {
    fn from(text: String) -> Self {
        Why::said(text)
    }
}

impl From<&str> for Why {
    fn from(text: &str) -> Self {
        Why::said(text)
    }
}

/// The controller operations the probe cycle uses. Distances in mm, angles in
/// degrees, speeds in percent of the monitor speed, as the controller takes them.
#[allow(async_fn_in_trait)]
pub trait Controller {
    /// `WHERE`.
    async fn readings(&mut self) -> Result<Readings, Fault>;
    /// One `WHERE`, not confirmed by a second: `Some` when the controller
    /// can vouch for its print (the line showed no fault since the last such
    /// reading, and the reply's format is whole), for a caller that proves
    /// it intact itself ([`super::redundancy`]: the location is the
    /// controller's forward kinematics of the joints); `None`: take
    /// [`readings`](Controller::readings). By default a controller gives none.
    async fn reading_once(&mut self) -> Result<Option<Readings>, Fault> {
        Ok(None)
    }
    /// Says that a reading from [`reading_once`](Controller::reading_once)
    /// was proved intact by the caller, before anything else is sent: the
    /// controller may then settle the next motion's lost reply from it as
    /// from a confirmed reading's location. By default nothing is kept.
    fn vouch(&mut self, _reading: &Readings) {}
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
    /// The same, guarded: the arm stops as soon as the controller sees the
    /// probe's trigger (VAL II's `REACTI`, spec §3.1), braking to a stop past
    /// the trigger point by what its speed and the controller's latency carry
    /// it. A controller that cannot stop a motion on a signal refuses it
    /// before anything moves.
    async fn guarded_move_by(&mut self, _displacement: [f64; 3]) -> Result<(), Fault> {
        Err(Fault::Controller("this controller cannot stop a motion on the probe's signal (no guarded motion)".into()))
    }
    /// The same away from the plate, stopping as soon as the controller sees
    /// the probe's trigger go off (`DO REACTI -1001`, spec §3.1): the arm
    /// brakes to a stop past the release point by what its speed and the
    /// latency carry it. Refused before anything moves by a controller that
    /// cannot.
    async fn guarded_release_by(&mut self, _displacement: [f64; 3]) -> Result<(), Fault> {
        Err(Fault::Controller("this controller cannot stop a motion on the probe's signal (no guarded motion)".into()))
    }
    /// `SPEED n ALWAYS`.
    async fn set_speed(&mut self, percent: f64) -> Result<(), Fault>;
    /// `FINE ALWAYS` (true) or `COARSE ALWAYS` (false): the servo's end-of-motion
    /// tolerance, and with it the settling time.
    async fn set_fine(&mut self, fine: bool) -> Result<(), Fault>;
    /// `DELAY s`, on the controller's clock.
    async fn delay(&mut self, seconds: f64) -> Result<(), Fault>;
    /// Sets the TOOL to a translation (frame-6 axes, mm) with no rotation.
    async fn set_tool(&mut self, offset: [f64; 3]) -> Result<(), Fault>;
    /// The controller's TOOL transformation X Y Z O A T (bare `TOOL`), when it
    /// can say; the model its readings are computed with.
    async fn tool(&mut self) -> Result<Option<[f64; 6]>, Fault> {
        Ok(None)
    }
    /// The joints (degrees) the arm is at, when a layer has reckoned them
    /// from the last reading and the motions since, without asking the
    /// controller ([`super::reach::Reckoned`]); `None`: not known, read them.
    fn joints_reckoned(&mut self) -> Option<[f64; 6]> {
        None
    }
}

/// A controller in front of another that changes a few of its operations:
/// every operation it does not define goes to the controller behind it, and
/// the type is a [`Controller`] by that alone. A layer says what it adds, not
/// eleven forwarding lines.
#[allow(async_fn_in_trait)]
pub trait Layer {
    type Behind: Controller;
    fn behind(&mut self) -> &mut Self::Behind;

    async fn readings(&mut self) -> Result<Readings, Fault> {
        self.behind().readings().await
    }
    async fn reading_once(&mut self) -> Result<Option<Readings>, Fault> {
        self.behind().reading_once().await
    }
    fn vouch(&mut self, reading: &Readings) {
        self.behind().vouch(reading)
    }
    async fn trigger(&mut self) -> Result<bool, Fault> {
        self.behind().trigger().await
    }
    async fn move_to(&mut self, location: [f64; 6]) -> Result<(), Fault> {
        self.behind().move_to(location).await
    }
    async fn move_to_point(&mut self, name: &str) -> Result<(), Fault> {
        self.behind().move_to_point(name).await
    }
    async fn precision_point(&mut self, name: &str) -> Result<[f64; 6], Fault> {
        self.behind().precision_point(name).await
    }
    async fn move_straight_to(&mut self, location: [f64; 6]) -> Result<(), Fault> {
        self.behind().move_straight_to(location).await
    }
    async fn move_straight_by(&mut self, displacement: [f64; 3]) -> Result<(), Fault> {
        self.behind().move_straight_by(displacement).await
    }
    async fn guarded_move_by(&mut self, displacement: [f64; 3]) -> Result<(), Fault> {
        self.behind().guarded_move_by(displacement).await
    }
    async fn guarded_release_by(&mut self, displacement: [f64; 3]) -> Result<(), Fault> {
        self.behind().guarded_release_by(displacement).await
    }
    async fn set_speed(&mut self, percent: f64) -> Result<(), Fault> {
        self.behind().set_speed(percent).await
    }
    async fn set_fine(&mut self, fine: bool) -> Result<(), Fault> {
        self.behind().set_fine(fine).await
    }
    async fn delay(&mut self, seconds: f64) -> Result<(), Fault> {
        self.behind().delay(seconds).await
    }
    async fn set_tool(&mut self, offset: [f64; 3]) -> Result<(), Fault> {
        self.behind().set_tool(offset).await
    }
    async fn tool(&mut self) -> Result<Option<[f64; 6]>, Fault> {
        self.behind().tool().await
    }
    fn joints_reckoned(&mut self) -> Option<[f64; 6]> {
        self.behind().joints_reckoned()
    }
}

impl<L: Layer> Controller for L {
    async fn readings(&mut self) -> Result<Readings, Fault> {
        Layer::readings(self).await
    }
    async fn reading_once(&mut self) -> Result<Option<Readings>, Fault> {
        Layer::reading_once(self).await
    }
    fn vouch(&mut self, reading: &Readings) {
        Layer::vouch(self, reading)
    }
    async fn trigger(&mut self) -> Result<bool, Fault> {
        Layer::trigger(self).await
    }
    async fn move_to(&mut self, location: [f64; 6]) -> Result<(), Fault> {
        Layer::move_to(self, location).await
    }
    async fn move_to_point(&mut self, name: &str) -> Result<(), Fault> {
        Layer::move_to_point(self, name).await
    }
    async fn precision_point(&mut self, name: &str) -> Result<[f64; 6], Fault> {
        Layer::precision_point(self, name).await
    }
    async fn move_straight_to(&mut self, location: [f64; 6]) -> Result<(), Fault> {
        Layer::move_straight_to(self, location).await
    }
    async fn move_straight_by(&mut self, displacement: [f64; 3]) -> Result<(), Fault> {
        Layer::move_straight_by(self, displacement).await
    }
    async fn guarded_move_by(&mut self, displacement: [f64; 3]) -> Result<(), Fault> {
        Layer::guarded_move_by(self, displacement).await
    }
    async fn guarded_release_by(&mut self, displacement: [f64; 3]) -> Result<(), Fault> {
        Layer::guarded_release_by(self, displacement).await
    }
    async fn set_speed(&mut self, percent: f64) -> Result<(), Fault> {
        Layer::set_speed(self, percent).await
    }
    async fn set_fine(&mut self, fine: bool) -> Result<(), Fault> {
        Layer::set_fine(self, fine).await
    }
    async fn delay(&mut self, seconds: f64) -> Result<(), Fault> {
        Layer::delay(self, seconds).await
    }
    async fn set_tool(&mut self, offset: [f64; 3]) -> Result<(), Fault> {
        Layer::set_tool(self, offset).await
    }
    async fn tool(&mut self) -> Result<Option<[f64; 6]>, Fault> {
        Layer::tool(self).await
    }
    fn joints_reckoned(&mut self) -> Option<[f64; 6]> {
        Layer::joints_reckoned(self)
    }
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
}

impl<C: Controller> Layer for Memo<'_, C> {
    type Behind = C;
    fn behind(&mut self) -> &mut C {
        self.inner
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
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An error standing for the link's, to see it kept whole.
    #[derive(Debug, thiserror::Error)]
    #[error("`DO MOVES TRANS(1, 2, 3, 0, 90, 0)` on /dev/ttyS0: the controller answered *Joint limit*")]
    struct LinkSaid;

    /// The message reads as it did when the link's error was flattened into
    /// it, and the error itself is the fault's source.
    #[test]
    fn a_fault_keeps_the_link_error_as_its_source() {
        let f = Fault::Refused(Why::link(LinkSaid).context("the clear path to plane \"y\" is not reachable at #clear.y"));
        assert_eq!(
            f.to_string(),
            "the controller refused the motion: the clear path to plane \"y\" is not reachable at #clear.y: `DO MOVES TRANS(1, 2, 3, 0, 90, 0)` on /dev/ttyS0: the controller answered *Joint limit*"
        );
        assert!(f.source().and_then(|e| e.downcast_ref::<LinkSaid>()).is_some());
        let said = Fault::Controller("the probe trigger stays on".into());
        assert_eq!(said.to_string(), "the controller reported an error: the probe trigger stays on");
        assert!(said.source().is_none());
    }
}
