//! The physics of one motion: where along a joint path the TRUE probe ball first
//! meets a surface (a face, a sphere: [`Surface`]), when it leaves it, and
//! whether it over-travels on the way.
//!
//! A motion is a joint path q(s), s ∈ [0, 1]: a straight line in joint space for a
//! joint-interpolated `MOVE`, or — for a straight-line `MOVES` — a polyline
//! through joints the controller's *nominal* inverse gives for points of the
//! nominal Cartesian line, which is how a VAL controller interpolates it (Cartesian
//! set points, joint interpolation between them). The ball goes where the TRUE
//! robot puts it: `truth.fk(q(s))`. The controller does not stop on the probe
//! signal; the arm completes the path and the stylus deflects.
//!
//! The path is scanned in steps that move the ball at most [`SCAN_STEP_MM`], and
//! every change of state (trigger, release, damage) is bracketed and bisected
//! until the ball moves less than [`ROOT_TOLERANCE_MM`] across the bracket — far
//! below the probe's 1 µm repeatability. A graze shorter than a scan step can be
//! missed; probing motions approach faces head-on, where that cannot happen.

use super::plane::ConstraintPlane;
use super::probe::{Deflection, Probe};
use super::sphere::ConstraintSphere;
use super::surface::Surface;
use crate::kinematics::{Joints, Pose, Robot};
use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use serde::{Deserialize, Serialize};

/// The largest ball movement between two scanned points, mm.
pub const SCAN_STEP_MM: f64 = 0.2;
/// Bisection stops when the ball moves less than this across the bracket, mm.
pub const ROOT_TOLERANCE_MM: f64 = 1e-7;

/// A path through joint space, parameterised by s ∈ [0, 1].
#[derive(Debug, Clone, PartialEq)]
pub enum JointPath {
    /// Joint interpolation (`MOVE`).
    Line { from: Joints, to: Joints },
    /// Piecewise linear through set points equally spaced in s (`MOVES`).
    Polyline(Vec<Joints>),
}

impl JointPath {
    /// The joints at `s` (clamped to [0, 1]).
    pub fn at(&self, s: f64) -> Joints {
        let s = s.clamp(0.0, 1.0);
        match self {
            JointPath::Line { from, to } => lerp(from, to, s),
            JointPath::Polyline(points) => match points.len() {
                0 => [0.0; 6],
                1 => points[0],
                n => {
                    let x = s * (n - 1) as f64;
                    let i = (x.floor() as usize).min(n - 2);
                    lerp(&points[i], &points[i + 1], x - i as f64)
                }
            },
        }
    }

    pub fn start(&self) -> Joints {
        self.at(0.0)
    }

    pub fn end(&self) -> Joints {
        self.at(1.0)
    }

    /// The largest change of any joint along the path, rad.
    pub fn max_joint_travel(&self) -> f64 {
        let pts: Vec<Joints> = match self {
            JointPath::Line { from, to } => vec![*from, *to],
            JointPath::Polyline(p) => p.clone(),
        };
        let mut travel = [0.0f64; 6];
        for w in pts.windows(2) {
            for j in 0..6 {
                travel[j] += (w[1][j] - w[0][j]).abs();
            }
        }
        travel.into_iter().fold(0.0, f64::max)
    }

    /// The straight line from `from` to `to` in the controller's Cartesian space
    /// (translation linear, rotation by slerp), as set points every
    /// `max_step_mm` / `max_step_rad` at most, each turned into joints by `ik`
    /// (given the pose and the previous set point's joints, so that it stays on
    /// the current configuration). `ik` is the controller's nominal inverse.
    pub fn cartesian_line<E>(
        from: &Pose,
        to: &Pose,
        start: Joints,
        max_step_mm: f64,
        max_step_rad: f64,
        mut ik: impl FnMut(&Pose, &Joints) -> Result<Joints, E>,
    ) -> Result<JointPath, E> {
        let dist = (to.translation.vector - from.translation.vector).norm();
        let angle = from.rotation.angle_to(&to.rotation);
        let n = ((dist / max_step_mm).max(angle / max_step_rad).ceil() as usize).clamp(1, 10_000);
        let mut points = Vec::with_capacity(n + 1);
        points.push(start);
        let mut prev = start;
        for k in 1..=n {
            let s = k as f64 / n as f64;
            let p = from.translation.vector.lerp(&to.translation.vector, s);
            let r: UnitQuaternion<f64> = from.rotation.try_slerp(&to.rotation, s, 1e-12).unwrap_or(to.rotation);
            let q = ik(&Pose::from_parts(p.into(), r), &prev)?;
            points.push(q);
            prev = q;
        }
        Ok(JointPath::Polyline(points))
    }
}

fn lerp(a: &Joints, b: &Joints, s: f64) -> Joints {
    std::array::from_fn(|i| a[i] + (b[i] - a[i]) * s)
}

/// What the ball is doing at one point of a path.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactState {
    /// The true ball centre, world mm.
    pub centre: Vector3<f64>,
    /// The surface ([`Scene::surface`]) the ball is pressed deepest into (or
    /// nearest above), if any surface can be met from where it is.
    pub surface: Option<usize>,
    /// Penetration into that surface, mm (negative: clearance above it; −∞: none).
    pub penetration_mm: f64,
    pub deflection: Deflection,
}

/// The parts of the world a motion interacts with.
#[derive(Debug, Clone, Copy)]
pub struct Scene<'a> {
    pub truth: &'a Robot,
    pub planes: &'a [ConstraintPlane],
    pub spheres: &'a [ConstraintSphere],
    pub probe: &'a Probe,
}

impl Scene<'_> {
    /// Every surface, the planes first: the index of one is its place here.
    pub fn surfaces(&self) -> impl Iterator<Item = &dyn Surface> + '_ {
        self.planes.iter().map(|p| p as &dyn Surface).chain(self.spheres.iter().map(|s| s as &dyn Surface))
    }

    /// Surface `i` of [`Scene::surfaces`].
    pub fn surface(&self, i: usize) -> &dyn Surface {
        match self.planes.get(i) {
            Some(p) => p,
            None => &self.spheres[i - self.planes.len()],
        }
    }

    /// The ball's state for true joints `q`.
    pub fn state(&self, q: &Joints) -> ContactState {
        let pose = self.truth.fk(q);
        let centre = pose.translation.vector;
        let stylus = pose.rotation * Vector3::z();
        let mut best: Option<(usize, f64)> = None;
        let mut consider = |i: usize, gap: Option<f64>| {
            if let Some(gap) = gap
                && best.is_none_or(|(_, b)| -gap > b)
            {
                best = Some((i, -gap));
            }
        };
        // The surfaces in `surfaces()` order, each kind without a virtual call:
        // this runs at every scanned point of every motion.
        let r = self.probe.ball_radius_mm;
        for (i, p) in self.planes.iter().enumerate() {
            consider(i, p.clearance(&centre, r));
        }
        for (k, s) in self.spheres.iter().enumerate() {
            consider(self.planes.len() + k, s.ball_clearance(&centre, r));
        }
        match best {
            Some((i, pen)) => {
                let normal = match self.planes.get(i) {
                    Some(p) => p.normal,
                    None => self.spheres[i - self.planes.len()].outward_normal(&centre),
                };
                ContactState { centre, surface: Some(i), penetration_mm: pen, deflection: self.probe.deflection(pen, &normal, &stylus) }
            }
            None => ContactState { centre, surface: None, penetration_mm: f64::NEG_INFINITY, deflection: Deflection::default() },
        }
    }
}

/// The probe's own state, carried from one motion to the next.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ProbeState {
    /// The signal: ON while the ball is pressed in past the current threshold.
    pub on: bool,
    /// The penetration at which the current (or next) contact triggers, mm.
    pub threshold_mm: f64,
    /// Set once the stylus has over-travelled; a damaged probe stays damaged.
    pub damaged: bool,
}

/// A change of the probe's state along a path.
#[derive(Debug, Clone, PartialEq)]
pub enum SweepEvent {
    /// The signal came on: the ball centre, the true surface point it touches.
    Trigger { s: f64, surface: usize, centre: Vector3<f64>, contact: Vector3<f64>, joints: Joints },
    /// The signal went off.
    Release { s: f64, surface: usize },
    /// The stylus passed its over-travel limit.
    Damage { s: f64, surface: usize, deflection: Deflection },
}

impl SweepEvent {
    pub fn s(&self) -> f64 {
        match self {
            SweepEvent::Trigger { s, .. } | SweepEvent::Release { s, .. } | SweepEvent::Damage { s, .. } => *s,
        }
    }
}

/// The result of one sweep: its events in order and the state where it ended.
#[derive(Debug, Clone)]
pub struct Sweep {
    pub events: Vec<SweepEvent>,
    pub end: ContactState,
    /// The largest load (fraction of the over-travel limit) met on the way.
    pub max_load: f64,
}

/// Runs the ball along true joints `q(s)` for s from 0 to `s_end`, updating the
/// probe state. `q` maps the path parameter to the TRUE joint angles.
pub fn sweep(scene: &Scene, q: &dyn Fn(f64) -> Joints, s_end: f64, probe: &mut ProbeState, rng: &mut impl Rng) -> Sweep {
    let s_end = s_end.clamp(0.0, 1.0);
    // The ball's path length, from a coarse look, sets the scan density.
    let coarse = 32;
    let mut length = 0.0;
    let mut prev = scene.truth.fk(&q(0.0)).translation.vector;
    for k in 1..=coarse {
        let p = scene.truth.fk(&q(s_end * k as f64 / coarse as f64)).translation.vector;
        length += (p - prev).norm();
        prev = p;
    }
    let n = ((length / SCAN_STEP_MM).ceil() as usize).clamp(coarse, 200_000);

    let mut events = Vec::new();
    let mut max_load: f64 = 0.0;
    let mut s0 = 0.0;
    let mut st0 = scene.state(&q(0.0));
    max_load = max_load.max(scene.probe.load(&st0.deflection));
    // A probe already pressed in past its limit at the start is damaged at once.
    if !probe.damaged && scene.probe.load(&st0.deflection) >= 1.0 {
        probe.damaged = true;
        events.push(SweepEvent::Damage { s: 0.0, surface: st0.surface.unwrap_or(0), deflection: st0.deflection });
    }
    for k in 1..=n {
        let s1 = s_end * k as f64 / n as f64;
        let st1 = scene.state(&q(s1));
        max_load = max_load.max(scene.probe.load(&st1.deflection));
        let (mut a, mut sa) = (s0, st0);
        // Several changes can fall in one step (trigger, then damage); handle them
        // in order, each from where the previous was found. A release and a
        // damage cannot share a step: damage needs millimetres of penetration, a
        // release less than the 1 µm threshold, and a step moves the ball 0.2 mm.
        loop {
            let triggers = !probe.on && st1.penetration_mm >= probe.threshold_mm;
            let releases = probe.on && st1.penetration_mm < probe.threshold_mm;
            let damages = !probe.damaged && scene.probe.load(&st1.deflection) >= 1.0;
            if triggers {
                let th = probe.threshold_mm;
                let (s, st) = bisect(scene, q, a, s1, |c| c.penetration_mm >= th);
                let surface = st.surface.unwrap_or(0);
                let contact = scene.surface(surface).surface_point(&st.centre);
                probe.on = true;
                events.push(SweepEvent::Trigger { s, surface, centre: st.centre, contact, joints: q(s) });
                (a, sa) = (s, st);
            } else if releases {
                let th = probe.threshold_mm;
                let (s, st) = bisect(scene, q, a, s1, |c| c.penetration_mm < th);
                probe.on = false;
                probe.threshold_mm = scene.probe.draw_threshold(rng);
                events.push(SweepEvent::Release { s, surface: sa.surface.or(st.surface).unwrap_or(0) });
                (a, sa) = (s, st);
            } else if damages {
                let (s, st) = bisect(scene, q, a, s1, |c| scene.probe.load(&c.deflection) >= 1.0);
                probe.damaged = true;
                events.push(SweepEvent::Damage { s, surface: st.surface.unwrap_or(0), deflection: st.deflection });
                (a, sa) = (s, st);
            } else {
                break;
            }
        }
        s0 = s1;
        st0 = st1;
    }
    Sweep { events, end: st0, max_load }
}

/// The first s in (a, b] where `hit` holds, given it fails at a and holds at b:
/// bisection until the ball moves less than [`ROOT_TOLERANCE_MM`] across the bracket.
fn bisect(scene: &Scene, q: &dyn Fn(f64) -> Joints, mut a: f64, mut b: f64, hit: impl Fn(&ContactState) -> bool) -> (f64, ContactState) {
    let mut sb = scene.state(&q(b));
    let mut pa = scene.truth.fk(&q(a)).translation.vector;
    for _ in 0..200 {
        if (sb.centre - pa).norm() < ROOT_TOLERANCE_MM {
            break;
        }
        let m = 0.5 * (a + b);
        let sm = scene.state(&q(m));
        if hit(&sm) {
            b = m;
            sb = sm;
        } else {
            a = m;
            pa = sm.centre;
        }
    }
    (b, sb)
}
