//! The kinematic core: link models, the robot chain, the PUMA 560 presets,
//! forward kinematics, the special and ordinary Jacobians (thesis Chapter 3,
//! §4.5, Appendices 1, 3 and 4), named parameters and identifiability.

pub mod chain;
pub mod description;
pub mod identifiability;
pub mod inverse;
pub mod link;
pub mod listing;
pub mod params;
pub mod presets;
pub mod robot;
pub mod transform;
pub mod val2;

pub use chain::{Axes, Chain, ChainFrames, Column};
pub use identifiability::Identifiability;
pub use inverse::{Arm, Configuration, Elbow, IkError, JointLimits, Wrist, configuration_of, inverse, inverse_all, inverse_nearest, refine, refine_position};
pub use link::Link;
pub use listing::Listing;
pub use params::{LinkParam, ParamId, ParamSet, ParamVector, ToolParam};
pub use robot::{Joints, Robot, Tool};
pub use transform::{Pose, pose_error};
pub use val2::{JointsDeg, Location};
