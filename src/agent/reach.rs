//! The reach check the agent makes before every approach: the touch's motions
//! followed as the controller will make them, with the nominal inverse
//! (thesis Appendix 2) against the PUMA's joint limits narrowed by the
//! preflight's margin ([`LIMIT_MARGIN_DEG`]).
//!
//! Near a plate every motion is a straight line (`MOVES`, `../shared/reference/val2.md`),
//! and the controller refuses one with *Joint limit* when "the target, or the
//! path to it, needs a joint beyond its limit" (`protocols/val2/spec.md`). Along
//! the line it keeps the arm's configuration and takes, at every point, the
//! wrist solution nearest the joints it has ([`inverse_nearest`], what the
//! simulated controller does; VAL keeps the configuration of the current
//! location for a motion to a transformation). So a location is reachable for
//! a touch only when the straight lines the touch makes — from the joints the
//! arm is at (`WHERE`), through the strategy's way in, to the approach point
//! and on down the normal as deep as the search may go — keep every joint
//! inside its narrowed range. Checking the location alone with any of the
//! eight solutions, as before, let the controller refuse about one approach in
//! six on the shop floor's x plate, where the wrist solution nearest the arm's
//! joints is past J4's or J5's limit while another is not.

use super::controller::{Controller, Fault, Layer, Readings};
use super::locations::clearance_of;
use super::plan::{Plan, PlanePlan};
use super::redundancy::ReadingCheck;
use super::sweep::SweepCheck;
use crate::kinematics::inverse::{Configuration, JointLimits, inverse, inverse_nearest};
use crate::kinematics::val2::Location;
use crate::kinematics::{Joints, Pose, Robot, Tool};
use nalgebra::UnitQuaternion;

/// How far inside its limits a joint must be at the locations where a plate
/// is searched for and touched, degrees: the nominal inverse is the
/// controller's model, and the arm's own errors move its joints by up to
/// Table 5.2's ±0.015 rad (0.86°) from it; rounded up to 1°.
pub const LIMIT_MARGIN_DEG: f64 = 1.0;

/// Checks, before any motion, that a location can be reached.
pub trait Reachability {
    /// `Err` says why the location X Y Z O A T (mm, deg) cannot be reached.
    fn check(&self, location: &[f64; 6]) -> Result<(), String>;
    /// Whether [`check_from`](Reachability::check_from) follows the motions
    /// from the joints the arm is at, which the cycle then reads (`WHERE`)
    /// before each approach.
    fn follows_joints(&self) -> bool {
        false
    }
    /// Checks a touch's straight lines as the controller will make them:
    /// from the joints `from_deg` (degrees) where the arm is, through each
    /// location of `path` in turn. By default each location alone.
    fn check_from(&self, _from_deg: &[f64; 6], path: &[[f64; 6]]) -> Result<(), String> {
        path.iter().try_for_each(|l| self.check(l))
    }
    /// The check of joint-interpolated moves against the plan's plates, when
    /// the model to make it with is known.
    fn sweep_check(&self, _plan: &Plan) -> Option<SweepCheck> {
        None
    }
    /// The check of readings against the controller's model, when it is known.
    fn reading_check(&self) -> Option<ReadingCheck> {
        None
    }
}

/// The largest step between the samples of a straight line the check
/// follows: 2 mm and 0.5°, the simulated controller's own interpolation
/// (`puma-mock`'s `MOVES`). Finer would find nothing a margin of 1° does not
/// already cover: 2 mm moves a joint of the PUMA by well under a degree away
/// from a singularity.
const LINE_STEP_MM: f64 = 2.0;
const LINE_STEP_DEG: f64 = 0.5;

/// The controller's own model: the nominal robot with the controller's TOOL.
pub struct NominalReach {
    pub robot: Robot,
    pub limits: JointLimits,
    /// The configuration the controller keeps; `None` accepts any of the eight.
    pub configuration: Option<Configuration>,
}

impl NominalReach {
    pub fn new(robot: Robot, tool: Option<[f64; 3]>, configuration: Option<Configuration>) -> Self {
        let robot = match tool {
            Some([x, y, z]) => robot.with_tool(Tool::offset(x, y, z)),
            None => robot,
        };
        NominalReach { robot, limits: JointLimits::PUMA560, configuration }
    }

    /// The limits a touch's motions must keep inside: the controller's,
    /// narrowed by [`LIMIT_MARGIN_DEG`] on each side for the arm's own errors.
    pub fn narrowed(&self) -> JointLimits {
        narrowed(&self.limits)
    }

    /// Follows straight lines as the controller makes them: from the joints
    /// `from` (radians), through each location of `path` (X Y Z O A T, mm and
    /// degrees) in turn, every sample solved nearest the last and checked
    /// against the narrowed limits. The joints at the end, or why not (which
    /// line, how far along it, which joint).
    pub fn follow_straight(&self, from: &Joints, path: &[[f64; 6]]) -> Result<Joints, String> {
        follow_straight(&self.robot, &self.narrowed(), from, path)
    }
}

/// How far down its normal a touch at `target` may search, mm: no further
/// than the plan's tolerance of how the arm perceives the plate across it
/// plus half the probe's over-travel past the plate found `surface_mm` along
/// the normal from where the plan declares it, nor than the plan's travel.
/// Past the over-travel when the tolerance exceeds its other half
/// ([`Plan::dead_probe_warning`](super::plan::Plan::dead_probe_warning)).
pub fn search_depth_mm(plan: &Plan, plane: &PlanePlan, surface_mm: f64, target: &[f64; 6]) -> f64 {
    let past = plan.probe.max_deflection_mm();
    let depth = clearance_of(plan, plane, surface_mm, target) + plan.motion.plate_tolerance_mm + past;
    plan.motion.max_probe_travel_mm.min(depth)
}

/// `location` moved `mm` along the plane's normal (negative: toward it).
pub fn along_normal(plane: &PlanePlan, location: &[f64; 6], mm: f64) -> [f64; 6] {
    let n = plane.unit_normal();
    std::array::from_fn(|k| location[k] + if k < 3 { n[k] * mm } else { 0.0 })
}

/// `limits` narrowed by [`LIMIT_MARGIN_DEG`] on each side.
pub fn narrowed(limits: &JointLimits) -> JointLimits {
    JointLimits { min_deg: limits.min_deg.map(|v| v + LIMIT_MARGIN_DEG), max_deg: limits.max_deg.map(|v| v - LIMIT_MARGIN_DEG) }
}

/// [`NominalReach::follow_straight`] for any robot and limits.
///
/// A joint that starts outside `limits` (the arm stands within the margin of
/// a limit, where the last retract left it: its reading is where it is, no
/// model error in it) may move anywhere up to where it starts, no further.
pub fn follow_straight(robot: &Robot, limits: &JointLimits, from: &Joints, path: &[[f64; 6]]) -> Result<Joints, String> {
    let start = from.map(f64::to_degrees);
    let limits = &JointLimits { min_deg: std::array::from_fn(|i| limits.min_deg[i].min(start[i])), max_deg: std::array::from_fn(|i| limits.max_deg[i].max(start[i])) };
    let mut q = *from;
    let mut pose = robot.fk(from);
    for (k, to) in path.iter().enumerate() {
        let target = Location::from_values(*to).to_pose();
        q = follow_line(robot, limits, &q, &pose, &target).map_err(|(s, why)| {
            let what = if k == 0 { "the straight line to".to_string() } else { format!("the straight line from {} to", Location::from_values(path[k - 1])) };
            format!("{what} {} is refused {:.0} % of the way: {why} (the joint limits narrowed by {LIMIT_MARGIN_DEG}° for the arm's model errors)", Location::from_values(*to), 100.0 * s)
        })?;
        pose = target;
    }
    Ok(q)
}

/// One straight line `from` → `to` from the joints `q`, sampled as the
/// controller interpolates it; `Err` gives how far along (0–1) and why.
pub(crate) fn follow_line(robot: &Robot, limits: &JointLimits, q: &Joints, from: &Pose, to: &Pose) -> Result<Joints, (f64, String)> {
    let dist = (to.translation.vector - from.translation.vector).norm();
    let angle = from.rotation.angle_to(&to.rotation);
    let n = ((dist / LINE_STEP_MM).max(angle / LINE_STEP_DEG.to_radians()).ceil() as usize).clamp(1, 10_000);
    let mut q = *q;
    for k in 1..=n {
        let s = k as f64 / n as f64;
        let p = from.translation.vector.lerp(&to.translation.vector, s);
        let r: UnitQuaternion<f64> = from.rotation.try_slerp(&to.rotation, s, 1e-12).unwrap_or(to.rotation);
        q = inverse_nearest(robot, &Pose::from_parts(p.into(), r), &q, limits).map_err(|e| (s, e.to_string()))?;
    }
    Ok(q)
}

/// A controller whose joints are reckoned as it moves, so that a touch's
/// check starts from where the arm is without a `WHERE` before every approach
/// (a confirmed reading is two or more on the 9600-baud line): the joints of
/// the last reading, then each motion the controller accepted followed with
/// the nominal inverse as the controller makes it — straight lines sampled as
/// [`follow_straight`], a joint-interpolated `MOVE` to the nearest solution.
/// The controller starts each motion from its own reading, which differs from
/// the reckoning by its servo's repeatability, far inside the check's 1°
/// margin. A refused motion did not happen and leaves the reckoning; any
/// other fault, a move to a precision point or a motion the reckoning cannot
/// follow forgets it, and the next check reads the joints instead.
pub struct Reckoned<'a, C> {
    pub inner: &'a mut C,
    /// `None`: no model to reckon with (a test's fake); nothing is reckoned.
    robot: Option<Robot>,
    /// Radians; `None`: not known since the last fault.
    joints: Option<Joints>,
}

impl<'a, C: Controller> Reckoned<'a, C> {
    /// `robot`: the controller's model, the nominal robot with its TOOL.
    pub fn new(inner: &'a mut C, robot: Option<Robot>) -> Self {
        Reckoned { inner, robot, joints: None }
    }

    /// After a motion to `to` (a pose, given the joints it starts from):
    /// where it left the joints.
    fn after(&mut self, result: &Result<(), Fault>, to: impl FnOnce(&Robot, &Joints) -> Option<Joints>) {
        self.joints = match result {
            Ok(()) => self.joints.zip(self.robot.as_ref()).and_then(|(q, robot)| to(robot, &q)),
            Err(Fault::Refused(_)) => self.joints,
            Err(_) => None,
        };
    }
}

impl<C: Controller> Layer for Reckoned<'_, C> {
    type Behind = C;
    fn behind(&mut self) -> &mut C {
        self.inner
    }
    async fn readings(&mut self) -> Result<Readings, Fault> {
        let r = self.inner.readings().await;
        self.joints = r.as_ref().ok().filter(|_| self.robot.is_some()).map(|r| r.joints_deg.map(f64::to_radians));
        r
    }
    async fn move_straight_to(&mut self, location: [f64; 6]) -> Result<(), Fault> {
        let r = self.inner.move_straight_to(location).await;
        self.after(&r, |robot, q| follow_straight(robot, &JointLimits::PUMA560, q, &[location]).ok());
        r
    }
    async fn move_straight_by(&mut self, d: [f64; 3]) -> Result<(), Fault> {
        let r = self.inner.move_straight_by(d).await;
        self.after(&r, |robot, q| {
            let mut to = robot.fk(q);
            to.translation.vector += nalgebra::Vector3::from(d);
            follow_straight(robot, &JointLimits::PUMA560, q, &[Location::from_pose(&to).values()]).ok()
        });
        r
    }
    async fn move_to(&mut self, location: [f64; 6]) -> Result<(), Fault> {
        let r = self.inner.move_to(location).await;
        self.after(&r, |robot, q| inverse_nearest(robot, &Location::from_values(location).to_pose(), q, &JointLimits::PUMA560).ok());
        r
    }
    async fn move_to_point(&mut self, name: &str) -> Result<(), Fault> {
        let r = self.inner.move_to_point(name).await;
        self.after(&r, |_, _| None);
        r
    }
    fn joints_reckoned(&mut self) -> Option<[f64; 6]> {
        self.joints.map(|q| q.map(f64::to_degrees))
    }
}

impl Reachability for NominalReach {
    fn check(&self, location: &[f64; 6]) -> Result<(), String> {
        let pose = Location::from_values(*location).to_pose();
        match self.configuration {
            Some(c) => inverse(&self.robot, &pose, c, &self.limits).map(|_| ()).map_err(|e| format!("{e} (configuration {c})")),
            None => {
                let mut why = None;
                for c in Configuration::ALL {
                    match inverse(&self.robot, &pose, c, &self.limits) {
                        Ok(_) => return Ok(()),
                        Err(e) => why = why.or(Some(e.to_string())),
                    }
                }
                Err(why.unwrap_or_else(|| "no configuration reaches it".into()))
            }
        }
    }

    fn follows_joints(&self) -> bool {
        true
    }

    fn check_from(&self, from_deg: &[f64; 6], path: &[[f64; 6]]) -> Result<(), String> {
        self.follow_straight(&from_deg.map(f64::to_radians), path).map(|_| ())
    }

    fn sweep_check(&self, plan: &crate::agent::plan::Plan) -> Option<crate::agent::sweep::SweepCheck> {
        Some(crate::agent::sweep::SweepCheck::new(self.robot.clone(), plan))
    }

    fn reading_check(&self) -> Option<crate::agent::redundancy::ReadingCheck> {
        Some(crate::agent::redundancy::ReadingCheck::new(self.robot.clone()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::presets::puma560_probe;

    /// A location 2 m from the shoulder is beyond the PUMA's reach (about
    /// 431.8 + 433.07 + 358.59 ≈ 1.2 m with the probe) and is refused with the
    /// distance; a location the nominal FK produced is accepted.
    #[test]
    fn far_locations_are_refused_reachable_ones_accepted() {
        let reach = NominalReach::new(puma560_probe(), None, None);
        let err = reach.check(&[2000.0, 0.0, 0.0, 0.0, 90.0, 0.0]).unwrap_err();
        assert!(err.contains("mm"), "{err}");
        let q = [0.2, -0.9, 1.2, 0.1, 0.6, -0.3];
        let here = Location::from_pose(&puma560_probe().fk(&q));
        reach.check(&here.values()).unwrap();
    }

    /// The controller's choice, not any solution: from joints with J4 at
    /// −100°, a straight line to where the wrist solution nearest them has J4
    /// at −115° (beyond −110°) is refused, although the other wrist solution
    /// (J4 +65°, J5 −5°) reaches the location; the check of the location
    /// alone accepts it, as the agent's check did while the controller refused
    /// such approaches with *Joint limit*.
    #[test]
    fn a_line_is_checked_in_the_wrist_solution_the_controller_takes() {
        let robot = puma560_probe();
        let reach = NominalReach::new(robot.clone(), None, None);
        let at = |j4: f64| [0.3, -0.8, 2.4, j4.to_radians(), 5f64.to_radians(), 0.2];
        let to = |j4: f64| Location::from_pose(&robot.fk(&at(j4))).values();
        reach.check(&to(-115.0)).unwrap();
        let err = reach.follow_straight(&at(-100.0), &[to(-115.0)]).unwrap_err();
        assert!(err.contains("joint 4"), "{err}");
        let end = reach.follow_straight(&at(-100.0), &[to(-105.0)]).unwrap();
        assert!((end[3].to_degrees() + 105.0).abs() < 1e-6, "{end:?}");
    }

    /// The margin: a line may not end within 1° of a limit (−109.5° for J4's
    /// −110°, which the controller itself would still take), but an arm that
    /// stands there may leave.
    #[test]
    fn a_line_keeps_the_margin_but_may_leave_it() {
        let robot = puma560_probe();
        let reach = NominalReach::new(robot.clone(), None, None);
        let at = |j4: f64| [0.3, -0.8, 2.4, j4.to_radians(), 5f64.to_radians(), 0.2];
        let to = |j4: f64| Location::from_pose(&robot.fk(&at(j4))).values();
        let err = reach.follow_straight(&at(-100.0), &[to(-109.5)]).unwrap_err();
        assert!(err.contains("joint 4") && err.contains("narrowed by 1°"), "{err}");
        reach.follow_straight(&at(-109.5), &[to(-100.0)]).unwrap();
        let err = reach.follow_straight(&at(-109.5), &[to(-109.8)]).unwrap_err();
        assert!(err.contains("joint 4"), "no further toward the limit than it starts: {err}");
    }

    /// The example plans' starts were chosen so that their random offsets stay
    /// reachable: check it over the first attempt of every touch.
    #[test]
    fn example_plans_mostly_reachable() {
        use crate::agent::locations::random_location;
        use crate::agent::plan::Plan;
        for name in ["thesis-three-planes", "edge-search-three-planes", "realistic-step-plate"] {
            let path = format!("{}/scripts/plans/{name}.toml", env!("CARGO_MANIFEST_DIR"));
            let plan = Plan::load(std::path::Path::new(&path)).unwrap();
            let reach = NominalReach::new(puma560_probe(), plan.tool, None);
            for plane in &plan.planes {
                for via in plane.via_path(plan.motion.via_height_mm) {
                    reach.check(&via).unwrap_or_else(|e| panic!("{name}, plane {}: the clear path is not reachable: {e}", plane.name));
                }
            }
            for (i, plane) in plan.planes.iter().enumerate() {
                let n = plan.touches_on(i) as u64;
                let ok = (0..n).filter(|&k| reach.check(&random_location(&plan, plane, 0.0, k, 0)).is_ok()).count() as u64;
                assert!(ok * 10 >= n * 9, "{name}, plane {}: only {ok} of {n} random locations reachable", plane.name);
            }
        }
    }
}
