//! Inverse kinematics: the closed-form PUMA solution of thesis Appendix 2 (Lee &
//! Ziegler's geometric method, with its ARM / ELBOW / WRIST indicators), the
//! PUMA 560's joint limits, and Newton iterations on the ordinary Jacobian
//! (Appendix 3) for any robot, e.g. a perturbed "true" robot.
//!
//! The closed form reads the geometry from the robot it is given (a1, d1, a2,
//! d2 + d3, a3, d4, d6, the joint offsets and the end of link 6 with the TOOL), so
//! it inverts every robot with the PUMA's structure — twists −90°, 0, 90°, −90°,
//! 90°, no β on links 1–5 and a spherical wrist (a4 = a5 = d5 = 0) — including the
//! base-link preset, whose target is first carried into D-H frame 0 with
//! [`Robot::frame0`]. Anything else is [`IkError::NotPumaGeometry`]; use
//! [`refine`] then.
//!
//! The indicators, as Appendix 2 defines them (and as they come out of the
//! derivation with u = a1 + a2 c2 + a3 c23 + d4 s23, the signed horizontal reach of
//! the wrist centre along x1):
//!
//! * ARM = +1 (RIGHT) when u ≤ 0: positive θ2 raises the wrist (the code's
//!   `−px c1 − py s1 ≥ 0`);
//! * ELBOW = +1 (ABOVE) when ARM · (d4 c3 − a3 s3) ≥ 0;
//! * WRIST = +1 (DOWN) when s · z4 ≥ 0, s the y axis of frame 6 (the flange,
//!   before the TOOL; falling back to n · z4 when s · z4 = 0). In these frames
//!   s · z4 = cos θ6 and n · z4 = sin θ6, so DOWN means θ6 ∈ (−90°, 90°]. The two
//!   wrist solutions are (θ4, θ5, θ6) and (θ4 + 180°, −θ5, θ6 + 180°). (VAL's own
//!   FLIP / NOFLIP is the sign of J5 instead; [`inverse_nearest`] sidesteps the
//!   difference by taking the nearer wrist solution.)
//!
//! READY (0, −90, 90, 0, 0, 0) is RIGHT, ABOVE, DOWN.

use super::robot::{Joints, Robot};
use super::transform::{Pose, pose_error, rot_x, rot_y, rotation_matrix, trans};
use super::val2::normalize_rad;
use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};
use serde::{Deserialize, Serialize};
use std::f64::consts::{FRAC_PI_2, PI, TAU};
use std::fmt;
use std::str::FromStr;

/// ARM = +1 RIGHT, −1 LEFT.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum Arm {
    Right,
    Left,
}

/// ELBOW = +1 ABOVE, −1 BELOW.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum Elbow {
    Above,
    Below,
}

/// WRIST = +1 DOWN, −1 UP.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "UPPERCASE")]
pub enum Wrist {
    Down,
    Up,
}

impl Arm {
    pub fn sign(self) -> f64 {
        if self == Arm::Right { 1.0 } else { -1.0 }
    }
}

impl Elbow {
    pub fn sign(self) -> f64 {
        if self == Elbow::Above { 1.0 } else { -1.0 }
    }
}

impl Wrist {
    pub fn sign(self) -> f64 {
        if self == Wrist::Down { 1.0 } else { -1.0 }
    }
}

/// One of the eight solution branches of the PUMA inverse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Configuration {
    pub arm: Arm,
    pub elbow: Elbow,
    pub wrist: Wrist,
}

impl Configuration {
    pub const fn new(arm: Arm, elbow: Elbow, wrist: Wrist) -> Self {
        Configuration { arm, elbow, wrist }
    }

    /// The configuration of READY: RIGHT, ABOVE, DOWN.
    pub const READY: Configuration = Configuration::new(Arm::Right, Elbow::Above, Wrist::Down);

    pub const ALL: [Configuration; 8] = {
        use Arm::*;
        use Elbow::*;
        use Wrist::*;
        [
            Configuration::new(Right, Above, Down),
            Configuration::new(Right, Above, Up),
            Configuration::new(Right, Below, Down),
            Configuration::new(Right, Below, Up),
            Configuration::new(Left, Above, Down),
            Configuration::new(Left, Above, Up),
            Configuration::new(Left, Below, Down),
            Configuration::new(Left, Below, Up),
        ]
    };
}

impl fmt::Display for Configuration {
    /// `RIGHT,ABOVE,DOWN`: the form `probecal ik --config` reads.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let arm = if self.arm == Arm::Right { "RIGHT" } else { "LEFT" };
        let elbow = if self.elbow == Elbow::Above { "ABOVE" } else { "BELOW" };
        let wrist = if self.wrist == Wrist::Down { "DOWN" } else { "UP" };
        write!(f, "{arm},{elbow},{wrist}")
    }
}

/// A configuration string that does not name one ARM, one ELBOW and one WRIST.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("bad configuration {text:?}: {why} (expected one each of RIGHT|LEFT, ABOVE|BELOW, DOWN|UP, e.g. RIGHT,ABOVE,DOWN)")]
pub struct BadConfiguration {
    pub text: String,
    pub why: String,
}

impl FromStr for Configuration {
    type Err = BadConfiguration;

    /// Reads `RIGHT,ABOVE,DOWN` in any order and case; VAL's RIGHTY/LEFTY too.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = |why: String| BadConfiguration { text: s.to_string(), why };
        let (mut arm, mut elbow, mut wrist) = (None, None, None);
        for word in s.split([',', ' ']).filter(|w| !w.is_empty()) {
            let w = word.to_ascii_uppercase();
            let (slot, dim) = match w.as_str() {
                "RIGHT" | "RIGHTY" => (arm.replace(Arm::Right).map(|_| ()), "ARM"),
                "LEFT" | "LEFTY" => (arm.replace(Arm::Left).map(|_| ()), "ARM"),
                "ABOVE" => (elbow.replace(Elbow::Above).map(|_| ()), "ELBOW"),
                "BELOW" => (elbow.replace(Elbow::Below).map(|_| ()), "ELBOW"),
                "DOWN" => (wrist.replace(Wrist::Down).map(|_| ()), "WRIST"),
                "UP" => (wrist.replace(Wrist::Up).map(|_| ()), "WRIST"),
                _ => return Err(bad(format!("unknown word {word:?}"))),
            };
            if slot.is_some() {
                return Err(bad(format!("{dim} given twice")));
            }
        }
        match (arm, elbow, wrist) {
            (Some(arm), Some(elbow), Some(wrist)) => Ok(Configuration { arm, elbow, wrist }),
            _ => Err(bad("missing one of ARM, ELBOW, WRIST".into())),
        }
    }
}

/// Joint limits in degrees, in VAL's sign convention (READY = (0, −90, 90, 0, 0, 0)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct JointLimits {
    pub min_deg: [f64; 6],
    pub max_deg: [f64; 6],
}

impl JointLimits {
    /// The PUMA 560's joint ranges (J1 ±160, J2 −225…45, J3 −45…225, J4 −110…170,
    /// J5 ±100, J6 ±266), Unimation's specified ranges as robotics toolboxes carry them, in this model's
    /// joint signs.
    pub const PUMA560: JointLimits =
        JointLimits { min_deg: [-160.0, -225.0, -45.0, -110.0, -100.0, -266.0], max_deg: [160.0, 45.0, 225.0, 170.0, 100.0, 266.0] };

    /// No limits: every angle is allowed (the principal values are returned).
    pub const NONE: JointLimits = JointLimits { min_deg: [f64::NEG_INFINITY; 6], max_deg: [f64::INFINITY; 6] };

    /// The first joint outside its range, as an error naming it (joints numbered 1–6).
    pub fn check(&self, q: &Joints) -> Result<(), IkError> {
        for (i, &qi) in q.iter().enumerate() {
            let v = qi.to_degrees();
            if !(v >= self.min_deg[i] && v <= self.max_deg[i]) {
                return Err(IkError::JointLimit { joint: i + 1, value_deg: v, min_deg: self.min_deg[i], max_deg: self.max_deg[i] });
            }
        }
        Ok(())
    }

    /// Picks for every joint the representation (value + k·360°) inside the limits,
    /// preferring the principal value: J2, J3, J4 and J6 have ranges that reach
    /// past ±180°, so a principal value outside the range may have a twin inside.
    fn fit(&self, q: &Joints) -> Result<Joints, IkError> {
        let mut out = *q;
        for (i, v) in out.iter_mut().enumerate() {
            let inside = |x: f64| {
                let d = x.to_degrees();
                d >= self.min_deg[i] && d <= self.max_deg[i]
            };
            if let Some(x) = [*v, *v - TAU, *v + TAU].into_iter().find(|&x| inside(x)) {
                *v = x;
            }
        }
        self.check(&out)?;
        Ok(out)
    }
}

/// Which reach boundary a target lies beyond.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ReachLimit {
    /// Farther from the shoulder than the stretched arm reaches.
    TooFar,
    /// Closer to the shoulder than the folded arm reaches.
    TooNear,
    /// Closer to the joint-1 axis than the shoulder offset d2 (+ d3).
    InsideShoulderOffset,
}

/// Why an inverse has no answer.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    #[error("{}", describe_reach(*.limit, *.distance_mm, *.limit_mm, *.by_mm))]
    OutOfReach {
        limit: ReachLimit,
        /// The distance that is out of range (mm), and the range's bound.
        distance_mm: f64,
        limit_mm: f64,
        /// How far beyond the bound the target is (mm, positive).
        by_mm: f64,
    },
    #[error("joint {joint} would be at {value_deg:.3}°, outside its range {min_deg}° … {max_deg}°")]
    JointLimit { joint: usize, value_deg: f64, min_deg: f64, max_deg: f64 },
    #[error(
        "the wrist is singular (joint 5 at {j5_deg}°): only J4 {sign} J6 = {combined_deg:.3}° is defined; give the current joints (inverse_nearest, `ik --near`) to choose J4"
    )]
    WristSingular {
        j5_deg: f64,
        /// "+" when J5 = 0 (J4 + J6 defined), "−" when J5 = 180° (J4 − J6).
        sign: char,
        combined_deg: f64,
    },
    #[error("the closed-form inverse needs the PUMA's structure, but {0}; use the iterative refine for this robot")]
    NotPumaGeometry(String),
    #[error(
        "the iteration did not converge in {iterations} steps: {position_error_mm:.3e} mm and {orientation_error_rad:.3e} rad left (tolerances {tol_mm:e} mm, {tol_rad:e} rad)"
    )]
    NotConverged { iterations: usize, position_error_mm: f64, orientation_error_rad: f64, tol_mm: f64, tol_rad: f64 },
}

fn describe_reach(limit: ReachLimit, distance: f64, bound: f64, by: f64) -> String {
    match limit {
        ReachLimit::TooFar => format!(
            "out of reach: the wrist centre is {distance:.2} mm from the shoulder in the arm's plane, {by:.2} mm beyond the stretched arm's {bound:.2} mm"
        ),
        ReachLimit::TooNear => {
            format!("out of reach: the wrist centre is {distance:.2} mm from the shoulder in the arm's plane, {by:.2} mm inside the folded arm's {bound:.2} mm")
        }
        ReachLimit::InsideShoulderOffset => {
            format!("out of reach: the wrist centre is {distance:.2} mm from the joint-1 axis, {by:.2} mm inside the shoulder offset of {bound:.2} mm")
        }
    }
}

/// Tolerances of the structural check: the nominal values are exact, a perturbed
/// "true" robot is not PUMA-shaped and must go to `refine`.
const TWIST_TOL: f64 = 1e-12;
const LENGTH_TOL: f64 = 1e-9;
/// Targets this close to a reach boundary (mm) are taken as on it: the boundary
/// is then a stretched or folded arm, and rounding must not make it unreachable.
const REACH_TOL: f64 = 1e-9;
/// Below this |sin θ5| the wrist axes 4 and 6 are taken as aligned.
const WRIST_SINGULAR_SIN: f64 = 1e-10;

/// The PUMA-shaped geometry read from a robot.
#[derive(Debug, Clone)]
struct Geometry {
    frame0: Pose,
    /// The fixed end of the chain after link 6's `Rot(z, θ6) · Trans(0, 0, d6)`:
    /// `Trans(a6, 0, 0) · Rot(x, α6) · Rot(y, β6) · TOOL`.
    end: Pose,
    a1: f64,
    d1: f64,
    a2: f64,
    /// d2 + d3: both run along the parallel axes z1, z2.
    w: f64,
    a3: f64,
    d4: f64,
    d6: f64,
    offsets: [f64; 6],
}

impl Geometry {
    fn of(robot: &Robot) -> Result<Self, IkError> {
        let l = &robot.links;
        let twists = [-FRAC_PI_2, 0.0, FRAC_PI_2, -FRAC_PI_2, FRAC_PI_2];
        for (i, (link, twist)) in l.iter().zip(twists).enumerate() {
            if (link.alpha - twist).abs() > TWIST_TOL {
                return Err(IkError::NotPumaGeometry(format!("alpha{} is {} rad, not the PUMA's {} rad", i + 1, link.alpha, twist)));
            }
            if link.beta.abs() > TWIST_TOL {
                return Err(IkError::NotPumaGeometry(format!("beta{} is {} rad, not 0", i + 1, link.beta)));
            }
        }
        for (name, v) in [("a4", l[3].a), ("a5", l[4].a), ("d5", l[4].d)] {
            if v.abs() > LENGTH_TOL {
                return Err(IkError::NotPumaGeometry(format!("{name} is {v} mm, so the wrist axes do not meet")));
            }
        }
        if l[1].a <= LENGTH_TOL {
            return Err(IkError::NotPumaGeometry(format!("a2 is {} mm; the closed form needs an upper arm a2 > 0", l[1].a)));
        }
        if l[2].a.hypot(l[3].d) <= LENGTH_TOL {
            return Err(IkError::NotPumaGeometry("the forearm (a3, d4) has zero length".into()));
        }
        let l6 = &l[5];
        let end = trans(l6.a, 0.0, 0.0) * rot_x(l6.alpha) * rot_y(l6.beta) * robot.tool.transform();
        Ok(Geometry {
            frame0: robot.frame0(),
            end,
            a1: l[0].a,
            d1: l[0].d,
            a2: l[1].a,
            w: l[1].d + l[2].d,
            a3: l[2].a,
            d4: l[3].d,
            d6: l6.d,
            offsets: std::array::from_fn(|i| l[i].theta_offset),
        })
    }

    /// The forearm from the elbow axis to the wrist centre: its length L and the
    /// angle ψ with a3 c3 + d4 s3 = L cos(θ3 − ψ).
    fn forearm(&self) -> (f64, f64) {
        (self.a3.hypot(self.d4), self.d4.atan2(self.a3))
    }

    /// The wrist frame the target asks for, `A1 … A5 · Rot(z, θ6) · Trans(0, 0, d6)`
    /// in frame 0, and the wrist centre (where axes 4, 5, 6 meet).
    fn wrist_target(&self, target: &Pose) -> (Pose, Vector3<f64>) {
        let w = self.frame0.inverse() * target * self.end.inverse();
        let centre = w.translation.vector - self.d6 * (w.rotation * Vector3::z());
        (w, centre)
    }

    /// θ1, θ2, θ3 (D-H angles) of one ARM/ELBOW branch, by the geometry of thesis
    /// Appendix 2: the wrist centre is `Rot(z, θ1)` applied to (a1 + u, d2 + d3)
    /// horizontally and d1 − v vertically, with (u, v) the planar two-link arm
    /// a2, (a3, d4).
    fn arm(&self, centre: &Vector3<f64>, arm: Arm, elbow: Elbow) -> Result<[f64; 3], IkError> {
        let (px, py) = (centre.x, centre.y);
        let r2 = px * px + py * py;
        let r = r2.sqrt();
        let w = self.w;
        if r + REACH_TOL < w.abs() {
            return Err(IkError::OutOfReach { limit: ReachLimit::InsideShoulderOffset, distance_mm: r, limit_mm: w.abs(), by_mm: w.abs() - r });
        }
        let u_full = -arm.sign() * (r2 - w * w).max(0.0).sqrt();
        let th1 = py.atan2(px) - w.atan2(u_full);
        let u = u_full - self.a1;
        let v = -(centre.z - self.d1);
        let rho = u.hypot(v);
        let (l, psi) = self.forearm();
        let a2 = self.a2;
        if rho > a2 + l + REACH_TOL {
            return Err(IkError::OutOfReach { limit: ReachLimit::TooFar, distance_mm: rho, limit_mm: a2 + l, by_mm: rho - (a2 + l) });
        }
        if rho + REACH_TOL < (a2 - l).abs() {
            return Err(IkError::OutOfReach { limit: ReachLimit::TooNear, distance_mm: rho, limit_mm: (a2 - l).abs(), by_mm: (a2 - l).abs() - rho });
        }
        // Law of cosines: ρ² = a2² + L² + 2 a2 L cos(θ3 − ψ).
        let cos_e = ((rho * rho - a2 * a2 - l * l) / (2.0 * a2 * l)).clamp(-1.0, 1.0);
        let k = arm.sign() * elbow.sign();
        let th3 = psi - k * cos_e.acos();
        let (s3, c3) = th3.sin_cos();
        let g1 = a2 + self.a3 * c3 + self.d4 * s3;
        let g2 = self.a3 * s3 - self.d4 * c3;
        let th2 = v.atan2(u) - g2.atan2(g1);
        Ok([th1, th2, th3])
    }

    /// The rotation R36 = Rz(θ4) · Ry(θ5) · Rz(θ6) the wrist must make (D-H angles;
    /// Rot(x, −90°) Rot(z, θ5) Rot(x, 90°) is Rot(y, θ5)).
    fn r36(&self, robot: &Robot, th: &[f64; 3], wrist_frame: &Pose) -> Matrix3<f64> {
        let mut r03 = Pose::identity();
        for i in 0..3 {
            r03 *= robot.links[i].transform(th[i] - self.offsets[i]);
        }
        rotation_matrix(&r03).transpose() * rotation_matrix(wrist_frame)
    }
}

/// The wrist angles of R36: both regular solutions, or the singular combination.
enum WristAngles {
    /// [θ4, θ5, θ6] with sin θ5 > 0, and the flipped twin with sin θ5 < 0.
    Regular([[f64; 3]; 2]),
    /// θ5 = 0 (R36 = Rz(θ4 + θ6)) or 180° (R36 = Rz(θ4 − θ6) · Ry(180°)).
    Singular { th5: f64, combined: f64 },
}

fn wrist_angles(r: &Matrix3<f64>) -> WristAngles {
    let s5 = r[(0, 2)].hypot(r[(1, 2)]);
    let c5 = r[(2, 2)];
    if s5 < WRIST_SINGULAR_SIN {
        return if c5 > 0.0 {
            WristAngles::Singular { th5: 0.0, combined: r[(1, 0)].atan2(r[(0, 0)]) }
        } else {
            WristAngles::Singular { th5: PI, combined: (-r[(1, 0)]).atan2(-r[(0, 0)]) }
        };
    }
    let plus = [r[(1, 2)].atan2(r[(0, 2)]), s5.atan2(c5), r[(2, 1)].atan2(-r[(2, 0)])];
    let minus = [(-r[(1, 2)]).atan2(-r[(0, 2)]), (-s5).atan2(c5), (-r[(2, 1)]).atan2(r[(2, 0)])];
    WristAngles::Regular([plus, minus])
}

/// The thesis's WRIST indicator on the D-H angle θ6: DOWN when s · z4 = cos θ6 > 0,
/// or when it is 0 and n · z4 = sin θ6 ≥ 0.
fn wrist_of(th6: f64) -> Wrist {
    let (s, c) = th6.sin_cos();
    if c > 0.0 || (c == 0.0 && s >= 0.0) { Wrist::Down } else { Wrist::Up }
}

/// D-H angles to joint readings in (−π, π].
fn to_joints(th: [f64; 6], offsets: &[f64; 6]) -> Joints {
    std::array::from_fn(|i| normalize_rad(th[i] - offsets[i]))
}

/// The joints that put the TOOL frame of `robot` at `target` (world frame) in the
/// given configuration, each joint in the representation inside `limits`.
pub fn inverse(robot: &Robot, target: &Pose, config: Configuration, limits: &JointLimits) -> Result<Joints, IkError> {
    let g = Geometry::of(robot)?;
    let (wf, centre) = g.wrist_target(target);
    let [t1, t2, t3] = g.arm(&centre, config.arm, config.elbow)?;
    let r36 = g.r36(robot, &[t1, t2, t3], &wf);
    match wrist_angles(&r36) {
        WristAngles::Regular(sols) => {
            let [t4, t5, t6] = if wrist_of(sols[0][2]) == config.wrist { sols[0] } else { sols[1] };
            limits.fit(&to_joints([t1, t2, t3, t4, t5, t6], &g.offsets))
        }
        WristAngles::Singular { th5, combined } => Err(IkError::WristSingular {
            j5_deg: (th5 - g.offsets[4]).to_degrees(),
            sign: if th5 == 0.0 { '+' } else { '−' },
            combined_deg: combined.to_degrees() + 0.0, // no "-0.000" in the message
        }),
    }
}

/// All eight configurations, each with its joints or the reason it has none.
pub fn inverse_all(robot: &Robot, target: &Pose, limits: &JointLimits) -> Vec<(Configuration, Result<Joints, IkError>)> {
    Configuration::ALL.iter().map(|&c| (c, inverse(robot, target, c, limits))).collect()
}

/// The configuration indicators of a posture, evaluated on the robot's own link
/// parameters (a1, a2, a3, d4 and the joint offsets) as the module doc defines them.
pub fn configuration_of(robot: &Robot, q: &Joints) -> Configuration {
    let l = &robot.links;
    let th: [f64; 6] = std::array::from_fn(|i| q[i] + l[i].theta_offset);
    let (a2, a3, d4) = (l[1].a, l[2].a, l[3].d);
    let u_full = l[0].a + a2 * th[1].cos() + a3 * (th[1] + th[2]).cos() + d4 * (th[1] + th[2]).sin();
    let arm = if u_full <= 0.0 { Arm::Right } else { Arm::Left };
    let elbow_side = arm.sign() * (d4 * th[2].cos() - a3 * th[2].sin());
    let elbow = if elbow_side >= 0.0 { Elbow::Above } else { Elbow::Below };
    Configuration { arm, elbow, wrist: wrist_of(th[5]) }
}

/// What a controller does for a small Cartesian step from `current`: the solution
/// with `current`'s ARM and ELBOW, every joint (4 and 6 in particular) unwrapped to
/// the representation nearest `current`.
///
/// Of the two wrist solutions it takes the one nearer `current` rather than the
/// one with `current`'s WRIST indicator: that indicator is the sign of cos θ6 and
/// changes when J6 passes ±90° with no flip of the wrist, where "same WRIST" would
/// throw J4 and J6 by 180°. At a wrist singularity J4 keeps its current value.
pub fn inverse_nearest(robot: &Robot, target: &Pose, current: &Joints, limits: &JointLimits) -> Result<Joints, IkError> {
    let g = Geometry::of(robot)?;
    let config = configuration_of(robot, current);
    let (wf, centre) = g.wrist_target(target);
    let [t1, t2, t3] = g.arm(&centre, config.arm, config.elbow)?;
    let r36 = g.r36(robot, &[t1, t2, t3], &wf);
    let candidates: Vec<[f64; 6]> = match wrist_angles(&r36) {
        WristAngles::Regular(sols) => sols.iter().map(|s| [t1, t2, t3, s[0], s[1], s[2]]).collect(),
        WristAngles::Singular { th5, combined } => {
            let t4 = current[3] + g.offsets[3];
            let t6 = if th5 == 0.0 { combined - t4 } else { t4 - combined };
            vec![[t1, t2, t3, t4, th5, t6]]
        }
    };
    let unwrap = |th: &[f64; 6]| -> Joints { std::array::from_fn(|i| current[i] + normalize_rad(th[i] - g.offsets[i] - current[i])) };
    let distance = |q: &Joints| q.iter().zip(current).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
    let best = candidates.iter().map(unwrap).min_by(|a, b| distance(a).total_cmp(&distance(b))).expect("at least one candidate");
    limits.check(&best)?;
    Ok(best)
}

/// Weight of an orientation error against a position error in the iterations'
/// cost: 1 rad counts as 1000 mm, so 1 mrad weighs as 1 mm at the end of a
/// metre-long arm.
const ROTATION_LENGTH_MM: f64 = 1000.0;

/// Full-pose Newton iteration (Levenberg–Marquardt damped) on `robot`'s ordinary
/// Jacobian from `seed`, until the TOOL frame is within `tol_mm` and `tol_rad` of
/// `target`. Works for any robot; a closed-form solution of the nominal model is
/// the natural seed for a perturbed one. Returns the joints and the number of
/// Jacobian steps taken.
pub fn refine(robot: &Robot, target: &Pose, seed: &Joints, tol_mm: f64, tol_rad: f64, max_iter: usize) -> Result<(Joints, usize), IkError> {
    // Prepared once: every step evaluates the same chain.
    let chain = robot.chain();
    let residual = |q: &Joints| pose_error(target, &chain.tool_frame(q).to_pose());
    let weight = Vector6::new(1.0, 1.0, 1.0, ROTATION_LENGTH_MM, ROTATION_LENGTH_MM, ROTATION_LENGTH_MM);
    let cost = |e: &Vector6<f64>| e.component_mul(&weight).norm_squared();
    let mut q = *seed;
    let mut e = residual(&q);
    let mut lambda = 1e-6;
    let mut steps = 0;
    loop {
        let (dp, dr) = (e.fixed_rows::<3>(0).norm(), e.fixed_rows::<3>(3).norm());
        if dp <= tol_mm && dr <= tol_rad {
            return Ok((q, steps));
        }
        if steps == max_iter {
            return Err(IkError::NotConverged { iterations: steps, position_error_mm: dp, orientation_error_rad: dr, tol_mm, tol_rad });
        }
        steps += 1;
        // Weighted rows make the damping treat mm and rad alike; as λ → 0 the step
        // is the plain Newton step J⁻¹ e, which does not depend on the weights.
        let w = Matrix6::from_diagonal(&weight);
        let j = w * chain.jacobian(&q);
        let rhs = j.transpose() * (w * e);
        let normal = j.transpose() * j;
        loop {
            let damped = normal + Matrix6::identity() * (lambda * lambda * normal.trace().max(1.0) / 6.0);
            // A damping this large means no step lowers the cost: stalled.
            if lambda > 1e6 {
                return Err(IkError::NotConverged { iterations: steps, position_error_mm: dp, orientation_error_rad: dr, tol_mm, tol_rad });
            }
            let Some(dq) = damped.cholesky().map(|c| c.solve(&rhs)) else {
                lambda = (lambda * 10.0).max(1e-6);
                continue;
            };
            let candidate: Joints = std::array::from_fn(|i| q[i] + dq[i]);
            let e_new = residual(&candidate);
            if cost(&e_new) < cost(&e) {
                q = candidate;
                e = e_new;
                lambda = (lambda / 10.0).max(1e-12);
                break;
            }
            lambda *= 10.0;
        }
    }
}

/// Position-only Newton iteration: the TOOL point of `robot` to `target` (mm,
/// world frame) within `tol_mm`, by damped minimum-norm steps
/// `Δq = Jpᵀ (Jp Jpᵀ + λ² I)⁻¹ e` on the position rows Jp of the ordinary
/// Jacobian; the three redundant directions keep the seed's values as far as the
/// minimum norm does. Returns the joints and the number of steps taken.
pub fn refine_position(robot: &Robot, target: Vector3<f64>, seed: &Joints, tol_mm: f64, max_iter: usize) -> Result<(Joints, usize), IkError> {
    let chain = robot.chain();
    let residual = |q: &Joints| target - chain.tip(q);
    let mut q = *seed;
    let mut e = residual(&q);
    let mut lambda = 1e-3;
    let mut steps = 0;
    loop {
        if e.norm() <= tol_mm {
            return Ok((q, steps));
        }
        if steps == max_iter {
            return Err(IkError::NotConverged { iterations: steps, position_error_mm: e.norm(), orientation_error_rad: 0.0, tol_mm, tol_rad: f64::INFINITY });
        }
        steps += 1;
        let jp = chain.jacobian(&q).fixed_rows::<3>(0).into_owned();
        let jjt = jp * jp.transpose();
        loop {
            let damped = jjt + Matrix3::identity() * (lambda * lambda);
            if lambda > 1e9 {
                return Err(IkError::NotConverged {
                    iterations: steps,
                    position_error_mm: e.norm(),
                    orientation_error_rad: 0.0,
                    tol_mm,
                    tol_rad: f64::INFINITY,
                });
            }
            let Some(y) = damped.cholesky().map(|c| c.solve(&e)) else {
                lambda = (lambda * 10.0).max(1e-3);
                continue;
            };
            let dq = jp.transpose() * y;
            let candidate: Joints = std::array::from_fn(|i| q[i] + dq[i]);
            let e_new = residual(&candidate);
            if e_new.norm() < e.norm() {
                q = candidate;
                e = e_new;
                lambda = (lambda / 10.0).max(1e-9);
                break;
            }
            lambda *= 10.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::presets::{READY_DEG, puma560_probe, puma560_standard};

    /// READY is RIGHT, ABOVE, DOWN (module doc: u = a3 = −20.32 mm ≤ 0;
    /// d4 c3 − a3 s3 = 20.32 > 0; θ6 = 0).
    #[test]
    fn ready_is_right_above_down() {
        let q = READY_DEG.map(f64::to_radians);
        assert_eq!(configuration_of(&puma560_standard(), &q), Configuration::READY);
    }

    /// READY has J5 = 0: the closed form says so rather than inventing J4, and
    /// inverse_nearest keeps the current J4.
    #[test]
    fn ready_is_wrist_singular() {
        let robot = puma560_probe();
        let q = READY_DEG.map(f64::to_radians);
        let target = robot.fk(&q);
        let err = inverse(&robot, &target, Configuration::READY, &JointLimits::PUMA560).unwrap_err();
        assert!(matches!(err, IkError::WristSingular { .. }), "{err}");
        let near = inverse_nearest(&robot, &target, &q, &JointLimits::PUMA560).unwrap();
        assert!(near.iter().zip(&q).all(|(a, b)| (a - b).abs() < 1e-9), "{near:?}");
    }

    #[test]
    fn configurations_parse_and_print() {
        for c in Configuration::ALL {
            assert_eq!(c.to_string().parse::<Configuration>().unwrap(), c);
        }
        assert_eq!("down,lefty,below".parse::<Configuration>().unwrap(), Configuration::new(Arm::Left, Elbow::Below, Wrist::Down));
        assert!("RIGHT,ABOVE".parse::<Configuration>().unwrap_err().why.contains("missing"));
        assert!("RIGHT,LEFT,ABOVE,UP".parse::<Configuration>().unwrap_err().why.contains("ARM given twice"));
    }

    /// A robot whose α2 is not 0 is not PUMA-shaped.
    #[test]
    fn perturbed_twist_is_not_puma_geometry() {
        let mut robot = puma560_probe();
        robot.links[1].alpha = 1e-3;
        let err = inverse(&robot, &Pose::identity(), Configuration::READY, &JointLimits::NONE).unwrap_err();
        assert!(err.to_string().contains("alpha2"), "{err}");
    }
}
