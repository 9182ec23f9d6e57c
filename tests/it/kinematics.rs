//! Property tests of the kinematic core: every analytic Jacobian against central
//! finite differences of forward kinematics, over seeded random configurations and
//! random (perturbed) robots of both link models, with base and tool.

use nalgebra::{DMatrix, Vector6};
use probecal::kinematics::presets::{puma560_modified_with_base, puma560_probe, puma560_standard};
use probecal::kinematics::{Identifiability, Joints, ParamId, ParamSet, ParamVector, Robot, pose_error};
use proptest::prelude::*;
use proptest::test_runner::{Config, RngAlgorithm, TestRng, TestRunner};

/// Central difference step: 1e-4 mm for lengths, 1e-6 rad for angles. The
/// truncation error (h²·f'''/6) and the rounding error (ε·|p|/h) are then both
/// below 1e-9 of a column's size for an arm of about a metre.
fn step(id: ParamId) -> f64 {
    if id.is_length() { 1e-4 } else { 1e-6 }
}

fn fd_column(robot: &Robot, q: &Joints, id: ParamId) -> Vector6<f64> {
    let h = step(id);
    let set = ParamSet::new([id]);
    let plus = robot.perturbed(&ParamVector::new(set.clone(), vec![h])).unwrap().fk(q);
    let minus = robot.perturbed(&ParamVector::new(set, vec![-h])).unwrap().fk(q);
    pose_error(&plus, &minus) / (2.0 * h)
}

/// 1e-6 relative to the column (the required bound), with an absolute floor for
/// columns that are exactly zero (e.g. a length's rotation part).
fn assert_close(analytic: &Vector6<f64>, numeric: &Vector6<f64>, what: &str) {
    let err = (analytic - numeric).norm();
    let bound = 1e-6 * analytic.norm().max(numeric.norm()) + 1e-9;
    assert!(err <= bound, "{what}: analytic {analytic:?} vs finite difference {numeric:?} (error {err:e} > {bound:e})");
}

prop_compose! {
    fn joints()(q in prop::array::uniform6(-std::f64::consts::PI..std::f64::consts::PI)) -> Joints { q }
}

prop_compose! {
    /// A robot of one of the thesis's three models, with every link parameter and
    /// the tool perturbed by up to ±2 mm / ±0.05 rad, β included, so that the
    /// Jacobian is checked away from the nominal geometry too.
    fn robot()(model in 0..3usize, errs in prop::collection::vec(-1.0f64..1.0, 41)) -> Robot {
        let base = match model { 0 => puma560_standard(), 1 => puma560_modified_with_base(), _ => puma560_probe() };
        let first = if base.link0.is_some() { 0 } else { 1 };
        let set = ParamSet::everything(first, true);
        let values = set.iter().zip(&errs).map(|(id, e)| if id.is_length() { 2.0 * e } else { 0.05 * e }).collect();
        base.perturbed(&ParamVector::new(set, values)).unwrap()
    }
}

fn runner(cases: u32) -> TestRunner {
    // A fixed seed: a failure is reproducible and CI runs what a developer ran.
    TestRunner::new_with_rng(Config { cases, failure_persistence: None, ..Config::default() }, TestRng::from_seed(RngAlgorithm::ChaCha, &[7; 32]))
}

#[test]
fn special_jacobian_matches_finite_differences() {
    runner(1000)
        .run(&(robot(), joints()), |(robot, q)| {
            let first = if robot.link0.is_some() { 0 } else { 1 };
            let set = ParamSet::everything(first, true);
            let j = robot.special_jacobian(&q, &set).unwrap();
            for (col, id) in set.iter().enumerate() {
                let analytic: Vector6<f64> = j.column(col).into_owned();
                assert_close(&analytic, &fd_column(&robot, &q, id), &format!("column {id} at q = {q:?}"));
            }
            Ok(())
        })
        .unwrap();
}

#[test]
fn ordinary_jacobian_matches_finite_differences() {
    runner(1000)
        .run(&(robot(), joints()), |(robot, q)| {
            let j = robot.jacobian(&q);
            for i in 0..6 {
                let h = 1e-6;
                let (mut qp, mut qm) = (q, q);
                qp[i] += h;
                qm[i] -= h;
                let numeric = pose_error(&robot.fk(&qp), &robot.fk(&qm)) / (2.0 * h);
                assert_close(&j.column(i).into_owned(), &numeric, &format!("joint {} at q = {q:?}", i + 1));
            }
            Ok(())
        })
        .unwrap();
}

/// A joint's column of the ordinary Jacobian is the θ column of the special one.
#[test]
fn theta_columns_are_the_ordinary_jacobian() {
    let robot = puma560_probe();
    let q = [0.3, -1.2, 0.8, 0.4, -0.6, 1.1];
    let set = ParamSet::parse_list("theta1,theta2,theta3,theta4,theta5,theta6").unwrap();
    let special = robot.special_jacobian(&q, &set).unwrap();
    let ordinary = robot.jacobian(&q);
    assert!((special - DMatrix::from_column_slice(6, 6, ordinary.as_slice())).abs().max() < 1e-12);
}

/// Stacks the special Jacobians of `configs` random configurations, rows weighted
/// as full-pose observations.
fn aggregated(robot: &Robot, set: &ParamSet, configs: usize, seed: u64) -> DMatrix<f64> {
    let mut rng = TestRng::from_seed(RngAlgorithm::ChaCha, &[seed as u8; 32]);
    let mut rows = Vec::new();
    for _ in 0..configs {
        let q: Joints = std::array::from_fn(|_| rng.random_range(-1.5..1.5));
        let j = robot.special_jacobian(&q, set).unwrap();
        rows.push(DMatrix::from_column_slice(6, set.len(), j.as_slice()));
    }
    let mut out = DMatrix::zeros(6 * configs, set.len());
    for (k, r) in rows.iter().enumerate() {
        out.view_mut((6 * k, 0), (6, set.len())).copy_from(r);
    }
    out
}

/// Thesis §4.5 footnote 3: with full-pose data the standard D-H model is singular
/// (condition number 3.2e17): d2 and d3 translate along the parallel axes z1 and
/// z2 (Eq. 3.35), so d2 − d3 is invisible.
#[test]
fn standard_dh_full_pose_is_singular_in_d2_d3() {
    let robot = puma560_standard();
    let set = ParamSet::full_pose_standard();
    let report = Identifiability::analyse(&aggregated(&robot, &set, 60, 1), &set, 1e-8);
    assert_eq!(report.rank, 23, "{report:#?}");
    assert!(report.raw_condition_number > 1e12, "{}", report.raw_condition_number);
    let unseen = &report.unseen[0];
    let d2 = unseen.combination.iter().find(|(id, _)| id.to_string() == "d2").map(|c| c.1).unwrap();
    let d3 = unseen.combination.iter().find(|(id, _)| id.to_string() == "d3").map(|c| c.1).unwrap();
    assert!((d2 + d3).abs() < 1e-6 && d2.abs() > 0.5, "{}", unseen.describe());
}

/// Table 4.5's 28 parameters of the modified model with the base link are all
/// identifiable from full-pose data.
#[test]
fn modified_model_with_base_is_identifiable() {
    let robot = puma560_modified_with_base();
    let set = ParamSet::full_pose_with_base();
    let report = Identifiability::analyse(&aggregated(&robot, &set, 60, 2), &set, 1e-8);
    assert!(report.is_full_rank(), "{report:#?}");
    assert!(report.condition_number < 1e6, "{}", report.condition_number);
}

/// The prepared chain's forward kinematics (one link step written out, see
/// `kinematics::chain`) against the product of the primitives of Eq. 3.3 and
/// 3.36 it stands for, `A0 · BOFF · A1(q1) ⋯ A6(q6) · TOOL`, on the same random
/// robots and configurations as the Jacobian tests: the finite differences
/// above check the Jacobians against this forward kinematics, so it must be
/// the chain the thesis defines.
#[test]
fn forward_kinematics_is_the_product_of_the_link_transforms() {
    runner(1000)
        .run(&(robot(), joints()), |(robot, q)| {
            let mut product = robot.frame0();
            for (link, qi) in robot.links.iter().zip(q) {
                product *= link.transform(qi);
            }
            product *= robot.tool.transform();
            let fk = robot.fk(&q);
            let chain = robot.chain();
            let tip = chain.tip(&q);
            // Rounding of a metre-long chain: 1e-9 mm and 1e-12 rad are far above it.
            let e = pose_error(&fk, &product);
            assert!(e.fixed_rows::<3>(0).norm() < 1e-9 && e.fixed_rows::<3>(3).norm() < 1e-12, "q = {q:?}: {e:?}");
            assert!((tip - product.translation.vector).norm() < 1e-9, "q = {q:?}");
            Ok(())
        })
        .unwrap();
}

/// The `Robot` methods reuse the chain last prepared on the thread while the
/// robot compares equal: a robot changed in place, or another robot, must get
/// its own chain — the same numbers as one prepared afresh, bit for bit.
#[test]
fn robot_methods_follow_the_robot_they_are_called_on() {
    let q: Joints = [0.4, -0.9, 2.6, 0.3, 0.7, -1.2];
    let set = ParamSet::probe_position();
    let mut robot = puma560_probe();
    let before = robot.fk(&q);
    assert_eq!(before, robot.chain().tool_frame(&q).to_pose());
    // A change of 1 µm in a2 moves the tip: a stale chain would not.
    robot.links[1].a += 1e-3;
    let after = robot.fk(&q);
    assert_eq!(after, robot.chain().tool_frame(&q).to_pose(), "fk after an in-place change is the fresh chain's");
    assert!((after.translation.vector - before.translation.vector).norm() > 5e-4, "the change moved the tip");
    // Alternating between two robots (what a finite difference does).
    let other = puma560_standard();
    for _ in 0..3 {
        assert_eq!(robot.fk(&q), after);
        assert_eq!(other.fk(&q), other.chain().tool_frame(&q).to_pose());
        let fresh = {
            let chain = robot.chain();
            let f = chain.frames(&q);
            let cols = chain.columns(&set).unwrap();
            nalgebra::Matrix6xX::from_columns(&cols.iter().map(|c| f.column(*c)).collect::<Vec<_>>())
        };
        assert_eq!(robot.special_jacobian(&q, &set).unwrap(), fresh);
        assert_eq!(robot.jacobian(&q), robot.chain().jacobian(&q));
    }
}

/// The caller's-buffer forms of the special Jacobian (`Robot::special_jacobian_into`,
/// `Chain::special_jacobian_into`) against central finite differences, with one
/// buffer reused across robots and configurations (first of the wrong size,
/// then holding the last case's columns), and the tip they return against the
/// forward kinematics.
#[test]
fn special_jacobian_into_a_reused_buffer_matches_finite_differences() {
    // The property runner takes a `Fn`: the buffers it reuses are cells.
    let robot_cell = std::cell::RefCell::new(nalgebra::Matrix6xX::from_element(3, f64::NAN));
    let chain_cell = std::cell::RefCell::new(nalgebra::Matrix6xX::zeros(0));
    runner(300)
        .run(&(robot(), joints()), |(robot, q)| {
            let (mut robot_buffer, mut chain_buffer) = (robot_cell.borrow_mut(), chain_cell.borrow_mut());
            let first = if robot.link0.is_some() { 0 } else { 1 };
            let set = ParamSet::everything(first, true);
            let tip = robot.special_jacobian_into(&q, &set, &mut robot_buffer).unwrap();
            assert!((tip - robot.fk(&q).translation.vector).norm() < 1e-9, "tip {tip:?} at q = {q:?}");
            let chain = robot.chain();
            let columns = chain.columns(&set).unwrap();
            if chain_buffer.ncols() != columns.len() {
                *chain_buffer = nalgebra::Matrix6xX::from_element(columns.len(), f64::NAN);
            }
            let frames = chain.special_jacobian_into(&q, &columns, &mut chain_buffer);
            assert!((frames.tip() - tip).norm() < 1e-9);
            for (col, id) in set.iter().enumerate() {
                let numeric = fd_column(&robot, &q, id);
                assert_close(&robot_buffer.column(col).into_owned(), &numeric, &format!("Robot::special_jacobian_into column {id} at q = {q:?}"));
                assert_close(&chain_buffer.column(col).into_owned(), &numeric, &format!("Chain::special_jacobian_into column {id} at q = {q:?}"));
            }
            Ok(())
        })
        .unwrap();
    // A set the robot cannot evaluate (link 0 on a robot without a base link)
    // is refused and leaves the buffer as it was.
    let robot = puma560_probe();
    let set = ParamSet::probe_position();
    let mut j = nalgebra::Matrix6xX::zeros(set.len());
    robot.special_jacobian_into(&[0.1; 6], &set, &mut j).unwrap();
    let before = j.clone();
    assert!(robot.special_jacobian_into(&[0.2; 6], &ParamSet::full_pose_with_base(), &mut j).is_none());
    assert_eq!(j, before);
}
