//! A point-probe fake for the agent's unit tests: a ball moving in straight
//! lines above a plate at z = PLATE_Z. The physics of a real arm are the
//! mock's business (tests/it/agent.rs).

use super::controller::{Controller, Fault, Readings};
use super::plan::Plan;

pub const PLATE_Z: f64 = -450.0;

pub struct Fake {
    pub at: [f64; 6],
    pub radius: f64,
    pub plate: bool,
    pub stuck_on: bool,
    /// Deepest the ball went below the contact height, mm.
    pub max_deflection: f64,
    /// Largest single straight move toward the plate while in contact or
    /// about to be, mm.
    pub max_step_down: f64,
    pub moves: u32,
    servo_noise: Option<(rand_chacha::ChaCha8Rng, f64)>,
    /// Where the last motion settled along z, relative to the command, mm.
    pub settled: f64,
    /// The edge of the reach once the probe has touched: a motion ending
    /// higher is refused with *Joint limit*, as the PUMA's elbow limit
    /// refuses a retract beside the y plate.
    pub ceiling_z: f64,
    /// Above this height, once the probe has touched, arm power fails: a
    /// power loss during the retract after the readings.
    pub power_fails_above_z: f64,
    pub touched: bool,
    /// The SPEED last set, percent.
    pub speed: f64,
    /// Guarded moves made, and the fastest SPEED one was sent at.
    pub guarded_moves: u32,
    pub fastest_guarded: f64,
}

impl Fake {
    pub fn new() -> Self {
        Fake { at: [0.0; 6], radius: 3.0, plate: true, stuck_on: false, max_deflection: 0.0, max_step_down: 0.0, moves: 0, servo_noise: None, settled: 0.0, ceiling_z: f64::INFINITY, power_fails_above_z: f64::INFINITY, touched: false, speed: 100.0, guarded_moves: 0, fastest_guarded: 0.0 }
    }
    /// Each motion settles off along z by a normal draw of σ `sigma_mm`,
    /// drawn afresh: the mock's repeatability model (a normal joint offset
    /// per motion) as the tool sees it.
    pub fn with_servo_noise(seed: u64, sigma_mm: f64) -> Self {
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

    /// `fraction` of the straight move `d`. A guarded move stopped by its
    /// reaction (`fraction` < 1) keeps the servo deviation it met the edge
    /// with, as the mock's does (its stop is where the TRUE ball crossed the
    /// edge, plus the stop's travel: `puma-mock`'s `react`): the trigger
    /// reads as the stop left it. A move that runs to its end settles afresh.
    async fn stop_part_way(&mut self, d: [f64; 3], fraction: f64) -> Result<(), Fault> {
        let held = self.settled;
        let part = d.map(|x| x * fraction);
        self.move_straight_by(part).await?;
        if fraction < 1.0 {
            self.settled = held;
            self.max_deflection = self.max_deflection.max(self.deflection());
            self.touched |= self.deflection() >= 0.0;
        }
        Ok(())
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
        if self.touched && location[2] > self.power_fails_above_z {
            return Err(Fault::PowerOff("*Power failure*".into()));
        }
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
        if self.touched && self.at[2] + d[2] > self.power_fails_above_z {
            return Err(Fault::PowerOff("*Power failure*".into()));
        }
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
    /// A guarded straight move down onto the plate: it stops past the
    /// contact by what the plan's reaction model says the speed carries it
    /// (the latency at its worst, then braking), or at its end.
    async fn guarded_move_by(&mut self, d: [f64; 3]) -> Result<(), Fault> {
        self.guarded_moves += 1;
        self.fastest_guarded = self.fastest_guarded.max(self.speed);
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let r = crate::agent::plan::Reaction::default();
        let past = r.overshoot_mm(self.speed);
        // Along the move, how far until contact (the deflection grows by the
        // move's z component).
        let fraction = if self.plate && d[2] < 0.0 && !self.stuck_on {
            let to_contact = (-self.deflection()).max(0.0) / -d[2];
            if self.deflection() >= 0.0 { 0.0 } else { (to_contact + past / len).min(1.0) }
        } else if self.stuck_on {
            0.0
        } else {
            1.0
        };
        self.stop_part_way(d, fraction).await
    }
    /// A guarded straight move away from the plate: it stops past the
    /// release by what the reaction model says the speed carries it, or at
    /// its end.
    async fn guarded_release_by(&mut self, d: [f64; 3]) -> Result<(), Fault> {
        self.guarded_moves += 1;
        self.fastest_guarded = self.fastest_guarded.max(self.speed);
        let past = crate::agent::plan::Reaction::default().overshoot_mm(self.speed);
        let fraction = if self.plate && d[2] > 0.0 && !self.stuck_on && self.deflection() >= 0.0 {
            ((self.deflection() + past) / d[2]).min(1.0)
        } else if !self.stuck_on && self.deflection() < 0.0 {
            0.0
        } else {
            1.0
        };
        self.stop_part_way(d, fraction).await
    }
    async fn set_speed(&mut self, percent: f64) -> Result<(), Fault> {
        self.speed = percent;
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

pub fn plan(strategy: &str) -> Plan {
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
