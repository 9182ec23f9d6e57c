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
}

impl ReadingCheck {
    /// The check with the robot's own TOOL and the real PUMA's margin. Three
    /// re-reads: on a line dropping one byte in 200 about one confirmed reading
    /// in 200 is spoilt (issue's fault campaign: 1 of 180 touches), so four in
    /// a row are a line that spoils everything, or a TOOL that is not the
    /// controller's.
    pub fn new(robot: Robot) -> Self {
        let tool = robot.tool.transform();
        ReadingCheck { robot, tool, margin_mm: 0.12, margin_deg: 0.02, rereads: 3 }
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

/// A controller whose readings are checked ([`ReadingCheck`]) and read again
/// when they disagree with themselves.
pub struct Checked<'a, C> {
    pub inner: &'a mut C,
    /// `None`: no model to check with (a test's fake); readings pass unchecked.
    pub check: Option<ReadingCheck>,
}

impl<C: Controller> Layer for Checked<'_, C> {
    type Behind = C;
    fn behind(&mut self) -> &mut C {
        self.inner
    }

    async fn readings(&mut self) -> Result<Readings, Fault> {
        let Some(check) = &self.check else { return self.inner.readings().await };
        let mut last = String::new();
        for attempt in 0..=check.rereads {
            let r = self.inner.readings().await?;
            match check.disagreement(&r) {
                None => return Ok(r),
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
