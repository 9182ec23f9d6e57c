//! Per-call cost of the kinematic core: forward kinematics, the special Jacobian
//! of the 23-parameter probe set (§5.5), the ordinary Jacobian (Appendix 3), the
//! closed-form PUMA inverse (Appendix 2) and the Newton refinement on a perturbed
//! robot. Run with `cargo bench --bench kinematics`.

use divan::{Bencher, black_box};
use probecal::kinematics::presets::puma560_probe;
use probecal::kinematics::{JointLimits, Joints, ParamSet, ParamVector, configuration_of, inverse, inverse_all, refine};
use rand::SeedableRng;

fn main() {
    divan::main();
}

/// A posture away from the singularities, in the PUMA's joint ranges.
const Q: Joints = [0.4, -0.9, 2.6, 0.3, 0.7, -1.2];

#[divan::bench]
fn forward_kinematics(b: Bencher) {
    let robot = puma560_probe();
    b.bench(|| black_box(&robot).fk(black_box(&Q)));
}

#[divan::bench]
fn special_jacobian_probe_23(b: Bencher) {
    let robot = puma560_probe();
    let set = ParamSet::probe_position();
    assert_eq!(set.len(), 23);
    b.bench(|| black_box(&robot).special_jacobian(black_box(&Q), &set));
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
