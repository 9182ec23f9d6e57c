//! Constraint planes of the simulated world: finite flat faces (a plate, a table
//! top) of any position and orientation, each with a flatness error, and length
//! references — two parallel faces at a known separation (a step plate, a gauge
//! block) — that give plane data the absolute length plane differences lack
//! (thesis §5.5.1–5.5.2; the plate of §5.5.2 is flat to ±0.001 mm, the granite
//! table to about 5 µm).
//!
//! Only the probe ball meets these faces: the arm's links pass through them, and
//! a face has no edges to touch — a ball whose centre projects outside the face's
//! rectangle meets nothing ("no plate there").

use super::SimError;
use super::surface::Surface;
use nalgebra::{Unit, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// A deterministic surface deviation along the face normal, bounded by
/// ±`amplitude_mm`: a sum of three plane waves whose weights add up to one, so the
/// bound is exact (peak to valley at most 2 · amplitude).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Flatness {
    pub amplitude_mm: f64,
    /// (k_u, k_v, phase, weight) of each wave; k in cycles per mm.
    waves: Vec<[f64; 4]>,
}

impl Flatness {
    /// A perfectly flat face.
    pub fn perfect() -> Self {
        Flatness { amplitude_mm: 0.0, waves: Vec::new() }
    }

    /// A seeded random surface within ±`amplitude_mm`, with undulations of a few
    /// per face length (`size_mm` is the face's larger dimension).
    pub fn random(amplitude_mm: f64, size_mm: f64, rng: &mut impl Rng) -> Self {
        let mut waves: Vec<[f64; 4]> = (0..3)
            .map(|_| {
                let ku = rng.random_range(0.5..3.0) / size_mm.max(1.0);
                let kv = rng.random_range(0.5..3.0) / size_mm.max(1.0);
                [ku, kv, rng.random_range(0.0..TAU), rng.random_range(0.2..1.0)]
            })
            .collect();
        let total: f64 = waves.iter().map(|w| w[3]).sum();
        for w in &mut waves {
            w[3] /= total;
        }
        Flatness { amplitude_mm, waves }
    }

    /// The deviation at in-face coordinates (u, v), mm.
    pub fn height(&self, u: f64, v: f64) -> f64 {
        self.amplitude_mm * self.waves.iter().map(|[ku, kv, ph, w]| w * (TAU * (ku * u + kv * v) + ph).sin()).sum::<f64>()
    }
}

/// A finite flat face: a rectangle centred at `origin`, spanned by `u` and
/// `v = normal × u`, facing along `normal` (toward the free side the probe comes
/// from), with a material `thickness_mm` behind it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ConstraintPlane {
    pub name: String,
    pub origin: Vector3<f64>,
    pub normal: Unit<Vector3<f64>>,
    pub u: Unit<Vector3<f64>>,
    /// Half the face's size along u and along v, mm.
    pub half_extent: [f64; 2],
    pub thickness_mm: f64,
    pub flatness: Flatness,
    /// False for a face that is declared but not there (a fault: "no plate"):
    /// the probe never meets it.
    #[serde(default = "present")]
    pub present: bool,
}

fn present() -> bool {
    true
}

impl ConstraintPlane {
    /// A face at `origin` facing `normal`; `u_hint` gives the direction of its
    /// first side (made perpendicular to the normal). Checks the geometry.
    pub fn new(
        name: impl Into<String>,
        origin: Vector3<f64>,
        normal: Vector3<f64>,
        u_hint: Vector3<f64>,
        half_extent: [f64; 2],
    ) -> Result<Self, SimError> {
        let name = name.into();
        let bad = |why: &str| SimError::InvalidPlane { name: name.clone(), why: why.to_string() };
        if !origin.iter().all(|x| x.is_finite()) {
            return Err(bad("origin is not finite"));
        }
        let normal = Unit::try_new(normal, 1e-9).ok_or_else(|| bad("normal has zero length"))?;
        let u = u_hint - normal.into_inner() * normal.dot(&u_hint);
        let u = Unit::try_new(u, 1e-9).ok_or_else(|| bad("u direction is parallel to the normal"))?;
        if !(half_extent[0] > 0.0 && half_extent[1] > 0.0 && half_extent.iter().all(|h| h.is_finite())) {
            return Err(bad("extent must be positive and finite"));
        }
        Ok(ConstraintPlane { name, origin, normal, u, half_extent, thickness_mm: 25.0, flatness: Flatness::perfect(), present: true })
    }

    /// The same face with a flatness error.
    pub fn with_flatness(mut self, flatness: Flatness) -> Self {
        self.flatness = flatness;
        self
    }

    pub fn v(&self) -> Vector3<f64> {
        self.normal.cross(&self.u)
    }

    /// In-face coordinates (u, v) and the height above the ideal plane of a point.
    pub fn local(&self, p: &Vector3<f64>) -> (f64, f64, f64) {
        let d = p - self.origin;
        (d.dot(&self.u), d.dot(&self.v()), d.dot(&self.normal))
    }

    /// Whether a point's foot lies on the face's rectangle.
    pub fn covers(&self, p: &Vector3<f64>) -> bool {
        let (u, v, _) = self.local(p);
        u.abs() <= self.half_extent[0] && v.abs() <= self.half_extent[1]
    }

    /// Signed clearance between a ball and the true surface, mm: positive when
    /// the ball is free, negative when it is pressed in (by the penetration).
    /// `None` when the ball is off the face or behind its material.
    pub fn clearance(&self, centre: &Vector3<f64>, radius: f64) -> Option<f64> {
        let (u, v, h) = self.local(centre);
        if !self.present || u.abs() > self.half_extent[0] || v.abs() > self.half_extent[1] {
            return None;
        }
        let gap = h - self.flatness.height(u, v) - radius;
        if gap < -(self.thickness_mm + radius) { None } else { Some(gap) }
    }

    /// The true surface point under a point (its foot, lifted by the flatness).
    pub fn surface_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        let (u, v, _) = self.local(p);
        self.origin + self.u.into_inner() * u + self.v() * v + self.normal.into_inner() * self.flatness.height(u, v)
    }

    /// Signed distance of a point from the true surface (positive on the free side).
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        let (u, v, h) = self.local(p);
        h - self.flatness.height(u, v)
    }

    /// Distance of a point from the face's rectangle (the ideal plane within its
    /// extent), mm: along the normal over it, to the nearest edge beside it.
    pub fn distance_to_face(&self, p: &Vector3<f64>) -> f64 {
        let (u, v, h) = self.local(p);
        let out = (u.abs() - self.half_extent[0]).max(0.0).powi(2) + (v.abs() - self.half_extent[1]).max(0.0).powi(2);
        (h * h + out).sqrt()
    }
}

/// A face as a surface. Its normal is the ideal plane's: the flatness error
/// (micrometres over hundreds of millimetres) moves where the ball meets it,
/// not the direction it is pushed.
impl Surface for ConstraintPlane {
    fn name(&self) -> &str {
        &self.name
    }

    fn signed_distance(&self, p: &Vector3<f64>) -> f64 {
        self.distance(p)
    }

    fn outward_normal(&self, _p: &Vector3<f64>) -> Unit<Vector3<f64>> {
        self.normal
    }

    fn surface_point(&self, p: &Vector3<f64>) -> Vector3<f64> {
        ConstraintPlane::surface_point(self, p)
    }

    fn ball_clearance(&self, centre: &Vector3<f64>, radius: f64) -> Option<f64> {
        self.clearance(centre, radius)
    }

    /// The face's rectangle; the material behind it is what the ball's
    /// contact model knows of ([`ConstraintPlane::clearance`]).
    fn distance_to_body(&self, p: &Vector3<f64>) -> f64 {
        self.distance_to_face(p)
    }
}

/// Two parallel faces at a known separation along their common normal: the
/// absolute length that plane differences alone cannot give.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LengthReference {
    pub name: String,
    /// Indices into the world's planes: the lower face and the upper one.
    pub faces: [usize; 2],
    pub separation_mm: f64,
}

impl LengthReference {
    /// A step plate: two faces facing the same way, side by side along `u`, the
    /// upper one `step_mm` higher along the normal. Each face is `half_extent`;
    /// the step sits at `origin` (between them). Returns the two planes, named
    /// `{name}.low` and `{name}.high`.
    pub fn step_plate(
        name: &str,
        origin: Vector3<f64>,
        normal: Vector3<f64>,
        u_hint: Vector3<f64>,
        half_extent: [f64; 2],
        step_mm: f64,
    ) -> Result<[ConstraintPlane; 2], SimError> {
        if !(step_mm > 0.0 && step_mm.is_finite()) {
            return Err(SimError::InvalidPlane { name: name.to_string(), why: "step must be positive and finite".into() });
        }
        let probe = ConstraintPlane::new(name, origin, normal, u_hint, half_extent)?;
        let (n, u) = (probe.normal.into_inner(), probe.u.into_inner());
        let low = ConstraintPlane::new(format!("{name}.low"), origin - u * half_extent[0], n, u, half_extent)?;
        let high = ConstraintPlane::new(format!("{name}.high"), origin + u * half_extent[0] + n * step_mm, n, u, half_extent)?;
        Ok([low, high])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn flatness_stays_within_its_amplitude() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let f = Flatness::random(0.005, 800.0, &mut rng);
        let mut max: f64 = 0.0;
        for i in 0..200 {
            for j in 0..200 {
                max = max.max(f.height(i as f64 * 4.0 - 400.0, j as f64 * 4.0 - 400.0).abs());
            }
        }
        assert!(max <= 0.005 + 1e-15, "{max}");
        // Not trivially flat either: three waves of weight ≥ 0.2/3 each.
        assert!(max > 0.001, "{max}");
    }

    #[test]
    fn clearance_of_a_ball_over_a_plane() {
        let p = ConstraintPlane::new("z", Vector3::new(0.0, 0.0, -450.0), Vector3::z(), Vector3::x(), [100.0, 50.0]).unwrap();
        assert!((p.clearance(&Vector3::new(10.0, 5.0, -440.0), 3.0).unwrap() - 7.0).abs() < 1e-12);
        assert!((p.clearance(&Vector3::new(10.0, 5.0, -448.0), 3.0).unwrap() + 1.0).abs() < 1e-12);
        assert_eq!(p.clearance(&Vector3::new(101.0, 0.0, -440.0), 3.0), None, "off the plate");
        assert_eq!(p.clearance(&Vector3::new(0.0, 0.0, -500.0), 3.0), None, "behind its 25 mm of material");
    }

    /// The face as a surface: the normal is the distance's gradient (a perfect
    /// face), the distance to the body is to the rectangle, not the plane.
    #[test]
    fn a_face_as_a_surface() {
        let p = ConstraintPlane::new("z", Vector3::new(0.0, 0.0, -450.0), Vector3::new(0.0, 0.6, 0.8), Vector3::x(), [100.0, 50.0]).unwrap();
        crate::sim::surface::tests::normal_is_the_distance_gradient(&p, &Vector3::new(10.0, 5.0, -440.0));
        let flat = ConstraintPlane::new("z", Vector3::zeros(), Vector3::z(), Vector3::x(), [10.0, 5.0]).unwrap();
        assert!((flat.distance_to_body(&Vector3::new(3.0, 2.0, 7.0)) - 7.0).abs() < 1e-12);
        // 3-4-5: 3 mm beyond the x edge, 4 mm above.
        assert!((flat.distance_to_body(&Vector3::new(13.0, 0.0, 4.0)) - 5.0).abs() < 1e-12);
        assert!((flat.distance_to_body(&Vector3::new(0.0, 0.0, -2.0)) - 2.0).abs() < 1e-12);
        assert_eq!(flat.ball_clearance(&Vector3::new(0.0, 0.0, 7.0), 3.0), Some(4.0));
    }

    #[test]
    fn bad_planes_are_named_errors() {
        let e = ConstraintPlane::new("x", Vector3::zeros(), Vector3::zeros(), Vector3::x(), [1.0, 1.0]).unwrap_err();
        assert!(e.to_string().contains("\"x\"") && e.to_string().contains("normal"), "{e}");
        let e = ConstraintPlane::new("y", Vector3::zeros(), Vector3::y(), Vector3::y(), [1.0, 1.0]).unwrap_err();
        assert!(e.to_string().contains("parallel"), "{e}");
    }

    #[test]
    fn step_plate_faces_are_parallel_at_the_step() {
        let [lo, hi] = LengthReference::step_plate("step", Vector3::new(0.0, -400.0, -300.0), Vector3::z(), Vector3::x(), [40.0, 30.0], 25.0).unwrap();
        assert_eq!((lo.name.as_str(), hi.name.as_str()), ("step.low", "step.high"));
        let q = hi.origin + hi.u.into_inner() * 3.0;
        assert!((lo.local(&q).2 - 25.0).abs() < 1e-12);
        assert!(!lo.covers(&hi.origin) && !hi.covers(&lo.origin), "side by side, not overlapping");
    }
}
