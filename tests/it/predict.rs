//! The predicted 3-D accuracy (`identify::predict`) against the truth: on the
//! thesis's simulated planes (§5.5.1, Table 5.4 protocol with noise and a
//! length reference) the predicted mean square rigid-aligned tip error over the
//! calibration volume matches the true one of actual identifications, over
//! independent noise draws, within the chi-square spread the prediction itself
//! implies.

use probecal::identify::predict::RigidTipSpread;
use probecal::identify::{PlaneModel, PlaneOptions, SolveOptions, identify_touches};
use probecal::study::planes::{StudyConfig, generate};
use probecal::study::volumetric::volumetric;

/// The `p` quantile of χ² with `k` degrees of freedom, by Wilson–Hilferty:
/// `k (1 − 2/(9k) + z √(2/(9k)))³` with `z` the standard normal quantile
/// (accurate to a few per cent for k ≥ 3, far below the margins used here).
fn chi2_quantile(k: f64, z: f64) -> f64 {
    let c = 2.0 / (9.0 * k);
    k * (1.0 - c + z * c.sqrt()).powi(3)
}

/// A hundred seeds of the Table 5.4 protocol (three planes, 40 calibration touches
/// each, errors ±2 mm / ±0.02 rad) with the fit model, probe noise 5 µm, joint
/// noise 0.002° and a 100 mm gauge block (so the arm's scale is seen and every
/// motion the touches cannot see — shift along and turn about z0 — is rigid,
/// removed by the alignment: the true error after alignment is the noise's
/// alone, which is what the covariance describes).
///
/// The bound, derived: if the prediction is right, one identification's true
/// mean square error over the volume is a weighted sum of χ²₁ with mean the
/// predicted one and `k` effective degrees of freedom
/// ([`RigidTipSpread::effective_dof`]); the sum over seeds of true / predicted
/// mean squares is then ≈ χ² with `K = Σ k` dof, divided by `K / seeds`. So
/// `Σ true / Σ predicted` (per-seed normalised) lies within the χ²_K quantiles
/// at z = ±3.29 (99.9 % two-sided) divided by K, widened by 15 % for what the
/// first-order propagation leaves out (σ̂ from ~120 residual dof has a 13 %
/// standard deviation per seed, about 1 % averaged over a hundred; the linearisation at
/// errors of a few mm is good to well below that).
#[test]
fn predicted_rms_matches_monte_carlo_of_identifications() {
    // One direction dominates each identification's error (k ≈ 1, measured),
    // so it takes ~100 seeds for K ≈ 100 and a bound of about ±30 % on the RMS.
    let seeds = 100;
    let (mut ratio_sum, mut dof_sum) = (0.0, 0.0);
    let mut rows = Vec::new();
    for seed in 1..=seeds {
        let config = StudyConfig {
            model: PlaneModel::Fit,
            probe_noise_mm: 0.005,
            joint_noise_deg: 0.002,
            length_reference_mm: Some(100.0),
            volume_points: 200,
            ..StudyConfig::table_5_4(seed)
        };
        let data = generate(&config).unwrap();
        let planes = PlaneOptions { model: config.model, ball_radius_mm: config.ball_radius_mm };
        let report = identify_touches(&data.nominal, &data.set, &data.calibration, &planes, &SolveOptions::default()).unwrap();
        let identified = data.nominal.perturbed(&report.errors).unwrap();
        let truth = volumetric(&identified, &data.actual, &data.volume).rigid.rms;
        let cov = report.covariance.as_ref().expect("residual degrees of freedom left: a covariance");
        let spread = RigidTipSpread::new(&identified, &data.set, cov, &data.volume).unwrap();
        let k = spread.effective_dof();
        rows.push(format!("seed {seed}: true {truth:.5} predicted {:.5} mm, dof {k:.2}", spread.rms_mm()));
        ratio_sum += truth * truth / spread.mean_square_mm2() * k;
        dof_sum += k;
    }
    // Σ k·(true/predicted) ~ χ²_K with K = Σ k.
    let ratio = ratio_sum / dof_sum;
    let lo = chi2_quantile(dof_sum, -3.29) / dof_sum / 1.15;
    let hi = chi2_quantile(dof_sum, 3.29) / dof_sum * 1.15;
    let table = rows.join("\n");
    eprintln!("{table}\nmean square true/predicted {ratio:.3}, allowed {lo:.3}…{hi:.3} (K = {dof_sum:.1})");
    assert!(ratio > lo && ratio < hi, "true/predicted mean square {ratio:.3} outside {lo:.3}…{hi:.3}:\n{table}");
}
