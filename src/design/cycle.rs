//! The probe cycle a designed touch will get, checked before the design
//! keeps it: every motion the collection makes there ([`crate::agent::cycle`]
//! with the plan's strategy), as the controller makes it — a straight line
//! (`MOVES`) followed as the agent's reach check follows it
//! ([`crate::agent::reach`]): a sample every 2 mm and 0.5°, each by the
//! nominal inverse nearest the joints before it (VAL keeps the configuration
//! and takes the nearest wrist solution; the simulated controller does the
//! same, `sim::JointPath::cartesian_line`) — with every joint inside the
//! PUMA 560's limits narrowed by the design's margin.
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
//! way from where the plan declares it, so every plate's sequence is checked
//! with the plate there and at either end ([`OFFSETS_MM`]). Where the cycle
//! falls back on another motion (a refused retract), the fallback must be the
//! same one within the narrowed limits as within the controller's full ones:
//! otherwise the design would not know where the next approach starts (a
//! design that modelled the retract only within the margin lost one touch
//! in 220 on every seed, its approach from a retract that went higher than
//! the model's).

use crate::agent::locations::{clearance_of, place};
use crate::agent::plan::{Plan, PlanePlan};
use crate::kinematics::inverse::{JointLimits, inverse_nearest};
use crate::kinematics::val2::Location;
use crate::kinematics::{Joints, Robot};
use crate::agent::reach::{along_normal, follow_line, search_depth_mm};

/// How far along its normal the plate as the arm perceives it may lie from
/// where the plan declares it, mm: thesis Table 5.7 gives the uncalibrated
/// PUMA's largest deviation from a constraint plane as 4.866 mm (the y
/// plate), rounded up.
pub const PERCEIVED_OFFSET_MM: f64 = 5.0;


/// The perceived offsets the cycle is checked at: the plate where the plan
/// declares it, and [`PERCEIVED_OFFSET_MM`] either way.
pub const OFFSETS_MM: [f64; 3] = [-PERCEIVED_OFFSET_MM, 0.0, PERCEIVED_OFFSET_MM];

/// The probe cycle's motions on one plan, checked with the controller's model:
/// every motion within `limits` (the PUMA 560's narrowed by the design's
/// margin), and where the cycle falls back on another motion when one is
/// refused (the retract), the same choice made under the full limits, so that
/// the design knows where the controller will leave the arm.
pub struct CycleCheck<'a> {
    pub plan: &'a Plan,
    pub robot: &'a Robot,
    pub limits: JointLimits,
}

/// Where a retract leaves the arm: which of the cycle's motions was made
/// (0 the full straight lift, 1 joint-interpolated to the same place, then
/// the halved straight lifts; the last: none), the location and the joints.
type Retract = (usize, [f64; 6], Joints);

impl CycleCheck<'_> {
    /// A straight line from `from` (the arm there at joints `q`) to `to`, as
    /// the controller makes it, within `limits`; the joints at its end.
    fn line_within(&self, from: &[f64; 6], to: &[f64; 6], q: &Joints, limits: &JointLimits) -> Result<Joints, String> {
        let (a, b) = (Location::from_values(*from).to_pose(), Location::from_values(*to).to_pose());
        follow_line(self.robot, limits, q, &a, &b).map_err(|(_, e)| format!("the straight line from {} to {}: {e}", Location::from_values(*from), Location::from_values(*to)))
    }

    /// The same within the narrowed limits.
    pub fn line(&self, from: &[f64; 6], to: &[f64; 6], q: &Joints) -> Result<Joints, String> {
        self.line_within(from, to, q, &self.limits)
    }

    /// The deepest a touch approached at `target` may be probed, as a
    /// clearance above the plate perceived `offset_mm` from where it is
    /// declared: half the probe's smallest over-travel and the plan's
    /// tolerance past the plate, or the plan's maximum travel, whichever is
    /// less.
    pub fn deepest(&self, plane: &PlanePlan, offset_mm: f64, target: &[f64; 6]) -> f64 {
        clearance_of(self.plan, plane, offset_mm, target) - search_depth_mm(self.plan, plane, offset_mm, target)
    }

    /// The retract from the readings at `readings` (joints `q`) as the cycle
    /// makes it (`agent::cycle::retract`), each motion tried within `limits`.
    fn retract_within(&self, plane: &PlanePlan, offset_mm: f64, readings: &[f64; 6], q: &Joints, limits: &JointLimits) -> Retract {
        let m = &self.plan.motion;
        let h = clearance_of(self.plan, plane, offset_mm, readings);
        let lifted = |lift: f64| along_normal(plane, readings, lift - h);
        let mut lift = m.retract_height_mm;
        if let Ok(q) = self.line_within(readings, &lifted(lift), q, limits) {
            return (0, lifted(lift), q);
        }
        // Joint-interpolated: the nearest solution there; a joint-interpolated
        // move between two sets of joints inside the limits stays inside them.
        if let Ok(q) = inverse_nearest(self.robot, &Location::from_values(lifted(lift)).to_pose(), q, limits) {
            return (1, lifted(lift), q);
        }
        let mut stage = 2;
        lift *= 0.5;
        while lift >= m.approach_clearance_mm {
            if let Ok(q) = self.line_within(readings, &lifted(lift), q, limits) {
                return (stage, lifted(lift), q);
            }
            lift *= 0.5;
            stage += 1;
        }
        (stage, *readings, *q)
    }

    /// The probing and the retract of a touch at `location` (on the plate as
    /// declared), with the plate perceived `offset_mm` from where it is
    /// declared and the arm at `q` at its approach point: the straight line
    /// from there down to the deepest the search may go, then the retract as
    /// the cycle makes it — `retract_height_mm` straight up from the
    /// readings, or joint-interpolated to the same place, or straight up by
    /// half as much, halving down to the approach clearance, or none (the
    /// readings are kept and the arm stays at the plate). The retract must
    /// make the same choice within the narrowed limits as within the full
    /// ones (else where it leaves the arm is not known). Returns where it
    /// leaves the arm and the joints there: where the next approach starts.
    pub fn probing_at(&self, plane: &PlanePlan, offset_mm: f64, location: &[f64; 6], q: &Joints) -> Result<Retract, String> {
        let target = place(self.plan, plane, offset_mm, location);
        let approach = clearance_of(self.plan, plane, offset_mm, &target);
        let low = self.deepest(plane, offset_mm, &target);
        self.line(&target, &along_normal(plane, &target, low - approach), q).map_err(|e| format!("probing toward the plate: {e}"))?;
        let readings = along_normal(plane, &target, -approach);
        let at_plate = inverse_nearest(self.robot, &Location::from_values(readings).to_pose(), q, &self.limits).map_err(|e| format!("the readings at the plate: {e}"))?;
        let narrow = self.retract_within(plane, offset_mm, &readings, &at_plate, &self.limits);
        let full = self.retract_within(plane, offset_mm, &readings, &at_plate, &JointLimits::PUMA560);
        if narrow.0 != full.0 {
            return Err(format!("the retract: the controller would make its motion {} where {} is checked within the margin", full.0, narrow.0));
        }
        Ok(narrow)
    }

    /// [`probing_at`](Self::probing_at) at every one of [`OFFSETS_MM`], the
    /// arm at `q` at the approach point of the plate as declared; where the
    /// retract leaves the arm with the plate as declared.
    pub fn probing(&self, plane: &PlanePlan, location: &[f64; 6], q: &Joints) -> Result<([f64; 6], Joints), String> {
        let mut at_declared = None;
        for offset in OFFSETS_MM {
            let target = place(self.plan, plane, offset, location);
            let q = inverse_nearest(self.robot, &Location::from_values(target).to_pose(), q, &self.limits).map_err(|e| format!("the approach point, the plate {offset} mm from where it is declared: {e}"))?;
            let (_, top, qt) = self.probing_at(plane, offset, location, &q).map_err(|e| format!("the plate {offset} mm from where it is declared: {e}"))?;
            if offset == 0.0 {
                at_declared = Some((top, qt));
            }
        }
        Ok(at_declared.expect("0 is one of the offsets"))
    }

    /// Where a plate's search leaves the arm before its first touch
    /// (`agent::cycle::locate`), the plate perceived `offset_mm` from where
    /// it is declared: from the start's joints `q_start`, the start lifted to
    /// the search height, then the retract from the plate found under it.
    /// The location and the joints there.
    pub fn after_search(&self, plane: &PlanePlan, offset_mm: f64, q_start: &Joints) -> Result<([f64; 6], Joints), String> {
        let m = &self.plan.motion;
        let h = clearance_of(self.plan, plane, 0.0, &plane.start);
        let above = along_normal(plane, &plane.start, m.search_height_mm - h);
        let q = inverse_nearest(self.robot, &Location::from_values(above).to_pose(), q_start, &self.limits).map_err(|e| format!("the search height above the start: {e}"))?;
        let top = along_normal(plane, &plane.start, offset_mm + m.retract_height_mm - h);
        Ok((top, self.line(&above, &top, &q)?))
    }

    /// A plate's touches in the order they are made, from where its search
    /// left the arm, with the plate perceived at each of [`OFFSETS_MM`]: for
    /// each touch the joints at its approach point (the plate as declared),
    /// or why the controller would refuse one of its motions at one of the
    /// offsets. A refused touch is given up where it is refused; the next
    /// approach starts where the arm was.
    pub fn sequence(&self, plane: &PlanePlan, locations: &[[f64; 6]], q_start: &Joints) -> Result<Vec<Result<Joints, String>>, String> {
        let mut out: Vec<Result<Joints, String>> = vec![Ok([0.0; 6]); locations.len()];
        for offset in OFFSETS_MM {
            let (mut here, mut q) = self.after_search(plane, offset, q_start)?;
            for (k, loc) in locations.iter().enumerate() {
                let target = place(self.plan, plane, offset, loc);
                let made = self.line(&here, &target, &q).map_err(|e| format!("the approach: {e}")).and_then(|at| self.probing_at(plane, offset, loc, &at).map(|r| (at, r)));
                match made {
                    Ok((at, (_, top, qt))) => {
                        here = top;
                        q = qt;
                        if offset == 0.0 && out[k].is_ok() {
                            out[k] = Ok(at);
                        }
                    }
                    Err(e) => out[k] = Err(format!("the plate {offset} mm from where it is declared: {e}")),
                }
            }
        }
        Ok(out)
    }
}
