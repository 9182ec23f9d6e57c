//! `puma-mock`: a simulated PUMA 560 behind a VAL II-style controller.
//!
//! The interpreter, motion timing and fault injection arrive with issue 3; until
//! then this crate is the empty member the workspace layout asks for.
