//! The verdict box as the terminal prints it: what was measured (the held-out
//! touches), what is predicted (the 3-D accuracy near the plates and in the
//! touches' box: expected RMS, the RMS's 95 % bound the verdict reads, and the
//! 95th percentile of the points) and, in simulation, the true figures
//! beside the predicted ones (the HTML box is in [`super::html`]). Nothing is
//! computed here.

use super::CalibrationReport;
use std::fmt::Write;

impl CalibrationReport {
    /// The verdict box for the terminal, ending with the PASSED / NOT PASSED line.
    pub fn verdict_text(&self) -> String {
        let v = &self.verdict;
        let mut s = String::new();
        let _ = writeln!(s, "What was measured:");
        match (v.before_rms_mm, v.after_rms_mm) {
            (Some(b), Some(a)) => {
                let check = match (v.consistent, v.consistency_limit_mm) {
                    (true, Some(limit)) => format!("consistent with the prediction (which allows up to {limit:.4} mm RMS)"),
                    (true, None) => "not worse than before".to_string(),
                    (false, _) => format!("NOT consistent: {}", v.consistency),
                };
                let _ = writeln!(
                    s,
                    "  {} touches kept out of the calibration lie {a:.4} mm RMS from their plates after calibration (robot's own model: {b:.4} mm):\n  {check}. This checks the calibration across each plate only; it checks the prediction, it does not decide the verdict.",
                    v.held_out
                );
            }
            _ => {
                let _ = writeln!(s, "  no touches were kept out of the calibration: nothing checks the prediction");
            }
        }
        let _ = writeln!(s, "What is predicted (3-D, once the base is located; from the touches' scatter, noise {}):", v.noise_sigma_mm.map_or("not estimated".to_string(), |n| format!("{n:.4} mm a touch")));
        if self.predicted_accuracy.is_empty() {
            let _ = writeln!(s, "  nothing: the identification gave no covariance of its errors, so the calibration cannot be judged");
        } else {
            let truth = self.volumetric.as_ref();
            let confidence = self.predicted_accuracy[0].confidence * 100.0;
            let _ = write!(s, "  {:<36}{:>14}{:>22}{:>16}", "(mm)", "expected RMS", format!("RMS at most ({confidence:.0} %)"), "95 % of points");
            if truth.is_some() {
                let _ = write!(s, "{:>12}{:>12}", "true RMS", "true max.");
            }
            let _ = writeln!(s);
            for p in &self.predicted_accuracy {
                let label = match p.name.as_str() {
                    "plates" => "near the plates",
                    "box" => "the touches' box, any hand pose",
                    other => other,
                };
                let _ = write!(s, "  {label:<36}{:>14.4}{:>22.4}{:>16.4}", p.rms_mm, p.rms_bound_mm, p.p95_mm);
                if let Some(t) = truth {
                    match t.volumes.iter().find(|f| f.name == p.name) {
                        Some(f) => {
                            let _ = write!(s, "{:>12.4}{:>12.4}", f.after.rigid.rms, f.after.rigid.max);
                        }
                        None => {
                            let _ = write!(s, "{:>12}{:>12}", "—", "—");
                        }
                    }
                }
                let _ = writeln!(s);
            }
        }
        let _ = write!(s, "\n{}: {}", if v.passed { "PASSED" } else { "NOT PASSED" }, v.statement);
        s
    }
}
