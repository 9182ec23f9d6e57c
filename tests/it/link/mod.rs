//! Tests of the controller link: VAL II's dialect, the client against a
//! scripted fake controller, capture and replay.

mod capture;
mod client;
mod dialect;
mod fake;
mod mock;
