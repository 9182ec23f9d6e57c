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

use super::chain::Chain;

pub use super::description::{Joints, Robot, Tool};
use super::link::Link;
use super::params::{LinkParam, ParamId, ParamSet, ParamVector, ToolParam};
use super::transform::Pose;
use nalgebra::{Matrix6, Matrix6xX, Vector3};
use std::cell::RefCell;

impl Tool {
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

/// The flange and TOOL frames of a chain at one configuration.
#[derive(Debug, Clone)]
pub struct Frames {
    /// Frame 6 and the TOOL frame.
    pub flange: Pose,
    pub tool: Pose,
}

/// Whether two robots hold the same numbers bit for bit: the test by which
/// [`Robot::with_chain`] reuses a chain, checked on every per-call method.
///
/// Stricter than the derived `==`, and that is what the cache needs: a chain
/// prepared from `0.0` is not always the one prepared from `−0.0` (a zero
/// twist keeps its sign as its sine), which `==` takes for the same robot,
/// while bit-identical robots always give bit-identical chains. A NaN anywhere
/// makes `==` false, so such a robot prepared a chain on every call; here it
/// reuses one only if its bits are the same, which again gives the same chain.
/// Written as one OR of XORs over all 48 numbers and a single test at the
/// end, without the early exits of `==` (two branches per field), so that
/// LLVM vectorises it: 124 instructions a call (out of line) against the
/// derived `==`'s 179 (callgrind, `PROBECAL_PROFILE=1` of benches/kinematics.rs).
#[inline(always)]
fn same_bits(a: &Robot, b: &Robot) -> bool {
    // Every field of the robot is compared below (a new one fails to compile).
    let Robot { link0: _, boff: _, links: _, tool: _ } = a;
    let mut differ = match (&a.link0, &b.link0) {
        (Some(la), Some(lb)) => differing_bits(link_bits(la), link_bits(lb)),
        (None, None) => 0,
        _ => 1,
    };
    differ |= differing_bits(pose_bits(&a.boff), pose_bits(&b.boff));
    for (la, lb) in a.links.iter().zip(&b.links) {
        differ |= differing_bits(link_bits(la), link_bits(lb));
    }
    differ |= differing_bits(tool_bits(&a.tool), tool_bits(&b.tool));
    differ == 0
}

/// The bits in which two lists of numbers differ, ORed together: zero exactly
/// when every number has the same bits.
#[inline(always)]
fn differing_bits<const N: usize>(a: [u64; N], b: [u64; N]) -> u64 {
    a.iter().zip(&b).fold(0, |differ, (x, y)| differ | (x ^ y))
}

#[inline(always)]
fn link_bits(l: &Link) -> [u64; 5] {
    // Destructured whole, so that a field added to the link fails to compile
    // here instead of being left out of the cache's test.
    let Link { a, d, alpha, theta_offset, beta } = *l;
    [a, d, alpha, theta_offset, beta].map(f64::to_bits)
}

#[inline(always)]
fn tool_bits(t: &Tool) -> [u64; 6] {
    let Tool { x, y, z, roll, pitch, yaw } = *t;
    [x, y, z, roll, pitch, yaw].map(f64::to_bits)
}

#[inline(always)]
fn pose_bits(p: &Pose) -> [u64; 7] {
    let (r, t) = (&p.rotation.coords, &p.translation.vector);
    [r.x, r.y, r.z, r.w, t.x, t.y, t.z].map(f64::to_bits)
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

    /// The chain prepared for evaluation at many configurations ([`Chain`]): the
    /// fixed-size, allocation-free path the Jacobians and the identifier use.
    pub fn chain(&self) -> Chain {
        Chain::new(self)
    }

    /// Runs `f` on this robot's prepared chain. The per-call methods below
    /// (forward kinematics, the Jacobians) are called many times on one robot
    /// (a simulation, a sweep, the inverse's refinement), so the chain last
    /// prepared on this thread is kept with the robot it came from and reused
    /// while the robot holds the same numbers bit for bit ([`same_bits`]): the
    /// chain is a function of those bits, so reusing it gives the numbers a
    /// fresh one would.
    ///
    /// Inlined whole into each method, with `f` and the chain's pass (the
    /// forward kinematics is called in loops: a call and a copy of the frames
    /// out and back cost as much as the test of the robot).
    #[inline(always)]
    fn with_chain<R>(&self, f: impl FnOnce(&Chain) -> R) -> R {
        thread_local! {
            static LAST: RefCell<Option<(Robot, Chain)>> = const { RefCell::new(None) };
        }
        // Preparing is the rare case and its copies are large: out of line, so
        // that the hit path stays small enough to be inlined whole.
        #[cold]
        #[inline(never)]
        fn prepare<'s>(slot: &'s mut Option<(Robot, Chain)>, robot: &Robot) -> &'s Chain {
            &slot.insert((robot.clone(), Chain::new(robot))).1
        }
        LAST.with(|cell| {
            let mut slot = cell.try_borrow_mut();
            let fresh;
            // One call of `f`, so that it is inlined here with the chain's
            // steps: the cache hit costs the test and no more.
            let chain = match &mut slot {
                Ok(slot) => match &**slot {
                    Some((robot, chain)) if same_bits(robot, self) => chain,
                    _ => prepare(slot, self),
                },
                // Called from inside `f` (not done today): prepare afresh.
                Err(_) => {
                    fresh = Chain::new(self);
                    &fresh
                }
            };
            f(chain)
        })
    }

    /// Forward kinematics: the TOOL frame in the world frame.
    pub fn fk(&self, q: &Joints) -> Pose {
        self.with_chain(|c| c.tool_frame(q).to_pose())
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
        self.with_chain(|c| c.flange(q).to_pose())
    }

    /// The flange and TOOL frames at `q`.
    pub fn frames(&self, q: &Joints) -> Frames {
        let f = self.with_chain(|c| c.frames(q));
        Frames { flange: f.flange.to_pose(), tool: f.tool.to_pose() }
    }

    /// The special Jacobian (Eq. 3.7, 3.30–3.33, 3.37): one 6-row column per
    /// parameter of `set`, mapping Δρ to `[dp; δ]` of the TOOL frame (world axes).
    ///
    /// Returns `None` if the set names link 0 on a robot that has none.
    pub fn special_jacobian(&self, q: &Joints, set: &ParamSet) -> Option<Matrix6xX<f64>> {
        self.with_chain(|chain| {
            if !chain.evaluates(set) {
                return None;
            }
            // Filled column by column as it is allocated: no zeroing first.
            let f = chain.frames(q);
            let mut data = Vec::with_capacity(6 * set.len());
            for id in set.iter() {
                data.extend_from_slice(f.column(chain.column(id).expect("checked by evaluates")).as_slice());
            }
            Some(Matrix6xX::from_vec(data))
        })
    }

    /// [`special_jacobian`](Self::special_jacobian) written into `out`, which
    /// is resized to `set.len()` columns only if it has another number (a
    /// caller evaluating many configurations allocates it once). Returns the
    /// tip (the TOOL point, world frame), which the same pass computed, or
    /// `None` (and leaves `out` as it was) if the set names link 0 on a robot
    /// that has none.
    pub fn special_jacobian_into(&self, q: &Joints, set: &ParamSet, out: &mut Matrix6xX<f64>) -> Option<Vector3<f64>> {
        self.with_chain(|chain| {
            // Checked before anything is written, so that a set the chain
            // cannot evaluate leaves `out` untouched.
            if !chain.evaluates(set) {
                return None;
            }
            if out.ncols() != set.len() {
                *out = Matrix6xX::zeros(set.len());
            }
            let f = chain.frames(q);
            for (dst, id) in out.as_mut_slice().chunks_exact_mut(6).zip(set.iter()) {
                dst.copy_from_slice(f.column(chain.column(id).expect("checked by evaluates")).as_slice());
            }
            Some(f.tip())
        })
    }

    /// The ordinary Jacobian `J_θ` (Appendix 3): columns for the six joints,
    /// mapping joint rates to `[v; ω]` of the TOOL frame in world axes.
    pub fn jacobian(&self, q: &Joints) -> Matrix6<f64> {
        self.with_chain(|c| c.jacobian(q))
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::presets::{puma560_modified_with_base, puma560_probe};

    /// The next number above `x` (one unit in the last place).
    fn next_up(x: f64) -> f64 {
        if x == 0.0 { f64::from_bits(1) } else if x > 0.0 { f64::from_bits(x.to_bits() + 1) } else { f64::from_bits(x.to_bits() - 1) }
    }

    /// The cache's test sees every one of the robot's 48 numbers: one unit in
    /// the last place in any of them, or a sign of zero, is another robot.
    #[test]
    fn same_bits_sees_every_number_of_the_robot() {
        let robot = puma560_modified_with_base();
        assert!(robot.link0.is_some(), "the robot of Table 4.4 has the base link, so all 48 numbers are there");
        assert!(same_bits(&robot, &robot.clone()));
        let mut seen = 0;
        for id in ParamSet::everything(0, true).iter() {
            let mut other = robot.clone();
            let v = other.param_mut(id).unwrap();
            *v = next_up(*v);
            assert!(!same_bits(&robot, &other) && !same_bits(&other, &robot), "{id} changed by one ulp");
            seen += 1;
        }
        for i in 0..7 {
            let mut other = robot.clone();
            let x = if i < 4 { &mut other.boff.rotation.as_mut_unchecked().coords[i] } else { &mut other.boff.translation.vector[i - 4] };
            *x = next_up(*x);
            assert!(!same_bits(&robot, &other), "BOFF number {i} changed by one ulp");
            seen += 1;
        }
        assert_eq!(seen, 48, "5 numbers for each of links 0–6, the TOOL's 6 and BOFF's 7");
        // A zero twist of either sign: `==` takes them for the same robot.
        let k = robot.links.iter().position(|l| l.alpha == 0.0).expect("the PUMA has zero twists");
        let mut negative = robot.clone();
        negative.links[k].alpha = -0.0;
        assert!(negative == robot && !same_bits(&negative, &robot));
        // With and without link 0 (the base link's numbers all zero there).
        let probe = puma560_probe();
        let mut with_base = probe.clone();
        with_base.link0 = Some(Link::dh(0.0, 0.0, 0.0));
        assert!(same_bits(&probe, &probe.clone()) && !same_bits(&probe, &with_base) && !same_bits(&with_base, &probe));
        // A NaN reuses the chain only with the same bits.
        let mut nan = robot.clone();
        nan.tool.x = f64::NAN;
        assert!(same_bits(&nan, &nan.clone()) && nan != nan.clone());
    }
}
