//! The probe cycle: one touch of a constraint plane (thesis §5.4, Appendix
//! 5), probed by the plan's strategy ([`super::strategy`]) at the location
//! its provider gives ([`super::locations`]), with the safety rules of
//! probing firmware (GRBL's `G38.2`, Marlin's and Klipper's probing,
//! Renishaw's advice):
//!
//! * refuse to probe when the trigger is already on;
//! * fail the touch when there is no contact within the maximum travel, and
//!   never drive the probe further past where the plate should be (the plate
//!   as located, or the deepest touch of it so far) than half its smallest
//!   over-travel: a probe whose signal never comes is not driven into the
//!   plate until it breaks;
//! * never command a step toward the plane larger than half the probe's smallest
//!   over-travel (the plan is checked for it, and the strategies never exceed the
//!   plan's steps): a VAL motion completes even after the trigger comes on, so
//!   the deflection is at most one step; a guarded move (one that stops on
//!   the trigger) is never sent at a speed whose stop could carry the probe
//!   further past the trigger than that half over-travel;
//! * a touch's straight lines, from the arm's joints to the bottom of its
//!   search, are checked against the joint limits with the nominal inverse
//!   the way the controller follows them ([`super::reach`]) before the robot
//!   moves, and the approach never ends inside the
//!   clearance above the plane's declared position;
//! * every exit from a touch that had the probe near the plane backs away along
//!   the normal first, which is always a safe direction.

use super::controller::{Controller, Fault, Readings};
use super::locations::{clearance_of, place};
use super::plan::{Motion, Plan, Strategy};
use super::strategy::{EdgeSearch, Guarded, Probe, Probing, ProbingStrategy, StopFlag, Thesis, scaled};
use super::reach::{along_normal, search_depth_mm};
pub use super::reach::Reachability;
use crate::kinematics::val2::Location;

/// How a touch ended, when the collection may go on.
#[derive(Debug, Clone, PartialEq)]
pub enum TouchOutcome {
    /// The trigger edge was found and the readings recorded.
    Touched {
        readings: Readings,
        /// The width of the bracket the edge was known to lie in when the
        /// readings were taken, mm (thesis: one back-off step).
        resolution_mm: f64,
        /// Motions commanded for this touch.
        motions: u32,
    },
    /// The readings were recorded, then the way back from the plate met a
    /// controller fault (power lost, a collision, the line gone): the touch is
    /// kept, and the collection stops on the fault with the arm where it is.
    TouchedThenFault {
        readings: Readings,
        resolution_mm: f64,
        motions: u32,
        fault: Fault,
    },
    /// The touch failed; the robot is back above the plane.
    Failed { reason: String },
    /// A stop was asked for; the robot is back above the plane.
    Stopped,
}

/// Where the arm perceives a plate, found by [`locate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Located {
    /// The perceived surface lies `offset_mm` along the normal from the declared
    /// point (the arm's model errors move it by millimetres: Table 5.3).
    Found { offset_mm: f64 },
    /// No contact down to `past_mm` beyond where the plan puts the plate.
    NotFound { past_mm: f64 },
    Stopped,
}

/// Finds the plate before its first touch of a session, as a technician teaches
/// `start` just above it (Appendix 5's `HERE start`): the arm takes the plane's
/// clear path, comes straight down to `search_height_mm` above the declared
/// start, and searches along the normal in fast steps for up to
/// `search_travel_mm`, then brackets the edge to a tenth of a millimetre. The
/// touch targets of the plane then follow the plate as the arm perceives it, so
/// a short approach clearance is enough even when the arm is millimetres off.
pub async fn locate<C: Controller>(plan: &Plan, plane_index: usize, controller: &mut C, stop: &dyn StopFlag) -> Result<Located, Fault> {
    let plane = &plan.planes[plane_index];
    let m = &plan.motion;
    controller.set_speed(m.speed).await?;
    // Leave wherever the arm is (the last plate's retract point, or where the
    // session found it) straight up, then go to the new plate's clear path in
    // straight lines: between locations above the plates a straight line stays
    // in the open space the plates bound, where a joint-interpolated motion can
    // swing the probe through one. A straight line the controller refuses (a
    // joint limit on the way) is tried once more joint-interpolated.
    //
    // A session may start (or resume after a cut) with the probe next to a
    // plate, anywhere over it: it first backs straight away from the nearest
    // one along its normal, the one direction that is always safe (as far as
    // the arm reaches: shorter retreats are tried when a longer one is
    // refused), since a joint-interpolated move from beside a plate can swing
    // the probe into it.
    back_away(plan, controller).await?;
    if let Some(point) = &plane.via_point {
        match controller.move_to_point(point).await {
            Err(Fault::Refused(why)) => return Err(Fault::Refused(why.context(format!("the clear path to plane {:?} is not reachable at #{point}", plane.name)))),
            other => other?,
        }
    }
    for via in plane.via_path(m.via_height_mm) {
        let straight = controller.move_straight_to(via).await;
        let result = match straight {
            Err(Fault::Refused(_)) => controller.move_to(via).await,
            other => other,
        };
        match result {
            Err(Fault::Refused(why)) => return Err(Fault::Refused(why.context(format!("the clear path to plane {:?} is not reachable at {}", plane.name, Location::from_values(via))))),
            other => other?,
        }
    }
    let n = plane.unit_normal();
    let start_height = clearance_of(plan, plane, 0.0, &plane.start);
    let lift = m.search_height_mm - start_height;
    let mut above = plane.start;
    for k in 0..3 {
        above[k] += n[k] * lift;
    }
    controller.move_straight_to(above).await?;
    if controller.trigger().await? {
        return Err(Fault::Controller(
            format!("the probe is triggered {:.0} mm above plane {:?}, before searching for it: the signal is stuck on or something is in the way", m.search_height_mm, plane.name).into(),
        ));
    }
    // The search never goes further past the declared plate than the plan's
    // tolerance of it and half the probe's over-travel: with a signal that
    // never comes, the stylus would otherwise be driven into the plate until
    // it breaks.
    let past = plan.probe.max_deflection_mm();
    let search = Motion { max_probe_travel_mm: m.search_travel_mm.min(m.search_height_mm + m.plate_tolerance_mm + past), edge_resolution_mm: 0.1, ..*m };
    let max_deflection_mm = past;
    let mut p = Probing { controller, normal: n, motion: &search, stop, motions: 0, expected_mm: None, reaction: plan.reaction, max_deflection_mm };
    Ok(match EdgeSearch.probe(&mut p).await? {
        Probe::Edge { .. } => {
            let here = p.controller.readings().await?;
            let perceived = clearance_of(plan, plane, 0.0, &here.location);
            p.move_along(m.retract_height_mm).await?;
            Located::Found { offset_mm: perceived }
        }
        Probe::NoContact { travel } => {
            p.move_along(travel).await?;
            Located::NotFound { past_mm: travel - m.search_height_mm }
        }
        Probe::Stopped { travel } => {
            p.move_along(travel + m.retract_height_mm).await?;
            Located::Stopped
        }
    })
}


/// Backs straight away from the plate the probe is nearest (when it is
/// within `motion.via_height_mm` of one, or behind it as far as a search
/// looks), along that plate's normal, then lifts `via_height_mm` straight up:
/// straight lines away from the plates, safe from wherever the arm is (shorter
/// retreats are tried when a longer one is refused; a refused lift is left).
pub async fn back_away<C: Controller>(plan: &Plan, controller: &mut C) -> Result<(), Fault> {
    let m = &plan.motion;
    let here = controller.readings().await?;
    let nearest = (0..plan.planes.len())
        .map(|i| (i, clearance_of(plan, &plan.planes[i], 0.0, &here.location)))
        // The arm can perceive a plate tens of millimetres from where it is
        // declared (Table 5.3): as far behind it as the search would look.
        .filter(|(_, h)| *h > -m.search_travel_mm && *h < m.via_height_mm)
        .min_by(|a, b| a.1.total_cmp(&b.1));
    if let Some((near, h)) = nearest {
        let n = plan.planes[near].unit_normal();
        tracing::info!(plane = %plan.planes[near].name, clearance_mm = h, "backing away from the nearest plate before the clear path");
        for back in [m.via_height_mm - h, m.retract_height_mm.max(m.search_height_mm) - h, m.search_height_mm - h] {
            if back <= 0.0 {
                break;
            }
            match controller.move_straight_by(scaled(&n, back)).await {
                Ok(()) => break,
                Err(Fault::Refused(why)) => tracing::info!(back, %why, "retreat refused; trying a shorter one"),
                Err(e) => return Err(e),
            }
        }
    }
    controller.move_straight_by([0.0, 0.0, m.via_height_mm]).await.or_else(|f| if matches!(f, Fault::Refused(_)) { Ok(()) } else { Err(f) })?;
    Ok(())
}

/// Leaves a plate the way the arm came: a straight line back above the plate's
/// start (safe: both ends are above the plate), then its taught precision point
/// if it has one, so that the next plate's clear path starts from a location a
/// person chose as clear.
pub async fn depart<C: Controller>(plan: &Plan, plane_index: usize, offset_mm: f64, controller: &mut C) -> Result<(), Fault> {
    let plane = &plan.planes[plane_index];
    let m = &plan.motion;
    let n = plane.unit_normal();
    let mut above = plane.start;
    let lift = m.search_height_mm - clearance_of(plan, plane, 0.0, &plane.start) + offset_mm;
    for k in 0..3 {
        above[k] += n[k] * lift;
    }
    controller.set_speed(m.speed).await?;
    match controller.move_straight_to(above).await {
        Ok(()) | Err(Fault::Refused(_)) => {}
        Err(e) => return Err(e),
    }
    if let Some(point) = &plane.via_point {
        controller.move_to_point(point).await?;
    }
    Ok(())
}

/// One touch of the collection: its plane, where [`locate`] found the plate
/// (`offset_mm` along the normal from its declared point), the deepest the
/// plate has been found so far (`deepest_mm`, the same measure: the located
/// plate or a touch of it, whichever is further along −normal), its index,
/// and the location its provider gave, on the plate as the plan declares it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TouchAt {
    pub plane_index: usize,
    pub offset_mm: f64,
    pub deepest_mm: f64,
    pub index: u64,
    pub location: [f64; 6],
}

/// One touch, probed by the plan's strategy.
///
/// Near the plate every motion is a straight line (`MOVES`) between locations
/// above it, which cannot cross it; the thesis's `MOVE #start` and
/// `MOVE random.loc` were joint-interpolated, whose tool path can dip between
/// two locations of different orientation.
pub async fn touch<C: Controller>(plan: &Plan, at: &TouchAt, controller: &mut C, reach: &dyn Reachability, stop: &dyn StopFlag) -> Result<TouchOutcome, Fault> {
    match plan.strategy {
        Strategy::Thesis => touch_by(&Thesis, plan, at, controller, reach, stop).await,
        Strategy::EdgeSearch => touch_by(&EdgeSearch, plan, at, controller, reach, stop).await,
        Strategy::Guarded => touch_by(&Guarded, plan, at, controller, reach, stop).await,
    }
}

/// One touch, probed by `strategy`.
pub async fn touch_by<C: Controller>(strategy: &impl ProbingStrategy, plan: &Plan, at: &TouchAt, controller: &mut C, reach: &dyn Reachability, stop: &dyn StopFlag) -> Result<TouchOutcome, Fault> {
    let plane = &plan.planes[at.plane_index];
    let target = place(plan, plane, at.offset_mm, &at.location);
    // `place` guarantees the clearance; this guards the invariant.
    debug_assert!(clearance_of(plan, plane, at.offset_mm, &target) >= plan.motion.approach_clearance_mm - 1e-9);
    let shown = Location::from_values(target);
    // The probe goes no further than half its over-travel past the deepest the
    // plate has been found (and the plan's tolerance of how the arm perceives
    // it across the plate): the plate should be there, and a signal that has
    // not come by then is not coming.
    let surface = clearance_of(plan, plane, at.deepest_mm.min(at.offset_mm), &target);
    let motion = Motion { max_probe_travel_mm: search_depth_mm(plan, plane, at.deepest_mm.min(at.offset_mm), &target), ..plan.motion };
    let m = &motion;
    let normal = plane.unit_normal();
    let start = along_normal(plane, &plane.start, at.offset_mm);
    // Before anything moves, the touch's straight lines as the controller
    // will make them (`reach`): Appendix 5's strategy goes back to the start
    // first (`Thesis::before_approach`), then the approach, then the search
    // down the normal as deep as it may go. A location that fails is redrawn
    // with the arm where it is.
    let bottom = along_normal(plane, &target, -m.max_probe_travel_mm);
    let path = match plan.strategy {
        Strategy::Thesis => vec![start, target, bottom],
        Strategy::EdgeSearch | Strategy::Guarded => vec![target, bottom],
    };
    let reachable = if reach.follows_joints() {
        let from = match controller.joints_reckoned() {
            Some(q) => q,
            None => controller.readings().await?.joints_deg,
        };
        reach.check_from(&from, &path)
    } else {
        reach.check(&target)
    };
    if let Err(why) = reachable {
        return Ok(TouchOutcome::Failed { reason: format!("location {shown} is not reachable: {why}") });
    }
    if stop.stop_requested() {
        return Ok(TouchOutcome::Stopped);
    }
    let past = plan.probe.max_deflection_mm();
    let expected_mm = Some(clearance_of(plan, plane, at.offset_mm, &target));
    let mut p = Probing { controller, normal, motion: m, stop, motions: 0, expected_mm, reaction: plan.reaction, max_deflection_mm: past };
    p.controller.set_speed(m.speed).await?;
    // A failed attempt may have left the probe against the plate: never move
    // sideways while it is deflected.
    if p.controller.trigger().await? {
        p.move_along(m.retract_height_mm).await?;
        if p.controller.trigger().await? {
            return Err(Fault::Controller(format!("the probe trigger stays on after lifting {:.0} mm off plane {:?}: the signal is stuck on", m.retract_height_mm, plane.name).into()));
        }
    }
    strategy.before_approach(&mut p, start).await?;
    match p.controller.move_straight_to(target).await {
        Ok(()) => p.motions += 1,
        Err(Fault::Refused(why)) => return Ok(TouchOutcome::Failed { reason: format!("the controller refused the approach to {shown}: {why}") }),
        Err(e) => return Err(e),
    }
    strategy.after_approach(&mut p).await?;
    // GRBL's rule: never probe with the trigger already on. The plate may be
    // closer than expected here (the arm's errors vary over the plate): back off
    // and fail the touch. If backing off does not clear it, the signal is stuck.
    if p.controller.trigger().await? {
        p.move_along(m.retract_height_mm).await?;
        if p.controller.trigger().await? {
            return Err(Fault::Controller(format!("the probe is triggered before probing at {shown} and stays on {:.0} mm higher: the signal is stuck on", m.retract_height_mm).into()));
        }
        return Ok(TouchOutcome::Failed { reason: format!("the probe touched before probing at {shown}: the plate is closer than the approach clearance there") });
    }
    Ok(match strategy.probe(&mut p).await? {
        Probe::Edge { resolution_mm } => {
            let readings = match strategy.read(&mut p).await {
                Ok(r) => r,
                // Readings that disagree with themselves however often they are
                // read are never recorded: the touch fails, off the plate.
                Err(Fault::Unreadable(why)) => {
                    p.controller.set_speed(m.speed).await?;
                    p.move_along(m.retract_height_mm).await?;
                    return Ok(TouchOutcome::Failed { reason: format!("the readings at the edge below {shown} were not recorded: {why}") });
                }
                Err(e) => return Err(e),
            };
            // The readings are in hand: whatever the way back meets, the touch
            // is returned (with the fault that stops the collection).
            let back = match p.controller.set_speed(m.speed).await {
                Ok(()) => retract(&mut p, &readings.location, strategy.retract_mm(m), at.index).await,
                Err(e) => Err(e),
            };
            match back {
                Ok(()) => TouchOutcome::Touched { readings, resolution_mm, motions: p.motions },
                Err(fault) => TouchOutcome::TouchedThenFault { readings, resolution_mm, motions: p.motions, fault },
            }
        }
        Probe::NoContact { travel } => {
            p.move_along(travel).await?;
            TouchOutcome::Failed {
                reason: format!(
                    "no contact on plate {:?} within {travel:.1} mm of travel from {shown}, {:.2} mm past where the plate should be: is the plate there, does the probe trigger?",
                    plane.name,
                    travel - surface
                ),
            }
        }
        Probe::Stopped { travel } => {
            p.move_along(travel + m.retract_height_mm).await?;
            TouchOutcome::Stopped
        }
    })
}

/// The last lift a refused retract tries, mm: well clear of any deflection a
/// touch's readings were taken with (a guarded touch's stop, at most its
/// reading error past the edge).
const CLEAR_LIFT_MM: f64 = 1.0;

/// Backs away from the plate along the normal after the readings at `from`
/// were taken, by `height_mm` (the strategy's retract). A straight retract can cross a joint limit where a
/// joint-interpolated one to the same place does not. Where both are refused
/// (near the edge of the reach: the elbow folded to its limit beside the y
/// plate) the arm lifts as far as it can, halving the straight lift down to
/// the approach clearance, and failing that, with the trigger still on (a
/// guarded touch is read pressed past the edge), by [`CLEAR_LIFT_MM`];
/// failing even that it stays just off the plate, from where the next
/// approach (a straight line above the plate) is still safe.
async fn retract<C: Controller>(p: &mut Probing<'_, C>, from: &[f64; 6], height_mm: f64, index: u64) -> Result<(), Fault> {
    let m = p.motion;
    let why = match p.step(height_mm).await {
        Ok(()) => return Ok(()),
        Err(Fault::Refused(why)) => why,
        Err(e) => return Err(e),
    };
    let mut up = *from;
    for (u, n) in up.iter_mut().zip(p.normal.iter()) {
        *u += n * height_mm;
    }
    let again = match p.controller.move_to(up).await {
        Ok(()) => {
            p.motions += 1;
            return Ok(());
        }
        Err(Fault::Refused(again)) => again.to_string(),
        Err(Fault::Unsafe(again)) => again,
        Err(e) => return Err(e),
    };
    let mut lift = 0.5 * height_mm;
    while lift >= m.approach_clearance_mm {
        match p.step(lift).await {
            Ok(()) => {
                tracing::info!(index, %why, %again, lift, "the full retract was refused; lifted {lift:.1} mm off the plate instead");
                return Ok(());
            }
            Err(Fault::Refused(_)) => lift *= 0.5,
            Err(e) => return Err(e),
        }
    }
    // A guarded touch is read pressed past the edge: lift it off at least,
    // or the next touch starts with the trigger on and fails where it stands.
    if p.controller.trigger().await? {
        match p.step(CLEAR_LIFT_MM).await {
            Ok(()) => {
                tracing::warn!(index, %why, %again, "the retract was refused; lifted {CLEAR_LIFT_MM} mm off the plate, the arm stays just above it");
                return Ok(());
            }
            Err(Fault::Refused(_)) => {}
            Err(e) => return Err(e),
        }
    }
    tracing::warn!(index, %why, %again, "the retract was refused; the arm stays just above the plate");
    Ok(())
}

#[cfg(test)]
mod tests {
    //! The cycle's logic and safety rules, and the strategies through it,
    //! against the point-probe fake ([`crate::agent::fake`]).
    use super::*;
    use crate::agent::fake::{Fake, PLATE_Z, plan};
    use crate::agent::locations::{Locations, RandomLocations, random_location};
    use std::sync::atomic::AtomicBool;

    struct Anywhere;
    impl Reachability for Anywhere {
        fn check(&self, _: &[f64; 6]) -> Result<(), String> {
            Ok(())
        }
    }

    /// Touch `index` of the plan's plane at its random location (first try),
    /// the plate where the plan declares it.
    fn at(plan: &Plan, index: u64) -> TouchAt {
        TouchAt { plane_index: 0, offset_mm: 0.0, deepest_mm: 0.0, index, location: RandomLocations.location(plan, 0, index, 0).unwrap() }
    }

    fn run(plan: &Plan, fake: &mut Fake, index: u64) -> Result<TouchOutcome, Fault> {
        let stop = AtomicBool::new(false);
        tokio::runtime::Builder::new_current_thread().build().unwrap().block_on(touch(plan, &at(plan, index), fake, &Anywhere, &stop))
    }

    /// The recorded point is off the plate (trigger off) and within one
    /// back-off step of the edge, as §5.4 describes; no step exceeds the plan's.
    #[test]
    fn thesis_cycle_records_within_one_backoff_step() {
        let plan = plan("thesis");
        for index in 0..5 {
            let mut fake = Fake::new();
            let outcome = run(&plan, &mut fake, index).unwrap();
            let TouchOutcome::Touched { readings, resolution_mm, .. } = outcome else { panic!("{outcome:?}") };
            let gap = readings.location[2] - (PLATE_Z + fake.radius);
            assert!(gap > 0.0 && gap <= resolution_mm + 1e-9, "gap {gap}");
            assert!((resolution_mm - 0.05).abs() < 1e-12);
            assert!(fake.max_step_down <= plan.motion.probe_step_mm + 1e-9);
            assert!(fake.max_deflection <= plan.motion.probe_step_mm + 1e-9);
            // Retracted by the retract height after recording.
            assert!((fake.at[2] - readings.location[2] - 50.0).abs() < 1e-9);
        }
    }

    #[test]
    fn edge_search_reaches_the_resolution_with_fewer_motions() {
        let (thesis, edge) = (plan("thesis"), plan("edge-search"));
        let mut motions = [0u32; 2];
        for index in 0..5 {
            for (k, p) in [&thesis, &edge].into_iter().enumerate() {
                let mut fake = Fake::new();
                let outcome = run(p, &mut fake, index).unwrap();
                let TouchOutcome::Touched { readings, resolution_mm, motions: m } = outcome else { panic!("{outcome:?}") };
                let gap = readings.location[2] - (PLATE_Z + fake.radius);
                assert!(gap >= 0.0 && gap <= resolution_mm + 1e-9, "strategy {k}: gap {gap} > {resolution_mm}");
                if k == 1 {
                    assert!(resolution_mm <= p.motion.edge_resolution_mm);
                    assert!(fake.max_deflection <= p.motion.fast_step_mm + 1e-9);
                }
                motions[k] += m;
            }
        }
        assert!(motions[1] < motions[0], "{motions:?}");
    }

    /// Servo noise of σ 0.025 mm (the PUMA 560's ±0.05 mm repeatability, thesis
    /// §1, taken as 2σ) is several times the plan's 0.004 mm edge resolution:
    /// the edge search must ride through a trigger that reads on again after
    /// reading off, widening its bracket, and never call that a stuck signal.
    /// Before this was fixed the search gave up after 0.02 mm of back-off and
    /// stopped the whole run (`run --sim` with 120 touches a plate on the
    /// realistic scenario stopped at touch 189).
    #[test]
    fn edge_search_rides_through_servo_noise_larger_than_its_resolution() {
        let p = plan("edge-search");
        let sigma = 0.025;
        let mut widest = 0.0f64;
        for index in 0..500 {
            let mut fake = Fake::with_servo_noise(index, sigma);
            let outcome = run(&p, &mut fake, index).unwrap_or_else(|e| panic!("touch {index}: {e}"));
            let TouchOutcome::Touched { resolution_mm, .. } = outcome else { panic!("touch {index}: {outcome:?}") };
            widest = widest.max(resolution_mm);
        }
        // The bracket is the last back-off step. A point that read off lies at
        // most a few σ inside the edge and every point a few σ outside reads
        // off, so the back-off needs some 2·5σ = 0.25 mm at worst over 500
        // touches; ten steps of 0.002 mm and then steps growing by a quarter
        // reach that with a last step of at most a fifth of it.
        assert!(widest <= 0.2 * 10.0 * sigma + p.motion.edge_resolution_mm, "widest bracket {widest} mm");
    }

    /// A touch at the edge of the reach: the full 50 mm retract is refused
    /// both straight and joint-interpolated. The touch is still returned, and
    /// the arm lifts as far as it can rather than staying at the plate; where
    /// not even the approach clearance can be lifted it stays put.
    /// Power lost on the way back from the plate, after the readings: the
    /// touch is returned with the fault (it was dropped, and the collection
    /// said one touch fewer was safe).
    #[test]
    fn a_fault_on_the_retract_returns_the_touch_with_the_fault() {
        let contact = PLATE_Z + 3.0;
        for strategy in ["edge-search", "guarded", "thesis"] {
            let p = plan(strategy);
            let mut fake = Fake::new();
            // Above the contact by more than the search's back-offs, within
            // the 50 mm retract (the guarded cycle's is the 5 mm clearance).
            fake.power_fails_above_z = contact + if strategy == "guarded" { 4.0 } else { 20.0 };
            let outcome = run(&p, &mut fake, 0).unwrap_or_else(|e| panic!("{strategy}: {e}"));
            let TouchOutcome::TouchedThenFault { readings, fault, .. } = outcome else { panic!("{strategy}: {outcome:?}") };
            assert!(matches!(fault, Fault::PowerOff(_)), "{strategy}: {fault:?}");
            assert!((readings.location[2] - contact).abs() < 1.0, "{strategy}: read at z {}", readings.location[2]);
        }
    }

    #[test]
    fn a_refused_retract_lifts_as_far_as_the_reach_allows() {
        let contact = PLATE_Z + 3.0;
        // Lifts tried: 50, 25, 12.5, 6.25 mm; 3.125 is below the clearance.
        // The guarded strategy retracts only the 5 mm approach clearance; its
        // readings are taken released, off the plate, so with no room for
        // even that it stays put too.
        for (strategy, headroom, lifted) in
            [("edge-search", 30.0, Some(25.0)), ("edge-search", 13.0, Some(12.5)), ("edge-search", 6.0, None), ("guarded", 6.0, Some(5.0)), ("guarded", 4.0, None)]
        {
            let p = plan(strategy);
            assert_eq!((p.motion.retract_height_mm, p.motion.approach_clearance_mm), (50.0, 5.0), "the numbers below assume the test plan's");
            let mut fake = Fake::new();
            fake.ceiling_z = contact + headroom;
            let outcome = run(&p, &mut fake, 0).unwrap_or_else(|e| panic!("{strategy}, headroom {headroom}: {e}"));
            let TouchOutcome::Touched { readings, .. } = outcome else { panic!("headroom {headroom}: {outcome:?}") };
            let rise = fake.at[2] - readings.location[2];
            match lifted {
                Some(l) => assert!((rise - l).abs() < 1e-9, "headroom {headroom}: rose {rise} mm, expected {l}"),
                None => assert!(rise.abs() < 1e-9, "headroom {headroom}: rose {rise} mm"),
            }
        }
    }

    #[test]
    fn refuses_to_probe_with_the_trigger_on() {
        for strategy in ["edge-search", "guarded"] {
            let mut fake = Fake::new();
            fake.stuck_on = true;
            let err = run(&plan(strategy), &mut fake, 0).unwrap_err();
            assert!(err.to_string().contains("stuck on"), "{strategy}: {err}");
            assert_eq!(fake.moves, 1, "{strategy}: only the lift off the plate may have been made");
            assert!(fake.max_step_down == 0.0 && fake.guarded_moves == 0, "{strategy}: no probing move toward the plate");
        }
    }

    /// The guarded strategy's readings are where its last pass, a release,
    /// stopped: off the contact by no more than the plan's reading error (the
    /// fake stops a guarded move as late as the reaction's worst latency and
    /// braking allow), never pressed into it; no stop deflects the stylus by more than
    /// half its smallest over-travel, and the fastest pass is the fastest
    /// whose stop stays within that, less the back-off margin.
    #[test]
    fn guarded_reads_within_its_reading_error_past_the_edge() {
        let p = plan("guarded");
        let r = p.reaction;
        let half = p.probe.max_deflection_mm();
        for index in 0..5 {
            let mut fake = Fake::new();
            let outcome = run(&p, &mut fake, index).unwrap();
            let TouchOutcome::Touched { readings, resolution_mm, motions } = outcome else { panic!("{outcome:?}") };
            let off = readings.location[2] - (PLATE_Z + fake.radius);
            assert!(off > 0.0 && off <= r.reading_error_mm + 1e-9, "touch {index}: read {off} mm off the contact");
            assert!(resolution_mm <= r.reading_error_mm, "{resolution_mm}");
            assert!(fake.max_deflection <= half + 1e-9, "deflected {} mm", fake.max_deflection);
            let fastest = r.fastest_within(half - crate::agent::strategy::BACKOFF_MARGIN_MM);
            assert!(fake.fastest_guarded > 0.0 && fake.fastest_guarded <= fastest, "{} > {fastest}", fake.fastest_guarded);
            assert!(fake.guarded_moves >= 2 && motions >= 4, "{} guarded moves, {motions} motions", fake.guarded_moves);
        }
    }

    /// `reaction.readings = 4`: the touch is read at four stops on the edge,
    /// each after a step away that settles afresh, and the mean's scatter
    /// about the contact is about half of one reading's (1/√4) on an arm
    /// whose every motion settles off by a fresh normal draw (the fake's
    /// σ 0.02 mm along the normal, the realistic worlds' 0.002° a joint seen
    /// at the tool). 200 touches each, so each standard deviation is known
    /// to 5 % and their ratio to 7 %: 0.5 ± 0.15 is some four of those
    /// (measured: 0.0184 and 0.0102 mm, 0.56).
    #[test]
    fn guarded_readings_at_several_stops_average_the_servo_deviation() {
        let scatter = |readings: u32| {
            let mut p = plan("guarded");
            p.reaction.readings = readings;
            let mut fake = Fake::with_servo_noise(7, 0.02);
            let offs: Vec<f64> = (0..200)
                .map(|index| {
                    let outcome = run(&p, &mut fake, index).unwrap();
                    let TouchOutcome::Touched { readings, .. } = outcome else { panic!("{outcome:?}") };
                    readings.location[2] - (PLATE_Z + fake.radius)
                })
                .collect();
            let mean = offs.iter().sum::<f64>() / offs.len() as f64;
            (offs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (offs.len() - 1) as f64).sqrt()
        };
        let (one, four) = (scatter(1), scatter(4));
        println!("guarded readings' scatter about the contact: one stop σ {one:.4} mm, the mean of four {four:.4} mm ({:.2}×)", four / one);
        assert!(one > 0.015 && one < 0.025, "one reading: σ {one:.4} mm, the servo's 0.02");
        assert!((four / one - 0.5).abs() < 0.15, "four readings: σ {four:.4} mm against one's {one:.4}");
    }

    /// A guarded move at a speed whose stop could carry the stylus past half
    /// its over-travel is refused before anything is sent: SPEED 50 of the
    /// default 500 mm/s stops up to 250·0.028 + 250²/2000 = 38 mm past the
    /// trigger, against half of 6.5 mm.
    #[test]
    fn a_guarded_move_too_fast_for_the_over_travel_is_refused_before_it_is_sent() {
        let plan = plan("guarded");
        let half = plan.probe.max_deflection_mm();
        assert!((plan.reaction.overshoot_mm(50.0) - 38.25).abs() < 1e-9);
        let mut fake = Fake::new();
        let stop = AtomicBool::new(false);
        let mut p = Probing { controller: &mut fake, normal: nalgebra::Vector3::z(), motion: &plan.motion, stop: &stop, motions: 0, expected_mm: None, reaction: plan.reaction, max_deflection_mm: half };
        let err = tokio::runtime::Builder::new_current_thread().build().unwrap().block_on(p.guarded(-5.0, 50.0)).unwrap_err();
        assert!(matches!(err, Fault::Unsafe(_)) && err.to_string().contains("not sent"), "{err}");
        // The fastest speed the rule allows is sent.
        let ok = plan.reaction.fastest_within(half);
        tokio::runtime::Builder::new_current_thread().build().unwrap().block_on(p.guarded(-1.0, ok)).unwrap();
        assert_eq!((fake.guarded_moves, fake.moves), (1, 1), "only the allowed move went out");
    }

    /// A plate closer than the clearance: the approach ends in contact, the
    /// touch fails after backing off, and the collection may go on.
    #[test]
    fn contact_before_probing_fails_the_touch() {
        let p = plan("edge-search");
        let mut fake = Fake::new();
        let stop = AtomicBool::new(false);
        let target = random_location(&p, &p.planes[0], 0.0, 0, 0);
        let below = target[2] - (PLATE_Z + fake.radius);
        // Put the fake plate just under the target: contact at the approach.
        fake.radius += below + 1.0;
        let out = tokio::runtime::Builder::new_current_thread().build().unwrap().block_on(touch(&p, &at(&p, 0), &mut fake, &Anywhere, &stop)).unwrap();
        let TouchOutcome::Failed { reason } = out else { panic!("{out:?}") };
        assert!(reason.contains("touched before probing"), "{reason}");
    }

    /// `locate` finds the plate from the search height and reports its offset.
    #[test]
    fn locate_finds_the_perceived_plate() {
        let p = plan("edge-search");
        let mut fake = Fake::new();
        fake.radius += 4.0; // the arm perceives the surface 4 mm higher than declared
        let stop = AtomicBool::new(false);
        let found = tokio::runtime::Builder::new_current_thread().build().unwrap().block_on(locate(&p, 0, &mut fake, &stop)).unwrap();
        let Located::Found { offset_mm } = found else { panic!("{found:?}") };
        assert!((offset_mm - 4.0).abs() <= 0.1, "{offset_mm}");
        assert!(fake.max_deflection <= p.motion.fast_step_mm + 1e-9);
    }

    #[test]
    fn no_plate_fails_the_touch_and_backs_away() {
        for strategy in ["thesis", "edge-search", "guarded"] {
            let p = plan(strategy);
            let mut fake = Fake::new();
            fake.plate = false;
            let TouchOutcome::Failed { reason } = run(&p, &mut fake, 0).unwrap() else { panic!() };
            assert!(reason.contains("no contact"), "{reason}");
            let approach = random_location(&p, &p.planes[0], 0.0, 0, 0);
            assert!((fake.at[2] - approach[2]).abs() < 1e-9, "{strategy}: back at the approach point");
        }
    }
}
