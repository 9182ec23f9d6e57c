//! The probing strategies: how a touch finds the trigger edge from its
//! approach point, and what it does around that (the strategy seam).
//!
//! * [`Thesis`]: Appendix 5 as written — return to the taught start before
//!   every touch, step toward the plane by the probing step until the trigger
//!   is on, back off by a tenth of the step until it is off (§5.4), with the
//!   program's settling delays.
//! * [`EdgeSearch`]: a fast approach in steps the over-travel absorbs, then a
//!   bisection of the trigger edge down to the plan's resolution.
//!
//! A strategy only probes: the cycle ([`super::cycle`]) makes the approach,
//! the checks around it and the retract the same for every strategy. Every
//! step toward the plane stays within the plan's steps, which the plan keeps
//! within half the probe's smallest over-travel.

use super::controller::{Controller, Fault, Readings};
use super::plan::Motion;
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
