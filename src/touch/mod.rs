//! The touch: one recorded contact of the probe with a feature (a constraint
//! plane of thesis §5.2 today), as the controller reported it — the one contract
//! between the agent (which records touches), the durable touch log
//! ([`log`], which keeps them with a typed header), and the identifier (which
//! turns them into parameter errors). Beside it, the declarations the
//! identifier needs with them ([`feature`]): which feature each touch is on,
//! what is known about it, and any length reference between two planes.
//!
//! Readings are kept in the controller's units, exactly as printed (joints in
//! degrees, X Y Z in mm, O A T in degrees), so a log can be compared with the
//! controller's own listing; conversion to radians happens at use.

pub mod feature;
pub mod log;
pub mod header;
mod header_v1;

pub use feature::{Axis, Facing, FeatureKind, FeatureSpec, LengthReference, PlaneKind, PlaneSpec, ReferenceSpec, SphereSpec};

use serde::{Deserialize, Serialize};

/// One touch, as the controller reported it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Touch {
    /// Sequence number within the session, from 0.
    pub index: u64,
    /// Name of the feature touched ([`FeatureSpec::name`]; a plane's
    /// [`PlaneSpec::name`] today, hence the field's name in the log).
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
    /// Sphere features (no error model identifies them yet: the identifier
    /// refuses a set that declares one).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub spheres: Vec<SphereSpec>,
    #[serde(default)]
    pub references: Vec<ReferenceSpec>,
    pub touches: Vec<Touch>,
}

impl TouchSet {
    /// The set of `features` (planes and spheres, in their order), `references`
    /// and `touches`.
    pub fn of_features(features: &[FeatureSpec], references: Vec<ReferenceSpec>, touches: Vec<Touch>) -> TouchSet {
        TouchSet { planes: features.iter().filter_map(FeatureSpec::plane).collect(), spheres: features.iter().filter_map(FeatureSpec::sphere).collect(), references, touches }
    }

    /// The same declarations with other touches.
    pub fn with_touches(&self, touches: Vec<Touch>) -> TouchSet {
        TouchSet { planes: self.planes.clone(), spheres: self.spheres.clone(), references: self.references.clone(), touches }
    }

    pub fn plane(&self, name: &str) -> Option<&PlaneSpec> {
        self.planes.iter().find(|p| p.name == name)
    }

    /// The touches on one plane, in recorded order.
    pub fn on_plane<'a>(&'a self, name: &'a str) -> impl Iterator<Item = &'a Touch> + 'a {
        self.touches.iter().filter(move |t| t.plane == name)
    }

    /// Leaves out the length references a face of which has no touch (a
    /// collection stopped before it reached the step plate, say) and says for
    /// each why, so the planes that were touched can still be identified; the
    /// scale the reference would have fixed is then left to the prior and the
    /// identifier's report says what could not be seen.
    pub fn without_untouched_references(&mut self) -> Vec<String> {
        let mut left_out = Vec::new();
        let touches = &self.touches;
        self.references.retain(|r| {
            let untouched: Vec<&str> = r.planes.iter().map(String::as_str).filter(|p| !touches.iter().any(|t| t.plane == *p)).collect();
            if untouched.is_empty() {
                return true;
            }
            left_out.push(format!(
                "length reference {} – {} ({} mm) left out: no touch on {}",
                r.planes[0],
                r.planes[1],
                r.separation_mm,
                untouched.join(" or ")
            ));
            false
        });
        left_out
    }
}
