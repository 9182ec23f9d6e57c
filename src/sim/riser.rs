//! A riser block: a length reference the arm's size can be read from at a
//! scale the 25 mm step plate cannot give (thesis §5.5.2: plane differences
//! alone give no absolute length; a calibrated length between two parallel
//! faces does). A precision block stands on a face (the granite table) with
//! its top face parallel to it, `height_mm` above: the top and the face it
//! stands on are the reference's two faces, touched far apart (the table
//! where the plan touches it, the top at the block), their separation along
//! the common normal the block's calibrated height.
//!
//! Its four side walls are faces too (a ball driven against one triggers on
//! it, as on any face), and the block is a solid the probe's body must not
//! enter: [`Block::body_inside`] is what the simulated controller's collision
//! stop tests (spec §4, `*Collision*`), and [`Block::walls`] are what the
//! agent's swept-path check keeps the probe's shaft clear of
//! (`agent::sweep`).

use super::SimError;
use super::plane::ConstraintPlane;
use nalgebra::{Unit, Vector3};
use serde::{Deserialize, Serialize};

/// A riser as a scenario states it (`[[world.risers]]`), mm.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RiserConfig {
    /// Its top face is named `{name}.top`, its walls `{name}.wall.±u`, `{name}.wall.±v`.
    pub name: String,
    /// The face it stands on (a `[[world.planes]]` name): its normal is the
    /// riser's up, and the top lies `height_mm` above its ideal plane.
    pub on: String,
    /// The block's centre, any height: projected onto the face it stands on.
    pub point: [f64; 3],
    /// The direction of the block's first side; any vector not along the normal.
    #[serde(default)]
    pub u: Option<[f64; 3]>,
    /// The top face's size along u and along v, mm (the footprint's too).
    pub top_mm: [f64; 2],
    /// The calibrated height: the top face above the face it stands on, mm.
    pub height_mm: f64,
    /// ± deviation of the top face from flat, mm.
    #[serde(default)]
    pub flatness_mm: f64,
}

/// How deep behind each of a block's faces the ball is still taken to press
/// into that face, mm. The contact model takes a ball to press into the face
/// it is deepest behind ([`super::Scene::state`]), which for faces of one
/// solid is the wrong one (a ball pressed 3 mm into the top, 30 mm in from a
/// wall, is 33 mm behind that wall's plane): so each face's material is
/// only this deep, less than any touch's distance from an edge (a plan keeps
/// its touches 20 mm and more from the walls) and more than the probe ever
/// presses in before it stops or is damaged (6.5 mm along its axis). Deeper
/// than that, the body is in the block and the arm has stopped with a
/// collision ([`Block::body_inside`]).
pub const FACE_DEPTH_MM: f64 = 10.0;

/// A rectangular block standing on a plane: its base centred at `base`, its
/// sides along `u` and `v = up × u`, `height_mm` tall along `up`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Block {
    pub name: String,
    pub base: Vector3<f64>,
    pub up: Unit<Vector3<f64>>,
    pub u: Unit<Vector3<f64>>,
    /// Half the footprint along u and along v, mm.
    pub half_extent: [f64; 2],
    pub height_mm: f64,
}

impl Block {
    /// A block on `base` along `up`; `u_hint` gives its first side (made
    /// perpendicular to `up`). Checks the geometry, naming the block.
    pub fn new(name: impl Into<String>, base: Vector3<f64>, up: Vector3<f64>, u_hint: Vector3<f64>, size_mm: [f64; 2], height_mm: f64) -> Result<Block, SimError> {
        let name = name.into();
        let bad = |why: &str| SimError::InvalidPlane { name: name.clone(), why: why.to_string() };
        if !base.iter().all(|x| x.is_finite()) {
            return Err(bad("its position is not finite"));
        }
        let up = Unit::try_new(up, 1e-9).ok_or_else(|| bad("its up direction has zero length"))?;
        let u = Unit::try_new(u_hint - up.into_inner() * up.dot(&u_hint), 1e-9).ok_or_else(|| bad("u direction is parallel to its up direction"))?;
        if !(size_mm.iter().all(|s| s.is_finite() && *s > 0.0)) {
            return Err(bad("its size must be positive and finite"));
        }
        if !(height_mm.is_finite() && height_mm > 0.0) {
            return Err(bad("its height must be positive and finite"));
        }
        Ok(Block { name, base, up, u, half_extent: [size_mm[0] / 2.0, size_mm[1] / 2.0], height_mm })
    }

    pub fn v(&self) -> Vector3<f64> {
        self.up.cross(&self.u)
    }

    /// Coordinates of a point along u, v and up from the base's centre.
    pub fn local(&self, p: &Vector3<f64>) -> (f64, f64, f64) {
        let d = p - self.base;
        (d.dot(&self.u), d.dot(&self.v()), d.dot(&self.up))
    }

    /// Whether a point is inside the block's material (its surface excluded).
    pub fn contains(&self, p: &Vector3<f64>) -> bool {
        let (u, v, h) = self.local(p);
        u.abs() < self.half_extent[0] && v.abs() < self.half_extent[1] && h > 0.0 && h < self.height_mm
    }

    /// The top face, named `{name}.top`: facing up, `height_mm` above the base.
    pub fn top(&self) -> ConstraintPlane {
        let mut top = ConstraintPlane::new(format!("{}.top", self.name), self.base + self.up.into_inner() * self.height_mm, self.up.into_inner(), self.u.into_inner(), self.half_extent)
            .expect("a block's geometry was checked when it was made");
        top.thickness_mm = FACE_DEPTH_MM.min(self.height_mm);
        top
    }

    /// The four side walls as faces facing out, each the block's height tall
    /// and [`FACE_DEPTH_MM`] of material behind it: `{name}.wall.+u`,
    /// `.wall.-u`, `.wall.+v`, `.wall.-v`.
    pub fn walls(&self) -> [ConstraintPlane; 4] {
        let (u, v, up) = (self.u.into_inner(), self.v(), self.up.into_inner());
        let mid = self.base + up * (self.height_mm / 2.0);
        let [a, b] = self.half_extent;
        let wall = |tag: &str, out: Vector3<f64>, half: f64, along: Vector3<f64>, along_half: f64, width: f64| {
            // Each wall's first side runs along the block's base; its second
            // (`out × along`) is up or down, half the height either way.
            let mut w = ConstraintPlane::new(format!("{}.wall.{tag}", self.name), mid + out * half, out, along, [along_half, self.height_mm / 2.0])
                .expect("a block's geometry was checked when it was made");
            w.thickness_mm = FACE_DEPTH_MM.min(width / 2.0);
            w
        };
        [wall("+u", u, a, v, b, 2.0 * a), wall("-u", -u, a, v, b, 2.0 * a), wall("+v", v, b, u, a, 2.0 * b), wall("-v", -v, b, u, a, 2.0 * b)]
    }

    /// Whether the probe's body between `flange` and the ball centre `tip`
    /// enters the block: the flange, the shaft, and the stylus down to the
    /// ball's top (the ball itself meets the faces as the probe's contact
    /// does: it triggers, or over-travels). Sampled every millimetre or less.
    pub fn body_inside(&self, flange: &Vector3<f64>, tip: &Vector3<f64>, ball_radius_mm: f64) -> bool {
        let axis = flange - tip;
        let length = axis.norm();
        if length <= ball_radius_mm {
            return self.contains(flange);
        }
        let dir = axis / length;
        let from = tip + dir * ball_radius_mm;
        let span = length - ball_radius_mm;
        let n = span.ceil().max(1.0) as usize;
        (0..=n).any(|k| self.contains(&(from + dir * (span * k as f64 / n as f64))))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn riser() -> Block {
        Block::new("riser", Vector3::new(-450.0, 0.0, -470.558), Vector3::z(), Vector3::x(), [150.0, 100.0], 300.0).unwrap()
    }

    /// The top is the height above the base; the walls close the block: a
    /// point just inside each wall is inside, just outside is not, and each
    /// wall's face lies on the block's side, facing out.
    #[test]
    fn the_top_and_the_walls_bound_the_block() {
        let b = riser();
        let top = b.top();
        assert_eq!(top.name, "riser.top");
        assert!((top.origin.z - (-470.558 + 300.0)).abs() < 1e-12);
        assert!(b.contains(&Vector3::new(-450.0, 0.0, -300.0)));
        assert!(!b.contains(&Vector3::new(-450.0, 0.0, -170.0)), "above the top");
        assert!(!b.contains(&Vector3::new(-450.0, 0.0, -471.0)), "below the base");
        for w in b.walls() {
            let n = w.normal.into_inner();
            let on = w.origin;
            assert!(b.contains(&(on - n * 0.5)) && !b.contains(&(on + n * 0.5)), "{}", w.name);
            // The wall spans the block's height: its corners are at the base and the top.
            assert!((w.half_extent[1] - 150.0).abs() < 1e-12, "{}", w.name);
            assert!((w.distance_to_face(&(on + n * 7.0)) - 7.0).abs() < 1e-9);
        }
        let names: Vec<String> = b.walls().iter().map(|w| w.name.clone()).collect();
        assert_eq!(names, ["riser.wall.+u", "riser.wall.-u", "riser.wall.+v", "riser.wall.-v"]);
    }

    /// A vertical probe over the top is clear of the block whatever its ball
    /// does at the face; one whose shaft crosses the top's edge is inside.
    #[test]
    fn the_body_over_the_top_is_clear_and_across_a_wall_is_not() {
        let b = riser();
        let z_top = -170.558;
        // Ball pressed 2 mm into the top (its centre 1 mm over the face): the
        // body starts at the ball's top, 4 mm over it.
        assert!(!b.body_inside(&Vector3::new(-450.0, 0.0, z_top + 360.0), &Vector3::new(-450.0, 0.0, z_top + 1.0), 3.0));
        // A horizontal probe whose ball is beyond the −u wall and below the
        // top, its shaft running back over the block: inside.
        assert!(b.body_inside(&Vector3::new(-250.0, 0.0, z_top - 20.0), &Vector3::new(-560.0, 0.0, z_top - 20.0), 3.0));
        // The same 30 mm higher: over the top.
        assert!(!b.body_inside(&Vector3::new(-250.0, 0.0, z_top + 10.0), &Vector3::new(-560.0, 0.0, z_top + 10.0), 3.0));
    }

    /// A ball pressed into the top 30 mm in from a wall presses into the top
    /// (the contact model's deepest face), and one pressed into a wall at
    /// mid-height into the wall: no face of the block claims a ball that is
    /// another's.
    #[test]
    fn a_ball_pressed_into_one_face_is_that_faces() {
        let b = riser();
        let mut planes = vec![b.top()];
        planes.extend(b.walls());
        // The face of least clearance (deepest penetration), as the contact
        // model picks it.
        let deepest = |centre: Vector3<f64>| {
            planes.iter().filter_map(|p| p.clearance(&centre, 3.0).map(|g| (p.name.clone(), g))).min_by(|a, b| a.1.total_cmp(&b.1))
        };
        let z_top = -170.558;
        let (name, gap) = deepest(Vector3::new(-405.0, 0.0, z_top + 3.0 - 3.5)).unwrap();
        assert_eq!(name, "riser.top");
        assert!((gap + 3.5).abs() < 1e-9, "{gap}");
        let (name, gap) = deepest(Vector3::new(-450.0, 50.0 + 3.0 - 2.0, -320.0)).unwrap();
        assert_eq!(name, "riser.wall.+v");
        assert!((gap + 2.0).abs() < 1e-9, "{gap}");
    }

    #[test]
    fn a_bad_block_is_a_named_error() {
        let e = Block::new("riser", Vector3::zeros(), Vector3::z(), Vector3::x(), [150.0, 100.0], 0.0).unwrap_err().to_string();
        assert!(e.contains("\"riser\"") && e.contains("height"), "{e}");
        let e = Block::new("riser", Vector3::zeros(), Vector3::z(), Vector3::z(), [150.0, 100.0], 300.0).unwrap_err().to_string();
        assert!(e.contains("parallel"), "{e}");
    }
}
