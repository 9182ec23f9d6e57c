//! The candidate touch locations of a design (see the module notes of
//! [`super`]): each plate's configuration from its start (or its taught via
//! point), and a seeded draw inside the plate's random ranges kept when the
//! nominal inverse (thesis Appendix 2) reaches it inside the narrowed joint
//! limits, its shaft clears the other plates and its probe cycle
//! ([`super::cycle`]) stays reachable.

use super::cycle::CycleCheck;
use super::options::{Candidate, DesignError, DesignOptions};
use crate::agent::locations::place;
use crate::agent::plan::{Plan, PlanePlan};
use crate::agent::reach::NominalReach;
use crate::agent::sweep::SweepCheck;
use crate::kinematics::inverse::{Configuration, JointLimits, configuration_of, inverse, inverse_nearest};
use crate::kinematics::presets::puma560_probe;
use crate::kinematics::val2::Location;
use crate::kinematics::{Joints, Robot};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The controller's model: the nominal PUMA 560 with the plan's TOOL.
pub fn nominal_robot(plan: &Plan) -> Robot {
    NominalReach::new(puma560_probe(), plan.tool, None).robot
}

/// The PUMA 560's joint limits narrowed by `margin_deg` on every side.
pub fn narrowed(margin_deg: f64) -> JointLimits {
    let l = JointLimits::PUMA560;
    JointLimits { min_deg: l.min_deg.map(|v| v + margin_deg), max_deg: l.max_deg.map(|v| v - margin_deg) }
}

/// The angle between the probe's axis (the TOOL frame's z) and the plate's
/// inward normal, degrees: how far the probe is tilted to the plate.
pub fn tilt_deg(location: &[f64; 6], plane: &PlanePlan) -> f64 {
    let z = Location::from_values(*location).to_pose().rotation * Vector3::z();
    z.dot(&-plane.unit_normal()).clamp(-1.0, 1.0).acos().to_degrees()
}

/// The most the plan itself tilts the probe on `plane`: over the corners of
/// its O, A ranges (T turns about the probe's axis and tilts nothing).
fn plan_tilt_deg(plane: &PlanePlan) -> f64 {
    let r = plane.random.as_array();
    let mut worst: f64 = 0.0;
    for corner in 0..4usize {
        let mut loc = plane.start;
        loc[3] += r[3][corner & 1];
        loc[4] += r[4][(corner >> 1) & 1];
        worst = worst.max(tilt_deg(&loc, plane));
    }
    worst
}

/// The configuration the arm touches `plane` in, and its joints at the start.
/// Where the plate has a `via_point` whose joints are in `points`, as the
/// collection's preflight does: from the point's joints along the clear path
/// to the start by the nominal inverse nearest them (VAL keeps the
/// configuration). Otherwise a guess: of the configurations that reach the
/// start, the one that reaches the most of a grid over the plate (ties: the
/// widest joint margin at the start).
pub fn plate_configuration(plan: &Plan, plane: &PlanePlan, robot: &Robot, limits: &JointLimits, points: &std::collections::BTreeMap<String, [f64; 6]>) -> Option<(Configuration, Joints)> {
    if let Some(q) = plane.via_point.as_ref().and_then(|p| points.get(p)) {
        let mut at: Joints = q.map(f64::to_radians);
        for via in plane.via_path(plan.motion.via_height_mm).into_iter().chain([plane.start]) {
            at = inverse_nearest(robot, &Location::from_values(via).to_pose(), &at, &JointLimits::PUMA560).ok()?;
        }
        limits.check(&at).ok()?;
        return Some((configuration_of(robot, &at), at));
    }
    let r = plane.random.as_array();
    let mut best: Option<(usize, f64, Configuration, Joints)> = None;
    for c in Configuration::ALL {
        let Ok(q0) = inverse(robot, &Location::from_values(plane.start).to_pose(), c, limits) else { continue };
        let mut reached = 0;
        for corner in 0..27usize {
            let f = [corner % 3, (corner / 3) % 3, corner / 9].map(|i| i as f64 * 0.5);
            let mut loc = plane.start;
            for k in 0..3 {
                loc[k] += r[k][0] + f[k] * (r[k][1] - r[k][0]);
            }
            if inverse_nearest(robot, &Location::from_values(place(plan, plane, 0.0, &loc)).to_pose(), &q0, limits).is_ok() {
                reached += 1;
            }
        }
        let margin = q0.iter().enumerate().map(|(i, v)| (v.to_degrees() - limits.min_deg[i]).min(limits.max_deg[i] - v.to_degrees())).fold(f64::INFINITY, f64::min);
        if best.as_ref().is_none_or(|b| (reached, margin) > (b.0, b.1)) {
            best = Some((reached, margin, c, q0));
        }
    }
    best.map(|(_, _, c, q)| (c, q))
}

/// The reachable candidates on every plate (see the module notes), seeded.
pub fn candidates(plan: &Plan, opts: &DesignOptions) -> Result<Vec<Vec<Candidate>>, DesignError> {
    let robot = nominal_robot(plan);
    let limits = narrowed(opts.margin_deg);
    let sweep = SweepCheck::new(robot.clone(), plan);
    let cycle = CycleCheck { plan, robot: &robot, limits: limits.clone() };
    let mut out = Vec::new();
    for (i, plane) in plan.planes.iter().enumerate() {
        let mut kept = Vec::new();
        if opts.leave_out.contains(&plane.name) {
            out.push(kept);
            continue;
        }
        let plate = |why: String| DesignError::Plate { plan: plan.name.clone(), plane: plane.name.clone(), why };
        let (config, q0) = plate_configuration(plan, plane, &robot, &limits, &opts.points).ok_or_else(|| plate(format!("the start {} is out of reach {}° inside the joint limits (from #{}, where it has a via point)", Location::from_values(plane.start), opts.margin_deg, plane.via_point.as_deref().unwrap_or("-"))))?;
        let max_tilt = plan_tilt_deg(plane) + 1e-9;
        let r = plane.random.as_array();
        let mut rng = ChaCha8Rng::seed_from_u64(opts.seed ^ 0x6465_7369_676e);
        rng.set_stream(i as u64);
        for _ in 0..opts.candidates_per_plate {
            let mut loc = plane.start;
            for k in 0..5 {
                if r[k][0] < r[k][1] {
                    loc[k] += rng.random_range(r[k][0]..=r[k][1]);
                } else {
                    loc[k] += r[k][0];
                }
            }
            loc[5] += rng.random_range(-opts.roll_deg..=opts.roll_deg);
            if tilt_deg(&loc, plane) > max_tilt {
                continue;
            }
            let placed = place(plan, plane, 0.0, &loc);
            let Ok(q) = inverse_nearest(&robot, &Location::from_values(placed).to_pose(), &q0, &limits) else { continue };
            if configuration_of(&robot, &q).arm != config.arm || configuration_of(&robot, &q).elbow != config.elbow {
                continue;
            }
            let qd = q.map(f64::to_degrees);
            // The shaft clear of every plate across the probe's way (a wall
            // beside the table); a parallel one (the other face of a step) is
            // below or above the touched face, as the plan's own draws are.
            let n = plane.unit_normal();
            let clear = sweep.closest_each(&qd, &qd).iter().all(|c| {
                let other = plan.planes.iter().find(|p| p.name == c.plate).map_or(Vector3::zeros(), PlanePlan::unit_normal);
                c.plate == plane.name || other.dot(&n).abs() > 0.99 || c.clearance_mm >= sweep.margin_mm
            });
            // The probing steps and the retract there, as the controller
            // will move them (the approach depends on the touch before, and is
            // checked once the order is known: `design`).
            if clear && cycle.probing(plane, &loc, &q).is_ok() {
                kept.push(Candidate { plane: i, location: loc, joints: q });
            }
        }
        if kept.is_empty() {
            return Err(plate(format!("none of {} candidate locations is reachable {}° inside the joint limits in configuration {config}", opts.candidates_per_plate, opts.margin_deg)));
        }
        out.push(kept);
    }
    Ok(out)
}
