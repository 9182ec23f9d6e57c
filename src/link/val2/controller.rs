//! The agent's [`Controller`] over the VAL II link: each operation one typed
//! link call, each link error classified by what the agent must do about it
//! and kept whole as the fault's source.

use super::client::{Link, LinkError};
use super::dialect::{ControllerError, LocationName, PROBE_SIGNAL, Target};
use crate::agent::controller::{Controller, Fault, Readings, Why};
use crate::link::transport::Transport;

impl From<LinkError> for Fault {
    fn from(e: LinkError) -> Self {
        let kind = match &e {
            LinkError::Controller { error, .. } => match error {
                ControllerError::LocationOutOfRange | ControllerError::JointLimit => Fault::Refused,
                ControllerError::ArmPowerOff | ControllerError::PowerFailure => Fault::PowerOff,
                ControllerError::ProbeDamaged => Fault::ProbeDamaged,
                _ => Fault::Controller,
            },
            LinkError::Encode { .. } => Fault::Controller,
            // Dead, closed, stalled, exhausted retries, readings that never
            // agree, a motion that cannot be confirmed: the line can no longer
            // be trusted to move the arm.
            _ => Fault::Line,
        };
        kind(Why::link(e))
    }
}

impl<S: Transport> Controller for Link<S> {
    async fn readings(&mut self) -> Result<Readings, Fault> {
        // The dialect has no checksum: a garbled digit still parses. Readings
        // that become a touch are taken until they agree.
        Ok(self.where_confirmed().await?)
    }

    async fn reading_once(&mut self) -> Result<Option<Readings>, Fault> {
        Ok(self.where_once().await?)
    }

    fn vouch(&mut self, reading: &Readings) {
        self.vouch_location(reading.location);
    }

    async fn trigger(&mut self) -> Result<bool, Fault> {
        Ok(self.probe_triggered().await?)
    }

    async fn move_to(&mut self, location: [f64; 6]) -> Result<(), Fault> {
        Ok(Link::move_to(self, Target::Trans(location)).await?)
    }

    async fn move_to_point(&mut self, name: &str) -> Result<(), Fault> {
        Ok(Link::move_to(self, Target::Named(LocationName::PrecisionPoint(name.to_string()))).await?)
    }

    async fn precision_point(&mut self, name: &str) -> Result<[f64; 6], Fault> {
        // Read until the listings agree, so that a dropped digit cannot make
        // the swept-path check look at another move.
        Ok(self.listl_confirmed(&LocationName::PrecisionPoint(name.to_string())).await?)
    }

    async fn move_straight_to(&mut self, location: [f64; 6]) -> Result<(), Fault> {
        Ok(self.moves_to(Target::Trans(location)).await?)
    }

    async fn move_straight_by(&mut self, d: [f64; 3]) -> Result<(), Fault> {
        Ok(self.shift(d[0], d[1], d[2]).await?)
    }

    async fn guarded_move_by(&mut self, d: [f64; 3]) -> Result<(), Fault> {
        Ok(self.guarded_shift(d[0], d[1], d[2]).await?)
    }

    async fn guarded_release_by(&mut self, d: [f64; 3]) -> Result<(), Fault> {
        Ok(self.guarded_shift_until(d[0], d[1], d[2], -PROBE_SIGNAL).await?)
    }

    async fn set_speed(&mut self, percent: f64) -> Result<(), Fault> {
        Ok(self.speed(percent).await?)
    }

    async fn set_fine(&mut self, fine: bool) -> Result<(), Fault> {
        if fine { self.fine().await? } else { self.coarse().await? }
        Ok(())
    }

    async fn delay(&mut self, seconds: f64) -> Result<(), Fault> {
        Ok(Link::delay(self, seconds).await?)
    }

    /// `TOOL TRANS(x, y, z, 90, -90, 0)`: in VAL's O A T convention
    /// (`R = Rz(O − 90°)·Ry(A + 90°)·Rz(T)`, checked against the thesis's real
    /// listing) the identity rotation is O A T = (90, −90, 0); (0, 0, 0) would
    /// turn the tool frame by 120° and swing the probe's tip with it.
    async fn set_tool(&mut self, offset: [f64; 3]) -> Result<(), Fault> {
        Ok(Link::set_tool(self, [offset[0], offset[1], offset[2], 90.0, -90.0, 0.0]).await?)
    }

    /// Bare `TOOL`, read until two replies in a row agree: it has no checksum
    /// either, and every reading of the session is checked against it.
    async fn tool(&mut self) -> Result<Option<[f64; 6]>, Fault> {
        let mut last = Link::tool(self).await?;
        for _ in 0..self.config().confirm_readings {
            let again = Link::tool(self).await?;
            if again == last {
                return Ok(Some(again));
            }
            last = again;
        }
        Err(Fault::Unreadable(format!("the TOOL replies on {} never agreed twice in a row", self.port())))
    }
}
