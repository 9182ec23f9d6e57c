//! The collection as the report shows it (the agent's results, when they are
//! there; thesis §5.4, Appendix 5): touches recorded and given up per plate
//! with the reasons, the strategy, and — for the session `probecal run` just
//! drove — the time per touch and the probing resolution the edge search
//! reached.
//!
//! Touches and failures come from the touch log itself. The timing and the
//! resolutions are not in the log (its lines are the identifier's input and stay
//! as they are); `probecal run` and `probecal collect` write them beside it,
//! `touches.jsonl` → `touches.collection.json` ([`SessionRecord`]), and the
//! report reads that file when it describes the same log.

use crate::agent::collect::CollectReport;
use crate::agent::plan::{Plan, Strategy};
use crate::touch::log::{FailedTouch, TouchLog, read_log};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The ending of the session record's name beside a touch log.
pub const SESSION_SUFFIX: &str = "collection.json";

/// What one collecting session measured that the touch log does not hold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionRecord {
    /// Touches in the log when the session ended (resumed sessions add to
    /// earlier ones): the record describes a log of exactly this many.
    pub log_touches: usize,
    /// Touches recorded and indices given up in this session.
    pub touches: usize,
    pub given_up: usize,
    pub motions: u64,
    /// Wall time of the session, s.
    pub wall_time_s: f64,
    /// `Some` for the simulated controller: real seconds per simulated second
    /// (0 = motions take no real time, so the wall time is the host's alone).
    pub sim_time_scale: Option<f64>,
    /// The controller's own clock over the session, s, when it reports one
    /// (the simulated controller's `STATUS` does, spec §5.4): the time the
    /// robot spent, which the wall time of a `--time-scale 0` run is not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sim_s: Option<f64>,
    /// The edge bracket width of each touch of the session, mm.
    pub resolutions: Vec<TouchResolution>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TouchResolution {
    pub index: u64,
    pub plane: String,
    pub resolution_mm: f64,
}

impl SessionRecord {
    pub fn new(report: &CollectReport, log_touches: usize, wall_time_s: f64, sim_time_scale: Option<f64>, sim_s: Option<f64>) -> SessionRecord {
        SessionRecord {
            log_touches,
            touches: report.touches.len(),
            given_up: report.failures.len(),
            motions: report.motions,
            wall_time_s,
            sim_time_scale,
            sim_s,
            resolutions: report.touches.iter().zip(&report.resolutions_mm).map(|(t, r)| TouchResolution { index: t.index, plane: t.plane.clone(), resolution_mm: *r }).collect(),
        }
    }

    /// The record's path beside `log`: its stem and `.collection.json`.
    pub fn path_beside(log: &Path) -> PathBuf {
        log.with_extension(SESSION_SUFFIX)
    }

    /// Records a finished session of `report` beside `log` (which holds the
    /// session's touches by now), with the controller's clock over it when
    /// it reports one; returns the record's path.
    pub fn record(report: &CollectReport, log: &Path, wall_time_s: f64, sim_time_scale: Option<f64>, sim_s: Option<f64>) -> anyhow::Result<PathBuf> {
        let in_log = read_log::<Plan>(log).map(|l| l.touches.len()).unwrap_or(report.touches.len());
        SessionRecord::new(report, in_log, wall_time_s, sim_time_scale, sim_s).write_beside(log)
    }

    pub fn write_beside(&self, log: &Path) -> anyhow::Result<PathBuf> {
        let path = Self::path_beside(log);
        crate::files::write_whole(&path, serde_json::to_string_pretty(self)?).map_err(|e| anyhow::anyhow!("writing {}: {e}", path.display()))?;
        Ok(path)
    }

    /// The record beside `log` if there is one that describes it: `Ok(None)`
    /// without a file, `Err` (a sentence for the report's warnings) when it
    /// cannot be read or belongs to another state of the log.
    pub fn read_beside(log: &Path, log_touches: usize) -> Result<Option<SessionRecord>, String> {
        let path = Self::path_beside(log);
        let text = match std::fs::read_to_string(&path) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(format!("{}: {e}; the collection's timing is not shown", path.display())),
        };
        let r: SessionRecord = serde_json::from_str(&text).map_err(|e| format!("{}: {e}; the collection's timing is not shown", path.display()))?;
        if r.log_touches != log_touches {
            return Err(format!("{} describes a log of {} touches, this one has {log_touches}; the collection's timing is not shown", path.display(), r.log_touches));
        }
        Ok(Some(r))
    }
}

/// One plate's collection (a row of the report's collection table).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlateCollection {
    pub plane: String,
    /// Touches the plan asked for, when the log records the plan.
    pub planned: Option<u64>,
    pub recorded: usize,
    pub given_up: usize,
    /// Median and largest edge bracket width of this session's touches on the
    /// plate, mm (from the session record).
    pub resolution_median_mm: Option<f64>,
    pub resolution_max_mm: Option<f64>,
}

/// The collection summary of the report and of `--json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CollectionSummary {
    /// The plan's strategy (`edge-search`, `thesis`), when recorded.
    pub strategy: Option<String>,
    /// The plan's target resolution of the trigger edge, mm.
    pub edge_resolution_mm: Option<f64>,
    pub plates: Vec<PlateCollection>,
    pub recorded: usize,
    pub given_up: usize,
    pub failures: Vec<FailedTouch>,
    /// The last session's timing, when the session record describes this log.
    pub session: Option<SessionTiming>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionTiming {
    pub touches: usize,
    pub motions: u64,
    pub wall_time_s: f64,
    /// Wall time per recorded touch, s.
    pub wall_s_per_touch: f64,
    pub sim_time_scale: Option<f64>,
    /// The controller's seconds per recorded touch over the session (locating
    /// the plates and moving between them included), when the controller
    /// reports its clock: the simulated controller's time.
    pub sim_s_per_touch: Option<f64>,
    /// Median and largest edge bracket width over the session, mm.
    pub resolution_median_mm: Option<f64>,
    pub resolution_max_mm: Option<f64>,
}

fn median(v: &mut [f64]) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    let m = v.len() / 2;
    Some(if v.len() % 2 == 1 { v[m] } else { (v[m - 1] + v[m]) / 2.0 })
}

fn max(v: &[f64]) -> Option<f64> {
    v.iter().copied().reduce(f64::max)
}

impl CollectionSummary {
    /// The summary of `log`, with `session` if a record describes it.
    pub fn of(log: &TouchLog<Plan>, session: Option<&SessionRecord>) -> CollectionSummary {
        let plan = log.header.plan.as_ref();
        let planned = |name: &str| -> Option<u64> {
            let plan = plan?;
            let i = plan.planes.iter().position(|p| p.name == name)?;
            Some(u64::from(plan.touches_on(i)))
        };
        // The log's feature order, then any feature only a failure names.
        let mut names: Vec<String> = log.header.features.iter().map(|f| f.name.clone()).collect();
        for n in log.touches.iter().map(|t| &t.plane).chain(log.failures.iter().map(|f| &f.plane)) {
            if !names.contains(n) {
                names.push(n.clone());
            }
        }
        let resolutions = |plane: Option<&str>| -> Vec<f64> { session.map(|s| s.resolutions.iter().filter(|r| plane.is_none_or(|p| r.plane == p)).map(|r| r.resolution_mm).collect()).unwrap_or_default() };
        // A redraw record (the attempt failed, a new location was drawn) is
        // not an index given up; nor, in a log written before redraws were
        // marked, is a failure record of an index touched afterwards.
        let given_up = |plane: Option<&str>| -> usize {
            let mut idx: Vec<u64> = log.failures.iter().filter(|f| f.gives_up() && plane.is_none_or(|p| f.plane == p) && !log.touches.iter().any(|t| t.index == f.index)).map(|f| f.index).collect();
            idx.sort_unstable();
            idx.dedup();
            idx.len()
        };
        let plates = names
            .iter()
            .map(|n| {
                let mut r = resolutions(Some(n));
                PlateCollection {
                    plane: n.clone(),
                    planned: planned(n),
                    recorded: log.touches.iter().filter(|t| &t.plane == n).count(),
                    given_up: given_up(Some(n)),
                    resolution_max_mm: max(&r),
                    resolution_median_mm: median(&mut r),
                }
            })
            .collect();
        let session = session.map(|s| {
            let mut r = resolutions(None);
            SessionTiming {
                touches: s.touches,
                motions: s.motions,
                wall_time_s: s.wall_time_s,
                wall_s_per_touch: s.wall_time_s / s.touches.max(1) as f64,
                sim_time_scale: s.sim_time_scale,
                sim_s_per_touch: s.sim_s.map(|t| t / s.touches.max(1) as f64),
                resolution_max_mm: max(&r),
                resolution_median_mm: median(&mut r),
            }
        });
        CollectionSummary {
            strategy: plan.map(|p| strategy_name(p.strategy).to_string()),
            edge_resolution_mm: plan.map(|p| p.motion.edge_resolution_mm),
            plates,
            recorded: log.touches.len(),
            given_up: given_up(None),
            failures: log.failures.clone(),
            session,
        }
    }
}

/// The strategy as a plan names it (`scripts/plans/README.md`).
fn strategy_name(s: Strategy) -> &'static str {
    match s {
        Strategy::Thesis => "thesis",
        Strategy::EdgeSearch => "edge-search",
        Strategy::Guarded => "guarded",
    }
}

impl CollectionSummary {
    /// The terminal's lines.
    pub fn text(&self) -> String {
        let mut s = format!(
            "Collection: strategy {}, {} touches recorded, {} indices given up\n",
            self.strategy.as_deref().unwrap_or("not recorded"),
            self.recorded,
            self.given_up
        );
        for p in &self.plates {
            let planned = p.planned.map(|x| format!(" of {x}")).unwrap_or_default();
            let res = match (p.resolution_median_mm, p.resolution_max_mm) {
                (Some(m), Some(x)) => format!(", edge bracket median {m:.4} mm, largest {x:.4} mm"),
                _ => String::new(),
            };
            s += &format!("  {}: {}{planned} recorded, {} given up{res}\n", p.plane, p.recorded, p.given_up);
        }
        for f in &self.failures {
            let what = if f.gives_up() { "given up" } else { "redrawn" };
            s += &format!("  {what}: touch {} on {}: {}\n", f.index, f.plane, f.reason);
        }
        if let Some(t) = &self.session {
            s += &format!("  last session: {} touches in {:.1} s of wall time, {:.2} s per touch\n", t.touches, t.wall_time_s, t.wall_s_per_touch);
            if let Some(c) = t.sim_s_per_touch {
                s += &format!("  the controller's clock: {c:.2} s per touch\n");
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A record is shown only with the log it describes: none beside the log
    /// is no record, one written for another number of touches is refused with
    /// a note naming the file.
    #[test]
    fn a_session_record_must_describe_its_log() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("touches.jsonl");
        assert_eq!(SessionRecord::read_beside(&log, 3), Ok(None));
        let r = SessionRecord { log_touches: 5, touches: 5, given_up: 0, motions: 40, wall_time_s: 2.5, sim_time_scale: None, sim_s: Some(12.0), resolutions: vec![] };
        let path = r.write_beside(&log).unwrap();
        assert_eq!(path, dir.path().join("touches.collection.json"));
        assert_eq!(SessionRecord::read_beside(&log, 5), Ok(Some(r)));
        let e = SessionRecord::read_beside(&log, 6).unwrap_err();
        assert!(e.contains("touches.collection.json") && e.contains("5 touches"), "{e}");
    }

    #[test]
    fn medians() {
        assert_eq!(median(&mut []), None);
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&mut [4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(max(&[0.5, 2.0, 1.0]), Some(2.0));
    }
}
