//! The probe cycle: one touch of a constraint plane, by the thesis's strategy
//! (§5.4, Appendix 5) or by the edge search, with the safety rules of probing
//! firmware (GRBL's `G38.2`, Marlin's and Klipper's probing, Renishaw's advice):
//!
//! * refuse to probe when the trigger is already on;
//! * fail the touch when there is no contact within the maximum travel;
//! * never command a step toward the plane larger than half the probe's smallest
//!   over-travel (the plan is checked for it, and the cycle never exceeds the
//!   plan's steps): a VAL motion completes even after the trigger comes on, so
//!   the deflection is at most one step;
//! * a random location is checked for reach and joint limits with the nominal
//!   inverse before the robot moves, and the approach never ends inside the
//!   clearance above the plane's declared position;
//! * every exit from a touch that had the probe near the plane backs away along
//!   the normal first, which is always a safe direction.

use super::controller::{Controller, Fault, Readings};
use super::plan::{Motion, Plan, PlanePlan, Strategy};
use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Checks, before any motion, that a location can be reached.
pub trait Reachability {
    /// `Err` says why the location X Y Z O A T (mm, deg) cannot be reached.
    fn check(&self, location: &[f64; 6]) -> Result<(), String>;
    /// The check of joint-interpolated moves against the plan's plates, when
    /// the model to make it with is known.
    fn sweep_check(&self, _plan: &Plan) -> Option<super::sweep::SweepCheck> {
        None
    }
}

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
    /// The touch failed; the robot is back above the plane.
    Failed { reason: String },
    /// A stop was asked for; the robot is back above the plane.
    Stopped,
}

/// The random location of touch `index`, attempt `attempt`, for a plane:
/// Appendix 5's `random` — the plane's start plus offsets drawn uniformly — then
/// lifted along the normal if it would end inside the approach clearance.
///
/// Each touch index draws from its own ChaCha stream of the plan's seed, so a
/// resumed collection touches exactly where an uninterrupted one would have.
pub fn random_location(plan: &Plan, plane: &PlanePlan, offset_mm: f64, index: u64, attempt: u32) -> [f64; 6] {
    let mut rng = ChaCha8Rng::seed_from_u64(plan.seed);
    rng.set_stream(index);
    let ranges = plane.random.as_array();
    let mut draw = || -> [f64; 6] { std::array::from_fn(|k| if ranges[k][0] < ranges[k][1] { rng.random_range(ranges[k][0]..=ranges[k][1]) } else { ranges[k][0] }) };
    let mut offsets = draw();
    for _ in 0..attempt {
        offsets = draw();
    }
    let n = plane.unit_normal();
    // The start and the offsets move with the plate as the arm perceives it.
    let mut loc: [f64; 6] = std::array::from_fn(|k| plane.start[k] + offsets[k] + if k < 3 { n[k] * offset_mm } else { 0.0 });
    let p = Vector3::new(loc[0], loc[1], loc[2]);
    let height = n.dot(&(p - Vector3::from(plane.point))) - offset_mm - plan.probe.ball_radius_mm;
    let lift = plan.motion.approach_clearance_mm - height;
    if lift > 0.0 {
        let q = p + n * lift;
        loc[0] = q.x;
        loc[1] = q.y;
        loc[2] = q.z;
    }
    loc
}

/// The height of the ball above the plate's surface as the arm perceives it, mm.
fn clearance_of(plan: &Plan, plane: &PlanePlan, offset_mm: f64, loc: &[f64; 6]) -> f64 {
    plane.unit_normal().dot(&(Vector3::new(loc[0], loc[1], loc[2]) - Vector3::from(plane.point))) - offset_mm - plan.probe.ball_radius_mm
}

fn scaled(n: &Vector3<f64>, s: f64) -> [f64; 3] {
    [n.x * s, n.y * s, n.z * s]
}

/// Shutdown requests, checked between motions.
pub trait StopFlag {
    fn stop_requested(&self) -> bool;
}

impl StopFlag for std::sync::atomic::AtomicBool {
    fn stop_requested(&self) -> bool {
        self.load(std::sync::atomic::Ordering::SeqCst)
    }
}

/// Where the arm perceives a plate, found by [`locate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Located {
    /// The perceived surface lies `offset_mm` along the normal from the declared
    /// point (the arm's model errors move it by millimetres: Table 5.3).
    Found { offset_mm: f64 },
    NotFound { reason: &'static str },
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
            Err(Fault::Refused(why)) => return Err(Fault::Refused(why.context(format!("the clear path to plane {:?} is not reachable at {}", plane.name, fmt_loc(&via))))),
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
    let search = Plan { motion: Motion { max_probe_travel_mm: m.search_travel_mm, edge_resolution_mm: 0.1, ..*m }, ..plan.clone() };
    let mut motions = 0;
    Ok(match edge_search(&search, &n, controller, stop, &mut motions).await? {
        Probe::Edge { .. } => {
            let here = controller.readings().await?;
            let perceived = clearance_of(plan, plane, 0.0, &here.location);
            controller.move_straight_by(scaled(&n, m.retract_height_mm)).await?;
            Located::Found { offset_mm: perceived }
        }
        Probe::NoContact { travel } => {
            controller.move_straight_by(scaled(&n, travel)).await?;
            Located::NotFound { reason: "no contact within the search travel" }
        }
        Probe::Stopped { travel } => {
            controller.move_straight_by(scaled(&n, travel + m.retract_height_mm)).await?;
            Located::Stopped
        }
    })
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

/// One touch of plane `plane_index`, attempt `attempt`, with the plate where
/// [`locate`] found it (`offset_mm` along the normal from its declared point).
///
/// Near the plate every motion is a straight line (`MOVES`) between locations
/// above it, which cannot cross it; the thesis's `MOVE #start` and
/// `MOVE random.loc` were joint-interpolated, whose tool path can dip between
/// two locations of different orientation.
#[allow(clippy::too_many_arguments)]
pub async fn touch<C: Controller>(
    plan: &Plan,
    plane_index: usize,
    offset_mm: f64,
    index: u64,
    attempt: u32,
    controller: &mut C,
    reach: &dyn Reachability,
    stop: &dyn StopFlag,
) -> Result<TouchOutcome, Fault> {
    let plane = &plan.planes[plane_index];
    let target = random_location(plan, plane, offset_mm, index, attempt);
    // The lift above guarantees the clearance; this guards the invariant.
    debug_assert!(clearance_of(plan, plane, offset_mm, &target) >= plan.motion.approach_clearance_mm - 1e-9);
    if let Err(why) = reach.check(&target) {
        return Ok(TouchOutcome::Failed { reason: format!("random location {} is not reachable: {why}", fmt_loc(&target)) });
    }
    if stop.stop_requested() {
        return Ok(TouchOutcome::Stopped);
    }
    let m = &plan.motion;
    let mut motions = 0u32;
    controller.set_speed(m.speed).await?;
    let n = plane.unit_normal();
    // A failed attempt may have left the probe against the plate: never move
    // sideways while it is deflected.
    if controller.trigger().await? {
        controller.move_straight_by(scaled(&n, m.retract_height_mm)).await?;
        if controller.trigger().await? {
            return Err(Fault::Controller(format!("the probe trigger stays on after lifting {:.0} mm off plane {:?}: the signal is stuck on", m.retract_height_mm, plane.name).into()));
        }
    }
    if plan.strategy == Strategy::Thesis {
        // Appendix 5, `main`: MOVE #start before every touch (the start as
        // taught, above the plate as the arm perceives it).
        let mut start = plane.start;
        for k in 0..3 {
            start[k] += n[k] * offset_mm;
        }
        controller.move_straight_to(start).await?;
        motions += 1;
    }
    match controller.move_straight_to(target).await {
        Ok(()) => motions += 1,
        Err(Fault::Refused(why)) => return Ok(TouchOutcome::Failed { reason: format!("the controller refused the approach to {}: {why}", fmt_loc(&target)) }),
        Err(e) => return Err(e),
    }
    if plan.strategy == Strategy::Thesis {
        // Appendix 5: `random` ends with DELAY 0.5 and `probe` starts with one.
        controller.delay(m.settle_delay_s).await?;
        controller.delay(m.settle_delay_s).await?;
    }
    // GRBL's rule: never probe with the trigger already on. The plate may be
    // closer than expected here (the arm's errors vary over the plate): back off
    // and fail the touch. If backing off does not clear it, the signal is stuck.
    if controller.trigger().await? {
        controller.move_straight_by(scaled(&n, m.retract_height_mm)).await?;
        if controller.trigger().await? {
            return Err(Fault::Controller(format!("the probe is triggered before probing at {} and stays on {:.0} mm higher: the signal is stuck on", fmt_loc(&target), m.retract_height_mm).into()));
        }
        return Ok(TouchOutcome::Failed { reason: format!("the probe touched before probing at {}: the plate is closer than the approach clearance there", fmt_loc(&target)) });
    }
    let outcome = match plan.strategy {
        Strategy::Thesis => thesis_probe(plan, &n, controller, stop, &mut motions).await?,
        Strategy::EdgeSearch => edge_search(plan, &n, controller, stop, &mut motions).await?,
    };
    Ok(match outcome {
        Probe::Edge { resolution_mm } => {
            if plan.strategy == Strategy::Thesis {
                // Appendix 5: DELAY 0.2 before `record.loc`, which waits 0.5 s
                // before each of its two HERE commands and after them.
                controller.delay(0.4 * m.settle_delay_s).await?;
                controller.delay(m.settle_delay_s).await?;
            }
            let readings = controller.readings().await?;
            if plan.strategy == Strategy::Thesis {
                controller.delay(m.settle_delay_s).await?;
                controller.delay(m.settle_delay_s).await?;
            }
            controller.set_speed(m.speed).await?;
            // The readings are in hand: whatever the retract meets, the touch is
            // returned. A straight retract can cross a joint limit where a
            // joint-interpolated one to the same place does not. Where both are
            // refused (near the edge of the reach: the elbow folded to its limit
            // beside the y plate) the arm lifts as far as it can, halving the
            // straight lift down to the approach clearance; failing even that
            // it stays just off the plate, from where the next approach (a
            // straight line above the plate) is still safe.
            match controller.move_straight_by(scaled(&n, m.retract_height_mm)).await {
                Ok(()) => motions += 1,
                Err(Fault::Refused(why)) => {
                    let mut up = readings.location;
                    for k in 0..3 {
                        up[k] += n[k] * m.retract_height_mm;
                    }
                    match controller.move_to(up).await {
                        Ok(()) => motions += 1,
                        Err(f @ (Fault::Refused(_) | Fault::Unsafe(_))) => {
                            let again = match f {
                                Fault::Unsafe(w) => w,
                                other => other.to_string(),
                            };
                            let mut lift = 0.5 * m.retract_height_mm;
                            let lifted = loop {
                                if lift < m.approach_clearance_mm {
                                    break None;
                                }
                                match controller.move_straight_by(scaled(&n, lift)).await {
                                    Ok(()) => break Some(lift),
                                    Err(Fault::Refused(_)) => lift *= 0.5,
                                    Err(e) => return Err(e),
                                }
                            };
                            match lifted {
                                Some(lift) => {
                                    motions += 1;
                                    tracing::info!(index, %why, %again, lift, "the full retract was refused; lifted {lift:.1} mm off the plate instead");
                                }
                                None => tracing::warn!(index, %why, %again, "the retract was refused; the arm stays just above the plate"),
                            }
                        }
                        Err(e) => return Err(e),
                    }
                }
                Err(e) => return Err(e),
            }
            TouchOutcome::Touched { readings, resolution_mm, motions }
        }
        Probe::NoContact { travel } => {
            controller.move_straight_by(scaled(&n, travel)).await?;
            TouchOutcome::Failed { reason: format!("no contact within {:.1} mm of travel from {}: is the plate there?", m.max_probe_travel_mm, fmt_loc(&target)) }
        }
        Probe::Stopped { travel } => {
            controller.move_straight_by(scaled(&n, travel + m.retract_height_mm)).await?;
            TouchOutcome::Stopped
        }
    })
}

/// How a probing run ended; `travel` is how far toward the plane from the
/// approach point it left the robot.
enum Probe {
    /// At the off side of the trigger edge, known to `resolution_mm`.
    Edge { resolution_mm: f64 },
    NoContact { travel: f64 },
    Stopped { travel: f64 },
}

/// Appendix 5's `probe`: step toward the plane until the trigger is on, then
/// back off by a tenth of the step until it is off.
async fn thesis_probe<C: Controller>(plan: &Plan, n: &Vector3<f64>, c: &mut C, stop: &dyn StopFlag, motions: &mut u32) -> Result<Probe, Fault> {
    let m = &plan.motion;
    c.set_speed(m.probe_speed).await?;
    // Appendix 5, `probe`: COARSE ALWAYS while stepping toward the plate, FINE
    // ALWAYS for the fine tuning.
    c.set_fine(false).await?;
    let step = m.probe_step_mm;
    let mut travel = 0.0;
    loop {
        if stop.stop_requested() {
            return Ok(Probe::Stopped { travel });
        }
        if travel + step > m.max_probe_travel_mm + 1e-9 {
            return Ok(Probe::NoContact { travel });
        }
        c.move_straight_by(scaled(n, -step)).await?;
        *motions += 1;
        travel += step;
        if c.trigger().await? {
            break;
        }
    }
    c.set_fine(true).await?;
    let back = step * m.retract_factor;
    // The trigger goes off within one probing step of backing off; more than
    // that means the signal is stuck.
    let max_backoffs = (1.0 / m.retract_factor).ceil() as u32 + 2;
    for _ in 0..max_backoffs {
        c.move_straight_by(scaled(n, back)).await?;
        *motions += 1;
        if !c.trigger().await? {
            return Ok(Probe::Edge { resolution_mm: back });
        }
    }
    Err(Fault::Controller(format!("the probe trigger stayed on after backing off {:.2} mm: signal stuck on?", back * f64::from(max_backoffs)).into()))
}

/// A fast approach in steps the over-travel absorbs, then bisection of the
/// trigger edge down to the plan's resolution; the readings are taken on the
/// off side of the final bracket, with no contact force on the arm.
async fn edge_search<C: Controller>(plan: &Plan, n: &Vector3<f64>, c: &mut C, stop: &dyn StopFlag, motions: &mut u32) -> Result<Probe, Fault> {
    let m = &plan.motion;
    let step = m.fast_step_mm;
    let mut travel = 0.0;
    // The fast approach only has to find the trigger: COARSE settling will do.
    // The bisection decides the edge: FINE.
    c.set_fine(false).await?;
    loop {
        if stop.stop_requested() {
            return Ok(Probe::Stopped { travel });
        }
        if travel >= m.max_probe_travel_mm - 1e-9 {
            return Ok(Probe::NoContact { travel });
        }
        let this = step.min(m.max_probe_travel_mm - travel);
        c.move_straight_by(scaled(n, -this)).await?;
        *motions += 1;
        travel += this;
        if c.trigger().await? {
            break;
        }
    }
    // The edge lies in (off, on] measured as travel from the approach point.
    let (mut off, mut on) = (travel - step.min(travel), travel);
    let mut at = travel;
    c.set_speed(m.probe_speed).await?;
    c.set_fine(true).await?;
    while on - off > m.edge_resolution_mm {
        if stop.stop_requested() {
            return Ok(Probe::Stopped { travel: at });
        }
        let mid = 0.5 * (off + on);
        // Moving from `at` to `mid` goes toward the plane only from the off side,
        // and then by less than the bracket: within the over-travel.
        c.move_straight_by(scaled(n, -(mid - at))).await?;
        *motions += 1;
        at = mid;
        if c.trigger().await? {
            on = mid;
        } else {
            off = mid;
        }
    }
    if at != off {
        c.move_straight_by(scaled(n, -(off - at))).await?;
        *motions += 1;
        // Near the edge the probe's repeatability and the arm's servo noise
        // (every motion settles a little differently: ±0.05 mm at the tool for
        // the PUMA) can put a point that read off a moment ago on the other
        // side. Step back by half the resolution until it reads off: the
        // reading is then taken within one small step of where the trigger
        // last read on. Ten such steps cover the usual case; past them the steps
        // grow by a quarter each, so a noisier arm costs a few more motions and
        // a little precision rather than the run. The fast approach read off
        // one fast step back, so a trigger still on beyond that is a stuck
        // signal, not noise.
        let mut back = 0.5 * m.edge_resolution_mm;
        let (mut backed, mut steps) = (0.0, 0u32);
        while c.trigger().await? {
            if backed + back > step + 1e-9 {
                return Err(Fault::Controller(
                    format!("the probe trigger stays on {backed:.3} mm back from where it read off, more than the fast step of {step} mm: the signal is stuck on").into(),
                ));
            }
            c.move_straight_by(scaled(n, back)).await?;
            *motions += 1;
            // The trigger read on one step nearer: that is the bracket now.
            on = off;
            off -= back;
            backed += back;
            steps += 1;
            if steps >= 10 {
                back *= 1.25;
            }
        }
    }
    Ok(Probe::Edge { resolution_mm: on - off })
}

pub fn fmt_loc(l: &[f64; 6]) -> String {
    format!("({:.2}, {:.2}, {:.2}, {:.3}, {:.3}, {:.3})", l[0], l[1], l[2], l[3], l[4], l[5])
}

#[cfg(test)]
mod tests {
    //! The cycle's logic and safety rules against a point-probe fake: a ball
    //! moving in straight lines above a plate at z = PLATE_Z. The physics of a
    //! real arm are the mock's business (tests/it/agent.rs).
    use super::*;
    use crate::agent::plan::Plan;
    use std::sync::atomic::AtomicBool;

    const PLATE_Z: f64 = -450.0;

    struct Fake {
        at: [f64; 6],
        radius: f64,
        plate: bool,
        stuck_on: bool,
        /// Deepest the ball went below the contact height, mm.
        max_deflection: f64,
        /// Largest single straight move toward the plate while in contact or
        /// about to be, mm.
        max_step_down: f64,
        moves: u32,
        servo_noise: Option<(rand_chacha::ChaCha8Rng, f64)>,
        /// Where the last motion settled along z, relative to the command, mm.
        settled: f64,
        /// The edge of the reach once the probe has touched: a motion ending
        /// higher is refused with *Joint limit*, as the PUMA's elbow limit
        /// refuses a retract beside the y plate.
        ceiling_z: f64,
        touched: bool,
    }

    impl Fake {
        fn new() -> Self {
            Fake { at: [0.0; 6], radius: 3.0, plate: true, stuck_on: false, max_deflection: 0.0, max_step_down: 0.0, moves: 0, servo_noise: None, settled: 0.0, ceiling_z: f64::INFINITY, touched: false }
        }
        /// Each motion settles off along z by a normal draw of σ `sigma_mm`,
        /// drawn afresh: the mock's repeatability model (a normal joint offset
        /// per motion) as the tool sees it.
        fn with_servo_noise(seed: u64, sigma_mm: f64) -> Self {
            use rand::SeedableRng;
            Fake { servo_noise: Some((rand_chacha::ChaCha8Rng::seed_from_u64(seed), sigma_mm)), ..Fake::new() }
        }
        fn settle(&mut self) {
            use rand_distr::Distribution;
            if let Some((rng, sigma)) = &mut self.servo_noise {
                self.settled = rand_distr::Normal::new(0.0, *sigma).expect("σ > 0").sample(rng);
            }
        }
        fn deflection(&self) -> f64 {
            if self.plate { PLATE_Z + self.radius - (self.at[2] + self.settled) } else { f64::NEG_INFINITY }
        }
    }

    impl Controller for Fake {
        async fn readings(&mut self) -> Result<Readings, Fault> {
            Ok(Readings { location: self.at, joints_deg: [0.0; 6] })
        }
        async fn trigger(&mut self) -> Result<bool, Fault> {
            Ok(self.stuck_on || self.deflection() >= 0.0)
        }
        async fn move_to(&mut self, location: [f64; 6]) -> Result<(), Fault> {
            if self.touched && location[2] > self.ceiling_z {
                return Err(Fault::Refused("*Joint limit*".into()));
            }
            self.at = location;
            self.settle();
            self.moves += 1;
            self.max_deflection = self.max_deflection.max(self.deflection());
            Ok(())
        }
        async fn move_straight_to(&mut self, location: [f64; 6]) -> Result<(), Fault> {
            self.move_to(location).await
        }
        async fn move_to_point(&mut self, _: &str) -> Result<(), Fault> {
            self.moves += 1;
            Ok(())
        }
        async fn precision_point(&mut self, _: &str) -> Result<[f64; 6], Fault> {
            Ok([0.0; 6])
        }
        async fn move_straight_by(&mut self, d: [f64; 3]) -> Result<(), Fault> {
            if self.touched && self.at[2] + d[2] > self.ceiling_z {
                return Err(Fault::Refused("*Joint limit*".into()));
            }
            if d[2] < 0.0 {
                self.max_step_down = self.max_step_down.max(-d[2]);
            }
            for k in 0..3 {
                self.at[k] += d[k];
            }
            self.settle();
            self.moves += 1;
            self.max_deflection = self.max_deflection.max(self.deflection());
            self.touched |= self.deflection() >= 0.0;
            Ok(())
        }
        async fn set_speed(&mut self, _: f64) -> Result<(), Fault> {
            Ok(())
        }
        async fn delay(&mut self, _: f64) -> Result<(), Fault> {
            Ok(())
        }
        async fn set_fine(&mut self, _: bool) -> Result<(), Fault> {
            Ok(())
        }
        async fn set_tool(&mut self, _: [f64; 3]) -> Result<(), Fault> {
            Ok(())
        }
    }

    struct Anywhere;
    impl Reachability for Anywhere {
        fn check(&self, _: &[f64; 6]) -> Result<(), String> {
            Ok(())
        }
    }

    fn plan(strategy: &str) -> Plan {
        let text = format!(
            r#"
name = "unit"
seed = 3
strategy = "{strategy}"
touches_per_plane = 5
on_failed_touch = "skip"
[[planes]]
name = "z"
normal = [0, 0, 1]
point = [0, 0, {PLATE_Z}]
aligned = true
start = [400, 0, -430, 0, 90, 0]
random = {{ x = [-50, 50], y = [-50, 50], z = [0, 10] }}
"#
        );
        Plan::parse(&text, "unit").unwrap()
    }

    fn run(plan: &Plan, fake: &mut Fake, index: u64) -> Result<TouchOutcome, Fault> {
        let stop = AtomicBool::new(false);
        tokio::runtime::Builder::new_current_thread().build().unwrap().block_on(touch(plan, 0, 0.0, index, 0, fake, &Anywhere, &stop))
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
    #[test]
    fn a_refused_retract_lifts_as_far_as_the_reach_allows() {
        let p = plan("edge-search");
        assert_eq!((p.motion.retract_height_mm, p.motion.approach_clearance_mm), (50.0, 5.0), "the numbers below assume the test plan's");
        let contact = PLATE_Z + 3.0;
        // Lifts tried: 50, 25, 12.5, 6.25 mm; 3.125 is below the clearance.
        for (headroom, lifted) in [(30.0, Some(25.0)), (13.0, Some(12.5)), (6.0, None)] {
            let mut fake = Fake::new();
            fake.ceiling_z = contact + headroom;
            let outcome = run(&p, &mut fake, 0).unwrap();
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
        let mut fake = Fake::new();
        fake.stuck_on = true;
        let err = run(&plan("edge-search"), &mut fake, 0).unwrap_err();
        assert!(err.to_string().contains("stuck on"), "{err}");
        assert_eq!(fake.moves, 1, "only the lift off the plate may have been made");
        assert!(fake.max_step_down == 0.0, "no probing step toward the plate");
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
        let out = tokio::runtime::Builder::new_current_thread().build().unwrap().block_on(touch(&p, 0, 0.0, 0, 0, &mut fake, &Anywhere, &stop)).unwrap();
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
        for strategy in ["thesis", "edge-search"] {
            let p = plan(strategy);
            let mut fake = Fake::new();
            fake.plate = false;
            let TouchOutcome::Failed { reason } = run(&p, &mut fake, 0).unwrap() else { panic!() };
            assert!(reason.contains("no contact"), "{reason}");
            let approach = random_location(&p, &p.planes[0], 0.0, 0, 0);
            assert!((fake.at[2] - approach[2]).abs() < 1e-9, "{strategy}: back at the approach point");
        }
    }

    /// The approach point is lifted out of the clearance when the random z range
    /// would end it too close to the plate.
    #[test]
    fn approach_never_ends_inside_the_clearance() {
        let mut p = plan("thesis");
        p.planes[0].random.z = [-40.0, 0.0];
        for index in 0..200 {
            let loc = random_location(&p, &p.planes[0], 0.0, index, 0);
            assert!(loc[2] - (PLATE_Z + p.probe.ball_radius_mm) >= p.motion.approach_clearance_mm - 1e-9);
        }
    }

    /// Every index has its own stream: a resumed run draws what the original drew.
    #[test]
    fn random_locations_depend_only_on_seed_index_and_attempt() {
        let p = plan("thesis");
        let a = random_location(&p, &p.planes[0], 0.0, 17, 1);
        let b = random_location(&p, &p.planes[0], 0.0, 17, 1);
        assert_eq!(a, b);
        assert_ne!(a, random_location(&p, &p.planes[0], 0.0, 17, 0));
        assert_ne!(a, random_location(&p, &p.planes[0], 0.0, 16, 1));
    }
}
