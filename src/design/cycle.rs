//! The probe cycle a designed touch will get, checked before the design
//! keeps it: every motion the collection makes there ([`crate::agent::cycle`]
//! with the plan's strategy), as the controller makes it — a straight line
//! (`MOVES`) sampled every 2 mm and 0.5°, each sample by the nominal inverse
//! nearest the joints before it (VAL keeps the configuration and takes the
//! nearest wrist solution; the simulated controller does the same,
//! `sim::JointPath::cartesian_line`) — with every joint inside the PUMA 560's
//! limits narrowed by the design's margin.
//!
//! A touch's motions, along the plate's outward normal n (heights are the
//! ball's clearance above the plate, [`clearance_of`]):
//!
//! * the approach: a straight line from where the previous touch's retract
//!   left the arm (or, for a plate's first touch, from where the plate's
//!   search left it: the start, `retract_height_mm` above the plate found
//!   under it) to the location lifted out of the approach clearance
//!   ([`place`]);
//! * the probing steps toward the plate (the edge search's fast steps and its
//!   bisection, or the thesis's steps): never deeper than half the probe's
//!   smallest over-travel past the plate (and the plan's tolerance of it), or
//!   the plan's maximum travel, whichever comes first;
//! * the back-off: within the last bracket, so inside the same line;
//! * the retract: `retract_height_mm` straight up from the readings, which
//!   are taken at the plate, with the cycle's fallbacks where the controller
//!   refuses it ([`CycleCheck::probing`]): the touch is kept whatever the
//!   retract meets, and the next approach starts where it left the arm.
//!
//! The plate is where the arm perceives it, which the search finds before the
//! first touch and the targets follow: up to [`PERCEIVED_OFFSET_MM`] either
//! way from where the plan declares it, so the line along n is checked that
//! much deeper and higher than the declared plate gives.

use crate::agent::locations::{clearance_of, place};
use crate::agent::plan::{Plan, PlanePlan, STEP_OVERTRAVEL_FRACTION};
use crate::kinematics::inverse::{JointLimits, inverse_nearest};
use crate::kinematics::val2::Location;
use crate::kinematics::{Joints, Robot};
use crate::sim::JointPath;

/// How far along its normal the plate as the arm perceives it may lie from
/// where the plan declares it, mm: thesis Table 5.7 gives the uncalibrated
/// PUMA's largest deviation from a constraint plane as 4.866 mm (the y
/// plate), rounded up.
pub const PERCEIVED_OFFSET_MM: f64 = 5.0;

/// The controller's straight-line sampling (`sim::JointPath::cartesian_line`
/// as the simulated controller calls it): 2 mm and 0.5° a sample.
const LINE_STEP_MM: f64 = 2.0;
const LINE_STEP_DEG: f64 = 0.5;

/// The probe cycle's motions on one plan, checked with the controller's model
/// and the narrowed limits.
pub struct CycleCheck<'a> {
    pub plan: &'a Plan,
    pub robot: &'a Robot,
    pub limits: JointLimits,
}

/// `loc` moved `mm` along the plate's outward normal.
fn along(plane: &PlanePlan, loc: &[f64; 6], mm: f64) -> [f64; 6] {
    let n = plane.unit_normal();
    let mut out = *loc;
    for k in 0..3 {
        out[k] += n[k] * mm;
    }
    out
}

impl CycleCheck<'_> {
    /// A straight line from `from` (the arm there at joints `q`) to `to`, as
    /// the controller makes it; the joints at its end.
    pub fn line(&self, from: &[f64; 6], to: &[f64; 6], q: &Joints) -> Result<Joints, String> {
        let (a, b) = (Location::from_values(*from).to_pose(), Location::from_values(*to).to_pose());
        let path = JointPath::cartesian_line(&a, &b, *q, LINE_STEP_MM, LINE_STEP_DEG.to_radians(), |p, near| inverse_nearest(self.robot, p, near, &self.limits))
            .map_err(|e| format!("the straight line from {} to {}: {e}", Location::from_values(*from), Location::from_values(*to)))?;
        Ok(match path {
            JointPath::Polyline(points) => *points.last().expect("the start at least"),
            JointPath::Line { to, .. } => to,
        })
    }

    /// The deepest a touch approached at `target` may be probed, as a
    /// clearance above the plate as declared: half the probe's smallest
    /// over-travel and the plan's tolerance past the plate, or the plan's
    /// maximum travel, whichever is less, and [`PERCEIVED_OFFSET_MM`] deeper.
    pub fn deepest(&self, plane: &PlanePlan, target: &[f64; 6]) -> f64 {
        let m = &self.plan.motion;
        let approach = clearance_of(self.plan, plane, 0.0, target);
        let past = STEP_OVERTRAVEL_FRACTION * self.plan.probe.min_overtravel_mm();
        (approach - m.max_probe_travel_mm).max(-(m.plate_tolerance_mm + past)) - PERCEIVED_OFFSET_MM
    }

    /// The probing and the retract of a touch at `location` (on the plate as
    /// declared), the arm at `q` at its approach point: the straight line
    /// from there down to the deepest the search may go, then the retract as
    /// the cycle makes it (`agent::cycle::retract`): `retract_height_mm`
    /// straight up from the readings, or joint-interpolated to the same place
    /// (the nearest solution there: a joint-interpolated move between two
    /// sets of joints inside the limits stays inside them), or straight up by
    /// half as much, halving down to the approach clearance, or none (the
    /// readings are kept and the arm stays at the plate). Each lift is
    /// checked [`PERCEIVED_OFFSET_MM`] higher than the plate as declared
    /// gives. Returns where the retract leaves the arm and the joints there:
    /// where the next approach starts.
    pub fn probing(&self, plane: &PlanePlan, location: &[f64; 6], q: &Joints) -> Result<([f64; 6], Joints), String> {
        let m = &self.plan.motion;
        let target = place(self.plan, plane, 0.0, location);
        let low = self.deepest(plane, &target);
        let approach = clearance_of(self.plan, plane, 0.0, &target);
        self.line(&target, &along(plane, &target, low - approach), q).map_err(|e| format!("probing toward the plate: {e}"))?;
        let pose = |loc: [f64; 6]| Location::from_values(loc).to_pose();
        let readings = along(plane, &target, -approach);
        let at_plate = inverse_nearest(self.robot, &pose(readings), q, &self.limits).map_err(|e| format!("the readings at the plate: {e}"))?;
        let lifted = |lift: f64| along(plane, &target, lift - approach);
        let mut lift = m.retract_height_mm;
        // Straight, then joint-interpolated, at the full height.
        if let Ok(q) = self.line(&readings, &lifted(lift + PERCEIVED_OFFSET_MM), &at_plate) {
            return Ok((lifted(lift), q));
        }
        if let Ok(q) = inverse_nearest(self.robot, &pose(lifted(lift + PERCEIVED_OFFSET_MM)), &at_plate, &self.limits) {
            return Ok((lifted(lift), q));
        }
        lift *= 0.5;
        while lift >= m.approach_clearance_mm {
            if let Ok(q) = self.line(&readings, &lifted(lift + PERCEIVED_OFFSET_MM), &at_plate) {
                return Ok((lifted(lift), q));
            }
            lift *= 0.5;
        }
        Ok((readings, at_plate))
    }

    /// Where a plate's search leaves the arm before its first touch
    /// (`agent::cycle::locate`): from the start's joints `q_start`, the start
    /// lifted to the search height, then the retract from the plate found
    /// under it. The location and the joints there.
    pub fn after_search(&self, plane: &PlanePlan, q_start: &Joints) -> Result<([f64; 6], Joints), String> {
        let m = &self.plan.motion;
        let h = clearance_of(self.plan, plane, 0.0, &plane.start);
        let above = along(plane, &plane.start, m.search_height_mm - h);
        let q = inverse_nearest(self.robot, &Location::from_values(above).to_pose(), q_start, &self.limits).map_err(|e| format!("the search height above the start: {e}"))?;
        let top = along(plane, &plane.start, m.retract_height_mm - h);
        Ok((top, self.line(&above, &top, &q)?))
    }

    /// A plate's touches in the order they are made, from where its search
    /// left the arm: for each, the joints at its approach point, or why the
    /// controller would refuse one of its motions. A refused touch is given
    /// up where it is refused; the next approach starts where the arm was.
    pub fn sequence(&self, plane: &PlanePlan, locations: &[[f64; 6]], q_start: &Joints) -> Result<Vec<Result<Joints, String>>, String> {
        let (mut here, mut q) = self.after_search(plane, q_start)?;
        Ok(locations
            .iter()
            .map(|loc| {
                let target = place(self.plan, plane, 0.0, loc);
                let at = self.line(&here, &target, &q).map_err(|e| format!("the approach: {e}"))?;
                let (top, q_top) = self.probing(plane, loc, &at)?;
                // The checked lift ends a little above where the retract
                // leaves the arm: the joints there, nearest the lift's.
                q = inverse_nearest(self.robot, &Location::from_values(top).to_pose(), &q_top, &self.limits).map_err(|e| format!("the retract: {e}"))?;
                here = top;
                Ok(at)
            })
            .collect())
    }
}
