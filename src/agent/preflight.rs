//! The plan checked against the arm before its first motion: every plate's
//! taught via point and clear path, its start, and the corners of its random
//! x, y, z ranges (Appendix 5's `random`: the start plus offsets drawn from
//! them),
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
use super::locations::place;
use super::plan::Plan;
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
pub async fn check_plan_reach<C: Controller>(plan: &Plan, robot: &Robot, controller: &mut C) -> Result<(), Preflight> {
    let limits = JointLimits::PUMA560;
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
        for (k, via) in plane.via_path(plan.motion.via_height_mm).into_iter().enumerate() {
            let field = if plane.via.is_some() { format!("via[{k}]") } else { "start (lifted to motion.via_height_mm, the default clear path)".to_string() };
            at = reach(field, via, &at)?;
        }
        at = reach("start".to_string(), plane.start, &at)?;
        let r = plane.random.as_array();
        // The corners of the x, y, z ranges, at the middle of the O, A, T
        // ranges: where the plate is touched. The orientation extremes combined
        // can reach a wrist limit somewhere in the box (the example plans reach
        // 90 % and more of their draws, `agent::reach`), which fails only those
        // touches, each checked again before it moves.
        for corner in 0..8usize {
            let offsets: [f64; 6] = std::array::from_fn(|k| if k < 3 { r[k][(corner >> k) & 1] } else { 0.5 * (r[k][0] + r[k][1]) });
            let loc: [f64; 6] = std::array::from_fn(|k| plane.start[k] + offsets[k]);
            let placed = place(plan, plane, 0.0, &loc);
            let named = ["x", "y", "z", "o", "a", "t"].iter().zip(offsets).map(|(n, v)| format!("{n} = {v}")).collect::<Vec<_>>().join(", ");
            reach(format!("random (the corner {named})"), placed, &at)?;
        }
    }
    Ok(())
}
