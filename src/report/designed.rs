//! The report's section on a designed plan (`probecal design`, thesis §5.4
//! footnote 5's off-line planning): how many locations the plan listed on
//! each plate, how many were touched, the roll about the probe axis they
//! span (the wrist variety the design chose), and the accuracy the design
//! predicted before the arm moved beside what the run's own identification
//! predicts and, in simulation, what is true.

use super::CalibrationReport;
use super::escape::esc;
use crate::agent::plan::{DesignNote, Plan};
use crate::touch::log::TouchLog;
use serde::{Deserialize, Serialize};
use std::fmt::Write;

/// One plate's designed locations.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignedPlate {
    pub name: String,
    pub listed: usize,
    pub touched: usize,
    /// The least and the greatest roll T of the listed locations, degrees.
    pub roll_deg: [f64; 2],
}

/// A designed plan's locations and stated prediction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DesignedTouches {
    pub plates: Vec<DesignedPlate>,
    /// What the plan states (`None`: the locations are listed, but not by a
    /// design that stated its prediction).
    pub note: Option<DesignNote>,
}

impl DesignedTouches {
    /// From the plan in the log's header, when it lists locations.
    pub fn of(log: &TouchLog<Plan>) -> Option<DesignedTouches> {
        let plan = log.header.plan.as_ref()?;
        let plates: Vec<DesignedPlate> = plan
            .planes
            .iter()
            .filter_map(|p| {
                let list = p.locations.as_ref()?;
                let roll = list.iter().fold([f64::INFINITY, f64::NEG_INFINITY], |[lo, hi], l| [lo.min(l[5]), hi.max(l[5])]);
                Some(DesignedPlate { name: p.name.clone(), listed: list.len(), touched: log.touches.iter().filter(|t| t.plane == p.name).count(), roll_deg: roll })
            })
            .collect();
        (!plates.is_empty()).then(|| DesignedTouches { plates, note: plan.design.clone() })
    }
}

/// The section, when the plan was designed.
pub fn section(s: &mut String, r: &CalibrationReport) {
    let Some(d) = &r.designed else { return };
    let _ = writeln!(s, "<h2>Designed touches</h2>");
    let _ = writeln!(s, "<p>The plan lists every touch's location (chosen before the arm moved by <code>probecal design</code>).</p>");
    let _ = writeln!(s, "<table><thead><tr><th class=\"l\">plate</th><th>listed</th><th>touched</th><th>roll T, degrees</th></tr></thead><tbody>");
    for p in &d.plates {
        let _ = writeln!(s, "<tr><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{:.0} … {:.0}</td></tr>", esc(&p.name), p.listed, p.touched, p.roll_deg[0], p.roll_deg[1]);
    }
    let _ = writeln!(s, "</tbody></table>");
    let Some(n) = &d.note else { return };
    let run = |name: &str| r.predicted_accuracy.iter().find(|a| a.name == name).map(|a| a.rms_mm);
    let truth = |name: &str| r.volumetric.as_ref().and_then(|v| v.volumes.iter().find(|x| x.name == name)).map(|x| x.after.rigid.rms);
    let cell = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:.3}"));
    let _ = writeln!(
        s,
        "<p>Rigid-aligned RMS 3-D error after calibration, mm. The design's prediction was made by the {} criterion under prior widths {} mm / {} rad and touch noise {} mm.</p>",
        esc(&n.criterion),
        n.prior_length_mm,
        n.prior_angle_rad,
        n.noise_mm
    );
    let _ = writeln!(s, "<table><thead><tr><th class=\"l\">volume</th><th>the design predicted</th><th>this run predicts</th><th>true (simulation)</th></tr></thead><tbody>");
    for (name, designed) in [("plates", Some(n.predicted_plates_rms_mm)), ("box", n.predicted_box_rms_mm)] {
        let _ = writeln!(s, "<tr><td class=\"l\">{name}</td><td>{}</td><td>{}</td><td>{}</td></tr>", cell(designed), cell(run(name)), cell(truth(name)));
    }
    let _ = writeln!(s, "</tbody></table>");
}
