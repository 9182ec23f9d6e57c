//! A [`Robot`]'s chain prepared for evaluation at many joint readings: forward
//! kinematics (Eq. 3.3–3.4 and the modified link of Eq. 3.36) and the columns of
//! the special Jacobian (Eq. 3.30–3.33, 3.37) and of the ordinary Jacobian
//! (Appendix 3), in fixed-size arithmetic and without allocation.
//!
//! What does not depend on the joints is computed once, when the chain is
//! prepared: the cosine and sine of each twist α and of Hayati's β, link 0 (a
//! fixed joint) with `BOFF`, and the TOOL transform. At a configuration each
//! joint's cosine and sine are computed once, and one pass along the chain
//! leaves every axis and origin the Jacobian columns are built from (the
//! geometric construction of §3.3, described in [`super::robot`]), so the
//! forward kinematics and all the columns share them.
//!
//! One link step, from the frame before the link (axes `x, y, z`, origin `o`) by
//! `Rot(z, θ) · Trans(0, 0, d) · Trans(a, 0, 0) · Rot(x, α) · Rot(y, β)`:
//! `u = x cθ + y sθ`, `v = y cθ − x sθ` are the axes after `Rot(z, θ)` (`u` is
//! the a/α axis), `o' = o + d z + a u`, `y' = v cα + z sα`, `z' = z cα − v sα`;
//! with β ≠ 0 also `x' = u cβ − z' sβ`, `z'' = u sβ + z' cβ`. That is the
//! product of the primitives written out, about 50 flops a link against the
//! 4 × 4 product's 100.

use super::params::{LinkParam, ParamId, ParamSet, ToolParam};
use super::description::{Joints, Robot};
use super::transform::Pose;
use super::link::Link;
use nalgebra::{IsometryMatrix3, Matrix3, Matrix6, Matrix6xX, Rotation3, Translation3, UnitQuaternion, Vector3, Vector6};

/// A frame as its three axes and its origin, in world coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Axes {
    pub x: Vector3<f64>,
    pub y: Vector3<f64>,
    pub z: Vector3<f64>,
    pub origin: Vector3<f64>,
}

impl Axes {
    pub fn identity() -> Self {
        Axes { x: Vector3::x(), y: Vector3::y(), z: Vector3::z(), origin: Vector3::zeros() }
    }

    pub fn from_pose(pose: &Pose) -> Self {
        let r = pose.rotation.to_rotation_matrix().into_inner();
        Axes { x: r.column(0).into_owned(), y: r.column(1).into_owned(), z: r.column(2).into_owned(), origin: pose.translation.vector }
    }

    pub fn rotation(&self) -> Matrix3<f64> {
        Matrix3::from_columns(&[self.x, self.y, self.z])
    }

    /// A vector given in this frame's axes, in world axes.
    #[inline(always)]
    pub fn rotate(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.x * v.x + self.y * v.y + self.z * v.z
    }

    /// `self · other`: `other` given in this frame.
    #[inline(always)]
    pub fn then(&self, other: &Axes) -> Axes {
        Axes { x: self.rotate(&other.x), y: self.rotate(&other.y), z: self.rotate(&other.z), origin: self.origin + self.rotate(&other.origin) }
    }

    pub fn to_isometry(&self) -> IsometryMatrix3<f64> {
        IsometryMatrix3::from_parts(Translation3::from(self.origin), Rotation3::from_matrix_unchecked(self.rotation()))
    }

    /// As a [`Pose`] (unit quaternion rotation).
    pub fn to_pose(&self) -> Pose {
        Pose::from_parts(Translation3::from(self.origin), UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.rotation())))
    }
}

/// A link's constants: joint offset, lengths and the cosines and sines of its
/// twist and (if not zero) of its β.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LinkStep {
    offset: f64,
    a: f64,
    d: f64,
    cos_alpha: f64,
    sin_alpha: f64,
    beta: Option<(f64, f64)>,
}

impl LinkStep {
    fn new(link: &Link) -> Self {
        // A zero twist (two of the PUMA's six) needs no sine: sin ±0 = ±0 and
        // cos 0 = 1 exactly, what `sin_cos` returns.
        let (sin_alpha, cos_alpha) = if link.alpha == 0.0 { (link.alpha, 1.0) } else { link.alpha.sin_cos() };
        let beta = (link.beta != 0.0).then(|| {
            let (s, c) = link.beta.sin_cos();
            (c, s)
        });
        LinkStep { offset: link.theta_offset, a: link.a, d: link.d, cos_alpha, sin_alpha, beta }
    }

    /// The frame after the link, and the a/α axis `u` (x after `Rot(z, θ)`).
    #[inline(always)]
    fn step(&self, f: &Axes, q: f64) -> (Axes, Vector3<f64>) {
        let (s, c) = (q + self.offset).sin_cos();
        let u = f.x * c + f.y * s;
        let v = f.y * c - f.x * s;
        let origin = f.origin + f.z * self.d + u * self.a;
        let y = v * self.cos_alpha + f.z * self.sin_alpha;
        let z = f.z * self.cos_alpha - v * self.sin_alpha;
        let after = match self.beta {
            None => Axes { x: u, y, z, origin },
            Some((cb, sb)) => Axes { x: u * cb - z * sb, y, z: u * sb + z * cb, origin },
        };
        (after, u)
    }
}

/// The axes and origins one link contributes to the special Jacobian's columns.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Slot {
    /// z axis and origin of the frame the link is attached to.
    z_prev: Vector3<f64>,
    o_prev: Vector3<f64>,
    /// The a/α axis: x after the link's `Rot(z, θ)`.
    x_axis: Vector3<f64>,
    /// Origin and y axis (the β axis) of the frame after the link.
    o: Vector3<f64>,
    y: Vector3<f64>,
}

impl Slot {
    const ZERO: Slot = Slot { z_prev: Vector3::new(0.0, 0.0, 0.0), o_prev: Vector3::new(0.0, 0.0, 0.0), x_axis: Vector3::new(0.0, 0.0, 0.0), o: Vector3::new(0.0, 0.0, 0.0), y: Vector3::new(0.0, 0.0, 0.0) };

    fn new(before: &Axes, u: Vector3<f64>, after: &Axes) -> Self {
        Slot { z_prev: before.z, o_prev: before.origin, x_axis: u, o: after.origin, y: after.y }
    }
}

/// One column of a special Jacobian, resolved against a chain: which link slot
/// (0 for the base link, 1–6 for the arm) or TOOL parameter it differentiates.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Column {
    Link { slot: usize, param: LinkParam },
    Tool(ToolParam),
}

/// A robot's chain with its constants evaluated (see the module notes).
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// Link 0's contribution to the Jacobian, if the robot has a base link.
    base: Option<Slot>,
    /// D-H frame 0 in the world frame: `A0 · BOFF`.
    frame0: Axes,
    links: [LinkStep; 6],
    tool: Axes,
    /// `Rot(z, yaw) · y` in frame-6 axes: the pitch axis of the TOOL's Euler
    /// sequence.
    pitch_axis: Vector3<f64>,
}

/// The frames of a chain at one configuration: what the forward kinematics and
/// every Jacobian column are read from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ChainFrames {
    /// Slot 0 is the base link (zero if the robot has none), 1–6 the arm.
    slots: [Slot; 7],
    /// Frame 6 (the flange) and the TOOL frame, world axes.
    pub flange: Axes,
    pub tool: Axes,
    pitch_axis: Vector3<f64>,
}

impl Chain {
    pub fn new(robot: &Robot) -> Self {
        let (base, frame0) = match &robot.link0 {
            Some(l0) => {
                let world = Axes::identity();
                let (after, u) = LinkStep::new(l0).step(&world, 0.0);
                (Some(Slot::new(&world, u, &after)), after.then(&Axes::from_pose(&robot.boff)))
            }
            None => (None, Axes::from_pose(&robot.boff)),
        };
        let (sy, cy) = robot.tool.yaw.sin_cos();
        let t = &robot.tool;
        // A TOOL without rotation (the probe's offset) is its translation: the
        // product of the primitives gives exactly the identity axes then.
        let tool = if t.roll == 0.0 && t.pitch == 0.0 && t.yaw == 0.0 {
            Axes { origin: Vector3::new(t.x, t.y, t.z), ..Axes::identity() }
        } else {
            Axes::from_pose(&t.transform())
        };
        Chain {
            base,
            frame0,
            links: robot.links.map(|l| LinkStep::new(&l)),
            tool,
            pitch_axis: Vector3::new(-sy, cy, 0.0),
        }
    }

    /// Frame 6 in the world frame.
    #[inline(always)]
    pub fn flange(&self, q: &Joints) -> Axes {
        let mut f = self.frame0;
        for (link, &qi) in self.links.iter().zip(q) {
            f = link.step(&f, qi).0;
        }
        f
    }

    /// Forward kinematics: the TOOL frame in the world frame.
    #[inline]
    pub fn tool_frame(&self, q: &Joints) -> Axes {
        self.flange(q).then(&self.tool)
    }

    /// The TOOL point (the probe-ball centre) in the world frame.
    #[inline]
    pub fn tip(&self, q: &Joints) -> Vector3<f64> {
        let f = self.flange(q);
        f.origin + f.rotate(&self.tool.origin)
    }

    /// Every frame the Jacobians need, at `q`.
    #[inline(always)]
    pub fn frames(&self, q: &Joints) -> ChainFrames {
        let mut slots = [Slot::ZERO; 7];
        if let Some(b) = self.base {
            slots[0] = b;
        }
        let mut f = self.frame0;
        for (k, (link, &qi)) in self.links.iter().zip(q).enumerate() {
            let (after, u) = link.step(&f, qi);
            slots[k + 1] = Slot::new(&f, u, &after);
            f = after;
        }
        ChainFrames { slots, flange: f, tool: f.then(&self.tool), pitch_axis: self.pitch_axis }
    }

    /// The ordinary Jacobian `J_θ` (Appendix 3) at `q`.
    #[inline]
    pub fn jacobian(&self, q: &Joints) -> Matrix6<f64> {
        let f = self.frames(q);
        let mut j = Matrix6::zeros();
        for i in 0..6 {
            j.set_column(i, &f.joint_column(i));
        }
        j
    }

    /// The special Jacobian at `q` for the resolved `columns`
    /// ([`columns`](Self::columns)), written into `out` (6 × `columns.len()`,
    /// the caller's, so that a loop over configurations allocates nothing);
    /// returns the frames, whose TOOL frame is the forward kinematics.
    ///
    /// Panics if `out` has another number of columns: the caller sized it
    /// from the same `columns`.
    #[inline]
    pub fn special_jacobian_into(&self, q: &Joints, columns: &[Column], out: &mut Matrix6xX<f64>) -> ChainFrames {
        assert_eq!(out.ncols(), columns.len(), "special Jacobian: {} columns for {} parameters", out.ncols(), columns.len());
        let f = self.frames(q);
        for (dst, c) in out.as_mut_slice().chunks_exact_mut(6).zip(columns) {
            dst.copy_from_slice(f.column(*c).as_slice());
        }
        f
    }

    /// The column of one parameter, or `None` for link 0 on a robot without it.
    #[inline]
    pub fn column(&self, id: ParamId) -> Option<Column> {
        match id {
            ParamId::Link { link: 0, .. } if self.base.is_none() => None,
            ParamId::Link { link, param } => Some(Column::Link { slot: link as usize, param }),
            ParamId::Tool(t) => Some(Column::Tool(t)),
        }
    }

    /// Whether every parameter of `set` has a column on this chain (link 0's
    /// only if the robot has a base link).
    #[inline]
    pub fn evaluates(&self, set: &ParamSet) -> bool {
        self.base.is_some() || set.iter().all(|id| self.column(id).is_some())
    }

    /// The columns of `set` resolved against this chain, or `None` if the set
    /// names link 0 and the robot has none.
    pub fn columns(&self, set: &ParamSet) -> Option<Vec<Column>> {
        let mut out = Vec::with_capacity(set.len());
        for id in set.iter() {
            out.push(self.column(id)?);
        }
        Some(out)
    }
}

impl ChainFrames {
    /// The TOOL point in the world frame.
    #[inline]
    pub fn tip(&self) -> Vector3<f64> {
        self.tool.origin
    }

    /// The translation part `dp` of a special Jacobian column (Eq. 3.30–3.33, 3.37).
    #[inline(always)]
    pub fn position_column(&self, column: Column) -> Vector3<f64> {
        let p = &self.tool.origin;
        match column {
            Column::Link { slot, param } => {
                let s = &self.slots[slot];
                match param {
                    LinkParam::Theta => s.z_prev.cross(&(p - s.o_prev)),
                    LinkParam::D => s.z_prev,
                    LinkParam::A => s.x_axis,
                    LinkParam::Alpha => s.x_axis.cross(&(p - s.o)),
                    LinkParam::Beta => s.y.cross(&(p - s.o)),
                }
            }
            Column::Tool(t) => match t {
                ToolParam::X => self.flange.x,
                ToolParam::Y => self.flange.y,
                ToolParam::Z => self.flange.z,
                // Rotations of the Euler sequence act at the tool point itself,
                // so they move no position.
                ToolParam::Roll | ToolParam::Pitch | ToolParam::Yaw => Vector3::zeros(),
            },
        }
    }

    /// The rotation part `δ` of a special Jacobian column.
    #[inline(always)]
    pub fn rotation_column(&self, column: Column) -> Vector3<f64> {
        match column {
            Column::Link { slot, param } => {
                let s = &self.slots[slot];
                match param {
                    LinkParam::Theta => s.z_prev,
                    LinkParam::D | LinkParam::A => Vector3::zeros(),
                    LinkParam::Alpha => s.x_axis,
                    LinkParam::Beta => s.y,
                }
            }
            Column::Tool(t) => match t {
                ToolParam::X | ToolParam::Y | ToolParam::Z => Vector3::zeros(),
                ToolParam::Yaw => self.flange.z,
                ToolParam::Pitch => self.flange.rotate(&self.pitch_axis),
                ToolParam::Roll => self.tool.x,
            },
        }
    }

    /// A full special Jacobian column `[dp; δ]`.
    #[inline(always)]
    pub fn column(&self, column: Column) -> Vector6<f64> {
        let (t, r) = (self.position_column(column), self.rotation_column(column));
        Vector6::new(t.x, t.y, t.z, r.x, r.y, r.z)
    }

    /// Column `i` (0–5) of the ordinary Jacobian: rotation about joint `i + 1`'s
    /// axis, `[z × (p − o); z]`.
    #[inline]
    pub fn joint_column(&self, i: usize) -> Vector6<f64> {
        self.column(Column::Link { slot: i + 1, param: LinkParam::Theta })
    }
}
