//! The generic accuracy model of thesis Chapter 6 on the simulated CMM
//! (§6.2 and §6.5, Tables 6.1 and 6.2): the non-geometric errors of the true
//! robot, the Pi-sigma and back-propagation accuracy models and their weight
//! counts, and the back-propagation gradient against finite differences.
//!
//! Training here runs fewer Pi-sigma epochs than the CLI (3000, not 20 000) to
//! keep the debug-profile tests short; the back-propagation networks run the
//! thesis's 1500. Figures quoted below are of seed 1 with these settings.

use probecal::study::accuracy_model::{self, AccuracyModelConfig, NonGeometricErrors, run_backprop, run_kinematic, run_pisigma};
use probecal::compensate::backprop::Mlp;
use probecal::compensate::pisigma::PiSigma;
use probecal::study::cmm::{self as cmm_study, CmmData, CmmModel};
use probecal::kinematics::presets::READY_DEG;
use std::process::Command;
use std::sync::OnceLock;

fn config() -> AccuracyModelConfig {
    let mut c = AccuracyModelConfig::thesis(1);
    c.pisigma.epochs = 3000;
    c
}

/// The 288 poses of seed 1, generated once for the whole binary.
fn data() -> &'static CmmData {
    static DATA: OnceLock<CmmData> = OnceLock::new();
    DATA.get_or_init(|| accuracy_model::generate(&config()).expect("the grid is in reach"))
}

/// §6.5: "half of the collected 288 data points were used for network training
/// and the remaining 144 points were used for evaluation".
#[test]
fn split_is_half_and_half() {
    let d = data();
    assert_eq!((d.calibration.len(), d.test.len(), d.spare.len()), (144, 144, 0));
    let mut all: Vec<usize> = d.calibration.iter().chain(&d.test).copied().collect();
    all.sort();
    assert_eq!(all, (0..288).collect::<Vec<_>>());
}

/// Without non-geometric errors the hook changes nothing: the same poses, noise
/// and split as the Chapter 4 study with the same seed.
#[test]
fn no_joint_errors_reproduce_the_cmm_study() {
    let cfg = AccuracyModelConfig { nongeometric: NonGeometricErrors::none(), ..config() };
    let ours = accuracy_model::generate(&cfg).unwrap();
    let theirs = cmm_study::generate(&cfg.cmm()).unwrap();
    assert_eq!(ours.test, theirs.test);
    assert_eq!(ours.calibration, theirs.calibration);
    for (a, b) in ours.poses.iter().zip(&theirs.poses) {
        assert_eq!(a.measured, b.measured);
    }
}

/// The gravity terms follow the arm's posture: at READY (arm straight up, θ2 =
/// −90°, θ3 = 90°) gravity exerts no torque on joints 2 and 3, with the upper
/// arm horizontal (θ2 = 0) joint 2 deflects by the full `c_ua`; the
/// transmission terms are `a sin θ + b cos 2θ`.
#[test]
fn nongeometric_offsets_follow_their_formulas() {
    let gravity_only = NonGeometricErrors { transmission_deg: 0.0, ..NonGeometricErrors::default() };
    let ready = READY_DEG.map(f64::to_radians);
    let d = gravity_only.offsets(&ready);
    assert!(d.iter().all(|v| v.abs() < 1e-18), "{d:?}");
    let horizontal = [0.0, 0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0];
    let d = gravity_only.offsets(&horizontal);
    // sin(θ2 + θ3) = 1: forearm horizontal too.
    let want2 = (gravity_only.shoulder_upper_arm_deg + gravity_only.shoulder_forearm_deg).to_radians();
    assert!((d[1] - want2).abs() < 1e-15 && (d[2] - gravity_only.elbow_forearm_deg.to_radians()).abs() < 1e-15, "{d:?}");
    let ng = NonGeometricErrors::default();
    let tr = ng.transmission();
    let q = [0.3, -1.0, 1.2, 0.5, -0.7, 2.0];
    let d = ng.offsets(&q);
    for i in [0, 3, 4, 5] {
        assert!((d[i] - (tr[i].0 * q[i].sin() + tr[i].1 * (2.0 * q[i]).cos())).abs() < 1e-18);
        assert!(tr[i].0.abs() <= ng.transmission_deg.to_radians() && tr[i].1.abs() <= ng.transmission_deg.to_radians());
    }
}

/// §6.2: the configuration-dependent errors are outside the kinematic model. On
/// noise-free data the modified model with the base fits geometric-only errors
/// exactly (measured: 4·10⁻¹³ mm average on the test poses), but leaves a
/// residual with the non-geometric errors (measured 0.034 mm) that is far above
/// what the 4 µm CMM alone leaves with geometric errors only (measured
/// 0.0026 mm): asserted 5 times the noise floor and 10⁻⁶ mm for the exact fit.
#[test]
fn nongeometric_errors_are_not_representable_by_the_kinematic_model() {
    let residual = |acc: f64, ng: NonGeometricErrors| {
        let cfg = AccuracyModelConfig { cmm_accuracy_mm: acc, nongeometric: ng, ..config() };
        let d = accuracy_model::generate(&cfg).unwrap();
        let case = cmm_study::run_case(&cfg.cmm(), &d, "4.6", CmmModel::ModifiedWithBase, [1.0; 6], &d.calibration).unwrap();
        case.test_after.position_mm.avg
    };
    let exact = residual(0.0, NonGeometricErrors::none());
    let nongeometric = residual(0.0, NonGeometricErrors::default());
    let floor = residual(0.004, NonGeometricErrors::none());
    assert!(exact < 1e-6, "geometric only, noise-free: {exact}");
    assert!(nongeometric > 5.0 * floor, "non-geometric {nongeometric} mm vs CMM noise floor {floor} mm");
}

/// Weight counts: §6.5's "6 * 6 * (6 + 1) = 252" for the Pi-sigma networks;
/// the 6 × 30 × 3 pair has 2 · (30 · 7 + 3 · 31) = 606, the thesis's 600 leaving
/// out the three output biases of each network.
#[test]
fn weight_counts() {
    assert_eq!(6 * PiSigma::new(6, 6).weight_count(), 252);
    assert_eq!(2 * Mlp::nguyen_widrow(6, 30, 3, 1).weight_count(), 606);
    // §6.4's sin, cos encoding doubles the inputs: 6 · 6 · 13 and 2 · (30 · 13 + 93).
    assert_eq!(6 * PiSigma::new(12, 6).weight_count(), 468);
    assert_eq!(2 * Mlp::nguyen_widrow(12, 30, 3, 1).weight_count(), 966);
}

/// Table 6.1 against Table 4.6's "before": the thesis's Pi-sigma model leaves
/// 0.2411 / 3.30 = 7.3 % of the position error and 0.4419 / 2.63 = 16.8 % of
/// the orientation error. With §6.4's (sin, cos) inputs the model does at least
/// as well here: measured 0.298 mm of 4.17 (7.1 %) and 0.162° of 1.86° (8.7 %);
/// asserted below 10 % and 16.8 %.
#[test]
fn pisigma_accuracy_model_is_far_below_uncompensated() {
    let d = data();
    let (_, uncompensated) = run_kinematic(&config(), d).unwrap();
    let (_, ps) = run_pisigma(&config(), d, true);
    assert_eq!(ps.adjustable_parameters, 468);
    let p = ps.test.position_mm.avg / uncompensated.position_mm.avg;
    let o = ps.test.orientation_deg.avg / uncompensated.orientation_deg.avg;
    assert!(p < 0.10 && o < 0.168, "position {p:.3}, orientation {o:.3} of uncompensated: {:?}", ps.test);
}

/// §6.5's input layer, `sin θ` alone (252 weights), cannot tell apart poses
/// whose wrist joints differ by θ ↔ π − θ, and this grid moves joints 4 and 6
/// over more than 180°: the model stalls at 41 % of the uncompensated position
/// error (measured 1.73 mm), 5.8 times worse than with (sin, cos). Asserted:
/// the span, below the uncompensated error, and three times worse than
/// (sin, cos).
#[test]
fn sine_inputs_alone_cannot_tell_the_wrist_poses_apart() {
    let d = data();
    let span = |j: usize| {
        let v: Vec<f64> = d.poses.iter().map(|p| p.joints[j].to_degrees()).collect();
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max) - v.iter().copied().fold(f64::INFINITY, f64::min)
    };
    assert!(span(3) > 180.0 && span(5) > 180.0, "J4 {} J6 {}", span(3), span(5));
    let (_, uncompensated) = run_kinematic(&config(), d).unwrap();
    let (_, sine) = run_pisigma(&config(), d, false);
    let (_, both) = run_pisigma(&config(), d, true);
    assert_eq!(sine.adjustable_parameters, 252);
    assert!(sine.test.position_mm.avg < 0.6 * uncompensated.position_mm.avg, "{:?}", sine.test);
    assert!(sine.test.position_mm.avg > 3.0 * both.test.position_mm.avg, "sin {:?} sin,cos {:?}", sine.test, both.test);
}

/// Table 6.2 against 6.1: "the back-propagation networks achieved the same level
/// of accuracy as the Pi-sigma networks" (0.2383 vs 0.2411 mm, 0.4249 vs
/// 0.4419°). After the thesis's 1500 epochs, measured 0.300 mm / 0.130° against
/// Pi-sigma's 0.298 mm / 0.162°; asserted within a factor 1.5 either way.
#[test]
fn backprop_reaches_the_pisigma_level() {
    let d = data();
    let (_, ps) = run_pisigma(&config(), d, true);
    let (_, bp) = run_backprop(&config(), d, true);
    assert_eq!(bp.epochs, vec![1500, 1500]);
    for (a, b) in [(ps.test.position_mm.avg, bp.test.position_mm.avg), (ps.test.orientation_deg.avg, bp.test.orientation_deg.avg)] {
        assert!(a < 1.5 * b && b < 1.5 * a, "Pi-sigma {:?} back-prop {:?}", ps.test, bp.test);
    }
}

/// The back-propagation gradient (½ SSE over all weights) against central
/// differences, on a small network and random patterns.
#[test]
fn backprop_gradient_matches_finite_differences() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let net = Mlp::nguyen_widrow(4, 5, 3, 3);
    let xs: Vec<Vec<f64>> = (0..9).map(|_| (0..4).map(|_| rng.random_range(-1.0..1.0)).collect()).collect();
    let ts: Vec<Vec<f64>> = (0..9).map(|_| (0..3).map(|_| rng.random_range(-1.0..1.0)).collect()).collect();
    let g = net.gradient(&xs, &ts);
    let w = net.flat();
    assert_eq!(g.len(), w.len());
    let h = 1e-6;
    for k in 0..w.len() {
        let mut n = net.clone();
        let mut v = w.clone();
        v[k] += h;
        n.set_flat(&v);
        let up = n.half_sse(&xs, &ts);
        v[k] -= 2.0 * h;
        n.set_flat(&v);
        let down = n.half_sse(&xs, &ts);
        let fd = (up - down) / (2.0 * h);
        assert!((fd - g[k]).abs() < 1e-6 * (1.0 + g[k].abs()), "weight {k}: analytic {} fd {fd}", g[k]);
    }
}

/// The CLI prints the comparison as JSON; with few epochs, to keep it quick.
/// Its standard error is a pipe here, not a terminal: no training progress
/// bar is drawn into it.
#[test]
fn cli_prints_the_comparison_as_json() {
    let out = Command::new(env!("CARGO_BIN_EXE_probecal"))
        .args(["simulate", "--protocol", "accuracy-model", "--json", "--pisigma-epochs", "100", "--backprop-epochs", "100"])
        .output()
        .expect("run probecal");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("epochs") && !stderr.contains('\u{1b}'), "a progress bar on a pipe: {stderr}");
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["pisigma"]["adjustable_parameters"], 252);
    assert_eq!(v["backprop"]["adjustable_parameters"], 606);
    assert_eq!(v["pisigma"]["epochs"][0], 100);
    assert!(v["uncompensated"]["position_mm"]["avg"].as_f64().unwrap() > 1.0);
}

/// Moving the nominal pose by a predicted inaccuracy (`corrected`) inverts
/// `pose_error`: "predicting" with the calibrated kinematic model's own
/// difference from the nominal one gives back run_case's Table 4.6 figures
/// (an independent path: run_case evaluates the calibrated forward kinematics).
#[test]
fn compensating_with_the_kinematic_difference_is_the_calibrated_model() {
    use probecal::kinematics::pose_error;
    let d = data();
    let cfg = config();
    let case = cmm_study::run_case(&cfg.cmm(), d, "4.6", CmmModel::ModifiedWithBase, [1.0; 6], &d.calibration).unwrap();
    let identified = d.nominal.perturbed(&case.report.errors).unwrap();
    let via = accuracy_model::compensated_stats(d, &d.test, &|q| pose_error(&identified.fk(q), &d.nominal.fk(q)));
    assert!((via.position_mm.avg - case.test_after.position_mm.avg).abs() < 1e-9, "{via:?} vs {:?}", case.test_after);
    assert!((via.orientation_deg.max - case.test_after.orientation_deg.max).abs() < 1e-9, "{via:?} vs {:?}", case.test_after);
}
