//! The durable touch log ([`crate::touch::log`]) as the collection's sink:
//! every touch and every given-up index goes to the disk, synced, before the
//! collection moves on.

use super::collect::TouchSink;
use crate::touch::Touch;
use crate::touch::log::{FailedTouch, TouchLogWriter};
use std::io;

impl TouchSink for TouchLogWriter {
    fn record(&mut self, touch: &Touch) -> io::Result<()> {
        self.write_touch(touch).map_err(io::Error::other)
    }

    fn record_failure(&mut self, index: u64, plane: &str, reason: &str) -> io::Result<()> {
        self.write_failure(&FailedTouch { index, plane: plane.to_string(), reason: reason.to_string(), redraw: None }).map_err(io::Error::other)
    }

    fn record_redraw(&mut self, index: u64, plane: &str, attempt: u32, reason: &str) -> io::Result<()> {
        let reason = super::collect::redraw_reason(attempt, reason);
        self.write_failure(&FailedTouch { index, plane: plane.to_string(), reason, redraw: Some(attempt) }).map_err(io::Error::other)
    }
}
