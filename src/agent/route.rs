//! The way from wherever the arm is to the first plate of a session: a
//! collection may start, or resume after a controller restart, with the arm
//! anywhere (parked at the controller's power-on joints, or where a cut left
//! it), and a joint-interpolated `MOVE` straight to the plate's taught clear
//! point can swing the probe through another plate (thesis §5.4's probe
//! reaches 358 mm from the wrist; a change of arm configuration, RIGHT to
//! LEFT for the thesis's y plate, swings the whole arm).
//!
//! The agent knows two things to find a safe way with: the clear points the
//! technician taught (the plan's `via_point`s, precision points whose joints
//! `LISTL` gives), between which the plan's own moves go, and the swept-path
//! check of every joint-interpolated move against the plates
//! ([`super::sweep::SweepCheck`], the nominal model of thesis Eq. 4.1–4.4).
//! The way is the shortest chain of checked moves, here → taught clear points
//! → the plate's clear point, counted in the largest joint change of each
//! move (what a joint-interpolated move's duration follows), from where the
//! arm is or, when no move is safe from there, after it backed straight away
//! from the nearest plate. When there is none the agent stops before any
//! joint-interpolated move and says where the technician should jog the arm.

use super::controller::{Controller, Fault};
use super::plan::Plan;
use super::sweep::SweepCheck;

/// One taught clear point: its name and joints, degrees.
#[derive(Debug, Clone, PartialEq)]
pub struct ClearPoint {
    pub name: String,
    pub joints_deg: [f64; 6],
}

/// The shortest chain of moves, each passing `check`, from joints `here`
/// through `points` to `points[target]`: the indices of the points in the
/// order they are visited (ending with `target`), or `None` when no chain
/// is safe. A move's cost is its largest joint change (degrees).
pub fn shortest_way(check: &SweepCheck, here: &[f64; 6], points: &[ClearPoint], target: usize) -> Option<Vec<usize>> {
    let span = |a: &[f64; 6], b: &[f64; 6]| a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f64::max);
    let n = points.len();
    // Dijkstra over at most a handful of points (one a plate): the moves from
    // here are checked once each, those between points on demand.
    let mut cost = vec![f64::INFINITY; n];
    let mut prev: Vec<Option<usize>> = vec![None; n];
    let mut done = vec![false; n];
    for (i, p) in points.iter().enumerate() {
        if check.check(here, &p.joints_deg).is_ok() {
            cost[i] = span(here, &p.joints_deg);
        }
    }
    while let Some(u) = (0..n).filter(|&i| !done[i] && cost[i].is_finite()).min_by(|&a, &b| cost[a].total_cmp(&cost[b])) {
        done[u] = true;
        if u == target {
            break;
        }
        for v in 0..n {
            if done[v] {
                continue;
            }
            let c = cost[u] + span(&points[u].joints_deg, &points[v].joints_deg);
            if c < cost[v] && check.check(&points[u].joints_deg, &points[v].joints_deg).is_ok() {
                cost[v] = c;
                prev[v] = Some(u);
            }
        }
    }
    if !cost[target].is_finite() {
        return None;
    }
    let mut way = vec![target];
    while let Some(p) = prev[*way.last().expect("not empty")] {
        way.push(p);
    }
    way.reverse();
    Some(way)
}

/// Brings the arm from wherever it is to a place from which the plan's own
/// way to plate `plane_index` (its taught clear point, [`super::cycle::locate`])
/// is safe: nothing when the direct move is, else through the other plates'
/// clear points, stopping at the last one before the plate's own (from there
/// `locate` goes on as it does between plates). Without a taught clear point
/// for the plate there is nothing to route to and `locate`'s straight clear
/// path is left to the swept-path check as before.
///
/// `Err(Fault::Unsafe)` when no chain of checked moves exists, before any
/// joint-interpolated motion (the arm has only backed straight away from the
/// nearest plate, [`super::cycle::back_away`]), naming the points tried and
/// what the technician should do.
pub async fn toward_plate<C: Controller>(plan: &Plan, plane_index: usize, check: &SweepCheck, controller: &mut C) -> Result<(), Fault> {
    let plane = &plan.planes[plane_index];
    let Some(goal) = &plane.via_point else { return Ok(()) };
    let mut here = controller.readings().await?.joints_deg;
    let mut points: Vec<ClearPoint> = Vec::new();
    for name in plan.planes.iter().filter_map(|p| p.via_point.as_ref()) {
        if points.iter().any(|p| &p.name == name) {
            continue;
        }
        let joints_deg = controller.precision_point(name).await?;
        points.push(ClearPoint { name: name.clone(), joints_deg });
    }
    let target = points.iter().position(|p| &p.name == goal).expect("the plate's own point is listed");
    if check.check(&here, &points[target].joints_deg).is_ok() {
        return Ok(());
    }
    // Next to a plate (a restart mid-touch) no joint-interpolated move may be
    // safe until the probe has backed away along the plate's normal, which
    // `locate` does first anyway: the way is found from there.
    super::cycle::back_away(plan, controller).await?;
    here = controller.readings().await?.joints_deg;
    let direct = check.check(&here, &points[target].joints_deg);
    let Err(direct_why) = direct else { return Ok(()) };
    match shortest_way(check, &here, &points, target) {
        Some(way) => {
            let names: Vec<String> = way.iter().map(|&i| format!("#{}", points[i].name)).collect();
            tracing::info!(plane = %plane.name, way = %names.join(" → "), %direct_why, "the direct move to the plate's clear point is not safe from here; going through the taught clear points");
            for &i in &way[..way.len() - 1] {
                controller.move_to_point(&points[i].name).await?;
            }
            Ok(())
        }
        None => {
            let tried: Vec<String> = points
                .iter()
                .filter(|p| p.name != *goal)
                .map(|p| match check.check(&here, &p.joints_deg) {
                    Ok(()) => format!("#{} (reached, but no safe way on from it)", p.name),
                    Err(why) => format!("#{}: {why}", p.name),
                })
                .collect();
            // Where the plan's own moves are known safe from: a clear point
            // from which the plate's own is reached by checked moves.
            let from = points.iter().enumerate().find(|(i, p)| *i != target && shortest_way(check, &p.joints_deg, &points, target).is_some()).map(|(_, p)| p.name.clone()).unwrap_or_else(|| goal.clone());
            let listed = if tried.is_empty() { String::new() } else { format!("; through the other taught clear points neither: {}", tried.join("; ")) };
            Err(Fault::Unsafe(format!(
                "no safe way from where the arm is (joints {}) to plate {:?}: `MOVE #{goal}` {direct_why}{listed}. The arm only backed straight away from the nearest plate: jog it clear of the plates to #{from} (or near it) with the teach pendant, watching the probe, and resume",
                here.map(|q| format!("{q:.3}")).join(", "),
                plane.name,
            )))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::presets::puma560_probe;

    fn plan() -> Plan {
        Plan::load(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/plans/thesis-three-planes.toml"))).unwrap()
    }

    /// The thesis scenarios' taught clear points (mocks/scenarios/thesis-small.toml).
    fn points() -> Vec<ClearPoint> {
        [
            ("clear.x", [116.61, -119.494, -43.915, -64.353, -97.348, -14.916]),
            ("clear.y", [-60.59, 6.567, 187.092, 30.118, 78.129, 173.195]),
            ("clear.z", [70.244, -83.507, -34.367, 0.0, -62.125, 160.244]),
        ]
        .into_iter()
        .map(|(n, q)| ClearPoint { name: n.into(), joints_deg: q })
        .collect()
    }

    /// From the thesis controller's power-on joints (parked over plate z,
    /// thesis-small's `controller.joints_deg`) the direct move to #clear.y
    /// sweeps the probe through plate x; a chain through the other clear
    /// points is found, each of its moves passing the check, and it ends at
    /// #clear.y. From #clear.y itself the way is the direct one.
    #[test]
    fn the_way_from_the_parked_arm_to_the_y_plate_goes_through_clear_points() {
        let check = SweepCheck::new(puma560_probe(), &plan());
        let parked = [46.292, -132.125, -16.873, 0.0, -31.002, 136.292];
        let pts = points();
        assert!(check.check(&parked, &pts[1].joints_deg).is_err(), "the direct move must be the unsafe one of the campaign");
        let way = shortest_way(&check, &parked, &pts, 1).expect("a way through the clear points");
        assert!(way.len() >= 2 && *way.last().unwrap() == 1, "{way:?}");
        let mut from = parked;
        for &i in &way {
            check.check(&from, &pts[i].joints_deg).unwrap();
            from = pts[i].joints_deg;
        }
        assert_eq!(shortest_way(&check, &pts[1].joints_deg, &pts, 1), Some(vec![1]));
    }

    /// With no clear point but the plate's own, there is no way round.
    #[test]
    fn no_way_without_other_clear_points() {
        let check = SweepCheck::new(puma560_probe(), &plan());
        let parked = [46.292, -132.125, -16.873, 0.0, -31.002, 136.292];
        let only = vec![points()[1].clone()];
        assert_eq!(shortest_way(&check, &parked, &only, 0), None);
    }
}
