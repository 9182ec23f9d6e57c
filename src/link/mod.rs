//! The controller link (issue 4): transport, the VAL II dialect, the client,
//! capture and replay.
