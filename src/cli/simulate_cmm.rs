//! `probecal simulate --protocol cmm`: the full-pose study of thesis §4.4–4.5 on
//! the simulated CMM (Tables 4.3, 4.6, 4.7, Figures 4.9, 4.10; see
//! [`crate::study::cmm`]).

use std::io::Write as _;
use super::simulate::SimulateArgs;
use super::{CliError, Exit};
use crate::study::cmm::{self as cmm_study, CmmCase, CmmStudyConfig, CmmStudyResult};
use crate::kinematics::{LinkParam, ParamId};
use std::fmt::Write;

pub fn run(args: &SimulateArgs) -> anyhow::Result<Exit> {
    let mut results = super::results();
    let mut cfg = CmmStudyConfig::thesis(args.seed);
    cfg.cmm_accuracy_mm = args.cmm_accuracy_mm;
    cfg.joint_noise_deg = args.joint_noise_deg;
    cfg.solver = args.solver;
    cfg.solve.max_iterations = args.iterations.max(1);
    cfg.observation_subsets = args.subsets.max(1);
    if let Some(list) = &args.observations {
        cfg.observation_counts = list
            .split(',')
            .map(|s| s.trim().parse::<usize>().map_err(|_| CliError::bad_input(anyhow::anyhow!("--observations: {s:?} is not a number of poses"))))
            .collect::<Result<_, _>>()?;
    }
    if cfg.cmm_accuracy_mm.is_nan() || cfg.cmm_accuracy_mm < 0.0 {
        return Err(CliError::bad_input(anyhow::anyhow!("--cmm-accuracy-mm must be ≥ 0")).into());
    }
    let data = cmm_study::generate(&cfg).map_err(CliError::bad_input)?;
    if let Some(path) = &args.write_session {
        crate::files::write_whole(path, data.session(cfg.cube_side_mm).to_csv()).map_err(|e| CliError::bad_input(anyhow::anyhow!("{}: {e}", path.display())))?;
    }
    let result = cmm_study::run(&cfg, &data).map_err(CliError::bad_input)?;
    if args.json {
        writeln!(results, "{}", super::json_document("simulate-cmm", &result)?)?;
    } else {
        write!(results, "{}", render(&result))?;
    }
    Ok(if result.table_4_6.report.was_successful() && result.table_4_7.report.was_successful() { Exit::Success } else { Exit::NotPassed })
}

fn case_table(s: &mut String, title: &str, c: &CmmCase) {
    let _ = writeln!(s, "\n{title}");
    let r = &c.report;
    let _ = writeln!(
        s,
        "{} model, Q = diag({}), {} solver: {:?} after {} iteration(s), rank {} of {}, condition {:.2e}{}",
        c.model.name(),
        c.weights.map(|w| format!("{w}")).join(", "),
        r.solver.name(),
        r.termination,
        r.iterations,
        r.determined_rank,
        r.errors.set.len(),
        r.condition_number,
        if r.undetermined.is_empty() { String::new() } else { format!("; {} combination(s) undetermined, left at nominal", r.undetermined.len()) }
    );
    let _ = writeln!(s, "{:<16}{:>16}{:>16}{:>16}{:>16}", "", "Before", "", "After", "");
    let _ = writeln!(s, "{:<16}{:>16}{:>16}{:>16}{:>16}", "(in length)", "position (mm)", "orien. (deg)", "position (mm)", "orien. (deg)");
    let (b, a) = (&c.test_before, &c.test_after);
    for (label, f) in [("average", 0usize), ("standard dev.", 1), ("maximum", 2)] {
        let pick = |st: &crate::identify::table::Stats| [st.avg, st.stdev, st.max][f];
        let _ = writeln!(s, "{label:<16}{:>16.4}{:>16.4}{:>16.4}{:>16.4}", pick(&b.position_mm), pick(&b.orientation_deg), pick(&a.position_mm), pick(&a.orientation_deg));
    }
    let _ = writeln!(
        s,
        "calibration poses: {:.4} → {:.4} mm average; test poses against their true poses (without the CMM's error): {:.4} mm average, {:.4} max",
        c.calibration_before.position_mm.avg, c.calibration_after.position_mm.avg, c.test_after_truth.position_mm.avg, c.test_after_truth.position_mm.max
    );
}

/// The study as text.
pub fn render(r: &CmmStudyResult) -> String {
    let c = &r.config;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "Full-pose calibration with a CMM measuring cube (thesis §4.4–4.5), simulated: seed {}, CMM ±{} mm per coordinate, joint noise {}° (1σ), cube L = {} mm, 288 poses on the 3 × 4 × 3 grid × 8 orientations, {} calibration and {} test poses",
        c.seed, c.cmm_accuracy_mm, c.joint_noise_deg, c.cube_side_mm, c.calibration, c.test
    );
    let _ = writeln!(s, "\nTrue errors (Table 4.5) and those identified with the modified model, Q = I (Table 4.6's identification):");
    let _ = writeln!(s, "{:<6}{:>22}{:>22}{:>22}{:>22}", "link", "Δa (mm)", "Δd / Δβ2 (mm / rad)", "Δα (rad)", "Δθ (rad)");
    let id = &r.table_4_6.report.errors;
    for link in 0..=6u8 {
        let _ = write!(s, "{link:<6}");
        for p in [LinkParam::A, if link == 2 { LinkParam::Beta } else { LinkParam::D }, LinkParam::Alpha, LinkParam::Theta] {
            let k = ParamId::link(link, p);
            let (t, v) = (r.induced.get(k).unwrap_or(0.0), id.get(k).unwrap_or(f64::NAN));
            let _ = write!(s, "{:>22}", format!("{v:.6} ({t})"));
        }
        s.push('\n');
    }
    case_table(&mut s, "Table 4.3: residual errors of the 100 test poses, standard D-H model (thesis: 3.30 → 0.68 mm, 2.63 → 1.19°)", &r.table_4_3);
    case_table(&mut s, "Table 4.6: modified D-H model with the base (thesis: 3.30 → 0.19 mm, 2.63 → 1.31°)", &r.table_4_6);
    case_table(&mut s, "Table 4.7: modified D-H model, Q = diag(1, 1, 1, 20, 20, 20) (thesis: 3.30 → 0.82 mm, 2.63 → 0.79°)", &r.table_4_7);
    let _ = writeln!(s, "\nFigure 4.9: residual position errors of the 100 test poses after calibration (Table 4.6's model)");
    let most = r.figure_4_9.iter().map(|b| b.count).max().unwrap_or(1).max(1);
    // Enough decimals to tell the bin edges apart (the thesis's bins are 0.1 mm).
    let width = r.figure_4_9.first().map_or(1.0, |b| b.to_mm - b.from_mm);
    let decimals = if width > 0.0 { (-width.log10()).ceil().max(1.0) as usize } else { 3 };
    for b in &r.figure_4_9 {
        let bar = "#".repeat((b.count * 50).div_ceil(most));
        let _ = writeln!(s, "{:>12.decimals$} – {:<12.decimals$} mm {:>4} {bar}", b.from_mm, b.to_mm, b.count);
    }
    let _ = writeln!(s, "\nFigure 4.10: RMS position error of the 100 test poses against the number of calibration poses (modified model, Q = I; mean of {} random subsets)", c.observation_subsets);
    let _ = writeln!(s, "{:>6}{:>14}{:>24}{:>20}", "poses", "RMS (mm)", "subsets min … max (mm)", "vs true poses (mm)");
    let top = r.figure_4_10.iter().map(|p| p.rms_mm).fold(0.0, f64::max);
    for p in &r.figure_4_10 {
        let bar = if top > 0.0 { "*".repeat(((p.rms_mm / top) * 40.0).round() as usize) } else { String::new() };
        let _ = writeln!(s, "{:>6}{:>14.5}{:>24}{:>20.5}  {bar}", p.observations, p.rms_mm, format!("{:.5} … {:.5}", p.rms_min_mm, p.rms_max_mm), p.rms_truth_mm);
    }
    s
}
