//! Simulated time: what each byte and each motion costs on the controller's
//! clock.
//!
//! * A byte costs 10 bit times at the baud rate (start, 8 data, stop bits).
//! * A motion follows a trapezoidal velocity profile: accelerate at `a`, cruise at
//!   `v · SPEED/100`, decelerate — a triangle when the distance is too short to
//!   reach the cruise speed. `MOVE` is coordinated in joint space (the joint with
//!   the longest time sets the profile, all joints share its fraction), `MOVES`
//!   in Cartesian path length (or rotation, if that takes longer). Then the servo
//!   settles: longer for `FINE` than for `COARSE`.
//!
//! The limits are PUMA-like, not a data sheet's: they are chosen so that the
//! thesis's own cycle (Appendix 5 at SPEED 50) takes about the five seconds a
//! touch that §5.5.2 reports for the real PUMA; the `thesis_cycle` test measures it.

use std::time::Duration;

/// The limits of the motion model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionLimits {
    /// Joint speed at SPEED 100, deg/s, per joint.
    pub joint_speed_deg_s: [f64; 6],
    /// Joint acceleration, deg/s², per joint (not scaled by SPEED).
    pub joint_accel_deg_s2: [f64; 6],
    /// Tool speed of a straight line at SPEED 100, mm/s, and its acceleration.
    pub cartesian_speed_mm_s: f64,
    pub cartesian_accel_mm_s2: f64,
    /// Tool rotation speed at SPEED 100, deg/s, and its acceleration.
    pub rotation_speed_deg_s: f64,
    pub rotation_accel_deg_s2: f64,
    /// Settling at the end of a motion, s.
    pub settle_fine_s: f64,
    pub settle_coarse_s: f64,
    /// Planning a motion (one trajectory cycle of VAL II, 28 ms), s.
    pub planning_s: f64,
    /// From the probe's trigger to the arm starting to stop under a reaction
    /// (`DO REACTI`), s: uniform between these. VAL II looks at its inputs
    /// once a trajectory cycle (28 ms), so the stop starts up to one cycle
    /// after the signal came on; where in the cycle the trigger falls is
    /// chance. The arm then decelerates at the motion's own acceleration.
    pub reaction_latency_s: (f64, f64),
    /// `CALIBRATE`, s.
    pub calibrate_s: f64,
}

impl Default for MotionLimits {
    fn default() -> Self {
        MotionLimits {
            joint_speed_deg_s: [150.0, 150.0, 150.0, 300.0, 300.0, 300.0],
            joint_accel_deg_s2: [400.0, 400.0, 400.0, 800.0, 800.0, 800.0],
            cartesian_speed_mm_s: 500.0,
            cartesian_accel_mm_s2: 1000.0,
            rotation_speed_deg_s: 100.0,
            rotation_accel_deg_s2: 250.0,
            settle_fine_s: 0.06,
            settle_coarse_s: 0.02,
            planning_s: 0.028,
            reaction_latency_s: (0.0, 0.028),
            calibrate_s: 12.0,
        }
    }
}

/// A trapezoidal (or triangular) velocity profile over a distance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Profile {
    pub distance: f64,
    pub speed: f64,
    pub accel: f64,
}

impl Profile {
    /// Whether the cruise speed is reached.
    fn trapezoidal(&self) -> bool {
        self.distance >= self.speed * self.speed / self.accel
    }

    /// Time to cover the distance, s.
    pub fn duration(&self) -> f64 {
        if self.distance <= 0.0 {
            0.0
        } else if self.trapezoidal() {
            self.distance / self.speed + self.speed / self.accel
        } else {
            2.0 * (self.distance / self.accel).sqrt()
        }
    }

    /// The fraction of the distance covered at time `t`.
    pub fn fraction_at(&self, t: f64) -> f64 {
        let total = self.duration();
        if total <= 0.0 || t >= total {
            return 1.0;
        }
        let t = t.max(0.0);
        let (a, d) = (self.accel, self.distance);
        let (t_acc, v_peak) = if self.trapezoidal() { (self.speed / a, self.speed) } else { (total / 2.0, a * total / 2.0) };
        let x = if t <= t_acc {
            0.5 * a * t * t
        } else if t <= total - t_acc {
            0.5 * a * t_acc * t_acc + v_peak * (t - t_acc)
        } else {
            let r = total - t;
            d - 0.5 * a * r * r
        };
        (x / d).clamp(0.0, 1.0)
    }

    /// The speed at time `t`, in the profile's distance units a second.
    pub fn speed_at(&self, t: f64) -> f64 {
        let total = self.duration();
        if total <= 0.0 || t <= 0.0 || t >= total {
            return 0.0;
        }
        let a = self.accel;
        let (t_acc, v_peak) = if self.trapezoidal() { (self.speed / a, self.speed) } else { (total / 2.0, a * total / 2.0) };
        if t <= t_acc {
            a * t
        } else if t <= total - t_acc {
            v_peak
        } else {
            a * (total - t)
        }
    }

    /// Where a stop that starts at time `t` ends, as a fraction of the
    /// distance, and how long the stop takes, s: from the speed at `t`,
    /// decelerating at the profile's acceleration (a reaction's stop: v²/2a
    /// further on, v/a later), never past the end.
    pub fn stop_from(&self, t: f64) -> (f64, f64) {
        let total = self.duration();
        if t >= total || self.distance <= 0.0 {
            return (1.0, (total - t).max(0.0));
        }
        let v = self.speed_at(t);
        let braking = v * v / (2.0 * self.accel);
        ((self.fraction_at(t) + braking / self.distance).min(1.0), v / self.accel)
    }

    /// The time at which `fraction` of the distance is covered (bisection on the
    /// monotone `fraction_at`).
    pub fn time_at(&self, fraction: f64) -> f64 {
        let (mut lo, mut hi) = (0.0, self.duration());
        for _ in 0..60 {
            let m = 0.5 * (lo + hi);
            if self.fraction_at(m) < fraction { lo = m } else { hi = m }
        }
        hi
    }

    /// Of several profiles (one per joint), the one taking longest: a coordinated
    /// motion moves every joint on that one's schedule.
    pub fn slowest(profiles: impl IntoIterator<Item = Profile>) -> Profile {
        profiles.into_iter().fold(Profile { distance: 0.0, speed: 1.0, accel: 1.0 }, |a, b| if b.duration() > a.duration() { b } else { a })
    }
}

/// The time `n` bytes take on the line at `baud`.
pub fn bytes_time(n: usize, baud: u32) -> Duration {
    Duration::from_secs_f64(n as f64 * 10.0 / f64::from(baud.max(1)))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Textbook trapezoid: 100 mm at 50 mm/s and 100 mm/s²: 0.5 s up, 1.5 s cruise,
    /// 0.5 s down = 2.5 s; halfway in distance at half the time, by symmetry.
    #[test]
    fn trapezoid() {
        let p = Profile { distance: 100.0, speed: 50.0, accel: 100.0 };
        assert!((p.duration() - 2.5).abs() < 1e-12);
        assert!((p.fraction_at(1.25) - 0.5).abs() < 1e-12);
        assert!((p.fraction_at(0.5) - 12.5 / 100.0).abs() < 1e-12);
        assert!((p.time_at(0.5) - 1.25).abs() < 1e-9);
        // Triangle: 1 mm at 100 mm/s² never reaches 50 mm/s: 2·√(1/100) = 0.2 s.
        let t = Profile { distance: 1.0, speed: 50.0, accel: 100.0 };
        assert!((t.duration() - 0.2).abs() < 1e-12);
        assert!((t.fraction_at(0.1) - 0.5).abs() < 1e-12);
    }

    /// A stop from the cruise: 50 mm/s at 100 mm/s² brakes over
    /// 50²/(2·100) = 12.5 mm in 0.5 s; from the acceleration ramp, at
    /// 0.25 s (25 mm/s, 3.125 mm covered), over 25²/200 = 3.125 mm.
    #[test]
    fn a_stop_brakes_from_the_speed_it_starts_at() {
        let p = Profile { distance: 100.0, speed: 50.0, accel: 100.0 };
        assert!((p.speed_at(1.0) - 50.0).abs() < 1e-12 && (p.speed_at(0.25) - 25.0).abs() < 1e-12);
        let (f, t) = p.stop_from(1.0);
        assert!((f - (p.fraction_at(1.0) + 0.125)).abs() < 1e-12 && (t - 0.5).abs() < 1e-12, "{f} {t}");
        let (f, t) = p.stop_from(0.25);
        assert!((f - 0.0625).abs() < 1e-12 && (t - 0.25).abs() < 1e-12, "{f} {t}");
        // Near the end the stop cannot carry the arm past its target.
        assert!(p.stop_from(2.49).0 >= 1.0 - 1e-12);
    }

    /// 9600 baud, 10 bits a byte: 960 bytes a second.
    #[test]
    fn byte_cost() {
        assert_eq!(bytes_time(960, 9600), Duration::from_secs(1));
    }
}
