//! Physics tests of the simulated world: triggers on the true surface within the
//! probe's repeatability, over-travel at the limits of thesis §5.4, and the
//! repeatability noise.

use super::*;
use crate::kinematics::presets::puma560_probe;
use crate::kinematics::{Joints, ParamSet, ParamVector, Pose, Robot, refine};
use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

const DEG: f64 = std::f64::consts::PI / 180.0;

/// A bent-elbow, non-singular posture in front of the arm.
fn posture(rng: &mut impl Rng) -> Joints {
    let base = [20.0, -40.0, 170.0, 10.0, 30.0, 15.0];
    std::array::from_fn(|i| (base[i] + rng.random_range(-15.0..15.0)) * DEG)
}

/// A straight line of `robot`'s tool point from where `q0` puts it, by `delta`
/// (world mm), orientation held: `MOVES` as the given model sees it, each set
/// point's joints found by the kinematics' Newton refinement from the previous
/// one (so they stay on the current configuration, as a controller's do).
fn line(robot: &Robot, q0: Joints, delta: Vector3<f64>) -> JointPath {
    let from = robot.fk(&q0);
    let to = Pose::from_parts((from.translation.vector + delta).into(), from.rotation);
    JointPath::cartesian_line(&from, &to, q0, 1.0, 0.01, |p, q| refine(robot, p, q, 1e-9, 1e-12, 100).map(|(q, _)| q)).unwrap()
}

/// A world with the large errors of Table 5.4 (±2 mm, ±0.02 rad) and one face
/// placed relative to the true ball at `q0`: `gap` mm ahead of the ball along
/// `-normal`, tilted by `normal`.
fn world_with_face(seed: u64, q0: Joints, normal: Vector3<f64>, gap: f64, flatness_mm: f64) -> World {
    let cfg = WorldConfig { errors: InducedErrors::Uniform { linear_mm: 2.0, angular_rad: 0.02, params: None }, ..Default::default() };
    let mut w = World::new(&cfg, seed, q0).unwrap();
    let c = w.true_tool().translation.vector;
    let n = normal.normalize();
    let origin = c - n * (gap + w.probe.ball_radius_mm);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let plane = ConstraintPlane::new("face", origin, n, Vector3::new(0.3, 0.4, 0.5), [150.0, 100.0]).unwrap();
    w.planes.push(plane.with_flatness(Flatness::random(flatness_mm, 300.0, &mut rng)));
    w
}

fn stylus_axis(w: &World) -> Vector3<f64> {
    w.true_tool().rotation * Vector3::z()
}

/// The physics test: the ball centre at a trigger lies at one ball radius
/// from the TRUE (non-flat) surface, pressed in by the trigger threshold, which is
/// within the probe's repeatability (§5.4: 1 µm). The root-finder's tolerance
/// (1e-7 mm of ball travel) is the only other slack.
#[test]
fn trigger_lies_on_the_true_surface_within_repeatability() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    for seed in 0..20 {
        let q0 = posture(&mut rng);
        let nominal = puma560_probe();
        let w0 = World::new(&WorldConfig::default(), 0, q0).unwrap();
        let axis = stylus_axis(&w0);
        // A face tilted up to ~20° from square to the stylus, 5 mm ahead.
        let tilt = UnitQuaternion::from_scaled_axis(Vector3::new(rng.random_range(-0.35..0.35), rng.random_range(-0.35..0.35), 0.0));
        let mut w = world_with_face(seed, q0, -(tilt * axis), 5.0, 0.005);
        // The controller's straight line: nominal MOVES 10 mm along the nominal stylus.
        let nominal_axis = nominal.fk(&q0).rotation * Vector3::z();
        let report = w.execute(&line(&nominal, q0, nominal_axis * 10.0), None);
        assert_eq!(report.touches.len(), 1, "seed {seed}: {:?}", report.sweep.events);
        let t = &report.touches[0];
        let plane = &w.planes[w.plane_index("face").unwrap()];
        let d = plane.distance(&Vector3::from(t.centre)) - w.probe.ball_radius_mm;
        assert!(d <= 1e-6 && d >= -w.probe.repeatability_mm - 1e-6, "seed {seed}: ball centre {d:e} mm from contact");
        assert!(w.signal(), "the arm completed the move: still pressed in");
        assert!(!w.damaged(), "about 5 mm of travel past contact is inside the 6.5 mm axial limit");
    }
}

/// §5.4: 6.5 mm of over-travel along the stylus. A true straight line along the
/// stylus axis into a face square to it: 6.4 mm past contact is safe, 6.6 mm
/// damages the probe, and the damage is found where the axial deflection is
/// 6.5 mm (to the root-finder's tolerance plus the 1 µm trigger threshold,
/// which does not enter deflection).
#[test]
fn axial_overtravel_at_6_5_mm() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let q0 = posture(&mut rng);
    for (past, damaged) in [(6.4, false), (6.6, true)] {
        let w0 = world_with_face(3, q0, Vector3::z(), 2.0, 0.0);
        let axis = stylus_axis(&w0);
        let mut w = world_with_face(3, q0, -axis, 2.0, 0.0);
        let truth = w.truth.clone();
        let r = w.execute(&line(&truth, q0, axis * (2.0 + past)), None);
        assert_eq!(w.damaged(), damaged, "{past} mm past contact; max load {}", r.sweep.max_load);
        if damaged {
            let d = r.sweep.events.iter().find_map(|e| match e {
                SweepEvent::Damage { deflection, .. } => Some(*deflection),
                _ => None,
            });
            let d = d.expect("a damage event");
            assert!((d.axial_mm - 6.5).abs() < 1e-5, "{d:?}");
            assert!(d.tilt_deg < 1e-3, "{d:?}");
            assert!(!w.signal(), "a damaged probe switches nothing");
        } else {
            assert!((r.sweep.end.deflection.axial_mm - 6.4).abs() < 1e-4, "{:?}", r.sweep.end);
        }
    }
}

/// §5.4: 12.5° in ±X, ±Y — about 22 mm at the ball of a 100 mm stylus
/// (100 · tan 12.5° = 22.17 mm). A face parallel to the stylus, pushed sideways.
#[test]
fn lateral_overtravel_at_12_5_degrees() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let q0 = posture(&mut rng);
    // The true stylus axis of the errored world (seed 5), not the nominal one.
    let axis = stylus_axis(&world_with_face(5, q0, Vector3::z(), 1.0, 0.0));
    let side = axis.cross(&Vector3::new(0.2, 0.9, 0.1)).normalize();
    for (past, damaged) in [(22.0, false), (22.4, true)] {
        let mut w = world_with_face(5, q0, side, 1.0, 0.0);
        let truth = w.truth.clone();
        let r = w.execute(&line(&truth, q0, -side * (1.0 + past)), None);
        assert_eq!(w.damaged(), damaged, "{past} mm past contact; max load {}", r.sweep.max_load);
        if damaged {
            let d = r.sweep.events.iter().find_map(|e| match e {
                SweepEvent::Damage { deflection, .. } => Some(*deflection),
                _ => None,
            });
            let d = d.expect("a damage event");
            assert!((d.tilt_deg - 12.5).abs() < 1e-5 && (d.penetration_mm - 22.169).abs() < 1e-3, "{d:?}");
        }
    }
}

/// Backing off releases the signal; a face whose rectangle is not under the ball
/// is never touched (the "no plate there" case).
#[test]
fn release_and_missing_plate() {
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let q0 = posture(&mut rng);
    let w0 = World::new(&WorldConfig::default(), 0, q0).unwrap();
    let axis = stylus_axis(&w0);
    let mut w = world_with_face(7, q0, -axis, 1.0, 0.0);
    let truth = w.truth.clone();
    w.execute(&line(&truth, q0, axis * 2.0), None);
    assert!(w.signal());
    let here = w.reading();
    let r = w.execute(&line(&truth, here, -axis * 2.0), None);
    assert!(matches!(r.sweep.events.as_slice(), [SweepEvent::Release { .. }]), "{:?}", r.sweep.events);
    assert!(!w.signal());

    let mut w = world_with_face(7, q0, -axis, 1.0, 0.0);
    let i = w.plane_index("face").unwrap();
    let shift = w.planes[i].u.into_inner() * 400.0;
    w.planes[i].origin += shift;
    let r = w.execute(&line(&truth, q0, axis * 5.0), None);
    assert!(r.sweep.events.is_empty() && !w.signal());
}

/// A motion cut short stops where it was cut: the reading is the path at that
/// fraction (power lost mid-move).
#[test]
fn stop_part_way() {
    let q0 = [0.3, -0.6, 2.9, 0.1, 0.5, 0.2];
    let q1 = [0.5, -0.5, 2.7, 0.0, 0.6, 0.4];
    let mut w = World::new(&WorldConfig::default(), 1, q0).unwrap();
    let path = JointPath::Line { from: q0, to: q1 };
    let r = w.execute(&path, Some(0.25));
    assert_eq!(r.completed, 0.25);
    let expect = path.at(0.25);
    assert!(w.reading().iter().zip(expect).all(|(a, b)| (a - b).abs() < 1e-15));
}

/// The true link angles scatter about the readings with the configured σ:
/// over 2,000 motions the sample σ of each joint is within 10 % of it (the
/// standard error of a sample σ from n = 2000 is σ/√(2n) ≈ 1.6 %).
#[test]
fn repeatability_noise_has_its_sigma() {
    let cfg = WorldConfig { repeatability: Repeatability { joint_sigma_deg: 0.002 }, ..Default::default() };
    let q0 = [0.3, -0.6, 2.9, 0.1, 0.5, 0.2];
    let mut w = World::new(&cfg, 9, q0).unwrap();
    let n = 2000;
    let mut sum2 = [0.0; 6];
    for _ in 0..n {
        w.execute(&JointPath::Line { from: q0, to: q0 }, None);
        let t = w.true_joints();
        for i in 0..6 {
            sum2[i] += ((t[i] - q0[i]) / DEG).powi(2);
        }
    }
    for s in sum2 {
        let sigma = (s / n as f64).sqrt();
        assert!((sigma - 0.002).abs() < 0.0002, "{sigma}");
    }
}

/// A motion stopped part-way (a reaction's stop on the trigger, an edge
/// search's step, an abort) settles with the arm's full repeatability, as one
/// run to its end does: over 2,000 motions stopped at 30 %, 50 % and 70 % of
/// their path the sample σ of each joint's deviation is within 10 % of the
/// configured 0.002° (standard error ≈ 1.6 %, as above). A linear blend of
/// the old and new draws gives 0.0016°, 0.0014° and 0.0016°, and fails.
#[test]
fn a_motion_stopped_part_way_settles_with_the_full_repeatability() {
    let cfg = WorldConfig { repeatability: Repeatability { joint_sigma_deg: 0.002 }, ..Default::default() };
    let q0 = [0.3, -0.6, 2.9, 0.1, 0.5, 0.2];
    let q1 = [0.31, -0.59, 2.89, 0.11, 0.49, 0.21];
    for stop in [0.3, 0.5, 0.7] {
        let mut w = World::new(&cfg, 17, q0).unwrap();
        let n = 2000;
        let mut sum2 = [0.0; 6];
        for k in 0..n {
            let (from, to) = if k % 2 == 0 { (q0, q1) } else { (q1, q0) };
            // Back to the start first, so each stopped motion starts from a
            // settled arm.
            w.execute(&JointPath::Line { from: w.reading(), to: from }, None);
            w.execute(&JointPath::Line { from, to }, Some(stop));
            let (t, r) = (w.true_joints(), w.reading());
            for i in 0..6 {
                sum2[i] += ((t[i] - r[i]) / DEG).powi(2);
            }
        }
        for (i, s) in sum2.iter().enumerate() {
            let sigma = (s / n as f64).sqrt();
            assert!((sigma - 0.002).abs() < 0.0002, "stopped at {stop}: joint {} σ {sigma:.5}°", i + 1);
        }
    }
}

/// The induced errors the thesis's two cases use do move the true tip: with
/// Table 5.4's ±2 mm / ±0.02 rad the true tip is millimetres from the nominal one
/// (Table 5.5: deviations up to ~15 mm before calibration).
#[test]
fn induced_errors_move_the_tip() {
    let nominal = puma560_probe();
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    let errs = ParamVector::uniform(ParamSet::probe_position(), 2.0, 0.02, &mut rng);
    let truth = nominal.perturbed(&errs).unwrap();
    let q = posture(&mut rng);
    let d = (truth.fk(&q).translation.vector - nominal.fk(&q).translation.vector).norm();
    assert!(d > 1.0 && d < 40.0, "{d}");
}

/// A sphere is met where the ball's centre is the sphere's radius plus the
/// ball's from the sphere's centre, pressed in by the trigger threshold (within
/// §5.4's 1 µm repeatability), and the contact lies on the sphere — from off
/// its centre line too: the controller's straight line comes at it along the
/// stylus with the sphere up to 5 mm to the side, on the robot of Table 5.4's
/// errors.
#[test]
fn a_sphere_triggers_at_its_radius_plus_the_balls() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let nominal = puma560_probe();
    let radius = 12.7;
    for seed in 0..10 {
        let q0 = posture(&mut rng);
        let cfg = WorldConfig { errors: InducedErrors::Uniform { linear_mm: 2.0, angular_rad: 0.02, params: None }, ..Default::default() };
        let mut w = World::new(&cfg, seed, q0).unwrap();
        let axis = stylus_axis(&w);
        let side = axis.cross(&if axis.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() }).normalize();
        let centre = w.true_tool().translation.vector + axis * (5.0 + w.probe.ball_radius_mm + radius) + side * rng.random_range(-5.0..5.0);
        w.spheres.push(ConstraintSphere::new("ball", centre, radius).unwrap());
        let nominal_axis = nominal.fk(&q0).rotation * Vector3::z();
        let report = w.execute(&line(&nominal, q0, nominal_axis * 10.0), None);
        assert_eq!(report.touches.len(), 1, "seed {seed}: {:?}", report.sweep.events);
        let t = &report.touches[0];
        assert_eq!(t.plane, "ball");
        let d = (Vector3::from(t.centre) - centre).norm() - radius - w.probe.ball_radius_mm;
        assert!(d <= 1e-6 && d >= -w.probe.repeatability_mm - 1e-6, "seed {seed}: ball centre {d:e} mm from contact");
        assert!(((Vector3::from(t.contact) - centre).norm() - radius).abs() < 1e-9, "seed {seed}: the contact is on the sphere");
        assert!(w.signal() && !w.damaged(), "seed {seed}: still pressed in, within the over-travel");
    }
}

/// A scenario's world states spheres beside its faces; a bad one is named by
/// its field, and a sphere may not share a face's name.
#[test]
fn spheres_in_a_world_config() {
    let text = "[[planes]]\nname = \"z\"\npoint = [0, 0, -450]\nnormal = [0, 0, 1]\nsize_mm = [300, 300]\n[[spheres]]\nname = \"ball\"\ncentre = [-400, 200, -300]\nradius_mm = 12.7\n";
    let cfg: WorldConfig = toml::from_str(text).unwrap();
    let w = World::new(&cfg, 1, [0.0; 6]).unwrap();
    assert_eq!((w.planes.len(), w.spheres.len(), w.spheres[0].radius_mm), (1, 1, 12.7));
    assert_eq!(w.scene().surfaces().map(|s| s.name().to_string()).collect::<Vec<_>>(), ["z", "ball"]);
    let bad: WorldConfig = toml::from_str(&text.replace("radius_mm = 12.7", "radius_mm = -1")).unwrap();
    let e = World::new(&bad, 1, [0.0; 6]).unwrap_err().to_string();
    assert!(e.contains("spheres[0]") && e.contains("radius"), "{e}");
    let twice: WorldConfig = toml::from_str(&text.replace("name = \"ball\"", "name = \"z\"")).unwrap();
    let e = World::new(&twice, 1, [0.0; 6]).unwrap_err().to_string();
    assert!(e.contains("two surfaces are named \"z\""), "{e}");
}
