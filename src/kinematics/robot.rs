//! A serial robot chain `A0 · BOFF · A1 … A6 · TOOL` (thesis Eq. 4.46–4.47), its
//! forward kinematics, the special Jacobian of Eq. 3.30–3.33 and 3.37 and the
//! ordinary Jacobian of Appendix 3.
//!
//! The special Jacobian maps small parameter errors Δρ to the differential pose
//! error `[dp; δ]` of the TOOL frame in the world frame (Eq. 3.7). Its columns are
//! built geometrically, as §3.3 derives them, from the axes and origins of the
//! link frames:
//!
//! * θ_i: rotation about z_{i-1} through o_{i-1}: `[z_{i-1} × (p − o_{i-1}); z_{i-1}]`
//! * d_i: translation along z_{i-1}: `[z_{i-1}; 0]`
//! * a_i: translation along the x axis after Rot(z, θ_i): `[x_i; 0]`
//! * α_i: rotation about that x axis through o_i: `[x_i × (p − o_i); x_i]`
//! * β_i: rotation about y_i through o_i: `[y_i × (p − o_i); y_i]` (Eq. 3.37)
//!
//! Where β_i ≠ 0 the a/α axis is the x axis *before* Rot(y, β_i), which is what
//! makes the columns exact derivatives of the modified link, not just at β = 0.
//! (Eq. 3.33 prints the recursion for p_{i-1} with a and d exchanged; the code of
//! Appendix 4 has them right.) The tool columns are translations along the frame-6
//! axes and rotations about the axes of the TOOL transform's own Euler sequence.

use super::link::Link;
use super::params::{LinkParam, ParamId, ParamSet, ParamVector, ToolParam};
use super::transform::{Pose, rot_x, rot_y, rot_z, trans};
use nalgebra::{Matrix6, Matrix6xX, Vector3, Vector6};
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

    fn get(&self, p: ToolParam) -> f64 {
        match p {
            ToolParam::X => self.x,
            ToolParam::Y => self.y,
            ToolParam::Z => self.z,
            ToolParam::Roll => self.roll,
            ToolParam::Pitch => self.pitch,
            ToolParam::Yaw => self.yaw,
        }
    }

    fn get_mut(&mut self, p: ToolParam) -> &mut f64 {
        match p {
            ToolParam::X => &mut self.x,
            ToolParam::Y => &mut self.y,
            ToolParam::Z => &mut self.z,
            ToolParam::Roll => &mut self.roll,
            ToolParam::Pitch => &mut self.pitch,
            ToolParam::Yaw => &mut self.yaw,
        }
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

/// The world frames of a chain at one configuration.
#[derive(Debug, Clone)]
pub struct Frames {
    /// The frame each link is attached to: the world frame for link 0 (if any),
    /// then `A0 · BOFF` for link 1, then the frame after each of links 1–5.
    before: Vec<Pose>,
    /// The same frame rotated by the link's `Rot(z, θ)`: its x axis is the a/α axis.
    after_theta: Vec<Pose>,
    /// The frame after each link.
    after: Vec<Pose>,
    /// Frame 6 and the TOOL frame.
    pub flange: Pose,
    pub tool: Pose,
}

impl Robot {
    /// Links 1–6 with the world frame at D-H frame 0 and no tool.
    pub fn new(links: [Link; 6]) -> Self {
        Robot { boff: Pose::identity(), link0: None, links, tool: Tool::default() }
    }

    pub fn with_tool(mut self, tool: Tool) -> Self {
        self.tool = tool;
        self
    }

    /// Forward kinematics: the TOOL frame in the world frame.
    pub fn fk(&self, q: &Joints) -> Pose {
        self.flange(q) * self.tool.transform()
    }

    /// D-H frame 0 in the world frame: `A0 · BOFF`.
    pub fn frame0(&self) -> Pose {
        match &self.link0 {
            Some(l0) => l0.transform(0.0) * self.boff,
            None => self.boff,
        }
    }

    /// Frame 6 (the flange, before the TOOL) in the world frame.
    pub fn flange(&self, q: &Joints) -> Pose {
        let mut t = self.frame0();
        for (link, &qi) in self.links.iter().zip(q) {
            t *= link.transform(qi);
        }
        t
    }

    /// Every intermediate frame, for the Jacobians.
    pub fn frames(&self, q: &Joints) -> Frames {
        let n = 6 + usize::from(self.link0.is_some());
        let mut before = Vec::with_capacity(n);
        let mut after_theta = Vec::with_capacity(n);
        let mut after = Vec::with_capacity(n);
        let mut t = Pose::identity();
        let mut push = |t: &mut Pose, link: &Link, qi: f64| {
            before.push(*t);
            after_theta.push(*t * rot_z(qi + link.theta_offset));
            *t *= link.transform(qi);
            after.push(*t);
        };
        if let Some(l0) = &self.link0 {
            push(&mut t, l0, 0.0);
        }
        t *= self.boff;
        for (link, &qi) in self.links.iter().zip(q) {
            push(&mut t, link, qi);
        }
        let flange = t;
        Frames { before, after_theta, after, flange, tool: flange * self.tool.transform() }
    }

    fn link_slot(&self, link: u8) -> Option<usize> {
        match (link, self.link0.is_some()) {
            (0, true) => Some(0),
            (0, false) => None,
            (l, true) => Some(l as usize),
            (l, false) => Some(l as usize - 1),
        }
    }

    /// The special Jacobian (Eq. 3.7, 3.30–3.33, 3.37): one 6-row column per
    /// parameter of `set`, mapping Δρ to `[dp; δ]` of the TOOL frame (world axes).
    ///
    /// Returns `None` if the set names link 0 on a robot that has none.
    pub fn special_jacobian(&self, q: &Joints, set: &ParamSet) -> Option<Matrix6xX<f64>> {
        let f = self.frames(q);
        let p = f.tool.translation.vector;
        let mut j = Matrix6xX::zeros(set.len());
        for (col, id) in set.iter().enumerate() {
            let c = match id {
                ParamId::Link { link, param } => {
                    let k = self.link_slot(link)?;
                    let before = &f.before[k];
                    let o_prev = before.translation.vector;
                    let z_prev = before.rotation * Vector3::z();
                    let x_axis = f.after_theta[k].rotation * Vector3::x();
                    let o_i = f.after[k].translation.vector;
                    match param {
                        LinkParam::Theta => column(z_prev.cross(&(p - o_prev)), z_prev),
                        LinkParam::D => column(z_prev, Vector3::zeros()),
                        LinkParam::A => column(x_axis, Vector3::zeros()),
                        LinkParam::Alpha => column(x_axis.cross(&(p - o_i)), x_axis),
                        LinkParam::Beta => {
                            let y_axis = f.after[k].rotation * Vector3::y();
                            column(y_axis.cross(&(p - o_i)), y_axis)
                        }
                    }
                }
                ParamId::Tool(tp) => {
                    let r6 = f.flange.rotation;
                    let tl = &self.tool;
                    match tp {
                        ToolParam::X => column(r6 * Vector3::x(), Vector3::zeros()),
                        ToolParam::Y => column(r6 * Vector3::y(), Vector3::zeros()),
                        ToolParam::Z => column(r6 * Vector3::z(), Vector3::zeros()),
                        // Rotations of the Euler sequence act at the tool point itself,
                        // so they move no position.
                        ToolParam::Yaw => column(Vector3::zeros(), r6 * Vector3::z()),
                        ToolParam::Pitch => column(Vector3::zeros(), (r6 * rot_z(tl.yaw).rotation) * Vector3::y()),
                        ToolParam::Roll => column(Vector3::zeros(), f.tool.rotation * Vector3::x()),
                    }
                }
            };
            j.set_column(col, &c);
        }
        Some(j)
    }

    /// The ordinary Jacobian `J_θ` (Appendix 3): columns for the six joints,
    /// mapping joint rates to `[v; ω]` of the TOOL frame in world axes.
    pub fn jacobian(&self, q: &Joints) -> Matrix6<f64> {
        let f = self.frames(q);
        let p = f.tool.translation.vector;
        let first = usize::from(self.link0.is_some());
        let mut j = Matrix6::zeros();
        for i in 0..6 {
            let before = &f.before[first + i];
            let z = before.rotation * Vector3::z();
            let c = column(z.cross(&(p - before.translation.vector)), z);
            j.set_column(i, &c);
        }
        j
    }

    /// The value of one parameter, or `None` for link 0 on a robot without it.
    pub fn param(&self, id: ParamId) -> Option<f64> {
        Some(match id {
            ParamId::Link { link, param } => {
                let l = self.link_ref(link)?;
                match param {
                    LinkParam::A => l.a,
                    LinkParam::D => l.d,
                    LinkParam::Alpha => l.alpha,
                    LinkParam::Theta => l.theta_offset,
                    LinkParam::Beta => l.beta,
                }
            }
            ParamId::Tool(t) => self.tool.get(t),
        })
    }

    fn link_ref(&self, link: u8) -> Option<&Link> {
        if link == 0 { self.link0.as_ref() } else { self.links.get(link as usize - 1) }
    }

    fn param_mut(&mut self, id: ParamId) -> Option<&mut f64> {
        Some(match id {
            ParamId::Link { link, param } => {
                let l = if link == 0 { self.link0.as_mut()? } else { self.links.get_mut(link as usize - 1)? };
                match param {
                    LinkParam::A => &mut l.a,
                    LinkParam::D => &mut l.d,
                    LinkParam::Alpha => &mut l.alpha,
                    LinkParam::Theta => &mut l.theta_offset,
                    LinkParam::Beta => &mut l.beta,
                }
            }
            ParamId::Tool(t) => self.tool.get_mut(t),
        })
    }

    /// Adds `delta` to one parameter. Returns false (and changes nothing) for
    /// link 0 on a robot without it.
    pub fn add_to_param(&mut self, id: ParamId, delta: f64) -> bool {
        match self.param_mut(id) {
            Some(v) => {
                *v += delta;
                true
            }
            None => false,
        }
    }

    /// The robot with parameter errors added: `ρ⁰ + Δρ`.
    ///
    /// Returns `None` if the vector names link 0 on a robot that has none.
    pub fn perturbed(&self, errors: &ParamVector) -> Option<Robot> {
        let mut r = self.clone();
        for (id, v) in errors.iter() {
            if !r.add_to_param(id, v) {
                return None;
            }
        }
        Some(r)
    }

    /// The parameters of `set` as a vector of their current values.
    pub fn params(&self, set: &ParamSet) -> Option<ParamVector> {
        let values = set.iter().map(|id| self.param(id)).collect::<Option<Vec<_>>>()?;
        Some(ParamVector::new(set.clone(), values))
    }

    /// `other − self` for the parameters of `set`: the errors that turn this model
    /// into `other`.
    pub fn difference(&self, other: &Robot, set: &ParamSet) -> Option<ParamVector> {
        let a = self.params(set)?;
        let b = other.params(set)?;
        Some(ParamVector::new(set.clone(), b.values.iter().zip(&a.values).map(|(b, a)| b - a).collect()))
    }
}

/// A Jacobian column `[dp; δ]` from its translation and rotation parts.
fn column(translation: Vector3<f64>, rotation: Vector3<f64>) -> Vector6<f64> {
    Vector6::new(translation.x, translation.y, translation.z, rotation.x, rotation.y, rotation.z)
}
