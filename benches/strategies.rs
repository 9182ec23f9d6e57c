//! Simulated robot seconds per touch and edge resolution of the two probing
//! strategies on the same scenario: the thesis's cycle (Appendix 5)
//! and the edge search, each driving `puma-mock` through the real link over an
//! in-memory line, under tokio's paused clock so that the simulated duration
//! is what is measured. Run with `cargo bench --bench strategies`.
//!
//! Seconds per touch are the median interval between consecutive touches on
//! the same plate (locating each plate and moving between plates excluded);
//! the resolution is the width of the bracket the trigger edge was known to
//! lie in when the readings were taken (thesis: one back-off step).

use probecal::agent::collect::{Collection, MemorySink, Progress, collect};
use probecal::agent::cycle::TouchOutcome;
use probecal::agent::plan::Plan;
use probecal::agent::reach::NominalReach;
use probecal::kinematics::presets::puma560_probe;
use probecal::link::val2::{Link, LinkConfig};
use puma_mock::{Mock, Scenario};
use std::cell::RefCell;
use std::path::Path;
use std::sync::atomic::AtomicBool;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
const TOUCHES_PER_PLANE: u32 = 20;

/// Records the mock's clock at every completed touch.
struct Clock {
    mock: Mock,
    at: RefCell<Vec<(String, f64)>>,
}

impl Progress for Clock {
    fn touch_done(&self, _: u64, plane: &str, _: u64, outcome: &TouchOutcome) {
        if matches!(outcome, TouchOutcome::Touched { .. }) {
            self.at.borrow_mut().push((plane.to_string(), self.mock.clock().as_secs_f64()));
        }
    }
}

async fn measure(plan_name: &str) -> (f64, f64, f64, usize) {
    let scenario = Scenario::load(format!("{ROOT}/mocks/scenarios/thesis-small.toml")).unwrap();
    let mock = Mock::new(&scenario, 5).unwrap();
    let (host, controller) = tokio::io::duplex(1 << 16);
    let served = mock.clone();
    tokio::spawn(async move { served.serve(controller).await });
    let mut link = Link::connect(host, "duplex", LinkConfig::default()).await.unwrap();
    link.enable_power().await.unwrap();
    link.calibrate().await.unwrap();
    let mut plan = Plan::load(Path::new(&format!("{ROOT}/scripts/plans/{plan_name}.toml"))).unwrap();
    plan.touches_per_plane = TOUCHES_PER_PLANE;
    let reach = NominalReach::new(puma560_probe(), plan.tool, None);
    let clock = Clock { mock: mock.clone(), at: RefCell::new(Vec::new()) };
    let mut sink = MemorySink::default();
    let stop = AtomicBool::new(false);
    let report = collect(&Collection::new(&plan, &reach, &stop).with_progress(&clock), 0, &mut link, &mut sink).await.unwrap();
    let at = clock.at.borrow();
    let mut cycle: Vec<f64> = at.windows(2).filter(|w| w[0].0 == w[1].0).map(|w| w[1].1 - w[0].1).collect();
    cycle.sort_by(f64::total_cmp);
    let mut res = report.resolutions_mm.clone();
    res.sort_by(f64::total_cmp);
    (cycle[cycle.len() / 2], res[res.len() / 2], *res.last().unwrap(), report.touches.len())
}

fn main() {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().start_paused(true).build().unwrap();
    println!("scenario thesis-small (seed 5), {TOUCHES_PER_PLANE} touches on each of 3 plates, SPEED 100 between touches, 50 probing, 9600 baud");
    println!("{:<28} {:>16} {:>20} {:>18} {:>8}", "strategy", "s/touch (sim)", "resolution median", "resolution max", "touches");
    let mut rows = Vec::new();
    for plan in ["thesis-three-planes", "edge-search-three-planes"] {
        let (s, med, max, n) = rt.block_on(measure(plan));
        println!("{plan:<28} {s:>16.2} {med:>17.4} mm {max:>15.4} mm {n:>8}");
        rows.push((s, med));
    }
    println!("edge search: {:.1}× faster per touch at {:.0}× finer median resolution", rows[0].0 / rows[1].0, rows[0].1 / rows[1].1);
}
