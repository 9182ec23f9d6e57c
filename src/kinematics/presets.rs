//! The PUMA 560 models of the thesis.
//!
//! * [`puma560_standard`]: Table 4.1, standard D-H, TOOL = Trans(0, 0, 55).
//! * [`puma560_modified_with_base`]: Table 4.4, modified D-H with base link 0 and
//!   BOFF = Trans(−450, −145, −260) · Rot(x, 90°) (Eq. 4.47). Table 4.4 prints
//!   β3 = π/2; every other table, and the geometry, has all nominal β zero, so it
//!   is read as a repeat of α3.
//! * [`puma560_probe`]: Table 5.1, modified D-H with the Renishaw probe as TOOL,
//!   Trans(5, 0, 302.34) in frame-6 axes.
//!
//! The world frame of the two models without a base link is D-H frame 0, as it is
//! for VAL II (`../shared/reference/val2.md`).

use super::link::Link;
use super::robot::{Robot, Tool};
use super::transform::{rot_x, trans};
use std::f64::consts::FRAC_PI_2;

/// Links 1–6 of Table 4.1 (also the rows 1–6 of Tables 4.4 and 5.1).
pub const PUMA560_LINKS: [Link; 6] = [
    Link::dh(0.0, 0.0, -FRAC_PI_2),
    Link::dh(431.8, 149.09, 0.0),
    Link::dh(-20.32, 0.0, FRAC_PI_2),
    Link::dh(0.0, 433.07, -FRAC_PI_2),
    Link::dh(0.0, 0.0, FRAC_PI_2),
    Link::dh(0.0, 56.25, 0.0),
];

/// The TOOL of Table 4.1 (the measuring cube's reference point).
pub const CMM_TOOL: Tool = Tool::offset(0.0, 0.0, 55.0);

/// The TOOL of Table 5.1: the probe's ball centre, 302.34 mm beyond the flange of
/// link 6 (d6 = 56.25 mm) and 5 mm off its axis.
pub const PROBE_TOOL: Tool = Tool::offset(5.0, 0.0, 302.34);

/// Table 4.1: standard D-H model with the measuring-cube TOOL.
pub fn puma560_standard() -> Robot {
    Robot::new(PUMA560_LINKS).with_tool(CMM_TOOL)
}

/// Table 4.4: modified D-H model with the base link 0 and BOFF of Eq. 4.47.
pub fn puma560_modified_with_base() -> Robot {
    Robot {
        link0: Some(Link::dh(0.0, 0.0, 0.0)),
        boff: trans(-450.0, -145.0, -260.0) * rot_x(FRAC_PI_2),
        links: PUMA560_LINKS,
        tool: CMM_TOOL,
    }
}

/// Table 5.1: modified D-H model (nominal β all zero) with the probe TOOL.
pub fn puma560_probe() -> Robot {
    Robot::new(PUMA560_LINKS).with_tool(PROBE_TOOL)
}

/// The READY posture of VAL II, (0, −90, 90, 0, 0, 0)°, which points the arm
/// straight up.
pub const READY_DEG: [f64; 6] = [0.0, -90.0, 90.0, 0.0, 0.0, 0.0];

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    /// READY points the arm straight up: the flange sits on a vertical above the
    /// shoulder, offset sideways only by d2 (along y0) and a3 (along x0), and the
    /// tool axis is +z.
    #[test]
    fn ready_points_straight_up() {
        let q = READY_DEG.map(f64::to_radians);
        let robot = Robot::new(PUMA560_LINKS);
        let flange = robot.fk(&q);
        let p = flange.translation.vector;
        // Derivation: z1 = y0 carries d2 = 149.09 sideways; at θ2 = −90° the upper
        // arm a2 = 431.8 points along +z0; at θ3 = 90° the x axis of link 3 is +x0,
        // so a3 = −20.32 is a sideways step, and z3 = +z0 carries d4 = 433.07 and
        // d6 = 56.25 up: z = 431.8 + 433.07 + 56.25 = 921.12 mm.
        assert!((p - Vector3::new(-20.32, 149.09, 921.12)).norm() < 1e-9, "{p}");
        let z_tool = flange.rotation * Vector3::z();
        assert!((z_tool - Vector3::z()).norm() < 1e-12, "{z_tool}");
    }

    /// BOFF of Eq. 4.47 turns world z into base y: the PUMA's z0 is horizontal in
    /// the world frame of Table 4.4.
    #[test]
    fn boff_places_the_base() {
        let r = puma560_modified_with_base();
        let z0 = r.boff.rotation * Vector3::z();
        assert!((z0 - Vector3::new(0.0, -1.0, 0.0)).norm() < 1e-12);
        assert!((r.boff.translation.vector - Vector3::new(-450.0, -145.0, -260.0)).norm() < 1e-12);
    }
}
