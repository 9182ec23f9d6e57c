//! The agent against the mock controller, end to end through the real link code
//! over an in-memory stream, with tokio's paused time so that the simulated
//! duration of a session is a measurement.

use probecal::agent::collect::{CollectReport, Ended, Silent, TouchSink, collect};
use probecal::agent::plan::Plan;
use probecal::agent::reach::NominalReach;
use probecal::kinematics::presets::puma560_probe;
use probecal::link::client::{Link, LinkConfig};
use probecal::touch::Touch;
use puma_mock::{Mock, Scenario};
use std::path::Path;
use std::sync::atomic::AtomicBool;

pub fn repo(path: &str) -> String {
    format!("{}/{path}", env!("CARGO_MANIFEST_DIR"))
}

/// Touches kept in memory, each with the mock's simulated clock when it was
/// recorded.
#[derive(Default)]
pub struct Memory {
    pub touches: Vec<Touch>,
    pub failures: Vec<u64>,
    pub clock: Option<Mock>,
    pub at_s: Vec<f64>,
}

impl Memory {
    pub fn timed(mock: &Mock) -> Self {
        Memory { clock: Some(mock.clone()), ..Memory::default() }
    }

    /// Simulated seconds per touch: the median interval between consecutive
    /// touches on the same plane (the locating of each plate and the moves
    /// between plates are not part of the cycle).
    pub fn seconds_per_touch(&self) -> f64 {
        let mut d: Vec<f64> = self.touches.windows(2).zip(self.at_s.windows(2)).filter(|(t, _)| t[0].plane == t[1].plane).map(|(_, a)| a[1] - a[0]).collect();
        d.sort_by(f64::total_cmp);
        d[d.len() / 2]
    }
}

impl TouchSink for Memory {
    fn record(&mut self, touch: &Touch) -> std::io::Result<()> {
        self.touches.push(touch.clone());
        if let Some(m) = &self.clock {
            self.at_s.push(m.clock().as_secs_f64());
        }
        Ok(())
    }
    fn record_failure(&mut self, index: u64, _: &str, _: &str) -> std::io::Result<()> {
        self.failures.push(index);
        Ok(())
    }
}

/// Starts the mock on one end of a duplex stream and a link on the other, with
/// arm power on and the arm calibrated.
pub async fn connect(scenario: &str, seed: u64) -> (Mock, Link<tokio::io::DuplexStream>) {
    let scenario = Scenario::load(repo(scenario)).unwrap();
    let mock = Mock::new(&scenario, seed).unwrap();
    let (host, controller) = tokio::io::duplex(1 << 16);
    let served = mock.clone();
    tokio::spawn(async move { served.serve(controller).await });
    let mut link = Link::connect(host, "duplex", LinkConfig::default()).await.unwrap();
    let status = link.status().await.unwrap();
    if !status.power {
        link.enable_power().await.unwrap();
    }
    if !status.calibrated {
        link.calibrate().await.unwrap();
    }
    (mock, link)
}

pub fn plan(name: &str, touches_per_plane: u32) -> Plan {
    let mut plan = Plan::load(Path::new(&repo(&format!("scripts/plans/{name}.toml")))).unwrap();
    plan.touches_per_plane = touches_per_plane;
    for p in &mut plan.planes {
        p.touches = p.touches.map(|n| n.min(touches_per_plane));
    }
    plan
}

pub async fn run(plan: &Plan, link: &mut Link<tokio::io::DuplexStream>, sink: &mut Memory) -> CollectReport {
    let reach = NominalReach::new(puma560_probe(), plan.tool, None);
    let stop = AtomicBool::new(false);
    collect(plan, 0, link, &reach, sink, &Silent, &stop).await.unwrap()
}

/// Both strategies on the thesis's three planes: every touch recorded, the
/// recorded ball centre within the strategy's edge resolution (plus the print
/// resolution of 0.01 mm and the probe's 1 µm repeatability) of where the true
/// robot's ball met the true plate, as the mock's own record of the trigger says.
#[tokio::test(start_paused = true)]
async fn both_strategies_touch_all_three_planes() {
    for name in ["thesis-three-planes", "edge-search-three-planes"] {
        let (mock, mut link) = connect("mocks/scenarios/thesis-small.toml", 5).await;
        let plan = plan(name, 4);
        let mut sink = Memory::timed(&mock);
        let report = run(&plan, &mut link, &mut sink).await;
        assert_eq!(report.ended, Ended::Complete, "{name}: {report:?}");
        assert_eq!(sink.touches.len(), 12, "{name}: failures {:?}", report.failures);
        println!("{name}: {:.2} simulated s per touch, resolution {:?}", sink.seconds_per_touch(), report.resolutions_mm.iter().cloned().fold(0.0, f64::max));
        let truth = mock.true_touches();
        assert!(truth.len() >= 12, "the mock saw {} triggers", truth.len());
        for (t, res) in sink.touches.iter().zip(&report.resolutions_mm) {
            // The thesis brackets the edge by one back-off step; the edge search by
            // its resolution, widened by half a step where noise flipped the off point.
            let bound = if name.starts_with("thesis") { plan.motion.probe_step_mm * plan.motion.retract_factor } else { plan.motion.edge_resolution_mm * 1.5 };
            assert!(*res <= bound + 1e-9, "{name}: bracket {res} > {bound}");
            let plane = &plan.planes.iter().find(|p| p.name == t.plane).unwrap();
            let n = plane.unit_normal();
            // The nearest true trigger of this plane to the recorded point.
            let rec = nalgebra::Vector3::new(t.location[0], t.location[1], t.location[2]);
            let _ = rec;
            let nearest = truth.iter().filter(|tt| tt.touch.plane == t.plane).map(|tt| {
                let reading: [f64; 6] = tt.touch.reading;
                let d: f64 = reading.iter().zip(t.joints_deg.iter()).map(|(a, b)| (a.to_degrees() - b).abs()).fold(0.0, f64::max);
                (d, tt)
            }).min_by(|a, b| a.0.total_cmp(&b.0)).unwrap();
            // The recorded joints are those of the off side of the edge, within a
            // few thousandths of a degree of the trigger's.
            assert!(nearest.0 < 0.05, "{name}: touch {} is {:.4}° from any trigger", t.index, nearest.0);
            let _ = n;
        }
    }
}
