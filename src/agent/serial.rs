//! The agent's [`Controller`] over the serial link: each operation one typed
//! link call, each link error classified by what the agent must do about it.

use super::controller::{Controller, Fault, Readings};
use crate::link::client::{Link, LinkError};
use crate::link::dialect::{ControllerError, LocationName, Target};
use crate::link::transport::Transport;

impl From<LinkError> for Fault {
    fn from(e: LinkError) -> Self {
        let text = e.to_string();
        match &e {
            LinkError::Controller { error, .. } => match error {
                ControllerError::LocationOutOfRange | ControllerError::JointLimit => Fault::Refused(text),
                ControllerError::ArmPowerOff | ControllerError::PowerFailure => Fault::PowerOff(text),
                ControllerError::ProbeDamaged => Fault::ProbeDamaged(text),
                _ => Fault::Controller(text),
            },
            LinkError::Encode { .. } => Fault::Controller(text),
            // Dead, closed, stalled, exhausted retries, a motion that cannot be
            // confirmed: the line can no longer be trusted to move the arm.
            _ => Fault::Line(text),
        }
    }
}

impl<S: Transport> Controller for Link<S> {
    async fn readings(&mut self) -> Result<Readings, Fault> {
        // The dialect has no checksum: a garbled digit still parses. Readings
        // that become a touch are taken until two agree.
        let w = self.where_confirmed().await?;
        Ok(Readings { location: w.location, joints_deg: w.joints })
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
        // Like WHERE, a listing has no checksum: read it until the readings agree
        // (`consensus`), so that
        // a dropped digit cannot make the swept-path check look at another move.
        let point = LocationName::PrecisionPoint(name.to_string());
        let mut seen: Vec<[f64; 6]> = Vec::new();
        for _ in 0..self.config().confirm_readings {
            let listed = self.listl(std::slice::from_ref(&point)).await?;
            // A name spoilt on the line: read again.
            let Some(values) = listed.into_iter().find(|l| l.name == point).map(|l| l.values) else { continue };
            seen.push(values);
            if let Some(v) = crate::link::client::consensus(&seen) {
                return Ok(v);
            }
        }
        Err(Fault::Line(format!("LISTL #{name} on {}: no two of {} listings agreed", self.port(), seen.len())))
    }

    async fn move_straight_to(&mut self, location: [f64; 6]) -> Result<(), Fault> {
        Ok(self.moves_to(Target::Trans(location)).await?)
    }

    async fn move_straight_by(&mut self, d: [f64; 3]) -> Result<(), Fault> {
        Ok(self.shift(d[0], d[1], d[2]).await?)
    }

    async fn set_speed(&mut self, percent: f64) -> Result<(), Fault> {
        Ok(self.speed(percent).await?)
    }

    async fn set_fine(&mut self, fine: bool) -> Result<(), Fault> {
        Ok(if fine { self.fine().await? } else { self.coarse().await? })
    }

    async fn delay(&mut self, seconds: f64) -> Result<(), Fault> {
        Ok(Link::delay(self, seconds).await?)
    }

    async fn set_tool(&mut self, offset: [f64; 3]) -> Result<(), Fault> {
        Ok(Link::set_tool(self, [offset[0], offset[1], offset[2], 0.0, 0.0, 0.0]).await?)
    }
}
