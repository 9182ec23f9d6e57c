//! The touch: one recorded contact of the probe with a constraint plane, as the
//! controller reported it — the common currency of the agent (which records
//! touches), the touch log (which keeps them), and the identifier (which turns
//! them into parameter errors). Also the declarations the identifier needs with
//! them: which plane each touch is on, what is known about that plane, and any
//! length reference between two planes.
//!
//! Readings are kept in the controller's units, exactly as printed (joints in
//! degrees, X Y Z in mm, O A T in degrees), so a log can be compared with the
//! controller's own listing; conversion to radians happens at use.

use serde::{Deserialize, Serialize};

/// A base axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Axis {
    X,
    Y,
    Z,
}

impl Axis {
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }
}

/// What the identifier may assume about a constraint plane.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum PlaneKind {
    /// Perpendicular to a base axis (Eq. 5.10–5.12); its offset is unknown.
    Aligned { axis: Axis },
    /// Orientation and position unknown (Eq. 5.2–5.9); `normal` is the approximate
    /// outward normal the agent probes along, in base coordinates.
    General { normal: [f64; 3] },
}

/// A named constraint plane of a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaneSpec {
    pub name: String,
    #[serde(flatten)]
    pub kind: PlaneKind,
}

/// Two parallel faces at a known separation (a gauge block, a step plate): the
/// only thing that gives plane data an absolute length.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LengthReference {
    /// The plane touched on one face, and the one on the other.
    pub planes: [String; 2],
    /// Distance between the faces along their common normal, mm.
    pub separation_mm: f64,
}

/// One touch, as the controller reported it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Touch {
    /// Sequence number within the session, from 0.
    pub index: u64,
    /// Name of the plane touched ([`PlaneSpec::name`]).
    pub plane: String,
    /// Joint readings J1 … J6 in degrees (VAL II prints the D-H angles).
    pub joints_deg: [f64; 6],
    /// The TOOL point's location X, Y, Z (mm), O, A, T (degrees), as `WHERE`
    /// printed it.
    pub location: [f64; 6],
}

impl Touch {
    /// Joint readings in radians.
    pub fn joints_rad(&self) -> [f64; 6] {
        self.joints_deg.map(f64::to_radians)
    }
}

/// Touches with the declarations that say what they constrain.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TouchSet {
    pub planes: Vec<PlaneSpec>,
    #[serde(default)]
    pub references: Vec<LengthReference>,
    pub touches: Vec<Touch>,
}

impl TouchSet {
    pub fn plane(&self, name: &str) -> Option<&PlaneSpec> {
        self.planes.iter().find(|p| p.name == name)
    }

    /// The touches on one plane, in recorded order.
    pub fn on_plane<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a Touch> + 'a {
        self.touches.iter().filter(move |t| t.plane == name)
    }
}
