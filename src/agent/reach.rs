//! The reach check the agent makes before every approach: the nominal inverse
//! (thesis Appendix 2) against the PUMA's joint limits, in the arm
//! configuration the controller is in, since VAL keeps the configuration of
//! the current location for a `MOVE` to a transformation.

use super::cycle::Reachability;
use crate::kinematics::inverse::{Configuration, JointLimits, inverse};
use crate::kinematics::val2::Location;
use crate::kinematics::{Robot, Tool};

/// The controller's own model: the nominal robot with the controller's TOOL.
pub struct NominalReach {
    pub robot: Robot,
    pub limits: JointLimits,
    /// The configuration the controller keeps; `None` accepts any of the eight.
    pub configuration: Option<Configuration>,
}

impl NominalReach {
    pub fn new(robot: Robot, tool: Option<[f64; 3]>, configuration: Option<Configuration>) -> Self {
        let robot = match tool {
            Some([x, y, z]) => robot.with_tool(Tool::offset(x, y, z)),
            None => robot,
        };
        NominalReach { robot, limits: JointLimits::PUMA560, configuration }
    }
}

impl Reachability for NominalReach {
    fn check(&self, location: &[f64; 6]) -> Result<(), String> {
        let pose = Location::from_values(*location).to_pose();
        match self.configuration {
            Some(c) => inverse(&self.robot, &pose, c, &self.limits).map(|_| ()).map_err(|e| format!("{e} (configuration {c})")),
            None => {
                let mut why = None;
                for c in Configuration::ALL {
                    match inverse(&self.robot, &pose, c, &self.limits) {
                        Ok(_) => return Ok(()),
                        Err(e) => why = why.or(Some(e.to_string())),
                    }
                }
                Err(why.unwrap_or_else(|| "no configuration reaches it".into()))
            }
        }
    }

    fn sweep_check(&self, plan: &crate::agent::plan::Plan) -> Option<crate::agent::sweep::SweepCheck> {
        Some(crate::agent::sweep::SweepCheck::new(self.robot.clone(), plan))
    }

    fn reading_check(&self) -> Option<crate::agent::redundancy::ReadingCheck> {
        Some(crate::agent::redundancy::ReadingCheck::new(self.robot.clone()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::presets::puma560_probe;

    /// A location 2 m from the shoulder is beyond the PUMA's reach (about
    /// 431.8 + 433.07 + 358.59 ≈ 1.2 m with the probe) and is refused with the
    /// distance; a location the nominal FK produced is accepted.
    #[test]
    fn far_locations_are_refused_reachable_ones_accepted() {
        let reach = NominalReach::new(puma560_probe(), None, None);
        let err = reach.check(&[2000.0, 0.0, 0.0, 0.0, 90.0, 0.0]).unwrap_err();
        assert!(err.contains("mm"), "{err}");
        let q = [0.2, -0.9, 1.2, 0.1, 0.6, -0.3];
        let here = Location::from_pose(&puma560_probe().fk(&q));
        reach.check(&here.values()).unwrap();
    }

    /// The example plans' starts were chosen so that their random offsets stay
    /// reachable: check it over the first attempt of every touch.
    #[test]
    fn example_plans_mostly_reachable() {
        use crate::agent::locations::random_location;
        use crate::agent::plan::Plan;
        for name in ["thesis-three-planes", "edge-search-three-planes", "realistic-step-plate"] {
            let path = format!("{}/scripts/plans/{name}.toml", env!("CARGO_MANIFEST_DIR"));
            let plan = Plan::load(std::path::Path::new(&path)).unwrap();
            let reach = NominalReach::new(puma560_probe(), plan.tool, None);
            for plane in &plan.planes {
                for via in plane.via_path(plan.motion.via_height_mm) {
                    reach.check(&via).unwrap_or_else(|e| panic!("{name}, plane {}: the clear path is not reachable: {e}", plane.name));
                }
            }
            for (i, plane) in plan.planes.iter().enumerate() {
                let n = plan.touches_on(i) as u64;
                let ok = (0..n).filter(|&k| reach.check(&random_location(&plan, plane, 0.0, k, 0)).is_ok()).count() as u64;
                assert!(ok * 10 >= n * 9, "{name}, plane {}: only {ok} of {n} random locations reachable", plane.name);
            }
        }
    }
}
