//! The fixture seam of the simulated world: what a probe ball meets. A
//! [`Surface`] gives its signed distance and outward normal; the world's
//! contact and probe model ([`super::motion`]: where the ball triggers, how the
//! stylus deflects, thesis §5.4) and the agent's swept-path check
//! (`agent::sweep`) use nothing else of a fixture. A flat face
//! ([`super::ConstraintPlane`], §5.5.1–5.5.2) and a sphere
//! ([`super::ConstraintSphere`]) are the two there are.
//!
//! A new fixture is a new `Surface` here and a new error model in the
//! identifier (`identify::ErrorModel`) for what its touches constrain.

use nalgebra::{Unit, Vector3};
use std::fmt::Debug;

/// A surface a probe ball can touch.
pub trait Surface: Debug + Send + Sync {
    fn name(&self) -> &str;

    /// Signed distance of `p` from the true surface, mm: positive on the free
    /// side the probe comes from.
    fn signed_distance(&self, p: &Vector3<f64>) -> f64;

    /// The outward unit normal at the surface point nearest `p` (pointing to
    /// the free side).
    fn outward_normal(&self, p: &Vector3<f64>) -> Unit<Vector3<f64>>;

    /// The true surface point nearest `p`.
    fn surface_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        p - self.outward_normal(p).into_inner() * self.signed_distance(p)
    }

    /// Signed clearance between a ball of `radius` centred at `centre` and the
    /// surface, mm: positive when the ball is free, negative when it is pressed
    /// in (by the penetration). `None` where the ball cannot meet the surface:
    /// beyond a face's edges, behind its material, a fixture that is not there.
    fn ball_clearance(&self, centre: &Vector3<f64>, radius: f64) -> Option<f64>;

    /// Distance from `p` to the fixture as a body, mm (0 on or inside it): what
    /// a probe passing by must keep clear of.
    fn distance_to_body(&self, p: &Vector3<f64>) -> f64;

    /// The direction a probe at `p` moves to meet the surface head-on: against
    /// the outward normal (down onto a plate, towards a sphere's centre).
    fn approach(&self, p: &Vector3<f64>) -> Unit<Vector3<f64>> {
        -self.outward_normal(p)
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The outward normal is the gradient of the signed distance: checked by
    /// central differences at `p` (step 1e-5 mm, so the difference quotient's
    /// error is ~1e-10 for a curvature radius of millimetres or more).
    pub(crate) fn normal_is_the_distance_gradient(s: &dyn Surface, p: &Vector3<f64>) {
        let h = 1e-5;
        let g = Vector3::from_fn(|k, _| {
            let (mut a, mut b) = (*p, *p);
            a[k] += h;
            b[k] -= h;
            (s.signed_distance(&a) - s.signed_distance(&b)) / (2.0 * h)
        });
        let n = s.outward_normal(p).into_inner();
        assert!((g - n).norm() < 1e-6, "{}: gradient {g} against normal {n} at {p}", s.name());
        // The nearest surface point is on the surface, along the normal from p.
        let f = s.surface_point(p);
        assert!(s.signed_distance(&f).abs() < 1e-9, "{}: {f} is off the surface", s.name());
        assert!(((p - f) - n * s.signed_distance(p)).norm() < 1e-9);
        assert!((s.approach(p).into_inner() + n).norm() < 1e-15);
    }
}
