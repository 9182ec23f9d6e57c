//! The Renishaw trigger probe of thesis §5.4: a ruby ball on a stylus, whose
//! signal is ON while the ball touches an object, with 1 µm repeatability, and
//! whose stylus can over-travel 12.5° in ±X, ±Y (about 22 mm for a 100 mm stylus)
//! and 6.5 mm in Z before the probe is damaged.
//!
//! The ball is pressed into a face by a penetration δ along the face normal n; the
//! stylus, along the tool's z axis z_t, takes that as an axial over-travel
//! δ·|n·z_t| and a lateral one δ·√(1 − (n·z_t)²), the latter a tilt
//! atan(lateral / stylus length). Either past its limit damages the probe.

use nalgebra::Vector3;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// The probe's geometry and limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Probe {
    /// Radius of the ruby ball, mm. The thesis does not give it; 3 mm (a 6 mm ball)
    /// is a common Renishaw stylus.
    pub ball_radius_mm: f64,
    /// Stylus length from the pivot to the ball centre, mm (§5.4: "a 100 mm long
    /// probe stylus").
    pub stylus_length_mm: f64,
    /// Spread of the trigger point, mm (§5.4: 1 µm).
    pub repeatability_mm: f64,
    /// Lateral over-travel as a stylus tilt, degrees (§5.4: 12.5°).
    pub overtravel_xy_deg: f64,
    /// Axial over-travel, mm (§5.4: 6.5 mm).
    pub overtravel_z_mm: f64,
    /// Pre-travel: how far the ball is pressed into a face before the signal
    /// switches, mm, on top of the repeatability's spread. A constant along a
    /// face's normal, it moves every touch of the face alike (the face's
    /// offset takes it up); 0 by default, as the thesis gives none.
    #[serde(default)]
    pub pretravel_mm: f64,
}

impl Default for Probe {
    fn default() -> Self {
        Probe { ball_radius_mm: 3.0, stylus_length_mm: 100.0, repeatability_mm: 0.001, overtravel_xy_deg: 12.5, overtravel_z_mm: 6.5, pretravel_mm: 0.0 }
    }
}

/// How far the stylus is deflected, split as the probe's limits are.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Deflection {
    /// Penetration of the ball into the face along its normal, mm.
    pub penetration_mm: f64,
    /// Over-travel along the stylus axis, mm.
    pub axial_mm: f64,
    /// Stylus tilt, degrees.
    pub tilt_deg: f64,
}

impl Probe {
    /// The lateral over-travel at the ball that the tilt limit allows, mm
    /// (12.5° on 100 mm: 22.2 mm, the thesis's "about 22 mm").
    pub fn lateral_limit_mm(&self) -> f64 {
        self.stylus_length_mm * self.overtravel_xy_deg.to_radians().tan()
    }

    /// The deflection of a penetration `depth` (≥ 0) into a face of normal `n` with
    /// the stylus along `stylus_axis` (both unit vectors).
    pub fn deflection(&self, depth: f64, n: &Vector3<f64>, stylus_axis: &Vector3<f64>) -> Deflection {
        let depth = depth.max(0.0);
        let c = n.dot(stylus_axis).abs().min(1.0);
        let lateral = depth * (1.0 - c * c).sqrt();
        Deflection { penetration_mm: depth, axial_mm: depth * c, tilt_deg: (lateral / self.stylus_length_mm).atan().to_degrees() }
    }

    /// The largest fraction of either limit a deflection uses: ≥ 1 means damaged.
    pub fn load(&self, d: &Deflection) -> f64 {
        (d.axial_mm / self.overtravel_z_mm).max(d.tilt_deg / self.overtravel_xy_deg)
    }

    /// A fresh trigger threshold: the penetration at which the next contact turns
    /// the signal on, the pre-travel plus a uniform draw in [0, repeatability] —
    /// so every trigger point lies within the repeatability of the surface moved
    /// in by the pre-travel.
    pub fn draw_threshold(&self, rng: &mut impl Rng) -> f64 {
        self.pretravel_mm + if self.repeatability_mm > 0.0 { rng.random_range(0.0..=self.repeatability_mm) } else { 0.0 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// §5.4: "12.5° over-travel … equivalent to about 22 mm … for a 100 mm long
    /// probe stylus": 100 · tan 12.5° = 22.17 mm.
    #[test]
    fn lateral_limit_is_the_thesis_22_mm() {
        let l = Probe::default().lateral_limit_mm();
        assert!((l - 22.169).abs() < 1e-3, "{l}");
    }

    #[test]
    fn axial_and_lateral_pushes_meet_their_own_limits() {
        let p = Probe::default();
        let down = -Vector3::z();
        // Pushing straight along the stylus: axial limit 6.5 mm.
        let d = p.deflection(6.5, &Vector3::z(), &down);
        assert!((p.load(&d) - 1.0).abs() < 1e-12 && d.tilt_deg.abs() < 1e-12);
        // Pushing sideways: the 12.5° tilt is reached at 22.17 mm.
        let d = p.deflection(p.lateral_limit_mm(), &Vector3::x(), &down);
        assert!((p.load(&d) - 1.0).abs() < 1e-12 && d.axial_mm.abs() < 1e-12);
        assert!(p.load(&p.deflection(6.4, &Vector3::z(), &down)) < 1.0);
    }
}
