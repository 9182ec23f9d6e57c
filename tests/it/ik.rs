//! Property tests of the inverse kinematics (what the inverse must reach): FK ∘ IK round
//! trips for all eight configurations over seeded random reachable poses, on the
//! three presets and on PUMA-shaped robots with perturbed lengths, offsets, base
//! and tool; unreachable poses and joint limits as errors; the Newton refinement
//! on robots that are not PUMA-shaped.

use nalgebra::Vector3;
use probecal::kinematics::inverse::ReachLimit;
use probecal::kinematics::presets::{puma560_modified_with_base, puma560_probe, puma560_standard};
use probecal::kinematics::transform::{rot_x, rot_z, trans};
use probecal::kinematics::{
    Configuration, IkError, JointLimits, Joints, ParamSet, ParamVector, Pose, Robot, Tool, configuration_of, inverse, inverse_all, inverse_nearest, refine,
    refine_position,
};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};
use std::f64::consts::PI;

fn runner(cases: u32) -> TestRunner {
    // A fixed seed: a failure is reproducible and CI runs what a developer ran.
    TestRunner::new_with_rng(Config { cases, failure_persistence: None, ..Config::default() }, TestRng::from_seed(RngAlgorithm::ChaCha, &[11; 32]))
}

prop_compose! {
    /// Joints anywhere on the circle, J5 kept 0.5° off the wrist singularity (there
    /// the closed form reports `WristSingular` instead of picking J4).
    fn joints()(q in prop::array::uniform6(-PI..PI), flip in any::<bool>(), j5 in 0.01f64..(PI - 0.01)) -> Joints {
        let mut q = q;
        q[4] = if flip { -j5 } else { j5 };
        q
    }
}

prop_compose! {
    /// One of the presets, or a PUMA-shaped robot: every length, joint offset and
    /// the tool (rotation too) perturbed by up to ±2 mm / ±0.05 rad, and for the
    /// base-link preset link 0 as well, but no twist or β — the closed form must
    /// still invert it exactly.
    fn puma_shaped()(model in 0..3usize, perturb in any::<bool>(), errs in prop::collection::vec(-1.0f64..1.0, 40)) -> Robot {
        let base = match model { 0 => puma560_standard(), 1 => puma560_modified_with_base(), _ => puma560_probe() };
        if !perturb {
            return base;
        }
        let first = if base.link0.is_some() { 0 } else { 1 };
        let names: Vec<String> = (first..=6)
            .flat_map(|l| {
                let mut v = vec![format!("a{l}"), format!("d{l}"), format!("theta{l}")];
                if l == 0 {
                    v.extend([format!("alpha{l}"), format!("beta{l}")]);
                }
                v
            })
            .chain(["tool_x", "tool_y", "tool_z", "tool_roll", "tool_pitch", "tool_yaw"].map(String::from))
            // a4, a5, d5 would move the wrist axes apart: not PUMA-shaped.
            .filter(|n| !matches!(n.as_str(), "a4" | "a5" | "d5"))
            .collect();
        let set = ParamSet::parse_list(&names.join(",")).unwrap();
        let values = set.iter().zip(&errs).map(|(id, e)| if id.is_length() { 2.0 * e } else { 0.05 * e }).collect();
        base.perturbed(&ParamVector::new(set, values)).unwrap()
    }
}

fn assert_same_pose(a: &Pose, b: &Pose, what: &str) {
    let dp = (a.translation.vector - b.translation.vector).norm();
    let dr = a.rotation.angle_to(&b.rotation);
    // The required bound: below 1e-8 mm and 1e-9 rad.
    assert!(dp < 1e-8 && dr < 1e-9, "{what}: {dp:e} mm, {dr:e} rad");
}

/// FK ∘ IK below 1e-8 mm and 1e-9 rad for all eight configurations over
/// random reachable poses (FK of random joints), each solution in the
/// configuration asked for; one of the eight is the posture the pose came from.
#[test]
fn fk_of_ik_round_trips_in_all_eight_configurations() {
    runner(1000)
        .run(&(puma_shaped(), joints()), |(robot, q)| {
            let target = robot.fk(&q);
            let own = configuration_of(&robot, &q);
            let mut found_own = false;
            for (config, result) in inverse_all(&robot, &target, &JointLimits::NONE) {
                // With a1 ≠ 0 the two arms put the shoulder at different distances
                // from the wrist centre (u = ±√(r² − w²) − a1), so near the edge of
                // the workspace the other arm may be out of reach.
                if let Err(IkError::OutOfReach { limit: ReachLimit::TooFar | ReachLimit::TooNear, by_mm, .. }) = &result {
                    if robot.links[0].a != 0.0 && config.arm != own.arm && *by_mm <= 2.0 * robot.links[0].a.abs() {
                        continue;
                    }
                }
                let sol = result.unwrap_or_else(|e| panic!("{config} of q = {q:?}: {e}"));
                assert_same_pose(&robot.fk(&sol), &target, &format!("{config} at q = {q:?}"));
                assert_eq!(configuration_of(&robot, &sol), config, "solution {sol:?} of q = {q:?}");
                if config == own {
                    found_own = true;
                    let gap = sol.iter().zip(&q).map(|(a, b)| probecal::kinematics::val2::normalize_rad(a - b).abs()).fold(0.0, f64::max);
                    assert!(gap < 1e-7, "{config}: {sol:?} is not the original {q:?}");
                }
            }
            assert!(found_own);
            Ok(())
        })
        .unwrap();
}

/// The reach of the nominal probe model, derived independently of the solver: the
/// wrist centre c (the flange less d6 along its z) is at planar distance
/// ρ = √(cx² + cy² − d2² + cz²) from the shoulder (d1 = a1 = 0), the stretched arm
/// reaches a2 + √(a3² + d4²) = 431.8 + 433.547 = 865.347 mm (Table 5.1).
#[test]
fn targets_beyond_reach_say_by_how_much() {
    let robot = puma560_probe();
    let reach = 431.8 + 20.32f64.hypot(433.07);
    for (centre, expected_by) in
        [(Vector3::new(600.0, 149.09, 700.0), (600.0f64.powi(2) + 700.0f64.powi(2)).sqrt() - reach), (Vector3::new(0.0, 149.09, -1000.0), 1000.0 - reach)]
    {
        // A flange pointing down (A = 90) with the wrist centre at `centre`.
        let flange = trans(centre.x, centre.y, centre.z - 56.25) * rot_x(PI);
        let target = flange * robot.tool.transform();
        for (config, result) in inverse_all(&robot, &target, &JointLimits::NONE) {
            match result {
                Err(IkError::OutOfReach { limit: ReachLimit::TooFar, by_mm, .. }) => {
                    assert!((by_mm - expected_by).abs() < 1e-9, "{config}: {by_mm} vs {expected_by}")
                }
                other => panic!("{config}: expected out of reach, got {other:?}"),
            }
        }
    }
}

/// A wrist centre on the joint-1 axis is inside the shoulder offset d2 = 149.09 mm
/// (Table 5.1) by all of it.
#[test]
fn targets_inside_the_shoulder_offset_are_errors() {
    let robot = puma560_probe();
    let target = trans(0.0, 0.0, 500.0 - 56.25) * rot_x(PI) * robot.tool.transform();
    let err = inverse(&robot, &target, Configuration::READY, &JointLimits::NONE).unwrap_err();
    match &err {
        IkError::OutOfReach { limit: ReachLimit::InsideShoulderOffset, by_mm, .. } => assert!((by_mm - 149.09).abs() < 1e-9, "{err}"),
        other => panic!("{other:?}"),
    }
    assert!(err.to_string().contains("149.09 mm inside the shoulder offset"), "{err}");
}

/// Unreachable poses over random targets: scaling a reachable wrist centre beyond
/// the stretched arm makes every configuration fail with `TooFar`.
#[test]
fn random_far_targets_are_unreachable() {
    let robot = puma560_standard();
    runner(200)
        .run(&(joints(), 1.01f64..3.0), |(q, scale)| {
            let target = robot.fk(&q);
            let far = Pose::from_parts((target.translation.vector * (scale * 2000.0 / target.translation.vector.norm())).into(), target.rotation);
            for (config, r) in inverse_all(&robot, &far, &JointLimits::NONE) {
                prop_assert!(matches!(r, Err(IkError::OutOfReach { .. })), "{config}: {r:?}");
            }
            Ok(())
        })
        .unwrap();
}

/// Joint limits: a posture with J1 = 170° (the PUMA's J1 stops at ±160°) is
/// reported as joint 1 out of range; J2 = −200° is inside J2's −225…45 and comes
/// back as −200°, not as its principal value 160°.
#[test]
fn joint_limits_are_reported_and_respected() {
    let robot = puma560_probe();
    let deg = |d: [f64; 6]| d.map(f64::to_radians);
    let q = deg([170.0, -60.0, 150.0, 20.0, 40.0, 10.0]);
    let err = inverse(&robot, &robot.fk(&q), configuration_of(&robot, &q), &JointLimits::PUMA560).unwrap_err();
    match err {
        IkError::JointLimit { joint: 1, value_deg, min_deg: -160.0, max_deg: 160.0 } => assert!((value_deg - 170.0).abs() < 1e-9),
        other => panic!("{other:?}"),
    }
    assert_eq!(JointLimits::PUMA560.check(&q).unwrap_err().to_string(), "joint 1 would be at 170.000°, outside its range -160° … 160°");

    let q = deg([10.0, -200.0, 150.0, 20.0, 40.0, 10.0]);
    let sol = inverse(&robot, &robot.fk(&q), configuration_of(&robot, &q), &JointLimits::PUMA560).unwrap();
    assert!((sol[1].to_degrees() + 200.0).abs() < 1e-9, "{sol:?}");
}

/// A small Cartesian step from a posture with J4 and J6 beyond ±180° keeps them
/// there, as a controller does; the plain inverse would wrap them.
#[test]
fn nearest_solution_unwraps_joints_4_and_6() {
    let robot = puma560_probe();
    let current = [10.0, -50.0, 160.0, 165.0, 30.0, 250.0].map(f64::to_radians);
    let target = trans(0.5, -0.3, 0.2) * robot.fk(&current) * rot_z(1e-3);
    let q = inverse_nearest(&robot, &target, &current, &JointLimits::PUMA560).unwrap();
    assert_same_pose(&robot.fk(&q), &target, "nearest");
    for i in 0..6 {
        assert!((q[i] - current[i]).abs() < 0.01, "joint {}: {} from {}", i + 1, q[i].to_degrees(), current[i].to_degrees());
    }
    // J6 = 250° and J6 = 89.9° → 90.1° cross no wrist flip, though cos θ6 changes sign.
    let current = [0.0, -45.0, 170.0, 30.0, 45.0, 89.9].map(f64::to_radians);
    let mut stepped = current;
    stepped[5] = 90.1f64.to_radians();
    let q = inverse_nearest(&robot, &robot.fk(&stepped), &current, &JointLimits::PUMA560).unwrap();
    assert!(q.iter().zip(&stepped).all(|(a, b)| (a - b).abs() < 1e-9), "{q:?}");
}

/// `refine` inverts a robot that is not PUMA-shaped (twists and β perturbed) from
/// the nominal closed form, to a pose error far below the print resolution.
#[test]
fn refine_inverts_a_perturbed_robot() {
    let nominal = puma560_probe();
    let set = ParamSet::everything(1, true);
    let mut rng = TestRng::from_seed(RngAlgorithm::ChaCha, &[3; 32]);
    let errors = ParamVector::uniform(set, 0.5, 2e-3, &mut rng);
    let truth = nominal.perturbed(&errors).unwrap();
    runner(200)
        .run(&joints(), |q| {
            // Newton needs a regular Jacobian near the answer: keep away from the
            // shoulder (u = a2 c2 + a3 c23 + d4 s23 ≈ 0), elbow (stretched or folded
            // forearm, θ3 ≈ ψ = atan2(d4, a3) or ψ + 180°) and wrist (sin θ5 ≈ 0)
            // singularities, where the nominal seed may sit on another branch.
            let u = 431.8 * q[1].cos() - 20.32 * (q[1] + q[2]).cos() + 433.07 * (q[1] + q[2]).sin();
            let psi = 433.07f64.atan2(-20.32);
            prop_assume!(u.abs() > 30.0 && (q[2] - psi).sin().abs() > 0.1 && q[4].sin().abs() > 0.1);
            let target = truth.fk(&q);
            prop_assert!(matches!(inverse(&truth, &target, Configuration::READY, &JointLimits::NONE), Err(IkError::NotPumaGeometry(_))));
            // Near the shoulder cylinder the nominal model may not reach what the
            // true robot reaches; there is no closed-form seed then.
            let seed = inverse(&nominal, &target, configuration_of(&nominal, &q), &JointLimits::NONE);
            prop_assume!(seed.is_ok());
            let seed = seed.unwrap();
            let (sol, steps) = refine(&truth, &target, &seed, 1e-9, 1e-12, 20).unwrap_or_else(|e| panic!("q = {q:?}, seed {seed:?}: {e}"));
            assert_same_pose(&truth.fk(&sol), &target, "refined");
            prop_assert!(steps <= 8, "{steps} steps");
            let (psol, _) = refine_position(&truth, target.translation.vector, &seed, 1e-9, 50).unwrap();
            prop_assert!((truth.fk(&psol).translation.vector - target.translation.vector).norm() <= 1e-9);
            Ok(())
        })
        .unwrap();
}

/// An iteration that cannot get there says how far it got.
#[test]
fn refine_reports_failure_to_converge() {
    let robot = puma560_standard().with_tool(Tool::offset(0.0, 0.0, 100.0));
    let far = trans(5000.0, 0.0, 0.0);
    let err = refine(&robot, &far, &[0.0, -1.0, 1.0, 0.0, 0.5, 0.0], 1e-6, 1e-9, 30).unwrap_err();
    match err {
        IkError::NotConverged { position_error_mm, .. } => assert!(position_error_mm > 3000.0, "{err}"),
        other => panic!("{other:?}"),
    }
}
