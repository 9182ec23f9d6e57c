//! Simulated controller seconds per touch and probing resolution of the
//! probing strategies on identical worlds: the realistic plan's plates
//! (`scripts/plans/realistic-step-plate.toml` on `mocks/scenarios/realistic`,
//! Table 5.6's errors, servo and probe noise), each strategy driving
//! `puma-mock` through the real link over an in-memory line, under tokio's
//! paused clock so that the simulated duration is what is measured. The same
//! world seeds for every strategy. Run with `cargo bench --bench strategies`.
//!
//! Per run (one strategy, one world seed):
//! * s/touch: the median interval of the mock's clock between consecutive
//!   touches on the same plate (locating each plate and moving between plates
//!   excluded: the cycle itself); "session" is the whole collection's clock
//!   over its touches;
//! * bracket: the width the strategy knew the trigger edge to when it took the
//!   readings (thesis: one back-off step);
//! * edge: how far the TRUE ball was from the true trigger edge when the
//!   recorded `WHERE` was answered (the mock's own record), |mm|: what the
//!   identifier is told is a contact.
//!
//! Each figure is then given as the median and the worst over the seeds.
//! Then where a cycle's time goes: each command's cost on the mock's clock
//! (`Mock::command_costs`: its bytes in and out at 9600 baud, the motion's
//! planning, profile and settling), by phase, as the mean per touch over
//! every seed's measured cycles. `STRATEGIES_TRACE=1` also prints the
//! commands of one cycle of each strategy (seed 1).

use probecal::agent::collect::{Collection, MemorySink, Progress, collect};
use probecal::agent::cycle::TouchOutcome;
use probecal::agent::plan::{Plan, Strategy};
use probecal::agent::reach::NominalReach;
use probecal::kinematics::presets::puma560_probe;
use probecal::link::val2::{Link, LinkConfig};
use puma_mock::{CommandCost, Mock, Scenario};
use std::collections::BTreeMap;
use std::cell::RefCell;
use std::path::Path;
use std::sync::atomic::AtomicBool;

const ROOT: &str = env!("CARGO_MANIFEST_DIR");
const TOUCHES_PER_PLANE: u32 = 12;
const SEEDS: std::ops::RangeInclusive<u64> = 1..=10;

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

/// One run's figures.
struct Run {
    s_per_touch: f64,
    session_s_per_touch: f64,
    bracket_max: f64,
    edge_median: f64,
    edge_max: f64,
    touches: usize,
    /// Where the cycle's time went: per phase, (commands, s, s on the line)
    /// summed over the cycles measured, and how many cycles.
    phases: BTreeMap<String, (usize, f64, f64)>,
    cycles: usize,
}

/// The phase of the cycle a command belongs to, from its text, the last
/// command before it that is not a setting (`previous`) and the speed set
/// (`speed`): a shift after a `WHERE` is the retract, one after
/// `DO REACTI` a guarded pass (by its speed), other shifts the back-offs and
/// steps toward the plate.
fn phase(text: &str, previous: &str, speed: &str) -> String {
    let t = text.trim();
    let p = previous.trim();
    let s = if t == "WHERE" {
        "readings (WHERE)"
    } else if t.starts_with("DO TYPE SIG") {
        "trigger checks (DO TYPE SIG)"
    } else if t.starts_with("SPEED") || t.starts_with("FINE") || t.starts_with("COARSE") {
        "settings (SPEED, FINE, COARSE)"
    } else if t.starts_with("DO REACTI") {
        "guarded passes: DO REACTI"
    } else if t.starts_with("DO MOVES SHIFT") && p == "WHERE" {
        "retract"
    } else if t.starts_with("DO MOVES SHIFT") && p.starts_with("DO REACTI") {
        return format!("guarded pass at {speed}");
    } else if t.starts_with("DO MOVES SHIFT") {
        "steps and back-offs"
    } else if t.starts_with("DO MOVE") {
        "approach"
    } else if t.starts_with("DELAY") {
        "delays"
    } else {
        "other"
    };
    s.to_string()
}

fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

async fn measure(strategy: Strategy, single_readings: bool, seed: u64) -> Run {
    let scenario = Scenario::load(format!("{ROOT}/mocks/scenarios/realistic.toml")).unwrap();
    let mock = Mock::new(&scenario, seed).unwrap();
    let (host, controller) = tokio::io::duplex(1 << 16);
    let served = mock.clone();
    tokio::spawn(async move { served.serve(controller).await });
    let mut link = Link::connect(host, "duplex", LinkConfig::default()).await.unwrap();
    link.enable_power().await.unwrap();
    link.calibrate().await.unwrap();
    let mut plan = Plan::load(Path::new(&format!("{ROOT}/scripts/plans/realistic-step-plate.toml"))).unwrap();
    plan.strategy = strategy;
    plan.touches_per_plane = TOUCHES_PER_PLANE;
    for p in &mut plan.planes {
        p.touches = p.touches.map(|n| n.min(TOUCHES_PER_PLANE));
    }
    let reach = NominalReach::new(puma560_probe(), plan.tool, None);
    let clock = Clock { mock: mock.clone(), at: RefCell::new(Vec::new()) };
    let mut sink = MemorySink::default();
    let stop = AtomicBool::new(false);
    let started = mock.clock().as_secs_f64();
    let report = collect(&Collection::new(&plan, &reach, &stop).with_progress(&clock).with_single_readings(single_readings), 0, &mut link, &mut sink).await.unwrap();
    let session = mock.clock().as_secs_f64() - started;
    let at = clock.at.borrow();
    let mut cycle: Vec<f64> = at.windows(2).filter(|w| w[0].0 == w[1].0).map(|w| w[1].1 - w[0].1).collect();
    let truth = mock.true_readings();
    let mut edge: Vec<f64> = report
        .touches
        .iter()
        .map(|t| {
            let r = truth.iter().rev().find(|r| r.location == t.location && r.joints == t.joints_deg).expect("every recorded reading was a WHERE the mock printed");
            r.edge_gap_mm.expect("a recorded touch is at a surface").abs()
        })
        .collect();
    let n = report.touches.len();
    // The commands of each measured cycle: those whose replies came between
    // two consecutive touches on the same plate.
    let costs: Vec<CommandCost> = mock.command_costs();
    let mut phases: BTreeMap<String, (usize, f64, f64)> = BTreeMap::new();
    let mut cycles = 0;
    // `STRATEGIES_TRACE=1`: the commands of seed 1's first measured cycle.
    let trace = seed == 1 && std::env::var_os("STRATEGIES_TRACE").is_some();
    for w in at.windows(2).filter(|w| w[0].0 == w[1].0) {
        if trace && cycles == 0 {
            println!("{strategy:?}, seed 1, one cycle:");
            for c in costs.iter().filter(|c| c.done.as_secs_f64() > w[0].1 && c.done.as_secs_f64() <= w[1].1) {
                println!("  {:>7.3} s {:>6.3} s on the line  {}", c.total.as_secs_f64(), c.line.as_secs_f64(), c.text.trim());
            }
        }
        cycles += 1;
        let (mut previous, mut speed) = ("", "");
        for c in &costs {
            let done = c.done.as_secs_f64();
            let t = c.text.trim();
            if done > w[0].1 && done <= w[1].1 {
                let e = phases.entry(phase(&c.text, previous, speed)).or_default();
                e.0 += 1;
                e.1 += c.total.as_secs_f64();
                e.2 += c.line.as_secs_f64();
            }
            if t.starts_with("SPEED") {
                speed = t.trim_end_matches(" ALWAYS");
            } else if !(t.starts_with("FINE") || t.starts_with("COARSE")) {
                previous = t;
            }
        }
    }
    Run {
        s_per_touch: median(&mut cycle),
        session_s_per_touch: session / n.max(1) as f64,
        bracket_max: report.resolutions_mm.iter().copied().fold(0.0, f64::max),
        edge_max: edge.iter().copied().fold(0.0, f64::max),
        edge_median: median(&mut edge),
        touches: n,
        phases,
        cycles,
    }
}

fn main() {
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().start_paused(true).build().unwrap();
    println!(
        "realistic-step-plate on mocks/scenarios/realistic, world seeds {}–{}, {TOUCHES_PER_PLANE} touches a plate (5 plates), 9600 baud; median and worst over the seeds",
        SEEDS.start(),
        SEEDS.end()
    );
    println!("{:<17} {:>18} {:>18} {:>14} {:>18} {:>16} {:>8}", "strategy", "s/touch med/worst", "session s/touch", "bracket worst", "edge |mm| med", "edge |mm| worst", "touches");
    let mut cycles = Vec::new();
    let mut breakdown = Vec::new();
    // `guarded, 1 WHERE`: the same with each reading taken once where its
    // check against the controller's model passes it
    // (`Collection::with_single_readings`, off by default: a substituted last
    // digit can pass that check).
    for (name, strategy, single) in [
        ("thesis", Strategy::Thesis, false),
        ("edge-search", Strategy::EdgeSearch, false),
        ("guarded", Strategy::Guarded, false),
        ("guarded, 1 WHERE", Strategy::Guarded, true),
    ] {
        let runs: Vec<Run> = SEEDS.map(|seed| rt.block_on(measure(strategy, single, seed))).collect();
        let col = |f: &dyn Fn(&Run) -> f64| {
            let mut v: Vec<f64> = runs.iter().map(f).collect();
            let worst = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            (median(&mut v), worst)
        };
        let (s, s_w) = col(&|r| r.s_per_touch);
        let (ss, ss_w) = col(&|r| r.session_s_per_touch);
        let (_, b_w) = col(&|r| r.bracket_max);
        let (e, _) = col(&|r| r.edge_median);
        let (_, e_w) = col(&|r| r.edge_max);
        let touches: usize = runs.iter().map(|r| r.touches).min().unwrap_or(0);
        println!("{name:<17} {:>18} {:>18} {:>11.4} mm {:>15.4} mm {:>13.4} mm {:>8}", format!("{s:.2} / {s_w:.2}"), format!("{ss:.2} / {ss_w:.2}"), b_w, e, e_w, touches);
        cycles.push((name, s));
        breakdown.push((name, runs));
    }
    println!("\nwhere a cycle's time goes (mean per touch over every seed's cycles; bytes at 9600 baud, 960 a second)");
    println!("{:<17} {:<32} {:>9} {:>9} {:>10} {:>8}", "strategy", "phase", "commands", "s", "line s", "bytes");
    for (name, runs) in &breakdown {
        let mut sum: BTreeMap<&str, (usize, f64, f64)> = BTreeMap::new();
        let n: usize = runs.iter().map(|r| r.cycles).sum();
        for r in runs {
            for (k, v) in &r.phases {
                let e = sum.entry(k.as_str()).or_default();
                e.0 += v.0;
                e.1 += v.1;
                e.2 += v.2;
            }
        }
        let n = n.max(1) as f64;
        let (mut c, mut t, mut l) = (0.0, 0.0, 0.0);
        for (k, v) in &sum {
            if v.0 as f64 / n < 0.05 {
                continue;
            }
            println!("{name:<17} {k:<32} {:>9.1} {:>9.3} {:>10.3} {:>8.0}", v.0 as f64 / n, v.1 / n, v.2 / n, v.2 / n * 960.0);
            c += v.0 as f64 / n;
            t += v.1 / n;
            l += v.2 / n;
        }
        println!("{name:<17} {:<32} {c:>9.1} {t:>9.3} {l:>10.3} {:>8.0}", "whole cycle", l * 960.0);
    }
    let thesis = cycles[0].1;
    for (name, s) in &cycles[1..] {
        println!("{name}: {:.2}× faster per touch than the thesis cycle (median s/touch)", thesis / s);
    }
}
