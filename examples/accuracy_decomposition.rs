//! Where the remaining 3-D error of the default simulated run lives: for each
//! stored ten-seed log (`tests/data/run-sim-seeds`, world seeds 1–10 of
//! `probecal run --sim`), the true parameter error `δρ = ρ̂ − ρ_true` (the
//! truth is the scenario's, Table 5.6) and the posterior covariance `P` are
//! decomposed in the eigenbasis of the prior-whitened data precision
//! `Σ_p Hᵀ H Σ_p / σ̂²` (eigenvalue λ: how many times the data's precision
//! along that direction exceeds the prior's). For each direction the table
//! gives its contribution to the near-plate rigid-aligned mean square tip
//! error, true (`(vᵀ Σ_p⁻¹ δρ)² c²`) and predicted (`vᵀ Σ_p⁻¹ P Σ_p⁻¹ v c²`),
//! with `c` the RMS over the volume of the rigid-aligned tip motion of a unit
//! whitened error along it (thesis Eq. 5.1's position columns).
//!
//!   cargo run --release --example accuracy_decomposition [-- SEED...] [--evidence]
//!
//! `--evidence` identifies with the prior widths estimated from the data
//! (type-II maximum likelihood per parameter group).

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use probecal::agent::plan::Plan;
use probecal::identify::planes::split_holdout;
use probecal::identify::predict::aligned_tip_jacobian;
use probecal::identify::{PlaneModel, PlaneOptions, PlaneProblem, SolveOptions, identify_touches};
use probecal::kinematics::presets::puma560_probe;
use probecal::kinematics::ParamSet;
use probecal::sim::ScenarioWorld;
use probecal::study::volumetric::volumes;
use probecal::touch::log::read_log;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let evidence = args.iter().any(|a| a == "--evidence");
    let seeds: Vec<u64> = args.iter().filter_map(|a| a.parse().ok()).collect();
    let seeds = if seeds.is_empty() { (1..=10).collect() } else { seeds };
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let scenario = root.join("mocks/scenarios/realistic.toml");
    let world = ScenarioWorld::load(&scenario).unwrap();
    let nominal = puma560_probe();
    let set = ParamSet::probe_position();
    let mut opts = SolveOptions::default();
    if evidence {
        opts.prior_widths = probecal::identify::PriorWidths::Evidence;
    }
    for seed in seeds {
        let log = read_log::<Plan>(&root.join(format!("tests/data/run-sim-seeds/seed-{seed}.jsonl"))).unwrap();
        let plan = log.header.plan.clone().unwrap();
        let (cal, _) = split_holdout(&log.touch_set(), plan.holdout_fraction);
        let planes = PlaneOptions { model: PlaneModel::Fit, ball_radius_mm: log.header.ball_radius_mm };
        let report = identify_touches(&nominal, &set, &cal, &planes, &opts).unwrap();
        let identified = nominal.perturbed(&report.errors).unwrap();
        let (_, true_errors) = world.true_robot(&nominal, seed, &scenario).unwrap();
        let n = set.len();
        let truth = DVector::from_iterator(n, set.iter().map(|id| true_errors.iter().find(|(t, _)| *t == id).map_or(0.0, |(_, v)| v)));
        let est = DVector::from_row_slice(&report.errors.values);
        let err = &est - &truth;
        let p = report.covariance.clone().unwrap();
        let sigma = report.noise_sigma_mm.unwrap();
        let prior = report.prior.unwrap();
        let widths: Vec<f64> = match &report.prior_sigmas {
            Some(w) => w.clone(),
            None => set.iter().map(|id| prior.sigma(id)).collect(),
        };
        let ls = DVector::from_vec(widths.clone());
        let problem = PlaneProblem::new(&cal, &nominal, &set, &planes).unwrap();
        let sys = problem.linearise(&identified);
        let mut hw = sys.h.clone();
        for (j, mut col) in hw.column_iter_mut().enumerate() {
            col *= ls[j] / sigma;
        }
        let eig = SymmetricEigen::new(hw.transpose() * &hw);
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
        let near = volumes(&log, &identified, log.header.seed.unwrap_or(0)).into_iter().find(|v| v.name == "plates").unwrap();
        let pg = aligned_tip_jacobian(&identified, &set, &near.configurations).unwrap();
        let big = near.configurations.len() as f64;
        let u_err = err.component_div(&ls);
        let u_true = truth.component_div(&ls);
        let mut pw = p.clone();
        for i in 0..n {
            for j in 0..n {
                pw[(i, j)] /= ls[i] * ls[j];
            }
        }
        let lin_true = ((&pg * &err).norm_squared() / big).sqrt();
        let lin_pred = ((&pg * DMatrix::from_diagonal(&ls)) * &pw * (&pg * DMatrix::from_diagonal(&ls)).transpose()).trace() / big;
        println!("seed {seed}: σ̂ {sigma:.4} mm; linearised near-plate RMS true {lin_true:.3}, predicted {:.3} mm", lin_pred.sqrt());
        if let Some(w) = &report.prior_sigmas {
            let groups: Vec<String> = set.iter().zip(w).map(|(id, s)| format!("{id} {s:.3e}")).collect();
            println!("  prior widths: {}", groups.join(", "));
        }
        println!("  {:>3} {:>10} {:>9} {:>9} {:>9} {:>10} {:>10}  leading parameters", "k", "λ", "c mm", "u_true", "u_err", "true mm²", "pred mm²");
        for (rank, &k) in order.iter().enumerate() {
            let v = eig.eigenvectors.column(k).into_owned();
            let c = ((&pg * v.component_mul(&ls)).norm_squared() / big).sqrt();
            let t = v.dot(&u_err);
            let pv = v.dot(&(&pw * &v));
            let mut lead: Vec<(usize, f64)> = v.iter().copied().enumerate().collect();
            lead.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
            let names: Vec<String> = lead.iter().take(3).map(|(i, x)| format!("{:+.2}{}", x, set.ids()[*i])).collect();
            println!("  {rank:>3} {:>10.3e} {c:>9.4} {:>9.3} {t:>9.3} {:>10.5} {:>10.5}  {}", eig.eigenvalues[k], v.dot(&u_true), c * c * t * t, c * c * pv, names.join(" "));
        }
    }
}
