//! The calibrated model for other tools: the PUMA 560 with the identified
//! errors as a URDF ([`urdf`]) for ROS users, and its parameters as YAML
//! ([`yaml`]), after the outputs of ROS `robot_calibration` (a calibrated URDF
//! whose joint origins carry the identified offsets, and a YAML of the offsets
//! that names it).
//!
//! The calibrated robot is the nominal model plus the identified errors,
//! `ρ = ρ⁰ + Δρ` (thesis Eq. 3.7's Δρ), on the chain `A0 · BOFF · A1 … A6 ·
//! TOOL` of Eq. 4.46–4.47 with the modified links of Eq. 3.36 ([`calibrated`]).
//! The URDF is that chain written as joint origins ([`joint_origins`]):
//!
//! * **The base.** A fixed joint `world → base_link` holds `A0 · BOFF`: D-H
//!   frame 0 in the world frame. For the probe model of Table 5.1 it is the
//!   identity (the world frame is D-H frame 0, as for VAL II); for Table 4.4's
//!   model it is the base link 0 with its identified errors and BOFF.
//! * **The joints.** Link i's transform `Rot(z, θᵢ + Δθᵢ) · Trans(aᵢ, 0, dᵢ) ·
//!   Rot(x, αᵢ) · Rot(y, βᵢ)` is split at the joint: `Rot(z, Jᵢ)` is revolute
//!   joint `joint_i` about its frame's z axis, and the constant rest `Cᵢ =
//!   Rot(z, Δθᵢ) · Trans(aᵢ, 0, dᵢ) · Rot(x, αᵢ) · Rot(y, βᵢ)` is the origin of the
//!   next joint. So `joint_1`'s origin is the identity, `joint_i`'s is `C_{i−1}`,
//!   and the joint value is the controller's joint reading Jᵢ (rad), the joint
//!   offset Δθᵢ included in the origins. Frame `link_i` is D-H frame i−1 turned
//!   by Jᵢ.
//! * **The tool.** A fixed joint `link_6 → flange` holds C₆ (`flange` is D-H
//!   frame 6, the flange before the TOOL), and a fixed joint `flange → tool0`
//!   holds the TOOL transform (for the probe, the ball centre of Table 5.1 with
//!   its identified errors). `tool0` is where probecal's forward kinematics end.
//!
//! Lengths are metres and angles radians in the URDF (the format's units),
//! millimetres and radians in the YAML's keys that say so. URDF origins are
//! `xyz` and fixed-axis `rpy`, `R = Rz(yaw) · Ry(pitch) · Rx(roll)`.

pub mod urdf;
pub mod yaml;

use crate::kinematics::transform::Pose;
use crate::kinematics::{ParamVector, Robot};

/// The nominal model with the identified errors added.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("the errors name link-0 parameters ({names}), which this model has not (it has no base link: use --model modified-base)")]
pub struct NoBaseLink {
    pub names: String,
}

/// `ρ⁰ + Δρ`: the calibrated robot.
pub fn calibrated(nominal: &Robot, errors: &ParamVector) -> Result<Robot, NoBaseLink> {
    nominal.perturbed(errors).ok_or_else(|| NoBaseLink {
        names: errors.iter().filter(|(id, _)| matches!(id, crate::kinematics::ParamId::Link { link: 0, .. })).map(|(id, _)| id.to_string()).collect::<Vec<_>>().join(", "),
    })
}

/// Whether a joint of the exported chain moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointKind {
    /// Revolute about its frame's z axis; the number is the joint (1–6).
    Revolute(u8),
    Fixed,
}

/// One joint of the exported chain: the transform from the parent link's frame
/// to the joint's frame (mm), before the joint's own rotation.
#[derive(Debug, Clone, PartialEq)]
pub struct JointOrigin {
    pub name: &'static str,
    pub parent: &'static str,
    pub child: &'static str,
    pub kind: JointKind,
    pub origin: Pose,
}

/// The links of the exported chain, from the world to the tool.
pub const LINKS: [&str; 10] = ["world", "base_link", "link_1", "link_2", "link_3", "link_4", "link_5", "link_6", "flange", "tool0"];

const JOINTS: [&str; 9] = ["world_to_base", "joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6", "link_6_to_flange", "flange_to_tool0"];

/// The chain as joint origins (see the module's documentation): composing
/// them, with `Rot(z, Jᵢ)` after each revolute joint's origin, gives the
/// robot's [`Robot::fk`] exactly.
pub fn joint_origins(robot: &Robot) -> Vec<JointOrigin> {
    let mut origins = vec![robot.frame0(), Pose::identity()];
    // `Link::transform(0)` is `Rot(z, Δθ) · Trans(a, 0, d) · Rot(x, α) · Rot(y, β)`: the
    // link's transform without the joint's own rotation, which comes first.
    origins.extend(robot.links.iter().map(|l| l.transform(0.0)));
    origins.push(robot.tool.transform());
    origins
        .into_iter()
        .enumerate()
        .map(|(k, origin)| JointOrigin {
            name: JOINTS[k],
            parent: LINKS[k],
            child: LINKS[k + 1],
            kind: if (1..=6).contains(&k) { JointKind::Revolute(k as u8) } else { JointKind::Fixed },
            origin,
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::presets::puma560_modified_with_base;
    use crate::kinematics::transform::rot_z;
    use crate::kinematics::{ParamSet, ParamVector};
    use rand::SeedableRng;

    /// The origins, composed with each joint's rotation, are the chain: the
    /// same pose as `Robot::fk` to rounding, for Table 4.4's model with errors
    /// on every parameter (base, β, tool rotation included). The URDF's own
    /// round trip, through an independent reader, is `tests/it/export.rs`.
    #[test]
    fn origins_compose_to_the_chain() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let nominal = puma560_modified_with_base();
        let errors = ParamVector::uniform(ParamSet::everything(0, true), 2.0, 0.02, &mut rng);
        let robot = calibrated(&nominal, &errors).unwrap();
        let chain = joint_origins(&robot);
        assert_eq!(chain.len(), 9);
        for _ in 0..20 {
            let q: [f64; 6] = std::array::from_fn(|_| rand::Rng::random_range(&mut rng, -3.0..3.0));
            let mut t = Pose::identity();
            for j in &chain {
                t *= j.origin;
                if let JointKind::Revolute(i) = j.kind {
                    t *= rot_z(q[i as usize - 1]);
                }
            }
            let fk = robot.fk(&q);
            assert!((t.translation.vector - fk.translation.vector).norm() < 1e-9 && t.rotation.angle_to(&fk.rotation) < 1e-12);
        }
    }

    #[test]
    fn base_errors_need_a_base_link() {
        let errors = ParamVector::new(ParamSet::parse_list("a2,theta0,d0").unwrap(), vec![0.1, 0.01, 0.2]);
        let e = calibrated(&crate::kinematics::presets::puma560_probe(), &errors).unwrap_err();
        assert_eq!(e.names, "theta0, d0");
    }
}
