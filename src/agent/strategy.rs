//! The probing strategies: how a touch finds the trigger edge from its
//! approach point, and what it does around that (the strategy seam).
//!
//! * [`Thesis`]: Appendix 5 as written — return to the taught start before
//!   every touch, step toward the plane by the probing step until the trigger
//!   is on, back off by a tenth of the step until it is off (§5.4), with the
//!   program's settling delays.
//! * [`EdgeSearch`]: a fast approach in steps the over-travel absorbs, then a
//!   bisection of the trigger edge down to the plan's resolution.
//! * [`Guarded`]: guarded moves that stop on the trigger (VAL II's `REACTI`,
//!   `protocols/val2/spec.md` §3.1), as probing firmware does it (GRBL's
//!   `G38.2`, LinuxCNC's probing, the two-stage probing of Marlin and
//!   Klipper): fast until the trigger, back off, slower until the trigger,
//!   then a last pass away from the plate until the trigger goes off
//!   (`DO REACTI -1001`), slow enough to stop within the plan's reading
//!   error off the edge, where the readings are taken.
//!
//! A strategy only probes: the cycle ([`super::cycle`]) makes the approach,
//! the checks around it and the retract the same for every strategy. Every
//! step toward the plane stays within the plan's steps, which the plan keeps
//! within half the probe's smallest over-travel.

use super::controller::{Controller, Fault, Readings};
use super::plan::{Motion, Reaction};
pub use super::plan::DRIFT_ALLOWANCE;
use nalgebra::Vector3;

/// Shutdown requests, checked between motions.
pub trait StopFlag {
    fn stop_requested(&self) -> bool;
}

impl StopFlag for std::sync::atomic::AtomicBool {
    fn stop_requested(&self) -> bool {
        self.load(std::sync::atomic::Ordering::SeqCst)
    }
}

/// How a probing run ended; `travel` is how far toward the plane from the
/// approach point it left the robot.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Probe {
    /// At the off side of the trigger edge, known to `resolution_mm`.
    Edge { resolution_mm: f64 },
    NoContact { travel: f64 },
    Stopped { travel: f64 },
}

/// A touch in progress along a plane's normal: the controller, the outward
/// normal, the plan's speeds and distances, the stop flag, and the motions
/// commanded for the touch so far.
pub struct Probing<'a, C> {
    pub controller: &'a mut C,
    /// The plane's unit outward normal, base axes.
    pub normal: Vector3<f64>,
    pub motion: &'a Motion,
    pub stop: &'a dyn StopFlag,
    /// Motions counted for the touch (those that bring it to its readings and
    /// away from the plate).
    pub motions: u32,
    /// How far toward the plane from the approach point the plate is expected,
    /// mm (where it was located), when known.
    pub expected_mm: Option<f64>,
    /// How the controller stops a guarded move, and the most the stylus may
    /// be deflected by one: half the probe's smallest over-travel.
    pub reaction: Reaction,
    pub max_deflection_mm: f64,
}

impl<C: Controller> Probing<'_, C> {
    /// A straight move of `mm` along the normal (negative: toward the plane),
    /// not counted as a motion of the touch.
    pub async fn move_along(&mut self, mm: f64) -> Result<(), Fault> {
        self.controller.move_straight_by(scaled(&self.normal, mm)).await
    }

    /// The same, counted.
    pub async fn step(&mut self, mm: f64) -> Result<(), Fault> {
        self.move_along(mm).await?;
        self.motions += 1;
        Ok(())
    }

    /// A guarded move of `mm` along the normal at SPEED `speed`, counted:
    /// refused before it is sent when the stop from that speed could carry
    /// the stylus further past the trigger than half its over-travel
    /// ([`Fault::Unsafe`]: the speeds are the strategy's, so this is a
    /// defect, and the collection stops).
    pub async fn guarded(&mut self, mm: f64, speed: f64) -> Result<(), Fault> {
        let past = self.reaction.overshoot_mm(speed);
        if !(past <= self.max_deflection_mm) {
            return Err(Fault::Unsafe(format!(
                "a guarded move at SPEED {speed} may stop {past:.3} mm past the trigger, more than half the probe's smallest over-travel ({:.3} mm); it was not sent",
                self.max_deflection_mm
            )));
        }
        self.controller.set_speed(speed).await?;
        self.controller.guarded_move_by(scaled(&self.normal, mm)).await?;
        self.motions += 1;
        Ok(())
    }

    /// A guarded move of `mm` away from the plane at SPEED `speed`, stopping
    /// when the trigger goes off, counted. It moves the stylus off the plate,
    /// so no speed of it can deflect the stylus further.
    pub async fn guarded_release(&mut self, mm: f64, speed: f64) -> Result<(), Fault> {
        self.controller.set_speed(speed).await?;
        self.controller.guarded_release_by(scaled(&self.normal, mm)).await?;
        self.motions += 1;
        Ok(())
    }
}

/// `n` scaled to `s` mm, as a displacement.
pub fn scaled(n: &Vector3<f64>, s: f64) -> [f64; 3] {
    [n.x * s, n.y * s, n.z * s]
}

/// How a touch is probed. Only [`probe`](ProbingStrategy::probe) is needed;
/// the other phases are the thesis's additions around it and do nothing by
/// default.
#[allow(async_fn_in_trait)]
pub trait ProbingStrategy {
    /// Before the approach to the touch's location, with the trigger off and
    /// the arm above the plate; `start` is the plane's taught start above the
    /// plate as the arm perceives it.
    async fn before_approach<C: Controller>(&self, _p: &mut Probing<'_, C>, _start: [f64; 6]) -> Result<(), Fault> {
        Ok(())
    }

    /// At the approach point, before the trigger is checked and probing starts.
    async fn after_approach<C: Controller>(&self, _p: &mut Probing<'_, C>) -> Result<(), Fault> {
        Ok(())
    }

    /// From the approach point toward the plane until the trigger edge is
    /// bracketed, the probe left on its off side; or no contact within the
    /// plan's travel; or a stop.
    async fn probe<C: Controller>(&self, p: &mut Probing<'_, C>) -> Result<Probe, Fault>;

    /// The readings at the edge.
    async fn read<C: Controller>(&self, p: &mut Probing<'_, C>) -> Result<Readings, Fault> {
        p.controller.readings().await
    }

    /// How far the arm lifts off the plate along the normal after the
    /// readings, mm: the plan's retract height (Appendix 5's `DEPART`), unless
    /// the strategy says less.
    fn retract_mm(&self, m: &Motion) -> f64 {
        m.retract_height_mm
    }
}

/// Appendix 5's cycle.
#[derive(Debug, Clone, Copy, Default)]
pub struct Thesis;

impl ProbingStrategy for Thesis {
    /// Appendix 5, `main`: `MOVE #start` before every touch (the start as
    /// taught, above the plate as the arm perceives it).
    async fn before_approach<C: Controller>(&self, p: &mut Probing<'_, C>, start: [f64; 6]) -> Result<(), Fault> {
        p.controller.move_straight_to(start).await?;
        p.motions += 1;
        Ok(())
    }

    /// Appendix 5: `random` ends with `DELAY 0.5` and `probe` starts with one.
    async fn after_approach<C: Controller>(&self, p: &mut Probing<'_, C>) -> Result<(), Fault> {
        p.controller.delay(p.motion.settle_delay_s).await?;
        p.controller.delay(p.motion.settle_delay_s).await
    }

    /// Appendix 5's `probe`: step toward the plane until the trigger is on,
    /// then back off by a tenth of the step until it is off.
    async fn probe<C: Controller>(&self, p: &mut Probing<'_, C>) -> Result<Probe, Fault> {
        let m = p.motion;
        p.controller.set_speed(m.probe_speed).await?;
        // Appendix 5, `probe`: COARSE ALWAYS while stepping toward the plate,
        // FINE ALWAYS for the fine tuning.
        p.controller.set_fine(false).await?;
        let step = m.probe_step_mm;
        let mut travel = 0.0;
        loop {
            if p.stop.stop_requested() {
                return Ok(Probe::Stopped { travel });
            }
            if travel + step > m.max_probe_travel_mm + 1e-9 {
                return Ok(Probe::NoContact { travel });
            }
            p.step(-step).await?;
            travel += step;
            if p.controller.trigger().await? {
                break;
            }
        }
        p.controller.set_fine(true).await?;
        let back = step * m.retract_factor;
        // The trigger goes off within one probing step of backing off; more
        // than that means the signal is stuck.
        let max_backoffs = (1.0 / m.retract_factor).ceil() as u32 + 2;
        for _ in 0..max_backoffs {
            p.step(back).await?;
            if !p.controller.trigger().await? {
                return Ok(Probe::Edge { resolution_mm: back });
            }
        }
        Err(Fault::Controller(format!("the probe trigger stayed on after backing off {:.2} mm: signal stuck on?", back * f64::from(max_backoffs)).into()))
    }

    /// Appendix 5: `DELAY 0.2` before `record.loc`, which waits 0.5 s before
    /// each of its two `HERE` commands and after them.
    async fn read<C: Controller>(&self, p: &mut Probing<'_, C>) -> Result<Readings, Fault> {
        let settle = p.motion.settle_delay_s;
        p.controller.delay(0.4 * settle).await?;
        p.controller.delay(settle).await?;
        let readings = p.controller.readings().await?;
        p.controller.delay(settle).await?;
        p.controller.delay(settle).await?;
        Ok(readings)
    }
}

/// How far beyond where the plate was located a touch may meet it, mm: the
/// arm's errors tilt the plate as it perceives it (Table 5.3), by a
/// millimetre or so across the random ranges. The guarded strategy's first
/// pass goes that far past the located plate, and on in fast steps.
pub const EXPECTED_SCATTER_MM: f64 = 1.0;

/// A fast approach in steps the over-travel absorbs, then bisection of the
/// trigger edge down to the plan's resolution; the readings are taken on the
/// off side of the final bracket, with no contact force on the arm.
#[derive(Debug, Clone, Copy, Default)]
pub struct EdgeSearch;

impl ProbingStrategy for EdgeSearch {
    async fn probe<C: Controller>(&self, p: &mut Probing<'_, C>) -> Result<Probe, Fault> {
        let m = p.motion;
        let step = m.fast_step_mm;
        let mut travel = 0.0;
        // The fast approach only has to find the trigger: COARSE settling will
        // do. The bisection decides the edge: FINE.
        p.controller.set_fine(false).await?;
        loop {
            if p.stop.stop_requested() {
                return Ok(Probe::Stopped { travel });
            }
            if travel >= m.max_probe_travel_mm - 1e-9 {
                return Ok(Probe::NoContact { travel });
            }
            let this = step.min(m.max_probe_travel_mm - travel);
            p.step(-this).await?;
            travel += this;
            if p.controller.trigger().await? {
                break;
            }
        }
        // The edge lies in (off, on] measured as travel from the approach point.
        let (mut off, mut on) = (travel - step.min(travel), travel);
        let mut at = travel;
        p.controller.set_speed(m.probe_speed).await?;
        p.controller.set_fine(true).await?;
        while on - off > m.edge_resolution_mm {
            if p.stop.stop_requested() {
                return Ok(Probe::Stopped { travel: at });
            }
            let mid = 0.5 * (off + on);
            // Moving from `at` to `mid` goes toward the plane only from the off
            // side, and then by less than the bracket: within the over-travel.
            p.step(-(mid - at)).await?;
            at = mid;
            if p.controller.trigger().await? {
                on = mid;
            } else {
                off = mid;
            }
        }
        if at != off {
            p.step(-(off - at)).await?;
            // Near the edge the probe's repeatability and the arm's servo noise
            // (every motion settles a little differently: ±0.05 mm at the tool
            // for the PUMA) can put a point that read off a moment ago on the
            // other side. Step back by half the resolution until it reads off:
            // the reading is then taken within one small step of where the
            // trigger last read on. Ten such steps cover the usual case; past
            // them the steps grow by a quarter each, so a noisier arm costs a
            // few more motions and a little precision rather than the run. The
            // fast approach read off one fast step back, so a trigger still on
            // beyond that is a stuck signal, not noise.
            let mut back = 0.5 * m.edge_resolution_mm;
            let (mut backed, mut steps) = (0.0, 0u32);
            while p.controller.trigger().await? {
                if backed + back > step + 1e-9 {
                    return Err(Fault::Controller(
                        format!("the probe trigger stays on {backed:.3} mm back from where it read off, more than the fast step of {step} mm: the signal is stuck on").into(),
                    ));
                }
                p.step(back).await?;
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
}

/// How far a back-off clears the trigger beyond what the last pass can have
/// carried the probe past it, mm: the PUMA 560's ±0.05 mm repeatability
/// (thesis §1), since every motion settles a little differently.
pub const BACKOFF_MARGIN_MM: f64 = 0.05;

/// What a guarded pass costs beyond its travel, s, and a back-off between two
/// passes beyond its motion, measured on the simulated controller
/// (`STRATEGIES_TRACE=1 cargo bench --bench strategies`, spec §7.1): a pass
/// is `SPEED`, `DO REACTI`, `DO MOVES` and `DO TYPE SIG` on the 9600-baud
/// line (0.021 + 0.018 + 0.042 + 0.025 s), VAL II's 28 ms of planning and
/// 20 ms of COARSE settling; a back-off its `DO MOVES` and `DO TYPE SIG`
/// (0.041 + 0.024 s), planning and settling. Only the number of passes is
/// chosen with them.
const PASS_S: f64 = 0.154;
const BACKOFF_S: f64 = 0.113;

/// Guarded probing: a guarded move from the approach point toward the plane
/// at the fastest speed whose stop stays within half the probe's over-travel,
/// then, after backing off by the most that pass can have carried the probe
/// past the edge, slower ones over what is left of the bracket, and last a
/// release: from where the pass before stopped, pressed past the edge, away
/// from the plate until the trigger goes off, at the fastest speed that stops
/// within `reaction.reading_error_mm` of the edge. The readings are taken
/// where it stopped, off the trigger edge by at most that: the edge is where
/// the true ball leaves the plate, wherever the servo's noise had put the
/// arm. (With one pass only, it is read pressed, where that pass stopped.)
#[derive(Debug, Clone, Copy, Default)]
pub struct Guarded;

impl Guarded {
    /// The speeds of the passes, percent, fastest first: of one to five passes
    /// at speeds in geometric steps from the fastest safe one (or the plan's
    /// `speed`, if slower) down to the slowest precise one, the number that
    /// takes least time for a plate `first_mm` from the approach point.
    pub fn pass_speeds(r: &Reaction, first_mm: f64, max_deflection_mm: f64, cap: f64) -> Vec<f64> {
        let last = r.fastest_within(DRIFT_ALLOWANCE * r.reading_error_mm);
        // A later pass may, with a trigger that failed, run out its bracket:
        // the bracket's margin past the first pass's stop, within the limit too.
        let first = r.fastest_within(max_deflection_mm - BACKOFF_MARGIN_MM).min(cap);
        if first <= last {
            return vec![last];
        }
        // The expected time: a pass stops at the edge, which after a back-off
        // lies the margin and on average half the last pass's latency spread
        // ahead; the back-off, a short move, is over in 2·√(d/a).
        // The last pass of several is a release from where the one before
        // stopped, pressed past the edge by its braking and on average half
        // its latency's travel: no back-off.
        let time = |speeds: &[f64]| -> f64 {
            let mut t = first_mm / r.speed_mm_s(speeds[0]) + PASS_S;
            for (k, w) in speeds.windows(2).enumerate() {
                let v = r.speed_mm_s(w[0]);
                if k + 2 == speeds.len() {
                    let pressed = 0.5 * v * r.latency_s + v * v / (2.0 * r.decel_mm_s2);
                    t += pressed / r.speed_mm_s(w[1]) + PASS_S;
                    continue;
                }
                let ahead = BACKOFF_MARGIN_MM + 0.5 * v * r.latency_s;
                let back = r.overshoot_mm(w[0]) + BACKOFF_MARGIN_MM;
                t += ahead / r.speed_mm_s(w[1]) + PASS_S + BACKOFF_S + 2.0 * (back / r.decel_mm_s2).sqrt();
            }
            t
        };
        (1..=5usize)
            .map(|n| {
                if n == 1 {
                    return vec![last];
                }
                let ratio = (last / first).powf(1.0 / (n - 1) as f64);
                let mut v: Vec<f64> = (0..n).map(|k| ((first * ratio.powi(k as i32)) * 100.0).floor() / 100.0).collect();
                v[n - 1] = last;
                v.dedup();
                v
            })
            .filter(|v| v.windows(2).all(|w| w[0] > w[1]) && v.iter().all(|s| *s > 0.0))
            .min_by(|a, b| time(a).total_cmp(&time(b)))
            .unwrap_or_else(|| vec![last])
    }

    /// How far the first pass expects the plate from the approach point, mm.
    fn first_mm<C>(p: &Probing<'_, C>) -> f64 {
        p.expected_mm.unwrap_or(p.motion.approach_clearance_mm).max(0.0)
    }
}

/// The mean of readings taken a few hundredths of a millimetre apart: joints
/// and X Y Z as they are, O A T about the first so that a value printed
/// either side of ±180° averages near it, not at 0.
fn mean_readings(all: &[Readings]) -> Readings {
    let first = all[0];
    let n = all.len() as f64;
    let wrap = |d: f64| d - 360.0 * (d / 360.0).round();
    let mut out = first;
    for i in 0..6 {
        out.joints_deg[i] = all.iter().map(|r| r.joints_deg[i]).sum::<f64>() / n;
        out.location[i] = if i < 3 {
            all.iter().map(|r| r.location[i]).sum::<f64>() / n
        } else {
            first.location[i] + all.iter().map(|r| wrap(r.location[i] - first.location[i])).sum::<f64>() / n
        };
    }
    out
}

impl ProbingStrategy for Guarded {
    /// The readings where the probe stopped on the edge, and, with
    /// `reaction.readings` above 1, at further stops on it: each a step away
    /// that settles afresh, then a guarded pass at the last pass's speed
    /// toward the plate until the trigger comes on, stopping within the
    /// reading error past the edge with its own servo deviation, which the
    /// reading carries whole (the true ball is at the edge, the encoders are
    /// off it by the deviation). Their mean carries 1/√n of it. The first
    /// reading is released, the others pressed: on either side of the edge,
    /// so two also cancel most of the stops' overshoot. Each is a confirmed
    /// `WHERE` print; the touch records their mean, to 0.001° / n.
    async fn read<C: Controller>(&self, p: &mut Probing<'_, C>) -> Result<Readings, Fault> {
        let first = p.controller.readings().await?;
        let n = p.reaction.readings.max(1);
        if n == 1 {
            return Ok(first);
        }
        let r = p.reaction;
        let speeds = Guarded::pass_speeds(&r, Guarded::first_mm(p), p.max_deflection_mm, p.motion.speed);
        let speed = speeds[speeds.len() - 1];
        // One pass only reads pressed, where it stopped; otherwise the last
        // pass released the probe.
        let mut pressed = speeds.len() == 1;
        let mut all = vec![first];
        for _ in 1..n {
            if p.stop.stop_requested() {
                break;
            }
            // A stop part-way along a motion keeps most of the deviation the
            // arm had when it started (sim::world: it turns from the old
            // draw to the new one along the motion), so a pass straight back
            // across the edge would read nearly the same deviation again. A
            // step away that runs to its end settles afresh: off the plate
            // by a margin, two from a pressed stop, and by more margins while
            // the trigger is still on.
            let mut back = if pressed { 2.0 * BACKOFF_MARGIN_MM } else { BACKOFF_MARGIN_MM };
            p.step(back).await?;
            while p.controller.trigger().await? {
                if back > 6.0 * BACKOFF_MARGIN_MM {
                    return Err(Fault::Controller(format!("the probe trigger stays on {back:.3} mm back from a stop on the plate's edge: the signal is stuck on").into()));
                }
                p.step(BACKOFF_MARGIN_MM).await?;
                back += BACKOFF_MARGIN_MM;
            }
            // Then a guarded pass at the last pass's speed until the trigger
            // comes on: the edge is the step back ahead, moved by the
            // servo's noise; a pass that meets nothing goes on by two
            // margins, a few times.
            let mut touched = false;
            let mut moved = 0.0;
            for extra in 0..4 {
                let go = if extra == 0 { back + BACKOFF_MARGIN_MM } else { 2.0 * BACKOFF_MARGIN_MM };
                p.guarded(-go, speed).await?;
                moved += go;
                if p.controller.trigger().await? {
                    touched = true;
                    break;
                }
            }
            if !touched {
                return Err(Fault::Controller(format!("a guarded pass of {moved:.3} mm toward the plate from {back:.3} mm off its edge did not meet it").into()));
            }
            pressed = true;
            all.push(p.controller.readings().await?);
        }
        Ok(mean_readings(&all))
    }

    /// Only to the approach clearance: the next touch's approach is a straight
    /// line from there to a point the same clearance above the plate (above
    /// it all the way, the plate being flat), whose joints the reach check
    /// follows from where this retract leaves the arm; leaving the plate is a
    /// straight line up to the search height ([`super::cycle::depart`]). The
    /// readings are taken released, off the edge by at most the reading error
    /// (pressed by at most the one pass's stop when there is only one), so the
    /// probe is well clear.
    fn retract_mm(&self, m: &Motion) -> f64 {
        m.approach_clearance_mm.min(m.retract_height_mm)
    }

    async fn probe<C: Controller>(&self, p: &mut Probing<'_, C>) -> Result<Probe, Fault> {
        let m = p.motion;
        let r = p.reaction;
        let first_mm = Guarded::first_mm(p);
        let speeds = Guarded::pass_speeds(&r, first_mm, p.max_deflection_mm, m.speed);
        // `travel` bounds how far toward the plane from the approach point the
        // arm may be (a guarded stop's place is known only to its bracket):
        // what the retreat of a stop or a failure lifts it by, never less.
        let mut travel: f64 = 0.0;
        for (k, &speed) in speeds.iter().enumerate() {
            let last = k + 1 == speeds.len();
            // Only the last pass's stop is read: the others may settle COARSE.
            p.controller.set_fine(last).await?;
            if last && k > 0 {
                // The last pass releases the probe: from where the pass before
                // stopped, pressed past the edge by at most its stop, away from
                // the plate until the trigger goes off, reading off the plate
                // by at most this pass's stop. No back-off before it, which
                // saves a motion, its check and, at this speed, the back-off's
                // margin.
                let prev = speeds[k - 1];
                let (mut released, mut moved) = (false, 0.0);
                for extra in 0..4 {
                    if p.stop.stop_requested() {
                        return Ok(Probe::Stopped { travel: travel.max(0.0) });
                    }
                    // A release the servo's noise carried short goes on by
                    // the margin, a few times.
                    let go = if extra == 0 { r.overshoot_mm(prev) + BACKOFF_MARGIN_MM } else { 2.0 * BACKOFF_MARGIN_MM };
                    p.guarded_release(go, speed).await?;
                    travel -= go;
                    moved += go;
                    if !p.controller.trigger().await? {
                        released = true;
                        break;
                    }
                }
                if !released {
                    return Err(Fault::Controller(
                        format!("the probe trigger stays on {moved:.3} mm back from where a guarded move stopped on it: the signal is stuck on").into(),
                    ));
                }
                break;
            }
            let limit = if k == 0 {
                // No further than a little past where the plate is expected:
                // the controller plans a motion's whole path, and one running
                // on into the plate near the edge of the reach is refused for
                // a joint limit it would never reach. Further on, in fast
                // steps, if the plate is not there. And on by what the pass
                // needs to stop from its speed: a trigger that comes while
                // the motion is already slowing to its end stops it short of
                // its braking distance, and the back-off, made for a stop from
                // the full speed, would leave the edge that much further ahead
                // of the next, slower pass.
                first_mm + EXPECTED_SCATTER_MM + r.overshoot_mm(speed)
            } else {
                if p.stop.stop_requested() {
                    return Ok(Probe::Stopped { travel });
                }
                // Back off the most the last pass can have carried the probe
                // past the edge, and a margin: the probe is then off, with the
                // edge between the margin and the pass's spread ahead.
                let prev = speeds[k - 1];
                let back = r.overshoot_mm(prev) + BACKOFF_MARGIN_MM;
                // At the last pass's speed: a back-off of a pass's spread is
                // over before it would reach a faster one (the first one's
                // 1.7 mm take 2·√(1.7/1000) s at any speed over 57 mm/s), and
                // two SPEED round trips are saved.
                p.step(back).await?;
                travel -= back;
                let mut cleared = back;
                // Never start a guarded move with the trigger on: the noise
                // of the back-off may leave it on; a few margins more, then
                // it is a stuck signal.
                while p.controller.trigger().await? {
                    if cleared > back + 4.0 * BACKOFF_MARGIN_MM {
                        return Err(Fault::Controller(format!("the probe trigger stays on {cleared:.3} mm back from where a guarded move stopped on it: the signal is stuck on").into()));
                    }
                    p.step(BACKOFF_MARGIN_MM).await?;
                    travel -= BACKOFF_MARGIN_MM;
                    cleared += BACKOFF_MARGIN_MM;
                }
                // The last pass may have ended at its target just past the
                // edge, short of its braking distance: the edge may lie as far
                // as the whole back-off ahead.
                cleared + BACKOFF_MARGIN_MM
            };
            if p.stop.stop_requested() {
                return Ok(Probe::Stopped { travel: travel.max(0.0) });
            }
            // A pass after the first that meets nothing was cut short by the
            // noise at its ends: it goes on by its margin, a few times, within
            // the pass's safe travel.
            // The first pass goes the plan's travel (no further past the plate
            // than half the over-travel), and meeting nothing there the touch
            // fails.
            let mut reached = false;
            for extra in 0.. {
                let go = match (k, extra) {
                    (_, 0) => limit,
                    (0, _) => m.fast_step_mm,
                    _ if extra < 4 => 2.0 * BACKOFF_MARGIN_MM,
                    _ => break,
                };
                let go = if k == 0 { go.min(m.max_probe_travel_mm - travel) } else { go };
                if go <= 1e-9 {
                    break;
                }
                p.guarded(-go, speed).await?;
                travel += go;
                if p.controller.trigger().await? {
                    reached = true;
                    break;
                }
                if p.stop.stop_requested() {
                    return Ok(Probe::Stopped { travel: travel.max(0.0) });
                }
            }
            if !reached {
                return Ok(Probe::NoContact { travel: travel.max(0.0) });
            }
        }
        // The readings lie past the edge by what the last pass's stop carried
        // it, at most (the width the edge is known to).
        let last = speeds[speeds.len() - 1];
        Ok(Probe::Edge { resolution_mm: r.overshoot_mm(last) })
    }
}
