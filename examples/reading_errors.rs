//! How far each recorded touch is from its face on the TRUE robot: the error
//! a reading brings into the plane constraint (thesis Eq. 5.3 holds the ball
//! centre at the ball's radius from the face, for the recorded joints).
//!
//! For each log written by `probecal run --sim` (its header names the
//! scenario and the world seed), the simulated world is rebuilt and every
//! touch's joint readings are put through the true robot: the ball centre's
//! gap from its true face, less the ball's radius, is the reading's error
//! along the face's normal (positive: the reading puts the ball off the
//! face). A face's constant part is its offset, which the plane fit absorbs;
//! what calibrates worse is the scatter about it. The scatter is also given
//! in units of the arm's repeatability seen along the normal,
//! `σ_q · |nᵀ J_p(q)|` (the servo deviation of one stop, `sim::world`), so a
//! strategy whose readings carry one stop's deviation reads about 1 there.
//!
//!   cargo run --release --example reading_errors -- LOG...            (per face)
//!   READING_ERRORS_TOUCHES=1 cargo run --release --example reading_errors -- LOG
//!                                                       (and every touch)

use probecal::agent::plan::Plan;
use probecal::kinematics::presets::puma560_probe;
use probecal::sim::{ScenarioWorld, World};
use probecal::touch::log::{Source, read_log};
use std::collections::BTreeMap;

fn main() {
    let logs: Vec<String> = std::env::args().skip(1).collect();
    if logs.is_empty() {
        eprintln!("usage: reading_errors LOG...");
        std::process::exit(2);
    }
    let every = std::env::var_os("READING_ERRORS_TOUCHES").is_some();
    println!("{:<28} {:<14} {:>4} {:>8} {:>7} {:>7} {:>7} {:>6}  worst touches (index: mm off the mean)", "log", "face", "n", "mean", "σ", "max|d|", "σ/σ_s", ">3σ_s");
    for path in logs {
        let mut log = read_log::<Plan>(std::path::Path::new(&path)).unwrap_or_else(|e| panic!("{path}: {e}"));
        let Source::Simulation { scenario, scenario_seed, .. } = &mut log.header.source else { panic!("{path}: not a simulated run's log") };
        // A log recorded in another checkout: the scenario of that name here.
        if !scenario.exists() {
            *scenario = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("mocks/scenarios").join(scenario.file_name().unwrap());
        }
        let s = ScenarioWorld::load(&*scenario).unwrap_or_else(|e| panic!("{}: {e}", scenario.display()));
        let seed = scenario_seed.unwrap_or(s.seed);
        let world = World::with_nominal(puma560_probe(), &s.world, seed, [0.0; 6]).expect("the scenario's world");
        let radius = world.probe.ball_radius_mm;
        let sigma_q = world.repeatability.joint_sigma_deg.to_radians();
        let name = std::path::Path::new(&path).file_name().unwrap().to_string_lossy().to_string();
        let name = format!("{}/{name}", std::path::Path::new(&path).parent().and_then(|p| p.file_name()).map(|p| p.to_string_lossy().to_string()).unwrap_or_default());
        // Per face: (index, error, the repeatability along the normal).
        let mut faces: BTreeMap<String, Vec<(u64, f64, f64)>> = BTreeMap::new();
        for t in &log.touches {
            let Some(k) = world.plane_index(&t.plane) else { continue };
            let plane = &world.planes[k];
            let q = t.joints_deg.map(f64::to_radians);
            let centre = world.truth.fk(&q).translation.vector;
            let error = plane.distance(&centre) - radius;
            let j = world.truth.jacobian(&q);
            let n = plane.normal.into_inner();
            let row: Vec<f64> = (0..6).map(|c| n.x * j[(0, c)] + n.y * j[(1, c)] + n.z * j[(2, c)]).collect();
            let servo = sigma_q * row.iter().map(|x| x * x).sum::<f64>().sqrt();
            faces.entry(t.plane.clone()).or_default().push((t.index, error, servo));
        }
        for (face, e) in &faces {
            let n = e.len() as f64;
            let mean = e.iter().map(|x| x.1).sum::<f64>() / n;
            let sd = (e.iter().map(|x| (x.1 - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
            let z: Vec<f64> = e.iter().map(|x| (x.1 - mean) / x.2.max(1e-12)).collect();
            let zrms = (z.iter().map(|x| x * x).sum::<f64>() / n).sqrt();
            let far = z.iter().filter(|x| x.abs() > 3.0).count();
            let maxd = e.iter().map(|x| (x.1 - mean).abs()).fold(0.0, f64::max);
            let mut worst: Vec<&(u64, f64, f64)> = e.iter().collect();
            worst.sort_by(|a, b| (b.1 - mean).abs().total_cmp(&(a.1 - mean).abs()));
            let w: Vec<String> = worst.iter().take(3).map(|x| format!("{}: {:+.3}", x.0, x.1 - mean)).collect();
            println!("{:<28} {:<14} {:>4} {:>+8.4} {:>7.4} {:>7.4} {:>7.2} {:>6}  {}", name, face, e.len(), mean, sd, maxd, zrms, far, w.join(", "));
            if every {
                for (i, x) in e.iter().enumerate() {
                    println!("    {:>4} {:>+8.4} σ_s {:.4} z {:+.2}", x.0, x.1 - mean, x.2, z[i]);
                }
            }
        }
    }
}
