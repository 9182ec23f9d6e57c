//! The swept-path check of a joint-interpolated move, made before the robot
//! moves. A `MOVE` interpolates the joints, not the tool point, so between two
//! locations each well clear of the plates the probe can swing through one (a
//! configuration change swings the whole arm); thesis §5.4's probe has a
//! 358 mm reach from the wrist and over-travels only 6.5 mm.
//!
//! The path is sampled in joint space (every `step_deg` of the largest joint
//! change), the nominal forward kinematics (Eq. 4.1–4.4, the controller's own
//! model) gives the probe's flange and tip at each sample, and every point of
//! the shaft between them must stay `margin_mm` (plus the ball's radius at the
//! tip) away from every fixture the plan knows about, each a surface of the
//! simulated world's fixture seam ([`Surface::distance_to_body`]). A plate is the
//! part of its plane where the plan touches it — the start plus the random
//! offsets, projected onto the plane — widened by `border_mm` on every side,
//! since the real plate is larger than where it is touched: a face
//! ([`ConstraintPlane`]) of that rectangle. A plan's obstacles (a riser
//! block beside the plates, whose top may be a plate) add their four side
//! walls, each a face of the wall's rectangle ([`obstacle_walls`]).

use super::controller::{Controller, Fault, Layer};
use super::plan::Plan;
use crate::kinematics::Robot;
use crate::kinematics::inverse::{JointLimits, inverse_nearest};
use crate::kinematics::val2::Location;
use crate::sim::{ConstraintPlane, Flatness, Surface};
use nalgebra::{Unit, Vector3};
use std::sync::Arc;

/// The plates of a plan as faces: where each plane is touched, widened by
/// `border_mm`.
pub fn plates_of_plan(plan: &Plan, border_mm: f64) -> Vec<ConstraintPlane> {
    plan.planes
        .iter()
        .map(|plane| {
            let n = plane.unit_normal();
            // Any in-plane axis pair: the rectangle is grown to cover the
            // touch region whatever its orientation.
            let seed = if n.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
            let u = (seed - n * n.dot(&seed)).normalize();
            let v = n.cross(&u);
            let r = plane.random.as_array();
            let start = Vector3::new(plane.start[0], plane.start[1], plane.start[2]);
            // The corners of the random box, projected onto the plane.
            let mut lo = [f64::INFINITY; 2];
            let mut hi = [f64::NEG_INFINITY; 2];
            for corner in 0..8 {
                let c = Vector3::new(r[0][corner & 1], r[1][(corner >> 1) & 1], r[2][(corner >> 2) & 1]) + start;
                for (k, axis) in [u, v].iter().enumerate() {
                    lo[k] = lo[k].min(c.dot(axis));
                    hi[k] = hi[k].max(c.dot(axis));
                }
            }
            let on_plane = n.dot(&Vector3::from(plane.point));
            let centre = u * (0.5 * (lo[0] + hi[0])) + v * (0.5 * (lo[1] + hi[1])) + n * on_plane;
            // n and u are unit by construction; kept as computed (not
            // normalised again), so the clearances do not move in the last bit.
            ConstraintPlane {
                name: plane.name.clone(),
                origin: centre,
                normal: Unit::new_unchecked(n),
                u: Unit::new_unchecked(u),
                half_extent: [0.5 * (hi[0] - lo[0]) + border_mm, 0.5 * (hi[1] - lo[1]) + border_mm],
                thickness_mm: 0.0,
                flatness: Flatness::perfect(),
                present: true,
            }
        })
        .collect()
}

/// The side walls of a plan's obstacles as faces (the wall's rectangle, its
/// distance the distance to the body), named `{obstacle}.wall.±u`, `.±v`.
/// The plan's validation made sure every obstacle is a block.
pub fn obstacle_walls(plan: &Plan) -> Vec<ConstraintPlane> {
    plan.obstacles
        .iter()
        .filter_map(|o| o.block().ok())
        .flat_map(|b| {
            b.walls().map(|mut w| {
                w.thickness_mm = 0.0;
                w
            })
        })
        .collect()
}

/// How close a swept path came to a fixture.
#[derive(Debug, Clone, PartialEq)]
pub struct Closest {
    /// The fixture's name (a plate's: its plane's).
    pub plate: String,
    /// Clearance of the probe's surface (ball or shaft) from the fixture, mm.
    pub clearance_mm: f64,
    /// Where along the move, 0 (start) to 1 (end).
    pub at: f64,
    /// Whether the tip (ball) or the shaft came closest.
    pub tip: bool,
}

/// The check of joint-interpolated moves against a plan's fixtures.
#[derive(Debug, Clone)]
pub struct SweepCheck {
    /// The nominal robot with the probe as its TOOL.
    pub robot: Robot,
    /// What the probe must keep clear of: the plan's plates.
    pub fixtures: Vec<Arc<dyn Surface>>,
    pub margin_mm: f64,
    pub ball_radius_mm: f64,
    /// The largest joint change between samples, degrees.
    pub step_deg: f64,
    /// Points along the shaft, flange to tip.
    pub shaft_points: usize,
}

impl SweepCheck {
    /// The margin is 20 mm: the nominal model is off by up to a few mm at the
    /// probe (Table 5.3's errors over a 358 mm probe), and the ball sits 27 mm
    /// over the plate at the taught starts. The fixtures are the plan's
    /// plates and its obstacles' walls.
    pub fn new(robot: Robot, plan: &Plan) -> Self {
        let fixtures = plates_of_plan(plan, 100.0).into_iter().chain(obstacle_walls(plan)).map(|p| Arc::new(p) as Arc<dyn Surface>).collect();
        SweepCheck { robot, fixtures, margin_mm: 20.0, ball_radius_mm: plan.probe.ball_radius_mm, step_deg: 0.5, shaft_points: 12 }
    }

    /// The clearance (mm) of the probe's surface from each fixture at joints
    /// `q_deg`, and whether the ball (not the shaft) is what comes closest.
    fn clearances(&self, q_deg: &[f64; 6]) -> Vec<(f64, bool)> {
        let q = q_deg.map(f64::to_radians);
        let flange = self.robot.flange(&q).translation.vector;
        let tip = self.robot.fk(&q).translation.vector;
        self.fixtures
            .iter()
            .map(|fixture| {
                (0..=self.shaft_points)
                    .map(|j| {
                        let is_tip = j == self.shaft_points;
                        let p = flange + (tip - flange) * (j as f64 / self.shaft_points as f64);
                        (fixture.distance_to_body(&p) - if is_tip { self.ball_radius_mm } else { 0.0 }, is_tip)
                    })
                    .fold((f64::INFINITY, false), |a, b| if b.0 < a.0 { b } else { a })
            })
            .collect()
    }

    /// The closest approach of the probe to each plate over the
    /// joint-interpolated move `from` → `to` (degrees), in plate order.
    pub fn closest_each(&self, from_deg: &[f64; 6], to_deg: &[f64; 6]) -> Vec<Closest> {
        let span = from_deg.iter().zip(to_deg).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        let samples = ((span / self.step_deg).ceil() as usize).max(1);
        let mut best: Vec<Closest> = self.fixtures.iter().map(|f| Closest { plate: f.name().to_string(), clearance_mm: f64::INFINITY, at: 0.0, tip: false }).collect();
        for i in 0..=samples {
            let s = i as f64 / samples as f64;
            let q: [f64; 6] = std::array::from_fn(|k| from_deg[k] + s * (to_deg[k] - from_deg[k]));
            for (b, (clearance, tip)) in best.iter_mut().zip(self.clearances(&q)) {
                if clearance < b.clearance_mm {
                    *b = Closest { plate: b.plate.clone(), clearance_mm: clearance, at: s, tip };
                }
            }
        }
        best
    }

    /// The closest approach to any plate.
    pub fn closest(&self, from_deg: &[f64; 6], to_deg: &[f64; 6]) -> Option<Closest> {
        self.closest_each(from_deg, to_deg).into_iter().min_by(|a, b| a.clearance_mm.total_cmp(&b.clearance_mm))
    }

    /// `Err` says where the move would bring the probe within the margin of a
    /// plate. A move may start nearer than the margin (leaving a plate the arm
    /// stands over as it perceives it, which can be millimetres from where the
    /// plan declares it: Table 5.3); then it must not come nearer on the way
    /// than where it starts, less 1 mm for the sampling. It may never end
    /// nearer: a joint-interpolated approach to a plate is what is unsafe.
    pub fn check(&self, from_deg: &[f64; 6], to_deg: &[f64; 6]) -> Result<(), String> {
        let starts = self.clearances(from_deg);
        for (c, (start, _)) in self.closest_each(from_deg, to_deg).into_iter().zip(starts) {
            let allowed = self.margin_mm.min(start - 1.0);
            if c.clearance_mm < allowed {
                return Err(format!(
                    "its nominal path brings the probe's {} within {:.1} mm of plate {:?} at {:.0} % of the move (the margin is {:.0} mm{})",
                    if c.tip { "ball" } else { "shaft" },
                    c.clearance_mm,
                    c.plate,
                    100.0 * c.at,
                    self.margin_mm,
                    if allowed < self.margin_mm { format!(", and the move starts {start:.1} mm from it") } else { String::new() }
                ));
            }
        }
        Ok(())
    }
}

/// A controller whose joint-interpolated moves are checked before they are
/// sent: the start is where `WHERE` shows the arm, the end the precision
/// point's joints (`LISTL`) or, for a transformation, the nominal inverse in
/// the arm's configuration (VAL keeps it for a `MOVE`). A move that fails the
/// check is not sent; the arm stays where it is, which is where the last
/// checked or straight-line motion left it.
pub struct Guarded<'a, C> {
    pub inner: &'a mut C,
    /// `None`: no model to check with (a test's fake); moves pass unchecked.
    pub check: Option<SweepCheck>,
}

impl<C: Controller> Guarded<'_, C> {
    async fn guard(&mut self, what: &str, to: Result<[f64; 6], String>) -> Result<(), Fault> {
        if self.check.is_none() {
            return Ok(());
        }
        let from = self.inner.readings().await?.joints_deg;
        let to = to.map_err(|why| Fault::Unsafe(format!("`{what}` not sent: its end cannot be checked: {why}")))?;
        let check = self.check.as_ref().expect("checked above");
        check.check(&from, &to).map_err(|why| Fault::Unsafe(format!("`{what}` not sent: {why}")))
    }
}

// Only the joint-interpolated moves are checked; every other operation goes
// to the controller behind unchanged (`Layer`'s defaults).
impl<C: Controller> Layer for Guarded<'_, C> {
    type Behind = C;
    fn behind(&mut self) -> &mut C {
        self.inner
    }
    async fn move_to(&mut self, location: [f64; 6]) -> Result<(), Fault> {
        if let Some(robot) = self.check.as_ref().map(|c| c.robot.clone()) {
            let here = self.inner.readings().await?.joints_deg;
            let pose = Location::from_values(location).to_pose();
            // Out of reach: the controller refuses it without moving.
            if let Ok(q) = inverse_nearest(&robot, &pose, &here.map(f64::to_radians), &JointLimits::PUMA560) {
                self.guard(&format!("MOVE to {}", Location::from_values(location)), Ok(q.map(f64::to_degrees))).await?;
            }
        }
        self.inner.move_to(location).await
    }
    async fn move_to_point(&mut self, name: &str) -> Result<(), Fault> {
        if self.check.is_none() {
            return self.inner.move_to_point(name).await;
        }
        let to = self.inner.precision_point(name).await;
        let to = match to {
            Ok(q) => Ok(q),
            Err(Fault::Refused(why) | Fault::Controller(why)) => Err(why.to_string()),
            Err(e) => return Err(e),
        };
        self.guard(&format!("MOVE #{name}"), to).await?;
        self.inner.move_to_point(name).await
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::presets::puma560_probe;

    fn plan() -> Plan {
        Plan::load(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/plans/thesis-three-planes.toml"))).unwrap()
    }

    /// A plan's plate is the rectangle its touches span, widened by the
    /// border: the thesis plan's z plate (x −450 ± 100, y −250 ± 80 around the
    /// start, tests of `agent::plan`) at the declared z, 10 mm wider each side.
    #[test]
    fn a_plate_is_where_the_plan_touches_widened() {
        let plan = plan();
        let plates = plates_of_plan(&plan, 10.0);
        let z = plates.iter().find(|p| p.name == "z").unwrap();
        assert!((z.normal.into_inner() - Vector3::z()).norm() < 1e-15);
        let mut half = z.half_extent;
        half.sort_by(f64::total_cmp);
        assert!((half[0] - 90.0).abs() < 1e-9 && (half[1] - 110.0).abs() < 1e-9, "{half:?}");
        // Over the plate its clearance is the height; beyond its edge, to the edge.
        let over = Vector3::new(-450.0, -250.0, z.origin.z + 30.0);
        assert!((z.distance_to_body(&over) - 30.0).abs() < 1e-9);
        let beside = Vector3::new(-450.0 + 113.0, -250.0, z.origin.z + 4.0);
        assert!((z.distance_to_body(&beside) - 5.0).abs() < 1e-9, "3-4-5: {}", z.distance_to_body(&beside));
    }

    /// Any surface can stand in the check: a sphere on the path of a move is
    /// what the probe must keep clear of, as a plate is.
    #[test]
    fn a_sphere_in_the_way_is_refused_like_a_plate() {
        let robot = puma560_probe();
        let mut check = SweepCheck::new(robot.clone(), &plan());
        check.fixtures.clear();
        let q = [46.292f64, -132.125, -16.873, 0.0, -31.002, 136.292];
        let tip = robot.fk(&q.map(f64::to_radians)).translation.vector;
        let ball = crate::sim::ConstraintSphere::new("ball", tip + Vector3::new(0.0, 0.0, -40.0), 12.7).unwrap();
        check.fixtures.push(Arc::new(ball));
        let c = check.closest(&q, &q).unwrap();
        // 40 mm between the centres, less the sphere's 12.7 and the ball's 3.
        assert_eq!(c.plate, "ball");
        assert!((c.clearance_mm - 24.3).abs() < 1e-9 && c.tip, "{c:?}");
        check.check(&q, &q).unwrap();
        // 25 mm between the centres: a move that comes to q from farther away
        // ends 9.3 mm from the sphere (if it does not pass nearer on the way),
        // inside the 20 mm margin.
        check.fixtures[0] = Arc::new(crate::sim::ConstraintSphere::new("ball", tip + Vector3::new(0.0, 0.0, -25.0), 12.7).unwrap());
        let away = [-10.0, 10.0].map(|d| {
            let mut a = q;
            a[1] += d;
            a
        });
        let from = away.into_iter().find(|a| check.closest(a, a).unwrap().clearance_mm > 20.0).expect("one side is farther");
        let err = check.check(&from, &q).unwrap_err();
        assert!(err.contains("\"ball\"") && err.contains("the margin is 20 mm"), "{err}");
        assert!(check.closest(&from, &q).unwrap().clearance_mm <= 9.3 + 1e-9);
    }

    /// The riser of plan realistic-gauge (150 × 100 × 300 mm at (−450, 0) on
    /// the table, top at z = −170.558): a move that carries the probe, pointing
    /// down, across the block 130 mm below its top (from 110 mm beyond its −y
    /// wall to 110 mm beyond its +y wall) is refused; the walls alone refuse
    /// it, naming a wall the ball goes through (the shaft also crosses the
    /// top's plate). A touch on the top, its shaft over the block, keeps clear
    /// of the walls.
    #[test]
    fn a_move_through_the_risers_wall_is_refused() {
        let plan = Plan::load(std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/plans/realistic-gauge.toml"))).unwrap();
        let robot = puma560_probe();
        let check = SweepCheck::new(robot.clone(), &plan);
        // #clear.riser of scenario realistic-gauge.
        let clear = [19.984f64, -90.809, -11.635, 0.0, -77.555, 109.984].map(f64::to_radians);
        let ik = |y: f64, z: f64| {
            let pose = Location::from_values([-450.0, y, z, 0.0, 90.0, 0.0]).to_pose();
            inverse_nearest(&robot, &pose, &clear, &JointLimits::PUMA560).unwrap().map(f64::to_degrees)
        };
        let (beside, across) = (ik(-160.0, -300.0), ik(160.0, -300.0));
        check.check(&beside, &beside).unwrap();
        check.check(&across, &across).unwrap();
        check.check(&beside, &across).unwrap_err();
        let mut walls_only = check.clone();
        walls_only.fixtures.retain(|f| f.name().starts_with("riser.wall"));
        assert_eq!((walls_only.fixtures.len(), check.fixtures.len()), (4, plan.planes.len() + 4));
        let err = walls_only.check(&beside, &across).unwrap_err();
        assert!(err.contains("ball") && err.contains("plate \"riser.wall."), "{err}");
        // On the top at its start's x, y, the ball 3 mm up (touching): the
        // walls are 50 mm and more from the probe.
        let on_top = ik(0.0, -167.558);
        let walls = check.closest_each(&on_top, &on_top).into_iter().filter(|c| c.plate.starts_with("riser.wall")).map(|c| c.clearance_mm).fold(f64::INFINITY, f64::min);
        assert!(walls > 45.0, "{walls}");
    }

    /// A move that stands still at a location 40 mm (ball centre) over the z
    /// plate's surface clears it by 37 mm; the same location 10 mm over is
    /// refused, naming the plate and the ball.
    #[test]
    fn a_move_near_a_plate_is_refused_naming_it() {
        let plan = plan();
        let robot = puma560_probe();
        let check = SweepCheck::new(robot.clone(), &plan);
        // Near the scenarios' taught #start.z (mocks/scenarios/thesis-small.toml).
        let park = [46.292f64, -132.125, -16.873, 0.0, -31.002, 136.292].map(f64::to_radians);
        let ik = |z: f64| {
            let pose = Location::from_values([-450.0, -250.0, z, 0.0, 90.0, 0.0]).to_pose();
            inverse_nearest(&robot, &pose, &park, &JointLimits::PUMA560).unwrap().map(f64::to_degrees)
        };
        let high = ik(-410.0);
        let c = check.closest(&high, &high).unwrap();
        assert_eq!(c.plate, "z");
        assert!((c.clearance_mm - 37.0).abs() < 1e-6, "{c:?}");
        check.check(&high, &high).unwrap();
        let low = ik(-440.0);
        let err = check.check(&high, &low).unwrap_err();
        assert!(err.contains("plate \"z\"") && err.contains("ball"), "{err}");
        // Leaving the plate from 7 mm (ball surface) is allowed; coming back
        // to it is not.
        check.check(&low, &high).unwrap();
        let err = check.check(&low, &ik(-445.0)).unwrap_err();
        assert!(err.contains("starts 7.0 mm"), "{err}");
    }
}


