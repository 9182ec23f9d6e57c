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
//! ball's clearance above the plate, [`clearance_of`]), each as the agent
//! makes it for the plan's strategy (`agent::cycle::touch_by`), with the
//! strategy's own numbers ([`ProbingStrategy::retract_mm`],
//! [`Guarded::pass_speeds`]):
//!
//! * the approach: a straight line from where the previous touch's retract
//!   left the arm (or, for a plate's first touch, from where the plate's
//!   search left it: the start, `retract_height_mm` above the plate found
//!   under it) to the location lifted out of the approach clearance
//!   ([`place`]); Appendix 5's cycle goes back to the start first
//!   (`Thesis::before_approach`), so its approach is two lines, through the
//!   start;
//! * the probing toward the plate — the edge search's fast steps and its
//!   bisection, the thesis's steps, or the guarded passes (the first a
//!   guarded move to a little past where the plate is expected, then fast
//!   guarded steps, the slower passes, back-offs and the release between
//!   that pass's stop and the plate): every one a part of one straight line
//!   down the normal, never deeper than half the probe's smallest over-travel
//!   past the plate (and the plan's tolerance of it), or the plan's maximum
//!   travel, whichever comes first (`agent::reach::search_depth_mm`); the
//!   line is checked whole, to that deepest point;
//! * the retract: the strategy's ([`ProbingStrategy::retract_mm`]) straight
//!   up from the readings, which are taken at the plate — `retract_height_mm`
//!   (Appendix 5's `DEPART`) for the thesis and the edge search, only the
//!   approach clearance for the guarded cycle, whose next approach is a line
//!   that low across the plate — with the cycle's fallbacks where the
//!   controller refuses it ([`CycleCheck::probing`]): joint-interpolated to
//!   the same place, then straight lifts halved down to the approach
//!   clearance (none for the guarded cycle, whose retract is that
//!   clearance). The touch is kept whatever the retract meets, and the next
//!   approach starts where it left the arm. A guarded touch of one pass is
//!   read pressed, and the cycle then lifts it by a clear lift the design
//!   does not model: such a touch is refused where every checked lift is.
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
use crate::agent::plan::{Plan, PlanePlan, Strategy};
use crate::agent::strategy::{EdgeSearch, Guarded, ProbingStrategy, Thesis};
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

    /// How far the cycle lifts off the plate after the readings, mm: the
    /// plan's strategy's own retract (`ProbingStrategy::retract_mm`, what
    /// `agent::cycle::touch_by` lifts by).
    pub fn retract_mm(&self) -> f64 {
        let m = &self.plan.motion;
        match self.plan.strategy {
            Strategy::Thesis => Thesis.retract_mm(m),
            Strategy::EdgeSearch => EdgeSearch.retract_mm(m),
            Strategy::Guarded => Guarded.retract_mm(m),
        }
    }

    /// Whether a touch approached at `target` is read with the trigger on: a
    /// guarded touch whose passes (`Guarded::pass_speeds`, from the plate
    /// expected the approach clearance of `target` below, as the cycle
    /// expects it) are one, read where it stopped, pressed. Every other
    /// strategy, and a guarded touch of several passes (its last a release),
    /// reads off the plate.
    pub fn read_pressed(&self, plane: &PlanePlan, offset_mm: f64, target: &[f64; 6]) -> bool {
        let m = &self.plan.motion;
        let max_deflection_mm = self.plan.probe.max_deflection_mm();
        self.plan.strategy == Strategy::Guarded && Guarded::pass_speeds(&self.plan.reaction, clearance_of(self.plan, plane, offset_mm, target).max(0.0), max_deflection_mm, m.speed).len() == 1
    }

    /// The approach to `target` from `here` (joints `q`), the plate
    /// perceived `offset_mm` from where it is declared, as the cycle makes
    /// it: a straight line, through the start for Appendix 5's cycle (its
    /// `MOVE #start` before every touch, `Thesis::before_approach`: the start
    /// above the plate as the arm perceives it). The joints at `target`.
    pub fn approach(&self, plane: &PlanePlan, offset_mm: f64, here: &[f64; 6], target: &[f64; 6], q: &Joints) -> Result<Joints, String> {
        if self.plan.strategy == Strategy::Thesis {
            let start = along_normal(plane, &plane.start, offset_mm);
            let at = self.line(here, &start, q).map_err(|e| format!("the return to the start: {e}"))?;
            return self.line(&start, target, &at);
        }
        self.line(here, target, q)
    }

    /// The retract from the readings at `readings` (joints `q`) as the cycle
    /// makes it (`agent::cycle::retract`), each motion tried within `limits`:
    /// the strategy's lift ([`retract_mm`](Self::retract_mm)) straight up,
    /// joint-interpolated to the same place, then straight lifts of half as
    /// much, halving while they are at least the approach clearance.
    fn retract_within(&self, plane: &PlanePlan, offset_mm: f64, readings: &[f64; 6], q: &Joints, limits: &JointLimits) -> Retract {
        let m = &self.plan.motion;
        let h = clearance_of(self.plan, plane, offset_mm, readings);
        let lifted = |lift: f64| along_normal(plane, readings, lift - h);
        let mut lift = self.retract_mm();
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
    /// the cycle makes it — the strategy's lift straight up from the
    /// readings, or joint-interpolated to the same place, or straight up by
    /// half as much, halving down to the approach clearance, or none (the
    /// readings are kept and the arm stays at the plate; refused for a touch
    /// read pressed, which the cycle would lift by a motion not checked
    /// here). The retract must make the same choice within the narrowed
    /// limits as within the full ones (else where it leaves the arm is not
    /// known). Returns where it leaves the arm and the joints there: where
    /// the next approach starts.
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
        if narrow.1 == readings && self.read_pressed(plane, offset_mm, &target) {
            return Err("the retract: no lift off the plate is reachable, and the touch is read pressed into it".into());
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
    /// the search height, then the retract from the plate found under it
    /// (`retract_height_mm` whatever the strategy: the search is the edge
    /// search's for every plan).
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
                let made = self.approach(plane, offset, &here, &target, &q).map_err(|e| format!("the approach: {e}")).and_then(|at| self.probing_at(plane, offset, loc, &at).map(|r| (at, r)));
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
