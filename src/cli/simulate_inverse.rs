//! `probecal simulate --protocol inverse-compensation`: non-parametric inverse
//! compensation with Pi-sigma networks (thesis §7.2.2, Table 7.1; see
//! [`crate::study::inverse_compensation`]).

use std::io::Write as _;
use super::simulate::SimulateArgs;
use super::{CliError, Exit};
use crate::compensate::inverse_nn::Encoding;
use crate::study::inverse_compensation::{self as inverse_nn, ErrorStats, InverseCompConfig, InverseCompResult, TRANSDUCER_RESOLUTION_DEG, Table71};
use std::fmt::Write;

pub fn run(args: &SimulateArgs) -> anyhow::Result<Exit> {
    let mut results = super::results();
    let mut cfg = InverseCompConfig::thesis(args.seed);
    cfg.cmm.cmm_accuracy_mm = args.cmm_accuracy_mm;
    cfg.cmm.joint_noise_deg = args.joint_noise_deg;
    cfg.cmm.solver = args.solver;
    cfg.cmm.solve.max_iterations = args.iterations.max(1);
    cfg.encoding = args.encoding;
    if let Some(e) = args.epochs {
        cfg.epochs = e;
    }
    if cfg.cmm.cmm_accuracy_mm.is_nan() || cfg.cmm.cmm_accuracy_mm < 0.0 {
        return Err(CliError::bad_input(anyhow::anyhow!("--cmm-accuracy-mm must be ≥ 0")).into());
    }
    let bar = super::simulate::training_bar(inverse_nn::training_epochs(&cfg), "Table 7.1");
    let result = inverse_nn::run_observed(&cfg, &|n| bar.inc(n));
    bar.finish_and_clear();
    let result = result.map_err(CliError::bad_input)?;
    if args.json {
        writeln!(results, "{}", super::json_document("simulate-inverse-compensation", &result)?)?;
    } else {
        write!(results, "{}", render(&result))?;
    }
    // The training RMS is reported against the thesis's 0.1°, not made a pass
    // mark: on this grid the wrist joints' corrections stay above it (render).
    Ok(if result.identification_successful && result.training_not_converged == 0 { Exit::Success } else { Exit::NotPassed })
}

fn table(s: &mut String, title: &str, t: &Table71) {
    let _ = writeln!(s, "\n{title}");
    let _ = writeln!(s, "{:<12}{:>26}{:>26}{:>26}", "", "Before Compensation", "Optim. Compensation", "NN Compensation");
    let _ = writeln!(s, "{:<12}{}", "", ["Position", "Orientat."].repeat(3).iter().map(|h| format!("{h:>13}")).collect::<String>());
    let cols: [&ErrorStats; 3] = [&t.before, &t.optimisation, &t.network];
    for (label, f) in [("average", 0usize), ("std dev.", 1), ("maximum", 2)] {
        let pick = |st: &crate::identify::table::Stats| [st.avg, st.stdev, st.max][f];
        let _ = write!(s, "{label:<12}");
        for c in cols {
            let _ = write!(s, "{:>13.4}{:>13.4}", pick(&c.position_mm), pick(&c.orientation_deg));
        }
        s.push('\n');
    }
    let _ = writeln!(s, "(length in mm and angles in degrees; improvement factor of the NN compensation, average position: {:.2})", t.improvement_factor());
}

/// The study as text, in Table 7.1's layout.
pub fn render(r: &InverseCompResult) -> String {
    let c = &r.config;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Inverse compensation with Pi-sigma networks (thesis §7.2.2), simulated: seed {}, the 288 CMM grid poses (§4.4) as desired poses, the true robot with Table 4.5's errors, the calibrated model identified from {} CMM poses (modified D-H with base, Q = I; its test poses: {:.4} mm from the true ones on average)",
        c.seed, c.cmm.calibration, r.identification_truth_mm
    );
    let _ = writeln!(s, "{} training poses (Eq. 7.3 optimised, {} not converged), {} test poses of the rest; 6 networks of order {} over (1, {}), at most {} epochs", r.training.len(), r.training_not_converged, r.test.len(), c.order, match c.encoding { Encoding::Sin => "sin q1 … sin q6", Encoding::SinCos => "sin q1 … sin q6, cos q1 … cos q6" }, c.epochs);
    let _ = writeln!(s, "\nTraining (Figure 7.4; thesis: final RMS of every joint below {TRANSDUCER_RESOLUTION_DEG}°):");
    let _ = writeln!(s, "{:>6}{:>14}{:>16}{:>10}{:>16}{:>16}", "joint", "scale (deg)", "Δq RMS (deg)", "epochs", "RMS (deg)", "test RMS (deg)");
    for j in &r.joints {
        let _ = writeln!(s, "{:>6}{:>14.4}{:>16.4}{:>10}{:>16.5}{:>16.5}", j.joint, j.scale_deg, j.target_rms_deg, j.epochs, j.rms_deg, j.test_rms_deg);
    }
    let above: Vec<String> = r.joints.iter().filter(|j| j.rms_deg >= TRANSDUCER_RESOLUTION_DEG).map(|j| format!("J{}", j.joint)).collect();
    if !above.is_empty() {
        let _ = writeln!(
            s,
            "{} above {TRANSDUCER_RESOLUTION_DEG}°: the grid's wrist is near its singularity (|q5| of 11–40°), where Eq. 7.3 swings J4 and J6 against each other by up to their scale above; {}",
            above.join(", "),
            if c.encoding == Encoding::Sin { "the sine alone also folds q onto π − q (J1 spans −160° … −5° over the grid's arm configurations): try --encoding sin-cos" } else { "more epochs fit the training poses closer but do not generalise better" }
        );
    }
    table(&mut s, "Table 7.1: inverse accuracy compensation of the 100 test poses, errors computed with the calibrated model as the thesis does (thesis: before 4.3707 mm / 2.5767°, optim. 0.0021 / 0.1191, NN 0.6474 / 0.4974)", &r.calibrated);
    table(&mut s, "The same joints on the true robot (Table 4.5's errors; adds the calibration's own residual)", &r.truth);
    let _ = writeln!(
        s,
        "\nTime per point: optimisation (Newton–Raphson, Eq. 7.3) {:.2} µs, NN inference {:.3} µs (factor {:.0})",
        r.timing.optimisation_us,
        r.timing.network_us,
        r.timing.optimisation_us / r.timing.network_us
    );
    s
}
