//! Readable tables in the thesis's layout: parameter errors by link (Tables 5.2,
//! 5.4, 5.6: Δa, Δd, Δα, Δθ, Δβ per link, a second value in parentheses), the
//! deviation from each plane before and after (Tables 5.3, 5.5, 5.7), and the
//! report's diagnostics.

use super::solve::IdentifyReport;
use crate::kinematics::{LinkParam, ParamId, ParamVector};
use std::fmt::Write;

/// One statistics block: average, standard deviation and maximum deviation.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Stats {
    pub avg: f64,
    pub stdev: f64,
    pub max: f64,
}

impl Stats {
    pub fn of(values: &[f64]) -> Stats {
        let m = values.len().max(1) as f64;
        let avg = values.iter().sum::<f64>() / m;
        let stdev = (values.iter().map(|v| (v - avg).powi(2)).sum::<f64>() / (m - 1.0).max(1.0)).sqrt();
        let max = values.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        Stats { avg, stdev, max }
    }
}

const COLS: [(LinkParam, &str); 5] = [(LinkParam::A, "Δa (mm)"), (LinkParam::D, "Δd (mm)"), (LinkParam::Alpha, "Δα (rad)"), (LinkParam::Theta, "Δθ (rad)"), (LinkParam::Beta, "Δβ (rad)")];

fn cell(v: Option<f64>, length: bool) -> String {
    match v {
        Some(x) if length => format!("{x:.4}"),
        Some(x) => format!("{x:.6}"),
        None => "—".into(),
    }
}

/// Parameter errors by link, with a second vector (induced errors, or standard
/// deviations) in parentheses on the line below, labelled `second_label`.
pub fn parameter_table(first: &ParamVector, second: Option<(&str, &ParamVector)>) -> String {
    let mut s = String::new();
    let _ = write!(s, "{:<12}", "link");
    for (_, h) in COLS {
        let _ = write!(s, "{h:>14}");
    }
    s.push('\n');
    for link in 1..=6u8 {
        let _ = write!(s, "{:<12}", link);
        for (p, _) in COLS {
            let _ = write!(s, "{:>14}", cell(first.get(ParamId::link(link, p)), p.is_length()));
        }
        s.push('\n');
        if let Some((label, v)) = second {
            let _ = write!(s, "{:<12}", format!("({label})"));
            for (p, _) in COLS {
                let c = v.get(ParamId::link(link, p)).map(|x| format!("({})", cell(Some(x), p.is_length()))).unwrap_or_else(|| "—".into());
                let _ = write!(s, "{c:>14}");
            }
            s.push('\n');
        }
    }
    s.push_str("— : not in the identified set (fixed at nominal)\n");
    s
}

/// Before/after statistics per plane (Tables 5.3, 5.5, 5.7).
pub fn deviation_table(title: &str, rows: &[(String, Stats, Stats)]) -> String {
    let mut s = format!("{title}\n");
    let w = rows.iter().map(|(n, _, _)| n.chars().count() + 10).max().unwrap_or(12).max(12);
    let _ = write!(s, "{:<8}", "(mm)");
    for (name, _, _) in rows {
        let _ = write!(s, "{:>w$}", format!("before d{name}"));
    }
    for (name, _, _) in rows {
        let _ = write!(s, "{:>w$}", format!("after d{name}"));
    }
    s.push('\n');
    for (label, f) in [("avg.", 0usize), ("stdev.", 1), ("max.", 2)] {
        let _ = write!(s, "{label:<8}");
        let pick = |st: &Stats| [st.avg, st.stdev, st.max][f];
        for (_, b, _) in rows {
            let _ = write!(s, "{:>w$.4}", pick(b));
        }
        for (_, _, a) in rows {
            let _ = write!(s, "{:>w$.4}", pick(a));
        }
        s.push('\n');
    }
    s
}

/// The report's termination and diagnostics.
pub fn diagnostics(r: &IdentifyReport) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "solver {} on the {} model: {:?} after {} iteration(s), {} equations", r.solver.name(), r.model, r.termination, r.iterations, r.equations);
    let _ = writeln!(s, "residual RMS: {:.6} before, {:.6} after", r.residual_rms_initial, r.residual_rms_final);
    let _ = writeln!(s, "determined rank {} of {}; condition number {:.3e} (column-scaled)", r.determined_rank, r.errors.set.len(), r.condition_number);
    if let Some(rnn) = &r.rnn {
        let _ = writeln!(s, "RNN (first iteration): μ = {:.1e}, α = {:.3e}, settling time (2 %) {:.3e} s, energy {:.4e} → {:.4e}", rnn.mu, rnn.alpha, rnn.settling_time, rnn.initial_energy, rnn.final_energy);
    }
    if r.unseen_motions.is_empty() {
        let _ = writeln!(s, "the data see every motion of the arm the parameters can express");
    }
    for m in &r.unseen_motions {
        let _ = writeln!(s, "left at nominal (the data cannot see it): {} — {} moves the tips by up to {:.4} mm; parameters {}", m.description, m.report_unit, m.max_tip_displacement_mm, m.combination());
    }
    if let (Some(p), Some(sigma)) = (&r.prior, r.noise_sigma_mm) {
        let _ = writeln!(s, "MAP under a prior of σ {} mm (lengths), {} rad (angles); noise σ {:.5} mm (from the residuals, empirical Bayes)", p.length_mm, p.angle_rad, sigma);
    }
    if r.limited_steps > 0 {
        let _ = writeln!(s, "the trust region scaled down {} step(s)", r.limited_steps);
    }
    for l in &r.left_at_prior {
        let _ = writeln!(
            s,
            "left near nominal (the touches barely see it): {} — posterior σ {:.4} {unit} against the prior's {:.4} {unit}, moves the tips by up to {:.4} mm",
            l.param,
            l.posterior_sigma,
            l.prior_sigma,
            l.tip_effect_mm,
            unit = l.param.unit()
        );
    }
    for d in &r.undetermined {
        let what = if r.prior.is_some() { "undetermined by the data, held by the prior" } else { "undetermined by the data, left at nominal" };
        let _ = writeln!(s, "{what}: {}", d.describe());
    }
    for c in &r.correlated {
        let _ = writeln!(s, "strongly correlated: {} and {} ({:+.3})", c.a, c.b, c.correlation);
    }
    s
}
