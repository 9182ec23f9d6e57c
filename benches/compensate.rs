//! RNN compensation per task point (thesis §7.3.3): it is required to fit the
//! 25 ms cycle with a factor of 1,000 to spare, i.e. under 25 µs. One point is
//! two iterations of the RNN compensator (Eq. 7.13–7.21) at a spiral point
//! (Eq. 7.22–7.27) with Table 4.2 as the calibrated model; the nominal inverse
//! (Appendix 2) is benched beside it.

use probecal::compensate::path::{PATH_CONFIGURATION, spiral_pose};
use probecal::study::compensation::thesis_models;
use probecal::compensate::{RnnCompOptions, Stop, Task, newton_raphson, rnn};
use probecal::kinematics::{JointLimits, inverse};

fn main() {
    divan::main();
}

const TWO: Stop = Stop { max_iterations: 2, tol_mm: 0.0, tol_rad: 0.0, resolution_rad: 0.0 };

#[divan::bench]
fn rnn_two_iterations_per_task_point(bencher: divan::Bencher) {
    let (nominal, calibrated) = thesis_models();
    let target = spiral_pose(1.3);
    let q = inverse(&nominal, &target, PATH_CONFIGURATION, &JointLimits::NONE).expect("reachable");
    let opts = RnnCompOptions::scalar(0.0, 1e6);
    bencher.bench(|| {
        let task = Task { nominal: &nominal, calibrated: &calibrated, target: divan::black_box(&target), q_nominal: &q };
        let r = rnn(&task, &opts, &TWO);
        assert!(r.residual().position_mm < 0.01);
        r
    });
}

#[divan::bench]
fn newton_raphson_two_iterations_per_task_point(bencher: divan::Bencher) {
    let (nominal, calibrated) = thesis_models();
    let target = spiral_pose(1.3);
    let q = inverse(&nominal, &target, PATH_CONFIGURATION, &JointLimits::NONE).expect("reachable");
    bencher.bench(|| {
        let task = Task { nominal: &nominal, calibrated: &calibrated, target: divan::black_box(&target), q_nominal: &q };
        newton_raphson(&task, &TWO)
    });
}

#[divan::bench]
fn nominal_inverse_plus_rnn_per_task_point(bencher: divan::Bencher) {
    let (nominal, calibrated) = thesis_models();
    let opts = RnnCompOptions::scalar(0.0, 1e6);
    bencher.bench(|| {
        let target = spiral_pose(divan::black_box(1.3));
        let q = inverse(&nominal, &target, PATH_CONFIGURATION, &JointLimits::NONE).expect("reachable");
        let task = Task { nominal: &nominal, calibrated: &calibrated, target: &target, q_nominal: &q };
        rnn(&task, &opts, &TWO)
    });
}

/// Pi-sigma inference per point (Eq. 6.4–6.5): the trained second-order network
/// of §6.4 on one encoded joint value.
#[divan::bench]
fn pisigma_inference_per_point(bencher: divan::Bencher) {
    use probecal::compensate::pisigma::{PiSigma, Training, encode, eq_6_14};
    let thetas: Vec<f64> = (0..25).map(|k| -std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * k as f64 / 24.0).collect();
    let xs: Vec<Vec<f64>> = thetas.iter().map(|&t| encode(t)).collect();
    let ts: Vec<f64> = thetas.iter().map(|&t| eq_6_14(t)).collect();
    let mut net = PiSigma::new(2, 2);
    assert!(net.train(&xs, &ts, &Training::default()).rms < 1e-5);
    let x = encode(0.4);
    bencher.bench(|| net.output(divan::black_box(&x)));
}

/// Pi-sigma accuracy model inference per point (§6.5, Figure 6.5 b): the six
/// networks of 6 summing units over the sines of the six joints (252 weights)
/// predict one pose's inaccuracy. Trained briefly: the figure is the cost of
/// a prediction, which does not depend on how well the weights fit.
#[divan::bench]
fn pisigma_accuracy_model_per_pose(bencher: divan::Bencher) {
    use probecal::compensate::accuracy_model::PiSigmaAccuracyModel;
    use probecal::study::accuracy_model::{AccuracyModelConfig, generate, samples};
    use probecal::compensate::pisigma::Training;
    let cfg = AccuracyModelConfig::thesis(1);
    let data = generate(&cfg).expect("the grid is in reach");
    let (model, _) = PiSigmaAccuracyModel::train(&samples(&data, &data.calibration), 6, false, &Training { epochs: 50, ..cfg.pisigma });
    assert_eq!(model.weight_count(), 252);
    let q = data.poses[data.test[0]].joints;
    bencher.bench(|| model.predict(divan::black_box(&q)));
}

/// §7.2.2's comparison: Eq. 7.3 solved per point (Newton–Raphson with the
/// calibrated model's Jacobian, to 1e-6 mm / 1e-9 rad) against the six Pi-sigma
/// networks' constant-time inference (K = 6 over sin and cos of the joints;
/// the weights do not change the work, so an untrained compensator times it).
#[divan::bench]
fn eq_7_3_optimisation_per_point(bencher: divan::Bencher) {
    let (nominal, calibrated) = thesis_models();
    let target = spiral_pose(1.3);
    let q = inverse(&nominal, &target, PATH_CONFIGURATION, &JointLimits::NONE).expect("reachable");
    let stop = Stop { max_iterations: 20, tol_mm: 1e-6, tol_rad: 1e-9, resolution_rad: 0.0 };
    bencher.bench(|| probecal::compensate::inverse_nn::optimise(&calibrated, divan::black_box(&target), &q, &stop));
}

#[divan::bench]
fn pi_sigma_inverse_compensation_per_point(bencher: divan::Bencher) {
    use probecal::compensate::inverse_nn::{Encoding, InverseCompensator};
    use probecal::compensate::pisigma::PiSigma;
    let encoding = Encoding::SinCos;
    let nn = InverseCompensator { networks: (0..6).map(|_| PiSigma::new(encoding.inputs(), 6)).collect(), encoding, scale_rad: [0.01; 6] };
    let q = [0.3, -0.8, 1.1, 0.4, 0.9, -0.2];
    bencher.bench(|| nn.compensate(divan::black_box(&q)));
}
