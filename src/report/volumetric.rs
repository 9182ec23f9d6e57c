//! The true volumetric accuracy as the calibration report shows it, in
//! simulation only: the terminal's table of what [`crate::study::volumetric`]
//! measured (the HTML section is in [`super::html`]). Nothing is computed here.

use crate::study::volumetric::{VolumeFigures, Volumetric, VolumetricAccuracy};

impl VolumeFigures {
    /// The volume's name as the report prints it.
    pub fn label(&self) -> &str {
        match self.name.as_str() {
            "plates" => "near the plates",
            "box" => "the touches' box, any hand pose",
            other => other,
        }
    }
}

impl VolumetricAccuracy {
    /// The terminal's table: per volume raw, rigid, similarity, before and after, mm.
    pub fn table(&self) -> String {
        let mut s = format!("True volumetric accuracy (simulation; scenario {} seed {}): model tip against true tip, mm\n", self.scenario, self.scenario_seed);
        for v in &self.volumes {
            s += &format!("{}: {} ({} configurations):\n", v.label(), v.description, v.configurations);
            s += &format!("{:<12}{:>14}{:>14}{:>14}{:>14}\n", "(mm)", "before RMS", "before max.", "after RMS", "after max.");
            for (label, pick) in [("raw", (|v: &Volumetric| v.raw) as fn(&Volumetric) -> _), ("rigid", |v| v.rigid), ("similarity", |v| v.similarity)] {
                let (b, a) = (pick(&v.before), pick(&v.after));
                s += &format!("{label:<12}{:>14.4}{:>14.4}{:>14.4}{:>14.4}\n", b.rms, b.max, a.rms, a.max);
            }
        }
        s
    }
}
