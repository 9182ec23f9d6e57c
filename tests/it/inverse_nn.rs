//! Non-parametric inverse compensation (thesis §7.2.2, Table 7.1):
//! Eq. 7.3 by Newton–Raphson on the CMM-calibrated model, six Pi-sigma
//! networks, and `probecal simulate --protocol inverse-compensation`.
//!
//! The library tests share one run: seed 1, the sine-and-cosine inputs, and
//! 3 000 epochs per network instead of the CLI's 20 000 so that a debug build
//! stays within seconds (release: 1.1 s against 7 s). The figures quoted are
//! those of that run. The README's figures are those of the CLI's defaults (the
//! sine inputs, 20 000 epochs) and of `--encoding sin-cos`, run through the binary
//! below: about 1.5 s each at the tests' opt-level 1 (0.3 s for the 3 000-epoch
//! study).

use probecal::compensate::inverse_nn::Encoding;
use probecal::study::inverse_compensation::{self as inverse_nn, InverseCompConfig, InverseCompResult, TRANSDUCER_RESOLUTION_DEG};
use std::process::Command;
use std::sync::OnceLock;

fn study() -> &'static InverseCompResult {
    static RUN: OnceLock<InverseCompResult> = OnceLock::new();
    RUN.get_or_init(|| {
        let mut cfg = InverseCompConfig::thesis(1);
        cfg.encoding = Encoding::SinCos;
        cfg.epochs = 3_000;
        inverse_nn::run(&cfg).expect("the CMM study runs")
    })
}

/// Eq. 7.3 with six joints for six pose components: at the grid's non-singular
/// poses the minimum is a zero residual ("close to zero", §7.2.2). Newton stops
/// once within its tolerances (1e-6 mm, 1e-9 rad), so no test pose may be left
/// further than those with the calibrated model; before, the robot misses by
/// millimetres (here 4.47 mm average, thesis 4.37 mm). On the true robot the
/// optimised joints leave the calibration's own residual (0.0008 mm average;
/// bound: 0.01 mm, the CMM's 4 µm per coordinate summed over three axes and
/// rounded up).
#[test]
fn optimisation_brings_the_calibrated_error_to_the_solver_tolerance() {
    let r = study();
    let tol = r.config.optimisation;
    assert_eq!(r.training_not_converged, 0);
    assert_eq!(r.test.len(), 100);
    assert!(r.calibrated.before.position_mm.avg > 1.0, "{:?}", r.calibrated.before);
    assert!(r.calibrated.optimisation.position_mm.max <= tol.tol_mm, "{:?}", r.calibrated.optimisation);
    assert!(r.calibrated.optimisation.orientation_deg.max <= tol.tol_rad.to_degrees(), "{:?}", r.calibrated.optimisation);
    assert!(r.truth.optimisation.position_mm.max < 0.01, "{:?}", r.truth.optimisation);
    // Training and test poses are disjoint halves of the grid.
    assert!(r.test.iter().all(|k| !r.training.contains(k)));
}

/// The NN compensation improves the average position error by a clear factor:
/// thesis ≈ 6 (4.37 → 0.65 mm); here 3.39 (4.47 → 1.32 mm) after 3 000 epochs
/// and 4.6 after the CLI's 20 000. Bound 2.5: below the measurement with room
/// for rounding differences between builds, and still far from the factor 1
/// a network that learnt nothing would give. Orientation improves too (1.91 →
/// 1.12°; bound: it must not be worse than before).
#[test]
fn nn_compensation_improves_on_before_by_a_clear_factor() {
    let r = study();
    let f = r.calibrated.improvement_factor();
    assert!(f > 2.5, "improvement factor {f}: {:?}", r.calibrated);
    assert!(r.calibrated.network.orientation_deg.avg < r.calibrated.before.orientation_deg.avg);
    // Against the true robot the same joints do as well (the calibration is good
    // to 0.001 mm, so the two tables differ by about that).
    assert!((r.truth.network.position_mm.avg - r.calibrated.network.position_mm.avg).abs() < 0.01);
}

/// §7.2.2: "the final RMS error of each joint compensation is below 0.1 degree".
/// J1–J3 and J5 reach it (0.035, 0.020, 0.018, 0.054°). J4 and J6 do not on
/// this grid (1.56 and 1.46°): the wrist is 11–40° from its singularity, and
/// Eq. 7.3 swings the two against each other by up to 13°; they still learn
/// most of it (RMS of the corrections themselves 3.59 and 3.54°; bound: half).
#[test]
fn training_rms_below_the_transducer_resolution_except_the_near_singular_wrist() {
    let r = study();
    for j in &r.joints {
        if [4, 6].contains(&j.joint) {
            assert!(j.rms_deg < 0.5 * j.target_rms_deg, "{j:?}");
        } else {
            assert!(j.rms_deg < TRANSDUCER_RESOLUTION_DEG, "{j:?}");
            // And the fit generalises to the test poses within the same resolution.
            assert!(j.test_rms_deg < TRANSDUCER_RESOLUTION_DEG, "{j:?}");
        }
        assert_eq!(j.weights.len(), 6, "K = 6 summing units");
        assert_eq!(j.weights[0].len(), 13, "bias + 12 inputs");
    }
}

/// The CLI prints Table 7.1's layout and, with `--json`, the same study.
#[test]
fn simulate_inverse_compensation_prints_table_7_1() {
    let run = |extra: &[&str]| Command::new(env!("CARGO_BIN_EXE_probecal")).args(["simulate", "--protocol", "inverse-compensation", "--seed", "2", "--epochs", "300"]).args(extra).output().expect("run probecal");
    let o = run(&[]);
    let text = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{text}\n{}", String::from_utf8_lossy(&o.stderr));
    // Standard error is a pipe here: no training progress bar in it.
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!stderr.contains("epochs") && !stderr.contains('\u{1b}'), "a progress bar on a pipe: {stderr}");
    assert!(text.contains("Table 7.1") && text.contains("Optim. Compensation") && text.contains("NN Compensation"), "{text}");
    let o = run(&["--json"]);
    let doc: serde_json::Value = serde_json::from_slice(&o.stdout).expect("JSON");
    let before = doc["calibrated"]["before"]["position_mm"]["avg"].as_f64().unwrap();
    // The table's first "average" number is the same figure.
    let row = text.lines().find(|l| l.starts_with("average")).unwrap();
    let first: f64 = row.split_whitespace().nth(1).unwrap().parse().unwrap();
    assert!((first - before).abs() < 5e-5, "{row} vs {before}");
    assert_eq!(doc["config"]["seed"], 2);
    assert_eq!(doc["joints"].as_array().unwrap().len(), 6);
}

/// `probecal simulate --protocol inverse-compensation --seed S --json` with the
/// given extra arguments, parsed.
fn simulate_json(seed: u64, extra: &[&str]) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_probecal"))
        .args(["simulate", "--protocol", "inverse-compensation", "--seed", &seed.to_string(), "--json"])
        .args(extra)
        .output()
        .expect("run probecal");
    assert_eq!(o.status.code(), Some(0), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).expect("JSON")
}

/// Asserts `got` within `margin` (relative) of the README's `quoted` figure.
fn near_quoted(what: &str, got: f64, quoted: f64, margin: f64) {
    assert!((got - quoted).abs() <= margin * quoted, "{what}: {got}, the README quotes {quoted} (±{}%)", 100.0 * margin);
}

/// The run is seeded and single-threaded, and Rust does not reorder or fuse
/// floating-point operations, so the figures repeat exactly in debug and release
/// builds; 5 % leaves room for a platform's libm `sin`/`cos` rounding otherwise
/// and is still well inside the gap between the README's default and the
/// 3 000-epoch study above (NN 1.32 mm against 0.96 mm with the cosines).
const README_MARGIN: f64 = 0.05;

/// The README's figures for the CLI's defaults on seed 1 (its "Inverse
/// compensation with Pi-sigma networks" section): the sine inputs and 20 000
/// epochs; before 4.47 mm / 1.91°, the optimisation to 1e-6 mm, NN 2.42 mm /
/// 1.23°, factor 1.8; the wrist joints' training RMS near 1°.
#[test]
fn readme_figures_of_the_default_run() {
    let doc = simulate_json(1, &[]);
    assert_eq!(doc["config"]["encoding"], "sin", "the README's default inputs are sin q_i");
    assert_eq!(doc["config"]["epochs"], 20_000, "the README's default epochs");
    let c = &doc["calibrated"];
    let v = |path: [&str; 3]| c[path[0]][path[1]][path[2]].as_f64().unwrap();
    near_quoted("before, position", v(["before", "position_mm", "avg"]), 4.47, README_MARGIN);
    near_quoted("before, orientation", v(["before", "orientation_deg", "avg"]), 1.91, README_MARGIN);
    assert!(v(["optimisation", "position_mm", "max"]) <= 1e-6, "{}", c["optimisation"]);
    near_quoted("NN, position", v(["network", "position_mm", "avg"]), 2.42, README_MARGIN);
    near_quoted("NN, orientation", v(["network", "orientation_deg", "avg"]), 1.23, README_MARGIN);
    near_quoted("improvement factor", v(["before", "position_mm", "avg"]) / v(["network", "position_mm", "avg"]), 1.8, README_MARGIN);
    for j in doc["joints"].as_array().unwrap() {
        if [4, 6].contains(&j["joint"].as_u64().unwrap()) {
            // "stays near 1°, not below 0.1°": 1.04 and 0.88° on this run.
            let rms = j["rms_deg"].as_f64().unwrap();
            assert!((0.75..=1.25).contains(&rms), "{j}");
        }
    }
}

/// The README's `--encoding sin-cos` figures on seed 1: NN 0.96 mm, factor 4.7,
/// orientation 1.29° on average and 10.6° at worst.
#[test]
fn readme_figures_of_the_sin_cos_run() {
    let doc = simulate_json(1, &["--encoding", "sin-cos"]);
    assert_eq!(doc["config"]["encoding"], "sin-cos");
    assert_eq!(doc["config"]["epochs"], 20_000);
    let c = &doc["calibrated"];
    let v = |path: [&str; 3]| c[path[0]][path[1]][path[2]].as_f64().unwrap();
    near_quoted("NN, position", v(["network", "position_mm", "avg"]), 0.96, README_MARGIN);
    near_quoted("improvement factor", v(["before", "position_mm", "avg"]) / v(["network", "position_mm", "avg"]), 4.7, README_MARGIN);
    near_quoted("NN, orientation average", v(["network", "orientation_deg", "avg"]), 1.29, README_MARGIN);
    near_quoted("NN, orientation worst", v(["network", "orientation_deg", "max"]), 10.6, README_MARGIN);
}
