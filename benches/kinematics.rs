//! Per-call cost of the kinematic core: forward kinematics, the special Jacobian
//! of the 23-parameter probe set (§5.5), the ordinary Jacobian (Appendix 3), the
//! closed-form PUMA inverse (Appendix 2) and the Newton refinement on a perturbed
//! robot. Run with `cargo bench --bench kinematics`.
//!
//! The `Robot` methods reuse the chain (the twists' cosines, the base and TOOL
//! transforms) last prepared on the thread after a test of the robot's numbers;
//! `prepared` measures the same quantities on a chain prepared once, as the
//! identifier evaluates them at every touch, and `prepare` what a changed robot
//! pays on top.

use divan::{Bencher, black_box};
use probecal::kinematics::presets::puma560_probe;
use probecal::kinematics::{JointLimits, Joints, ParamSet, ParamVector, configuration_of, inverse, inverse_all, refine};
use nalgebra::{Matrix3xX, Matrix6xX};
use rand::SeedableRng;

fn main() {
    // `PROBECAL_PROFILE=1` calls each operation 10 000 times in a function of
    // its own instead of benchmarking, for instruction counts per call:
    //   PROBECAL_PROFILE=1 valgrind --tool=callgrind target/release/deps/kinematics-…
    //   callgrind_annotate --inclusive=yes callgrind.out.* | grep profile_
    if std::env::var_os("PROBECAL_PROFILE").is_some() {
        profile::all(10_000);
        return;
    }
    divan::main();
}

mod profile {
    use super::*;

    #[inline(never)]
    fn profile_robot_fk(n: usize) {
        let robot = puma560_probe();
        for _ in 0..n {
            black_box(black_box(&robot).fk(black_box(&Q)));
        }
    }

    #[inline(never)]
    fn profile_robot_special_jacobian_23(n: usize) {
        let robot = puma560_probe();
        let set = ParamSet::probe_position();
        for _ in 0..n {
            black_box(black_box(&robot).special_jacobian(black_box(&Q), &set));
        }
    }

    #[inline(never)]
    fn profile_prepared_fk(n: usize) {
        let chain = puma560_probe().chain();
        for _ in 0..n {
            black_box(black_box(&chain).tool_frame(black_box(&Q)));
        }
    }

    #[inline(never)]
    fn profile_prepared_special_jacobian_23(n: usize) {
        let chain = puma560_probe().chain();
        let columns = chain.columns(&ParamSet::probe_position()).unwrap();
        let mut j = Matrix6xX::zeros(columns.len());
        for _ in 0..n {
            let f = black_box(&chain).frames(black_box(&Q));
            for (k, c) in columns.iter().enumerate() {
                j.set_column(k, &f.column(*c));
            }
            black_box(&j);
        }
    }

    pub fn all(n: usize) {
        profile_robot_fk(n);
        profile_robot_special_jacobian_23(n);
        profile_prepared_fk(n);
        profile_prepared_special_jacobian_23(n);
    }
}

/// A posture away from the singularities, in the PUMA's joint ranges.
const Q: Joints = [0.4, -0.9, 2.6, 0.3, 0.7, -1.2];

/// The cached path of every call after the first. The first call, which
/// prepares the chain, is made before timing, and a sample is 32 calls (as
/// divan chooses for the prepared chain): left to choose, divan took the
/// first sample's microseconds for the cost of a call and timed one call per
/// sample, the timer's 20 ns in each.
#[divan::bench(sample_size = 32)]
fn forward_kinematics(b: Bencher) {
    let robot = puma560_probe();
    black_box(robot.fk(&Q));
    b.bench(|| black_box(&robot).fk(black_box(&Q)));
}

/// Each call allocates its matrix and frees it before the next (divan would
/// otherwise keep a sample's results alive and drop them together, or time a
/// single call per sample with the timer's 20 ns in it, so a sample is 800
/// calls, as divan chooses for the forms that allocate nothing).
#[divan::bench(sample_size = 800)]
fn special_jacobian_probe_23(b: Bencher) {
    let robot = puma560_probe();
    let set = ParamSet::probe_position();
    assert_eq!(set.len(), 23);
    b.bench_local(|| {
        let j = black_box(&robot).special_jacobian(black_box(&Q), &set);
        black_box(&j);
    });
}

/// The same into a matrix the caller allocated once (what a loop over
/// configurations does), with the tip from the same pass.
#[divan::bench]
fn special_jacobian_probe_23_into(b: Bencher) {
    let robot = puma560_probe();
    let set = ParamSet::probe_position();
    let mut j = Matrix6xX::zeros(set.len());
    b.bench_local(|| black_box(black_box(&robot).special_jacobian_into(black_box(&Q), &set, &mut j)));
}

#[divan::bench]
fn ordinary_jacobian(b: Bencher) {
    let robot = puma560_probe();
    b.bench(|| black_box(&robot).jacobian(black_box(&Q)));
}

#[divan::bench]
fn closed_form_inverse(b: Bencher) {
    let robot = puma560_probe();
    let target = robot.fk(&Q);
    let config = configuration_of(&robot, &Q);
    b.bench(|| inverse(black_box(&robot), black_box(&target), config, &JointLimits::PUMA560));
}

#[divan::bench]
fn closed_form_inverse_all_eight(b: Bencher) {
    let robot = puma560_probe();
    let target = robot.fk(&Q);
    b.bench(|| inverse_all(black_box(&robot), black_box(&target), &JointLimits::NONE));
}

/// Newton on a robot with 0.5 mm / 2 mrad errors in every parameter, seeded by
/// the nominal closed form, to 1e-9 mm and 1e-12 rad.
#[divan::bench]
fn refine_perturbed_from_nominal(b: Bencher) {
    let nominal = puma560_probe();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let truth = nominal.perturbed(&ParamVector::uniform(ParamSet::everything(1, true), 0.5, 2e-3, &mut rng)).unwrap();
    let target = truth.fk(&Q);
    let seed = inverse(&nominal, &target, configuration_of(&nominal, &Q), &JointLimits::NONE).unwrap();
    b.bench(|| refine(black_box(&truth), black_box(&target), &seed, 1e-9, 1e-12, 20).unwrap());
}

mod prepared {
    use super::*;

    #[divan::bench]
    fn forward_kinematics(b: Bencher) {
        let chain = puma560_probe().chain();
        b.bench(|| black_box(&chain).tool_frame(black_box(&Q)));
    }

    /// The tip alone, as the plane models need it.
    #[divan::bench]
    fn tip(b: Bencher) {
        let chain = puma560_probe().chain();
        b.bench(|| black_box(&chain).tip(black_box(&Q)));
    }

    /// All six rows of the 23 columns, into a matrix allocated once.
    #[divan::bench]
    fn special_jacobian_probe_23(b: Bencher) {
        let chain = puma560_probe().chain();
        let columns = chain.columns(&ParamSet::probe_position()).unwrap();
        let mut j = Matrix6xX::zeros(columns.len());
        b.bench_local(|| {
            black_box(black_box(&chain).special_jacobian_into(black_box(&Q), &columns, &mut j).tip());
        });
    }

    /// The tip and the position rows of the 23 columns: one touch of the
    /// plane models' linearisation.
    #[divan::bench]
    fn tip_and_position_jacobian_probe_23(b: Bencher) {
        let chain = puma560_probe().chain();
        let columns = chain.columns(&ParamSet::probe_position()).unwrap();
        let mut j = Matrix3xX::zeros(columns.len());
        b.bench_local(|| {
            let f = black_box(&chain).frames(black_box(&Q));
            for (k, c) in columns.iter().enumerate() {
                j.set_column(k, &f.position_column(*c));
            }
            black_box(&j);
            f.tip()
        });
    }

    #[divan::bench]
    fn ordinary_jacobian(b: Bencher) {
        let chain = puma560_probe().chain();
        b.bench(|| {
            let f = black_box(&chain).frames(black_box(&Q));
            std::array::from_fn::<_, 6, _>(|i| f.joint_column(i))
        });
    }

    /// Preparing the chain: what each `Robot` method pays on top.
    #[divan::bench]
    fn prepare(b: Bencher) {
        let robot = puma560_probe();
        b.bench(|| black_box(&robot).chain());
    }
}
