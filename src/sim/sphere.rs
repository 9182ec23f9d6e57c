//! A calibration sphere of the simulated world: a solid ball of known radius on
//! a stem, the fixture that follows the flat plate. Its surface is exact (a
//! precision sphere is round to a fraction of a micrometre); its centre is what
//! touches would have to find. The probe meets it from any side; the stem is
//! not modelled.

use super::SimError;
use super::surface::Surface;
use nalgebra::{Unit, Vector3};
use serde::{Deserialize, Serialize};

/// A sphere of radius `radius_mm` centred at `centre`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConstraintSphere {
    pub name: String,
    pub centre: Vector3<f64>,
    pub radius_mm: f64,
    /// False for a sphere that is declared but not there: the probe never meets it.
    #[serde(default = "present")]
    pub present: bool,
}

fn present() -> bool {
    true
}

impl ConstraintSphere {
    /// A sphere at `centre`; checks the geometry.
    pub fn new(name: impl Into<String>, centre: Vector3<f64>, radius_mm: f64) -> Result<Self, SimError> {
        let name = name.into();
        let bad = |why: &str| SimError::InvalidSphere { name: name.clone(), why: why.to_string() };
        if !centre.iter().all(|x| x.is_finite()) {
            return Err(bad("centre is not finite"));
        }
        if !(radius_mm.is_finite() && radius_mm > 0.0) {
            return Err(bad("radius must be positive and finite"));
        }
        Ok(ConstraintSphere { name, centre, radius_mm, present: true })
    }
}

impl Surface for ConstraintSphere {
    fn name(&self) -> &str {
        &self.name
    }

    fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        (p - self.centre).norm() - self.radius_mm
    }

    /// Radial; at the centre itself, where every direction is as near, +z.
    fn outward_normal(&self, p: &Vector3<f64>) -> Unit<Vector3<f64>> {
        Unit::try_new(p - self.centre, 1e-12).unwrap_or_else(Vector3::z_axis)
    }

    /// The ball meets a solid sphere wherever it is: the gap is the distance
    /// between the centres less both radii (down to −(R + r) with the ball's
    /// centre at the sphere's, far past any over-travel the probe survives).
    fn ball_clearance(&self, centre: &Vector3<f64>, radius: f64) -> Option<f64> {
        self.present.then(|| self.signed_distance(centre) - radius)
    }

    fn distance_to_body(&self, p: &Vector3<f64>) -> f64 {
        self.signed_distance(p).max(0.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::surface::tests::normal_is_the_distance_gradient;

    fn ball() -> ConstraintSphere {
        ConstraintSphere::new("ball", Vector3::new(-400.0, 200.0, -300.0), 12.7).unwrap()
    }

    /// Distances by construction: a point 10 mm out along (2, 3, 6)/7 is 10 mm
    /// from the surface, the centre 12.7 mm inside it; the normal is radial
    /// and the gradient of the distance, on every side.
    #[test]
    fn distance_and_normal_of_a_sphere() {
        let s = ball();
        let dir = Vector3::new(2.0, 3.0, 6.0) / 7.0;
        let p = s.centre + dir * (12.7 + 10.0);
        assert!((s.signed_distance(&p) - 10.0).abs() < 1e-12);
        assert!((s.outward_normal(&p).into_inner() - dir).norm() < 1e-15);
        assert!((s.surface_point(&p) - (s.centre + dir * 12.7)).norm() < 1e-12);
        assert!((s.signed_distance(&s.centre) + 12.7).abs() < 1e-12);
        assert_eq!(s.outward_normal(&s.centre), Vector3::z_axis());
        for d in [Vector3::x(), -Vector3::y(), Vector3::new(-1.0, 1.0, -1.0).normalize(), dir] {
            for r in [0.5, 12.7, 40.0] {
                normal_is_the_distance_gradient(&s, &(s.centre + d * r));
            }
        }
        // The approach from above goes down, towards the centre.
        let above = s.centre + Vector3::z() * 50.0;
        assert!((s.approach(&above).into_inner() + Vector3::z()).norm() < 1e-15);
    }

    /// A 3 mm ball 5 mm off the surface clears it by 2 mm; 1 mm in, it is
    /// pressed in by 2; the body's distance is zero inside; an absent sphere
    /// is never met.
    #[test]
    fn a_ball_against_a_sphere() {
        let mut s = ball();
        let dir = Vector3::new(0.0, 0.6, -0.8);
        assert!((s.ball_clearance(&(s.centre + dir * 17.7), 3.0).unwrap() - 2.0).abs() < 1e-12);
        assert!((s.ball_clearance(&(s.centre + dir * 13.7), 3.0).unwrap() + 2.0).abs() < 1e-12);
        assert_eq!(s.distance_to_body(&(s.centre + dir * 5.0)), 0.0);
        assert!((s.distance_to_body(&(s.centre + dir * 20.0)) - 7.3).abs() < 1e-12);
        s.present = false;
        assert_eq!(s.ball_clearance(&s.centre, 3.0), None);
    }

    #[test]
    fn bad_spheres_are_named_errors() {
        let e = ConstraintSphere::new("b", Vector3::zeros(), 0.0).unwrap_err().to_string();
        assert!(e.contains("\"b\"") && e.contains("radius"), "{e}");
        let e = ConstraintSphere::new("c", Vector3::new(f64::NAN, 0.0, 0.0), 5.0).unwrap_err().to_string();
        assert!(e.contains("\"c\"") && e.contains("centre"), "{e}");
    }
}
