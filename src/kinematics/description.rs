//! A six-joint serial robot as described to the kinematics: the links, the
//! base link 0 and BOFF of Eq. 4.46–4.47 and the TOOL transform. The chain
//! ([`super::chain`]) is prepared from it and the robot's own methods
//! ([`super::robot`]) evaluate it.

use super::link::Link;
use super::transform::{Pose, rot_x, rot_y, rot_z, trans};
use serde::{Deserialize, Serialize};

/// Joint readings of the six joints, in rad.
pub type Joints = [f64; 6];

/// The TOOL transform `Trans(x, y, z) · Rot(z, yaw) · Rot(y, pitch) · Rot(x, roll)`,
/// expressed in frame-6 axes. Lengths in mm, angles in rad.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Tool {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
}

impl Tool {
    /// A tool that only offsets the tool point.
    pub const fn offset(x: f64, y: f64, z: f64) -> Self {
        Tool { x, y, z, roll: 0.0, pitch: 0.0, yaw: 0.0 }
    }

    pub fn transform(&self) -> Pose {
        trans(self.x, self.y, self.z) * rot_z(self.yaw) * rot_y(self.pitch) * rot_x(self.roll)
    }
}

/// A six-joint serial robot: `A0 · BOFF · A1(q1) … A6(q6) · TOOL`.
///
/// The base link 0 of Table 4.4 carries the errors of the robot's placement
/// `BOFF · BASE` (Eq. 4.47) as four D-H parameters acting in world axes. Its
/// nominal transform is the identity; BOFF's Rot(x, 90°) makes the world z axis,
/// about which θ0 turns and along which d0 runs, perpendicular to z0. That is
/// what the thesis introduces it for: with link 0 written after BOFF instead,
/// its axis would coincide with joint 1's and d0/d1, θ0/θ1 could not be told
/// apart (the identifiability test shows both).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Robot {
    /// The base link 0, in world axes (a fixed joint: only its θ offset is used).
    pub link0: Option<Link>,
    /// The fixed transform from the world frame (after link 0) to D-H frame 0: the
    /// BOFF of Eq. 4.47, or the identity when the world frame is D-H frame 0.
    pub boff: Pose,
    /// Links 1–6.
    pub links: [Link; 6],
    pub tool: Tool,
}
