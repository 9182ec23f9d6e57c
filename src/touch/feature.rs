//! The features a touch can be on, as the identifier is told about them: the
//! constraint planes of thesis §5.2 (aligned with a base axis, Eq. 5.10–5.12, or
//! of unknown orientation, Eq. 5.2–5.9), a sphere of known radius (the next
//! fixture; no error model identifies it yet), and the length references
//! between two parallel planes (§5.5.2) with how their faces face the probe.
//!
//! These are declarations, not geometry: where a feature is and what its surface
//! does to the probe is the simulated world's business (`sim::Surface`), and
//! what its touches constrain is the identifier's (`identify::ErrorModel`).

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

/// A sphere of known radius whose centre is unknown (a calibration ball on a
/// stem): every touch's ball centre lies `radius_mm` plus the probe ball's
/// radius from it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SphereSpec {
    pub name: String,
    pub radius_mm: f64,
}

/// What a feature is, as a touch log declares it: the tag `kind` is `aligned`
/// or `general` for a plane ([`PlaneKind`]), `sphere` for a sphere.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum FeatureKind {
    Aligned { axis: Axis },
    General { normal: [f64; 3] },
    Sphere { radius_mm: f64 },
}

/// A named feature of a session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FeatureSpec {
    pub name: String,
    #[serde(flatten)]
    pub kind: FeatureKind,
}

impl FeatureSpec {
    /// The plane this feature is, if it is one.
    pub fn plane(&self) -> Option<PlaneSpec> {
        let kind = match self.kind {
            FeatureKind::Aligned { axis } => PlaneKind::Aligned { axis },
            FeatureKind::General { normal } => PlaneKind::General { normal },
            FeatureKind::Sphere { .. } => return None,
        };
        Some(PlaneSpec { name: self.name.clone(), kind })
    }

    /// The sphere this feature is, if it is one.
    pub fn sphere(&self) -> Option<SphereSpec> {
        match self.kind {
            FeatureKind::Sphere { radius_mm } => Some(SphereSpec { name: self.name.clone(), radius_mm }),
            _ => None,
        }
    }

    /// The kind in words, for messages.
    pub fn kind_name(&self) -> &'static str {
        match self.kind {
            FeatureKind::Aligned { .. } => "aligned plane",
            FeatureKind::General { .. } => "general plane",
            FeatureKind::Sphere { .. } => "sphere",
        }
    }
}

impl From<&PlaneSpec> for FeatureSpec {
    fn from(p: &PlaneSpec) -> Self {
        let kind = match p.kind {
            PlaneKind::Aligned { axis } => FeatureKind::Aligned { axis },
            PlaneKind::General { normal } => FeatureKind::General { normal },
        };
        FeatureSpec { name: p.name.clone(), kind }
    }
}

impl From<&SphereSpec> for FeatureSpec {
    fn from(s: &SphereSpec) -> Self {
        FeatureSpec { name: s.name.clone(), kind: FeatureKind::Sphere { radius_mm: s.radius_mm } }
    }
}

/// Two parallel faces at a known separation (a gauge block, a step plate), as a
/// collection plan declares them: the only thing that gives plane data an
/// absolute length.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LengthReference {
    /// The plane touched on one face, and the one on the other.
    pub planes: [String; 2],
    /// Distance between the faces along their common normal, mm.
    pub separation_mm: f64,
}

/// How the two faces of a length reference face the probe. The recorded location
/// is the probe ball's centre, so a face's touches lie on a plane offset from the
/// face by the ball radius `r`, towards the side the probe came from. The distance
/// between the two planes of ball centres is therefore the declared face
/// separation plus `2r` for the two outer faces of a gauge block, plus 0 for two
/// faces of a step plate that face the same way, and minus `2r` for the two inner
/// faces of a slot.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Facing {
    /// Outer faces of a gauge block, probed from outside: centres `D + 2r` apart.
    #[default]
    Outward,
    /// Faces that look the same way (a step): centres `D` apart.
    SameWay,
    /// Faces that look at each other (a slot): centres `D − 2r` apart.
    Inward,
}

impl Facing {
    /// The distance between the planes of ball centres.
    pub fn centre_separation(self, face_separation_mm: f64, ball_radius_mm: f64) -> f64 {
        match self {
            Facing::Outward => face_separation_mm + 2.0 * ball_radius_mm,
            Facing::SameWay => face_separation_mm,
            Facing::Inward => face_separation_mm - 2.0 * ball_radius_mm,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Facing::Outward => "outward",
            Facing::SameWay => "same-way",
            Facing::Inward => "inward",
        }
    }
}

/// A length reference as the identifier takes it: the two planes, their face
/// separation, and how the faces face the probe — the facing travels with the
/// reference it belongs to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReferenceSpec {
    pub planes: [String; 2],
    pub separation_mm: f64,
    /// Default [`Facing::Outward`] when a log omits it.
    #[serde(default)]
    pub facing: Facing,
}

impl ReferenceSpec {
    pub fn new(reference: &LengthReference, facing: Facing) -> Self {
        ReferenceSpec { planes: reference.planes.clone(), separation_mm: reference.separation_mm, facing }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The tags a version-1 log wrote for planes read as features, and a sphere
    /// is a feature of its own kind.
    #[test]
    fn features_read_the_plane_tags_and_the_sphere() {
        let f: Vec<FeatureSpec> = serde_json::from_str(r#"[{"name":"x","kind":"aligned","axis":"x"},{"name":"t","kind":"general","normal":[0.0,0.6,0.8]},{"name":"ball","kind":"sphere","radius_mm":12.7}]"#).unwrap();
        assert_eq!(f[0].plane(), Some(PlaneSpec { name: "x".into(), kind: PlaneKind::Aligned { axis: Axis::X } }));
        assert_eq!(f[1].plane().unwrap().kind, PlaneKind::General { normal: [0.0, 0.6, 0.8] });
        assert_eq!((f[2].plane(), f[2].sphere()), (None, Some(SphereSpec { name: "ball".into(), radius_mm: 12.7 })));
        // A plane written as a feature is the PlaneSpec's own JSON.
        let p = f[0].plane().unwrap();
        assert_eq!(serde_json::to_value(FeatureSpec::from(&p)).unwrap(), serde_json::to_value(&p).unwrap());
    }

    /// Ball centres of a 25 mm reference with a 3 mm ball: 31 mm apart over a
    /// gauge block's outer faces, 25 over a step, 19 across a slot.
    #[test]
    fn centre_separation_by_facing() {
        assert_eq!(Facing::Outward.centre_separation(25.0, 3.0), 31.0);
        assert_eq!(Facing::SameWay.centre_separation(25.0, 3.0), 25.0);
        assert_eq!(Facing::Inward.centre_separation(25.0, 3.0), 19.0);
        let r: ReferenceSpec = serde_json::from_str(r#"{"planes":["a","b"],"separation_mm":25.0}"#).unwrap();
        assert_eq!(r.facing, Facing::Outward, "the default when a log omits it");
    }
}
