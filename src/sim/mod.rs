//! The simulated world: the true robot (nominal model plus induced errors,
//! thesis §5.5.1, Tables 5.2 and 5.4), constraint planes and length references
//! (§5.5.2) — a step plate, or a riser block on the table ([`riser`]) —, the Renishaw probe (§5.4), repeatability noise and print
//! resolution, the physics of a motion, and the simulated CMM with its measuring
//! cube (§4.4; its pose is rebuilt by the identifier's cube fit, Eq.
//! 4.26–4.32). Pure and deterministic from a seed; no I/O.
//!
//! What the probe meets is a [`Surface`] (a flat face, a sphere): the contact
//! model uses nothing else of a fixture.
//!
//! The mock controller (`puma-mock`) runs on [`World`]; studies can use it
//! directly.

pub mod cmm;
pub mod motion;
pub mod plane;
pub mod probe;
pub mod riser;
pub mod scenario;
pub mod sphere;
pub mod surface;
pub mod world;

pub use cmm::{Cmm, MeasuringCube};
pub use motion::{ContactState, JointPath, ProbeState, Scene, Sweep, SweepEvent, sweep};
pub use plane::{ConstraintPlane, Flatness, LengthReference};
pub use probe::{Deflection, Probe};
pub use riser::{Block, RiserConfig};
pub use scenario::{ScenarioWorld, ScenarioWorldError};
pub use sphere::ConstraintSphere;
pub use surface::Surface;
pub use world::{
    ANGLE_RESOLUTION_DEG, CARTESIAN_RESOLUTION_MM, InducedErrors, JOINT_RESOLUTION_DEG, MotionReport, PlaneConfig, Repeatability,
    SphereConfig, StepPlateConfig, TrueTouch, World, WorldConfig, quantize,
};

/// A world that cannot be built as stated, or a measurement that cannot be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimError {
    #[error("constraint plane {name:?}: {why}")]
    InvalidPlane { name: String, why: String },
    #[error("sphere {name:?}: {why}")]
    InvalidSphere { name: String, why: String },
    #[error("{field}: {why}")]
    Field { field: String, why: String },
    #[error("CMM: {why}")]
    Cmm { why: String },
}

#[cfg(test)]
mod tests;
