//! `probecal simulate`: the simulation study of thesis §5.5.1 (Tables 5.2–5.5).

use std::io::Write as _;
use super::{CliError, Exit};
use crate::agent::plan::Plan;
use crate::study::planes::{self as study, StudyConfig, StudyResult};
use crate::identify::table::{self, Stats};
use crate::identify::{PlaneModel, Solver};
use crate::touch::FeatureSpec;
use crate::touch::log::{LogHeader, Source, StudySource, TouchLogWriter};
use clap::{Args, ValueEnum};
use std::fmt::Write;
use std::path::PathBuf;

#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum Protocol {
    /// Tables 5.2–5.3: errors ±0.15 mm / ±0.015 rad, general model.
    #[value(name = "table-5-2")]
    Table52,
    /// Tables 5.4–5.5: errors ±2 mm / ±0.02 rad, aligned (difference) model.
    #[value(name = "table-5-4")]
    Table54,
    /// Chapter 4: full poses from a CMM measuring cube, Tables 4.3, 4.6, 4.7,
    /// Figures 4.9 and 4.10 (true errors of Table 4.5).
    Cmm,
    /// Chapter 6: the generic accuracy model (Pi-sigma, Table 6.1; back-propagation,
    /// Table 6.2; kinematic calibration) on CMM data with non-geometric errors.
    #[value(name = "accuracy-model")]
    AccuracyModel,
    /// §7.2.2: inverse compensation with Pi-sigma networks on the CMM grid,
    /// Table 7.1.
    InverseCompensation,
}

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Which of the thesis's studies to run.
    #[arg(long, value_enum, default_value = "table-5-4")]
    pub protocol: Protocol,
    /// Seed of the induced errors, configurations and noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Error model (default: the protocol's).
    #[arg(long)]
    pub model: Option<PlaneModel>,
    /// Solver: rnn (Hopfield network, §5.3), svd or lm (the comparators).
    #[arg(long, default_value = "rnn")]
    pub solver: Solver,
    /// Probe trigger noise, 1σ, mm.
    #[arg(long, default_value_t = 0.0)]
    pub probe_noise_mm: f64,
    /// Joint reading noise, 1σ, degrees.
    #[arg(long, default_value_t = 0.0)]
    pub joint_noise_deg: f64,
    /// Add a gauge block of this length on the y plane as a length reference, mm.
    #[arg(long)]
    pub length_reference_mm: Option<f64>,
    /// Touches per plane, and how many of them calibrate (the rest test).
    #[arg(long, default_value_t = 60)]
    pub per_plane: usize,
    /// Of the --per-plane touches, how many calibrate (the first ones); the
    /// rest are held out to test (the thesis's 40 of 60).
    #[arg(long, default_value_t = 40)]
    pub calibration: usize,
    /// Outer iterations at most (the thesis uses 3).
    #[arg(long, default_value_t = 20)]
    pub iterations: usize,
    /// Also write all touches (calibration first per plane) as a touch log.
    #[arg(long)]
    pub write_log: Option<PathBuf>,
    /// Print the result as JSON (`protocols/outputs.md`).
    #[arg(long)]
    pub json: bool,
    /// `--protocol cmm`: largest error of each touch-point coordinate, mm (§4.4).
    #[arg(long, default_value_t = 0.004)]
    pub cmm_accuracy_mm: f64,
    /// `--protocol cmm`: numbers of calibration poses for Figure 4.10, e.g. `10,20,120`.
    #[arg(long)]
    pub observations: Option<String>,
    /// `--protocol cmm`: random calibration subsets per number of poses in Figure 4.10.
    #[arg(long, default_value_t = 5)]
    pub subsets: usize,
    /// `--protocol cmm`: also write the 288 simulated poses as a CMM session file.
    #[arg(long)]
    pub write_session: Option<PathBuf>,
    /// `--protocol accuracy-model`: Pi-sigma training epochs (default 20000).
    #[arg(long)]
    pub pisigma_epochs: Option<usize>,
    /// `--protocol accuracy-model`: back-propagation training epochs (default 1500, §6.5).
    #[arg(long)]
    pub backprop_epochs: Option<usize>,
    /// `--protocol accuracy-model`: multiply the non-geometric joint errors (0: none).
    #[arg(long, default_value_t = 1.0)]
    pub nongeometric_scale: f64,
    /// `--protocol inverse-compensation`: training epochs at most per network (default 20000).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// `--protocol inverse-compensation`: the networks' inputs (§7.2.2: sin).
    #[arg(long, value_enum, default_value = "sin")]
    pub encoding: crate::compensate::inverse_nn::Encoding,
}

/// The §5.5.1 protocols (Tables 5.2–5.5); the command line sends the others
/// to their own files.
pub fn run(args: SimulateArgs) -> anyhow::Result<Exit> {
    let mut results = super::results();
    let mut cfg = match args.protocol {
        Protocol::Table52 => StudyConfig::table_5_2(args.seed),
        _ => StudyConfig::table_5_4(args.seed),
    };
    if let Some(m) = args.model {
        cfg.model = m;
    }
    cfg.solver = args.solver;
    // The noise goes into the log's header as given: a value the simulation
    // would have to bend (NaN, a negative σ) is refused, as is one so large
    // that no touch lands on its plate.
    for (flag, v, unit, most) in [("--probe-noise-mm", args.probe_noise_mm, "mm", 100.0), ("--joint-noise-deg", args.joint_noise_deg, "degrees", 10.0)] {
        if !(0.0..=most).contains(&v) {
            return Err(CliError::bad_input(anyhow::anyhow!("{flag} must be a standard deviation from 0 to {most} {unit}, got {v}")).into());
        }
    }
    if let Some(d) = args.length_reference_mm {
        if !(d > 0.0 && d.is_finite()) {
            return Err(CliError::bad_input(anyhow::anyhow!("--length-reference-mm must be a positive length in mm, got {d}")).into());
        }
    }
    cfg.probe_noise_mm = args.probe_noise_mm;
    cfg.joint_noise_deg = args.joint_noise_deg;
    cfg.length_reference_mm = args.length_reference_mm;
    cfg.per_plane = args.per_plane;
    cfg.calibration_per_plane = args.calibration;
    cfg.solve.max_iterations = args.iterations.max(1);
    cfg.solve.trace_samples = 40;
    let data = study::generate(&cfg).map_err(CliError::bad_input)?;
    if let Some(path) = &args.write_log {
        let source = Source::Study(StudySource {
            study: "thesis §5.5.1".into(),
            seed: cfg.seed,
            linear_error_mm: cfg.linear_error_mm,
            angular_error_rad: cfg.angular_error_rad,
            probe_noise_mm: cfg.probe_noise_mm,
            joint_noise_deg: cfg.joint_noise_deg,
            length_reference_mm: cfg.length_reference_mm,
            per_plane: cfg.per_plane,
            calibration_per_plane: cfg.calibration_per_plane,
        });
        let mut header = LogHeader::<Plan>::new(source, data.calibration.planes.iter().map(FeatureSpec::from).collect());
        header.seed = Some(cfg.seed);
        header.ball_radius_mm = cfg.ball_radius_mm;
        header.references = data.calibration.references.clone();
        let mut w = TouchLogWriter::create(path, &header).map_err(CliError::bad_input)?;
        for spec in &data.calibration.planes {
            for t in data.calibration.on_plane(&spec.name).chain(data.test.on_plane(&spec.name)) {
                w.write_touch(t).map_err(CliError::bad_input)?;
            }
        }
    }
    let planes = crate::identify::PlaneOptions { model: cfg.model, ball_radius_mm: cfg.ball_radius_mm };
    let opts = crate::identify::SolveOptions { solver: cfg.solver, ..cfg.solve.clone() };
    let report = crate::identify::identify_touches(&data.nominal, &data.set, &data.calibration, &planes, &opts).map_err(CliError::bad_input)?;
    let result = study::evaluate(&cfg, &data, report).map_err(CliError::bad_input)?;
    if args.json {
        writeln!(results, "{}", super::json_document("simulate", &result)?)?;
    } else {
        write!(results, "{}", render(&result))?;
    }
    Ok(if result.report.was_successful() { Exit::Success } else { Exit::NotPassed })
}

/// The study as text: Tables 5.2/5.4, 5.3/5.5 and the volumetric accuracy.
pub fn render(r: &StudyResult) -> String {
    let c = &r.config;
    let mut s = String::new();
    let _ = writeln!(s, "Simulation study of §5.5.1: seed {}, errors ±{} mm / ±{} rad, {} model, {} solver, noise {} mm (probe) / {}° (joints){}", c.seed, c.linear_error_mm, c.angular_error_rad, c.model.name(), c.solver.name(), c.probe_noise_mm, c.joint_noise_deg, c.length_reference_mm.map(|d| format!(", gauge block {d} mm")).unwrap_or_default());
    let _ = writeln!(s, "\nIdentified errors, induced errors in parentheses, the induced ones moved along the unseen motions to where the data put them (Table 5.2/5.4 layout):\n");
    s += &table::parameter_table(&r.report.errors, Some(("induced", &r.induced_determined)));
    let _ = writeln!(s);
    s += &table::diagnostics(&r.report);
    for (title, rows) in [("calibration", &r.calibration), ("test", &r.test)] {
        let t: Vec<(String, Stats, Stats)> = rows.iter().map(|p| (p.plane.clone(), Stats { avg: p.before.avg, stdev: p.before.stdev, max: p.before.max }, Stats { avg: p.after.avg, stdev: p.after.stdev, max: p.after.max })).collect();
        let _ = writeln!(s);
        s += &table::deviation_table(&format!("Deviation of the {title} touches from the true planes (Table 5.3/5.5 layout)"), &t);
        let _ = writeln!(s, "{:<8}{}", "", rows.iter().map(|p| format!("d{}: max {:.4} → {:.4} with the parallel offset removed, {:.4} → {:.4} from the fitted plane", p.plane, p.before.max_offset_removed, p.after.max_offset_removed, p.before.max_from_fitted_plane, p.after.max_from_fitted_plane)).collect::<Vec<_>>().join("\n        "));
    }
    if let Some(run) = &r.report.rnn {
        // Figure 5.6: the first iteration's trajectory, the five parameters that
        // move most, lengths in cm and angles in rad as the figure plots them.
        let set = &r.report.errors.set;
        if let Some(last) = run.trace.last() {
            let mut order: Vec<usize> = (0..set.len()).collect();
            let size = |i: usize| last.states[i].abs() * if set.ids()[i].is_length() { 0.1 } else { 1.0 };
            order.sort_by(|&a, &b| size(b).total_cmp(&size(a)));
            order.truncate(5);
            let _ = writeln!(s, "\nRNN trajectory of the first iteration (Figure 5.6: lengths in cm, angles in rad):");
            let _ = write!(s, "{:>12}{:>14}", "t (s)", "energy");
            for &i in &order {
                let _ = write!(s, "{:>12}", set.ids()[i].to_string());
            }
            s.push('\n');
            let step = (run.trace.len() / 10).max(1);
            for sample in run.trace.iter().step_by(step).chain(std::iter::once(last)) {
                let _ = write!(s, "{:>12.3e}{:>14.6e}", sample.time, sample.energy);
                for &i in &order {
                    let v = sample.states[i] * if set.ids()[i].is_length() { 0.1 } else { 1.0 };
                    let _ = write!(s, "{v:>12.6}");
                }
                s.push('\n');
            }
        }
    }
    let (fit, floor) = r.test_residual();
    let _ = writeln!(s, "\ntest residual RMS {fit:.5} mm; the actual robot on the same data (the noise alone): {floor:.5} mm");
    let _ = writeln!(s, "\nTrue volumetric accuracy over {} configurations in the calibration volume (distance from the actual tip, mm):", c.volume_points);
    let _ = writeln!(s, "{:<28}{:>12}{:>12}{:>12}{:>12}", "", "before rms", "before max", "after rms", "after max");
    for (label, b, a) in [("raw", r.volumetric_before.raw, r.volumetric_after.raw), ("after rigid alignment", r.volumetric_before.rigid, r.volumetric_after.rigid), ("after similarity alignment", r.volumetric_before.similarity, r.volumetric_after.similarity)] {
        let _ = writeln!(s, "{label:<28}{:>12.4}{:>12.4}{:>12.4}{:>12.4}", b.rms, b.max, a.rms, a.max);
    }
    let _ = writeln!(s, "(similarity scale − 1 after calibration: {:.3e})", r.volumetric_after.similarity_scale_minus_one);
    s
}

/// A progress bar over the networks' training epochs, on standard error when
/// it is a terminal (hidden otherwise: a log or a pipe gets no bar), in the
/// style of `collect`'s: `total` epochs at most, the study's name beside it.
pub fn training_bar(total: u64, what: &str) -> indicatif::ProgressBar {
    use std::io::IsTerminal;
    if !std::io::stderr().is_terminal() {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(indicatif::ProgressStyle::with_template("{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} training epochs  {msg}  ETA {eta}").expect("valid template"));
    bar.set_message(what.to_string());
    bar
}
