//! The redundancy of a `WHERE` reply, checked before a reading is used: the
//! controller prints the location (X Y Z O A T) and the joints, and computes
//! the first from the second with its own nominal model and TOOL
//! (`/work/shared/reference/val2.md`; the mock does the same). The dialect has
//! no checksum, so two replies that lost the same digit agree with each other
//! (the link's consensus, `link::val2::client`), but not with the forward
//! kinematics (thesis Eq. 4.1–4.4) of their joints: a lost digit in a joint
//! moves the tool point by millimetres, one in the location by as much.
//!
//! A reading whose joints do not reproduce its location to the print
//! resolution, plus the model's margin, is read again; after
//! [`ReadingCheck::rereads`] more disagreeing readings the layer gives up with
//! [`Fault::Unreadable`], which fails the touch (it is never recorded) and
//! stops anything else (no motion is checked with joints that may be wrong).

use super::controller::{Controller, Fault, Layer, Readings};
use crate::kinematics::val2::Location;
use crate::kinematics::{Pose, Robot};

/// VAL II's print resolution (reference page): joints 0.001°, Cartesian values
/// 0.01 mm, the angles of a transformation 0.001°. A printed value is within
/// half of it of the controller's own.
pub const JOINT_PRINT_DEG: f64 = 0.001;
pub const CARTESIAN_PRINT_MM: f64 = 0.01;
pub const ANGLE_PRINT_DEG: f64 = 0.001;

/// The check of readings against the controller's model.
#[derive(Debug, Clone)]
pub struct ReadingCheck {
    /// The nominal arm; only its flange is used, the TOOL is [`Self::tool`].
    pub robot: Robot,
    /// The controller's TOOL transformation.
    pub tool: Pose,
    /// What the controller's model may differ from ours by, beyond the print
    /// resolution, mm and degrees. A real PUMA's listing is reproduced by the
    /// nominal model to at most 0.107 mm and 0.014° over its six pairs once its
    /// TOOL is known (`tests/it/val2_convention.rs`: `APPENDIX5_MAX_MM`,
    /// `APPENDIX5_MAX_DEG`, 0.12 mm and 0.02°); the mock computes with the
    /// nominal model itself.
    pub margin_mm: f64,
    pub margin_deg: f64,
    /// Readings taken again after one that disagrees, before giving up.
    pub rereads: u32,
    /// Whether a reading may be taken once ([`Checked`]); off: confirmed.
    pub single_readings: bool,
}

impl ReadingCheck {
    /// The check with the robot's own TOOL and the real PUMA's margin. Three
    /// re-reads: on a line dropping one byte in 200 about one confirmed reading
    /// in 200 is spoilt (issue's fault campaign: 1 of 180 touches), so four in
    /// a row are a line that spoils everything, or a TOOL that is not the
    /// controller's.
    pub fn new(robot: Robot) -> Self {
        let tool = robot.tool.transform();
        ReadingCheck { robot, tool, margin_mm: 0.12, margin_deg: 0.02, rereads: 3, single_readings: false }
    }

    /// The same with the controller's TOOL as it reports it (X Y Z O A T).
    pub fn with_tool(self, tool: [f64; 6]) -> Self {
        ReadingCheck { tool: Location::from_values(tool).to_pose(), ..self }
    }

    /// The tool pose the controller computes for joints `q_deg`.
    fn pose(&self, q_deg: &[f64; 6]) -> Pose {
        self.robot.flange(&q_deg.map(f64::to_radians)) * self.tool
    }

    /// How far a clean reading at `q_deg` can be from its location, mm and
    /// degrees: each joint rounded by half a print unit moves the tool point by
    /// what that rotation moves it (taken from the model at `q_deg` itself, so
    /// the lever is the real one), the printed X Y Z add half a unit each
    /// (√3 of them together), and the orientation is off by at most the sum of
    /// the six joints' and the three printed angles' half units; then the
    /// model's margin.
    pub fn tolerance(&self, q_deg: &[f64; 6]) -> (f64, f64) {
        let p0 = self.pose(q_deg).translation.vector;
        let half = 0.5 * JOINT_PRINT_DEG;
        let joints_mm: f64 = (0..6)
            .map(|i| {
                let mut q = *q_deg;
                q[i] += half;
                (self.pose(&q).translation.vector - p0).norm()
            })
            .sum();
        let mm = joints_mm + 3f64.sqrt() * 0.5 * CARTESIAN_PRINT_MM + self.margin_mm;
        let deg = 6.0 * half + 3.0 * 0.5 * ANGLE_PRINT_DEG + self.margin_deg;
        (mm, deg)
    }

    /// The largest change of a reading's tool point a corruption can make and
    /// still pass the check at `q_deg`, mm: a spoilt location passes while it
    /// stays within the tolerance of the joints' forward kinematics, spoilt
    /// joints while their forward kinematics stay within it of the location,
    /// which is itself within half a print unit a coordinate of the true point
    /// (so the point moves by at most the tolerance and that rounding).
    pub fn largest_passing_mm(&self, q_deg: &[f64; 6]) -> f64 {
        self.tolerance(q_deg).0 + 3f64.sqrt() * 0.5 * CARTESIAN_PRINT_MM
    }

    /// The distance (mm) and rotation angle (degrees) between the location a
    /// reading shows and the forward kinematics of its joints.
    pub fn gap(&self, r: &Readings) -> (f64, f64) {
        let fk = self.pose(&r.joints_deg);
        let shown = Location::from_values(r.location).to_pose();
        ((fk.translation.vector - shown.translation.vector).norm(), fk.rotation.angle_to(&shown.rotation).to_degrees())
    }

    /// `Some(why)` when the reading's joints do not reproduce its location.
    pub fn disagreement(&self, r: &Readings) -> Option<String> {
        if r.location.iter().chain(&r.joints_deg).any(|v| !v.is_finite()) {
            return Some(format!("the reading {r:?} has a value that is not a number"));
        }
        let (mm, deg) = self.gap(r);
        let (tol_mm, tol_deg) = self.tolerance(&r.joints_deg);
        (mm > tol_mm || deg > tol_deg).then(|| {
            format!(
                "WHERE showed {} and joints {:?}, whose forward kinematics with the controller's model and TOOL lie {mm:.3} mm and {deg:.3}° from it (a clean reading agrees to {tol_mm:.3} mm and {tol_deg:.3}°)",
                Location::from_values(r.location),
                r.joints_deg
            )
        })
    }
}

/// How many confirmed readings must agree with the host's model to the print
/// resolution alone (no margin) before single readings are taken: the
/// session's first readings (backing away, locating the plates, the
/// pre-flight) are confirmed ones, so a controller whose model differs from
/// the host's (the real PUMA's listing: up to 0.107 mm) shows it before any
/// touch is read once.
pub const MODEL_AGREEMENTS_FOR_SINGLE: u32 = 3;

/// A controller whose readings are checked ([`ReadingCheck`]) and read again
/// when they disagree with themselves.
///
/// **One reading where the check passes it** (only with
/// [`ReadingCheck::single_readings`]). While the controller's
/// model is the host's to the print resolution (every confirmed reading of
/// the session so far agreed with the host's forward kinematics with no
/// margin, [`MODEL_AGREEMENTS_FOR_SINGLE`] of them at least), a reading is
/// taken once ([`Controller::reading_once`]: offered only on a line that met
/// no fault since the last such reading, with its print format whole) and
/// kept when its location is the forward kinematics of its joints to the
/// print resolution. A spoilt digit moves one side and not the other: a
/// dropped one changes a value's decimals (the parser refuses it) or its
/// magnitude (the check sees it); a substituted one is caught unless it is a
/// last digit close to the true one: 255 of 2736 one-digit substitutions at
/// five postures pass (`tests` below), moving the tool point by at most
/// [`ReadingCheck::largest_passing_mm`] (up to 0.044 mm; the largest seen
/// 0.040 mm). On a quiet line such a substitution needs the line's first
/// fault in a whole cycle to fall on one of the twelve last digits
/// (measured: 1 kept of 1300 single readings at one garbled byte in 1000, an
/// O of 0.003° for 0.000 at A = 90°, `every_spoilt_single_reading_is_caught_…`
/// in `tests/it/agent.rs`), which is why it is not the default: the touch log
/// must never hold a reading the controller did not print. Anything else
/// (the model differs, the line faulted, the single reading fails) is read
/// confirmed, as before.
pub struct Checked<'a, C> {
    pub inner: &'a mut C,
    /// `None`: no model to check with (a test's fake); readings pass unchecked.
    pub check: Option<ReadingCheck>,
    /// Confirmed readings that agreed with the model with no margin; `None`
    /// once one did not (single readings are then never taken).
    agreements: Option<u32>,
    /// Readings taken once and kept, and taken once and refused by the check.
    pub single: u64,
    pub single_refused: u64,
}

impl<'a, C> Checked<'a, C> {
    pub fn new(inner: &'a mut C, check: Option<ReadingCheck>) -> Self {
        Checked { inner, check, agreements: Some(0), single: 0, single_refused: 0 }
    }
}

impl<C: Controller> Layer for Checked<'_, C> {
    type Behind = C;
    fn behind(&mut self) -> &mut C {
        self.inner
    }

    async fn readings(&mut self) -> Result<Readings, Fault> {
        let Some(check) = &self.check else { return self.inner.readings().await };
        let strict = ReadingCheck { margin_mm: 0.0, margin_deg: 0.0, ..check.clone() };
        if check.single_readings
            && self.agreements.is_some_and(|n| n >= MODEL_AGREEMENTS_FOR_SINGLE)
            && let Some(r) = self.inner.reading_once().await?
        {
            match strict.disagreement(&r) {
                None => {
                    self.single += 1;
                    self.inner.vouch(&r);
                    return Ok(r);
                }
                Some(why) => {
                    self.single_refused += 1;
                    tracing::warn!(%why, "a single WHERE reading disagrees with itself; reading it confirmed");
                }
            }
        }
        let mut last = String::new();
        for attempt in 0..=check.rereads {
            let r = self.inner.readings().await?;
            match check.disagreement(&r) {
                None => {
                    // A confirmed reading is the controller's print: whether
                    // it also agrees with no margin says whether the
                    // controller's model is the host's.
                    self.agreements = match (self.agreements, strict.disagreement(&r)) {
                        (Some(n), None) => Some(n + 1),
                        (Some(_), Some(why)) => {
                            tracing::info!(%why, "the controller's model is not the host's to the print resolution: every reading is confirmed");
                            None
                        }
                        (None, _) => None,
                    };
                    return Ok(r);
                }
                Some(why) => {
                    tracing::warn!(attempt, %why, "a WHERE reading disagrees with itself; reading again");
                    last = why;
                }
            }
        }
        Err(Fault::Unreadable(format!("{} readings in a row disagreed with themselves, the last: {last}", check.rereads + 1)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::presets::puma560_probe;

    /// A reading as the mock prints it: the nominal FK of the joints (printed
    /// to 0.001°), rounded to the print resolution.
    fn printed(q_deg: [f64; 6]) -> Readings {
        let q_deg = q_deg.map(|v| (v * 1000.0).round() / 1000.0);
        let l = Location::from_pose(&puma560_probe().fk(&q_deg.map(f64::to_radians)));
        let r = |v: f64, d: f64| (v * d).round() / d;
        Readings { location: [r(l.x, 100.0), r(l.y, 100.0), r(l.z, 100.0), r(l.o, 1000.0), r(l.a, 1000.0), r(l.t, 1000.0)], joints_deg: q_deg }
    }

    /// The scenarios' park over the z plate and two other postures: a clean
    /// reading passes with no margin at all (the print resolution alone covers
    /// it); the campaign's corruption, J3 = 1.006 for 12.006 (72 mm away), and
    /// a lost digit of X, are caught with the real PUMA's margin.
    #[test]
    fn clean_readings_pass_and_a_lost_digit_is_caught() {
        let mut strict = ReadingCheck::new(puma560_probe());
        strict.margin_mm = 0.0;
        strict.margin_deg = 0.0;
        let check = ReadingCheck::new(puma560_probe());
        for q in [[46.292, -132.125, -16.873, 0.0, -31.002, 136.292], [10.0, -60.0, 12.006, 30.0, 45.0, -20.0], [-44.917, 9.157, 193.956, 47.477, 73.909, 163.184]] {
            let clean = printed(q);
            assert_eq!(strict.disagreement(&clean), None, "{q:?}: {:?}", strict.gap(&clean));
            let mut j = clean;
            j.joints_deg[2] -= 11.0;
            let why = check.disagreement(&j).expect("a lost digit of J3");
            assert!(why.contains("forward kinematics"), "{why}");
            let mut x = clean;
            x.location[0] = (x.location[0] / 10.0).trunc();
            assert!(check.disagreement(&x).is_some(), "{q:?}: a lost digit of X");
        }
        let mut nan = printed([0.0, -90.0, 90.0, 0.0, 0.0, 0.0]);
        nan.joints_deg[1] = f64::NAN;
        assert!(check.disagreement(&nan).is_some());
    }

    /// What a single reading's check lets through: every one-digit
    /// substitution (each digit of each of the twelve printed values, each
    /// other digit in its place: what a garbled byte that still parses does)
    /// of clean readings at postures over the realistic plan's plates and the
    /// scenarios' park. The ones the check with no margin (the model the
    /// controller's) passes move the tool point by at most
    /// [`ReadingCheck::largest_passing_mm`]; everything that moves it more, or
    /// turns it by more than the angle tolerance, is caught. The figures are
    /// printed: the largest passing change of the tool point, and of a
    /// value's own digits.
    #[test]
    fn a_substituted_digit_passes_the_check_only_within_its_tolerance() {
        let mut strict = ReadingCheck::new(puma560_probe());
        strict.margin_mm = 0.0;
        strict.margin_deg = 0.0;
        let postures = [
            [46.292, -132.125, -16.873, 0.0, -31.002, 136.292],
            [10.0, -60.0, 12.006, 30.0, 45.0, -20.0],
            [-44.917, 9.157, 193.956, 47.477, 73.909, 163.184],
            [20.5, -40.25, 150.125, -10.5, 60.75, 5.0],
            [-15.0, -20.0, 170.0, 80.0, -30.0, 100.0],
        ];
        let (mut worst_mm, mut worst_bound, mut caught, mut passed) = (0.0f64, 0.0f64, 0u32, 0u32);
        for q in postures {
            let clean = printed(q);
            assert_eq!(strict.disagreement(&clean), None);
            let bound = strict.largest_passing_mm(&clean.joints_deg);
            worst_bound = worst_bound.max(bound);
            let p0 = strict.pose(&clean.joints_deg).translation.vector;
            for k in 0..12 {
                let (v, places) = if k < 3 { (clean.location[k], 2) } else if k < 6 { (clean.location[k], 3) } else { (clean.joints_deg[k - 6], 3) };
                let text = format!("{v:.places$}");
                for (i, c) in text.char_indices().filter(|(_, c)| c.is_ascii_digit()) {
                    for d in (b'0'..=b'9').map(char::from).filter(|d| *d != c) {
                        let mut spoilt_text = text.clone();
                        spoilt_text.replace_range(i..i + 1, &d.to_string());
                        let spoilt_value: f64 = spoilt_text.parse().unwrap();
                        let mut r = clean;
                        if k < 6 { r.location[k] = spoilt_value } else { r.joints_deg[k - 6] = spoilt_value }
                        if strict.disagreement(&r).is_some() {
                            caught += 1;
                            continue;
                        }
                        passed += 1;
                        // Only a value's last printed digit can pass: one
                        // place up is 0.1 mm of X Y Z, 0.01° of a joint or
                        // an angle, beyond the tolerance (0.0045° for the
                        // rotation; a wrist joint's 0.01° turns the tool
                        // that much even where it hardly moves the point).
                        assert_eq!(i, text.len() - 1, "{q:?}: value {k} `{text}` → `{spoilt_text}` passes with a digit other than the last spoilt");
                        // How far the tool point the touch records moves: the
                        // location's, or the joints' forward kinematics.
                        let moved = if k < 3 {
                            (spoilt_value - v).abs()
                        } else if k < 6 {
                            0.0
                        } else {
                            (strict.pose(&r.joints_deg).translation.vector - p0).norm()
                        };
                        assert!(moved <= bound + 1e-9, "{q:?}: value {k} `{text}` → `{spoilt_text}` moves the point {moved:.4} mm and passes (bound {bound:.4})");
                        worst_mm = worst_mm.max(moved);
                    }
                }
            }
        }
        println!("one-digit substitutions: {caught} caught, {passed} passed; the largest passing moves the tool point {worst_mm:.4} mm (bound {worst_bound:.4} mm)");
        // Measured: 2481 caught, 255 passed (9 %: last digits near the true
        // one), the largest passing moving the point 0.040 mm (bound 0.044).
        assert!(passed * 5 < caught, "the check catches most: {passed} passed of {}", passed + caught);
        // The check is what keeps a single reading: a bound larger than this
        // would pass errors beyond any reading budget worth the name.
        assert!(worst_bound < 0.05, "{worst_bound}");
    }

    /// The tolerance's joint part is the FK's displacement under half a print
    /// unit, which for a small rotation is the Jacobian's: checked against the
    /// analytic Jacobian's position rows (|J_v,i| · δ).
    #[test]
    fn the_rounding_bound_matches_the_jacobian() {
        let mut check = ReadingCheck::new(puma560_probe());
        check.margin_mm = 0.0;
        let q = [10.0, -60.0, 12.006, 30.0, 45.0, -20.0];
        let (mm, _) = check.tolerance(&q);
        let j = puma560_probe().jacobian(&q.map(f64::to_radians));
        let delta = (0.5 * JOINT_PRINT_DEG).to_radians();
        let by_jacobian: f64 = (0..6).map(|i| (j[(0, i)].powi(2) + j[(1, i)].powi(2) + j[(2, i)].powi(2)).sqrt() * delta).sum::<f64>() + 3f64.sqrt() * 0.005;
        assert!((mm - by_jacobian).abs() < 1e-6, "{mm} vs {by_jacobian}");
    }
}
