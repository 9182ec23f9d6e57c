//! `probecal simulate --protocol accuracy-model`: the generic accuracy model of
//! thesis §6.5 on the simulated CMM — Pi-sigma (Table 6.1), back-propagation
//! (Table 6.2) and kinematic calibration side by side (see
//! [`crate::study::accuracy_model`]).

use std::io::Write as _;
use super::simulate::SimulateArgs;
use super::{CliError, Exit};
use crate::study::accuracy_model::{self, AccuracyModelConfig, AccuracyModelResult, ModelSummary};
use std::fmt::Write;

pub fn run(args: &SimulateArgs) -> anyhow::Result<Exit> {
    let mut results = super::results();
    let mut cfg = AccuracyModelConfig::thesis(args.seed);
    cfg.cmm_accuracy_mm = args.cmm_accuracy_mm;
    if cfg.cmm_accuracy_mm.is_nan() || cfg.cmm_accuracy_mm < 0.0 {
        return Err(CliError::bad_input(anyhow::anyhow!("--cmm-accuracy-mm must be ≥ 0")).into());
    }
    if !(args.nongeometric_scale.is_finite() && args.nongeometric_scale >= 0.0) {
        return Err(CliError::bad_input(anyhow::anyhow!("--nongeometric-scale must be a finite number ≥ 0")).into());
    }
    cfg.nongeometric = cfg.nongeometric.scaled(args.nongeometric_scale);
    if let Some(e) = args.pisigma_epochs {
        cfg.pisigma.epochs = e;
    }
    if let Some(e) = args.backprop_epochs {
        cfg.backprop.epochs = e;
    }
    let data = accuracy_model::generate(&cfg).map_err(CliError::bad_input)?;
    let bar = super::simulate::training_bar(accuracy_model::training_epochs(&cfg), "Tables 6.1, 6.2");
    let result = accuracy_model::run_observed(&cfg, &data, &|n| bar.inc(n));
    bar.finish_and_clear();
    let result = result.map_err(CliError::bad_input)?;
    if args.json {
        writeln!(results, "{}", super::json_document("simulate-accuracy-model", &result)?)?;
    } else {
        write!(results, "{}", render(&result))?;
    }
    Ok(Exit::Success)
}

/// The three models as text, Table 6.1 / 6.2 layout side by side.
pub fn render(r: &AccuracyModelResult) -> String {
    let c = &r.config;
    let ng = &c.nongeometric;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Generic accuracy model (thesis §6.2, §6.5), simulated CMM: seed {}, CMM ±{} mm per coordinate, {} training and {} test poses of the 288-pose grid",
        c.seed, c.cmm_accuracy_mm, c.training, c.test
    );
    let _ = writeln!(s, "True robot: Table 4.5's geometric errors plus non-geometric joint errors (seed {}):", ng.seed);
    let _ = writeln!(s, "  transmission δθi = ai sin θi + bi cos 2θi (deg): {}", r.transmission_deg.iter().enumerate().map(|(i, (a, b))| format!("J{} ({a:+.4}, {b:+.4})", i + 1)).collect::<Vec<_>>().join(", "));
    let _ = writeln!(
        s,
        "  gravity compliance (deg): δθ2 += {} cos θ2 + {} sin(θ2+θ3), δθ3 += {} sin(θ2+θ3)",
        ng.shoulder_upper_arm_deg, ng.shoulder_forearm_deg, ng.elbow_forearm_deg
    );
    let _ = writeln!(s, "  largest joint error over the grid (deg): {}", r.largest_joint_error_deg.iter().map(|v| format!("{v:.4}")).collect::<Vec<_>>().join(", "));
    let _ = writeln!(s, "  joint ranges over the grid (deg): {}", r.joint_range_deg.iter().enumerate().map(|(i, (a, b))| format!("J{} {a:.0} … {b:.0}", i + 1)).collect::<Vec<_>>().join(", "));
    let models: [(&str, &ModelSummary); 5] = [
        ("Pi-sigma sin", &r.pisigma),
        ("back-prop sin", &r.backprop),
        ("Pi-sigma sin,cos", &r.pisigma_sin_cos),
        ("back-prop sin,cos", &r.backprop_sin_cos),
        ("kinematic", &r.kinematic),
    ];
    let _ = writeln!(s, "\nErrors of the {} test poses against their CMM measurements (thesis Table 6.1: 0.2411 / 0.1488 / 0.7774 mm, 0.4419 / 0.3744 / 1.9460°; Table 6.2: 0.2383 / 0.1450 / 1.0140 mm, 0.4249 / 0.3494 / 1.4229°)", c.test);
    let _ = write!(s, "{:<24}{:>14}", "", "uncompensated");
    for (n, _) in &models {
        let _ = write!(s, "{n:>18}");
    }
    s.push('\n');
    for (quantity, unit) in [("position", "mm"), ("orientation", "deg")] {
        for (label, f) in [("average", 0usize), ("std. dev.", 1), ("max.", 2)] {
            let pick = |p: &crate::study::cmm::PoseStats| {
                let st = if quantity == "position" { p.position_mm } else { p.orientation_deg };
                [st.avg, st.stdev, st.max][f]
            };
            let _ = write!(s, "{:<24}{:>14.4}", format!("{quantity} {label}"), pick(&r.uncompensated));
            for (_, m) in &models {
                let _ = write!(s, "{:>18.4}", pick(&m.test));
            }
            let _ = writeln!(s, "  {unit}");
        }
    }
    let _ = write!(s, "{:<24}{:>14}", "vs true, avg mm", "");
    for (_, m) in &models {
        let _ = write!(s, "{:>18.4}", m.test_truth.position_mm.avg);
    }
    let _ = write!(s, "\n{:<24}{:>14}", "training avg mm", "");
    for (_, m) in &models {
        let _ = write!(s, "{:>18.4}", m.training.position_mm.avg);
    }
    let _ = write!(s, "\n{:<24}{:>14}", "parameters", "");
    for (_, m) in &models {
        let _ = write!(s, "{:>18}", m.adjustable_parameters);
    }
    let _ = write!(s, "\n{:<24}{:>14}", "training (s)", "");
    for (_, m) in &models {
        let _ = write!(s, "{:>18.3}", m.training_seconds);
    }
    let _ = write!(s, "\n{:<24}{:>14}", "µs per pose", "");
    for (_, m) in &models {
        let _ = write!(s, "{:>18.3}", m.inference_us_per_pose);
    }
    let _ = writeln!(s, "\n\n(thesis: 252 Pi-sigma weights, 600 back-propagation weights counting no output biases, 30 kinematic parameters; \"sin\" is §6.5's input layer, \"sin,cos\" §6.4's; the kinematic model's µs per pose is its forward kinematics)");
    for (n, m) in &models[..4] {
        let _ = writeln!(s, "{n}: {}; epochs {:?}, training RMS (scaled targets) {}", m.name, m.epochs, m.training_rms.iter().map(|v| format!("{v:.2e}")).collect::<Vec<_>>().join(", "));
    }
    s
}
