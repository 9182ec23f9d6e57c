//! The plan checked against the arm before its first motion: every plate's
//! taught via point and clear path, its start, where its search goes, the
//! corners of its random x, y, z ranges and every location the plan's
//! provider gives its touches (Appendix 5's `random`: the start plus offsets
//! drawn from the ranges), and every location of a designed list,
//! each with the nominal inverse (thesis Appendix 2) from the joints the
//! controller will be at when it gets there — VAL keeps the arm's
//! configuration for a motion to a transformation, and the controller takes
//! the solution nearest its joints ([`inverse_nearest`]) — so that a plan
//! that asks for a location the arm cannot reach is refused naming the plate
//! and the field, with nothing moved, instead of failing four moves in.
//!
//! Before any of that, every precision point the plan names is listed on the
//! controller: a plan written for another cell (or a controller whose
//! points were never taught) is refused with one message naming every point
//! that is missing and the field that names it, instead of one per retry.

use std::collections::HashMap;

use super::controller::{Controller, Fault};
use super::locations::{clearance_of, place};
use super::locations::Locations;
use super::plan::{OnFailedTouch, Plan};
use super::reach::{along_normal, follow_straight, narrowed, search_depth_mm};
pub use super::reach::LIMIT_MARGIN_DEG;
use crate::kinematics::inverse::{JointLimits, configuration_of, inverse_nearest};
use crate::kinematics::val2::Location;
use crate::kinematics::{Joints, Robot};

/// Why a plan cannot be run, when it is the plan (not the controller).
#[derive(Debug, Clone, PartialEq)]
pub enum Preflight {
    Unreachable(String),
    Fault(Fault),
}

/// Lists every precision point the plan names (its plates' via points), once
/// each; the joints of each, or one refusal naming all that the controller
/// does not have.
async fn list_named_points<C: Controller>(plan: &Plan, controller: &mut C) -> Result<HashMap<String, [f64; 6]>, Preflight> {
    let mut taught = HashMap::new();
    // Each missing point once, with why and every field that names it.
    let mut missing: Vec<(String, String, Vec<String>)> = Vec::new();
    for (i, plane) in plan.planes.iter().enumerate() {
        let Some(point) = &plane.via_point else { continue };
        let field = format!("planes[{i}].via_point");
        if taught.contains_key(point) {
            continue;
        }
        if let Some((_, _, fields)) = missing.iter_mut().find(|(name, _, _)| name == point) {
            fields.push(field);
            continue;
        }
        match controller.precision_point(point).await {
            Ok(q) => {
                taught.insert(point.clone(), q);
            }
            // Refused or reported (VAL II's *Undefined location*): the point is
            // not there. Any other fault (line, power) is the controller's.
            Err(Fault::Refused(why) | Fault::Controller(why)) => missing.push((point.clone(), why.to_string(), vec![field])),
            Err(f) => return Err(Preflight::Fault(f)),
        }
    }
    if missing.is_empty() {
        return Ok(taught);
    }
    let list = missing.iter().map(|(name, why, fields)| format!("#{name} (named by {}: {why})", fields.join(", "))).collect::<Vec<_>>().join("; ");
    Err(Preflight::Unreachable(format!(
        "plan {:?} names {} precision point{} the controller does not have: {list}. Teach {} on the controller (`HERE #name` with the arm there) or change the plan's via points",
        plan.name,
        missing.len(),
        if missing.len() == 1 { "" } else { "s" },
        if missing.len() == 1 { "it" } else { "them" },
    )))
}

/// Checks every plate of `plan` in the order the collection visits them,
/// from where the arm is now.
pub async fn check_plan_reach<C: Controller>(plan: &Plan, locations: &dyn Locations, first_index: u64, robot: &Robot, controller: &mut C) -> Result<(), Preflight> {
    let limits = JointLimits::PUMA560;
    let narrowed = narrowed(&limits);
    let taught = list_named_points(plan, controller).await?;
    let mut at: Joints = controller.readings().await.map_err(Preflight::Fault)?.joints_deg.map(f64::to_radians);
    for (i, plane) in plan.planes.iter().enumerate() {
        let unreachable = |field: String, loc: &[f64; 6], from: &Joints, why: String| {
            Preflight::Unreachable(format!(
                "plan {:?}, field `planes[{i}].{field}` (plate {:?}): {} cannot be reached from the joints the controller will be at (configuration {}): {why}",
                plan.name,
                plane.name,
                Location::from_values(*loc),
                configuration_of(robot, from)
            ))
        };
        if let Some(point) = &plane.via_point {
            at = taught[point].map(f64::to_radians);
        }
        let reach = |field: String, loc: [f64; 6], from: &Joints| -> Result<Joints, Preflight> {
            inverse_nearest(robot, &Location::from_values(loc).to_pose(), from, &limits).map_err(|e| unreachable(field, &loc, from, e.to_string()))
        };
        let reach_within = |field: String, loc: [f64; 6], from: &Joints| -> Result<Joints, Preflight> {
            inverse_nearest(robot, &Location::from_values(loc).to_pose(), from, &narrowed).map_err(|e| unreachable(field, &loc, from, format!("{e} (the joint limits narrowed by {LIMIT_MARGIN_DEG}° for the arm's model errors)")))
        };
        for (k, via) in plane.via_path(plan.motion.via_height_mm).into_iter().enumerate() {
            let field = if plane.via.is_some() { format!("via[{k}]") } else { "start (lifted to motion.via_height_mm, the default clear path)".to_string() };
            at = reach(field, via, &at)?;
        }
        at = reach("start".to_string(), plane.start, &at)?;
        // Where the plate is searched for from (`cycle::locate`): the start at
        // the search height, and the bottom of the search, the plate's
        // surface under the start as far as the plan's tolerance of it. A
        // start beside its plate, or over it where the arm cannot come down,
        // fails here instead of at the search's first step.
        let n = plane.unit_normal();
        let height = clearance_of(plan, plane, 0.0, &plane.start);
        for (what, along) in [("the search height above it, motion.search_height_mm", plan.motion.search_height_mm - height), ("the plate's surface under it, less motion.plate_tolerance_mm", -height - plan.motion.plate_tolerance_mm)] {
            let mut loc = plane.start;
            for k in 0..3 {
                loc[k] += n[k] * along;
            }
            reach_within(format!("start (at {what})"), loc, &at)?;
        }
        let r = plane.random.as_array();
        // The corners of the x, y, z ranges, at the middle of the O, A, T
        // ranges: where the plate is touched.
        for corner in 0..8usize {
            let offsets: [f64; 6] = std::array::from_fn(|k| if k < 3 { r[k][(corner >> k) & 1] } else { 0.5 * (r[k][0] + r[k][1]) });
            let loc: [f64; 6] = std::array::from_fn(|k| plane.start[k] + offsets[k]);
            let placed = place(plan, plane, 0.0, &loc);
            let named = ["x", "y", "z", "o", "a", "t"].iter().zip(offsets).map(|(n, v)| format!("{n} = {v}")).collect::<Vec<_>>().join(", ");
            reach(format!("random (the corner {named})"), placed, &at)?;
        }
        // The O, A, T ends are not checked as corners: the example plans' own
        // ranges fail there with one angle at an end (the thesis plan's x
        // plate at o = −20: J5 −100.5°; the shop floor's x plate at o = +20:
        // J4 −124°), and the sampler draws all six offsets independently, so
        // such draws are a few per cent of the touches, each failed or redrawn
        // by the check before it moves. What is checked instead is the set the
        // provider actually gives this plan and seed: every location of every
        // touch still to come on the plate, each attempt. A plate none of whose
        // locations the arm reaches would collect nothing: the plan is refused
        // naming the plate and the field. Each is checked as the cycle checks
        // it before its approach ([`super::reach`]), from the start's joints.
        let attempts = match plan.on_failed_touch {
            OnFailedTouch::Retry => plan.max_retries + 1,
            OnFailedTouch::Skip | OnFailedTouch::Abort => 1,
        };
        let end = plan.first_index(i) + u64::from(plan.touches_on(i));
        let mut first_why = None;
        let mut reached = false;
        let mut given = 0u64;
        'touches: for index in plan.first_index(i).max(first_index)..end {
            for attempt in 0..attempts {
                let Some(loc) = locations.location(plan, i, index, attempt) else { break };
                given += 1;
                // As the cycle checks it before the approach (`reach`): the
                // straight line from the start's joints and the search below
                // it, within the narrowed limits.
                let placed = place(plan, plane, 0.0, &loc);
                let bottom = along_normal(plane, &placed, -search_depth_mm(plan, plane, 0.0, &placed));
                match follow_straight(robot, &narrowed, &at, &[placed, bottom]) {
                    Ok(_) => {
                        reached = true;
                        break 'touches;
                    }
                    Err(e) => {
                        first_why.get_or_insert((index, placed, e));
                    }
                }
            }
        }
        if !reached && let Some((index, loc, why)) = first_why {
            return Err(unreachable(format!("random (none of the {given} locations the plate's touches are given is reachable; touch {index}'s first)"), &loc, &at, why));
        }
        // A designed list: every location, from the start's joints (the
        // plate's touches keep its configuration), since a listed touch gets
        // one try.
        for (k, loc) in plane.locations.iter().flatten().enumerate() {
            reach(format!("locations[{k}]"), place(plan, plane, 0.0, loc), &at)?;
        }
    }
    Ok(())
}
