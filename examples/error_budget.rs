//! The error budget of a set of simulated runs: what carries the true 3-D error
//! left after calibration, near the plates and over the touches' box.
//!
//! For each log (written by `probecal run --sim`, so its header names the
//! scenario and seed that give the true robot), the touches are identified as
//! `probecal identify` does by default (plane-fit model, MAP under the 1 mm /
//! 0.01 rad prior with evidence widths, the plan's hold-out). The true error
//! `δρ = ρ̂ − ρ_true` is carried to the tips of each volume after the best rigid
//! alignment, `e = Π G δρ` (identify::predict; thesis Eq. 5.1's position
//! columns), and `e` is split into orthogonal, additive parts:
//!
//! * **scale**: along `r = p_k − c` stacked (a uniform scale about the tips'
//!   centroid is orthogonal to the rigid motions), the one motion plane touches
//!   without a length reference cannot see (a scaled arm maps planes to planes);
//! * **principal directions of the posterior**: the left singular vectors of
//!   `Π G L` (`P = L Lᵀ`), largest first: each is one parameter combination's
//!   tip pattern; its true share `(u_kᵀ e)²` beside its predicted one `s_k²`;
//! * **d3 alone**: the part of `e` along d3's own aligned column (not additive
//!   with the others; says whether d3, which the one-arm designs barely see, is the culprit).
//!
//! Shares are of the linearised mean square; the nonlinear rigid and similarity
//! RMS (study::volumetric) are printed beside it.
//!
//!   cargo run --release --example error_budget -- LOG...
//!
//! e.g. `tests/data/run-sim-designed/seed-{1..10}.jsonl`.

use nalgebra::{DMatrix, DVector, SymmetricEigen};
use probecal::agent::plan::Plan;
use probecal::identify::planes::split_holdout;
use probecal::identify::predict::aligned_tip_jacobian;
use probecal::identify::{PlaneModel, PlaneOptions, Prior, PriorWidths, SolveOptions, identify_touches};
use probecal::kinematics::ParamSet;
use probecal::kinematics::presets::puma560_probe;
use probecal::study::volumetric::{Truth, volumes, volumetric};
use probecal::touch::log::read_log;

/// `L` with `P = L Lᵀ` (eigen-decomposition; negative rounding dropped).
fn factor(p: &DMatrix<f64>) -> DMatrix<f64> {
    let n = p.nrows();
    let sym = (p + p.transpose()) * 0.5;
    let eig = SymmetricEigen::new(sym);
    let mut l = DMatrix::zeros(n, n);
    for k in 0..n {
        let s = eig.eigenvalues[k].max(0.0).sqrt();
        for i in 0..n {
            l[(i, k)] = eig.eigenvectors[(i, k)] * s;
        }
    }
    l
}

fn main() {
    let logs: Vec<String> = std::env::args().skip(1).collect();
    if logs.is_empty() {
        eprintln!("usage: error_budget LOG...");
        std::process::exit(2);
    }
    let nominal = puma560_probe();
    let set = ParamSet::probe_position();
    let n = set.len();
    let d3 = set.iter().position(|id| id.to_string() == "d3").expect("d3 in the 23");
    println!(
        "{:<34} {:>6} {:>7} {:>7} {:>7} {:>6} {:>6} {:>6} {:>6} {:>6} {:>6}  leading combination (prior-width units)",
        "log / volume", "pred", "rigid", "simil", "lin", "scale", "d3", "dir1", "dir2", "dir3", "rest"
    );
    for path in logs {
        let log = read_log::<Plan>(std::path::Path::new(&path)).unwrap_or_else(|e| panic!("{path}: {e}"));
        let plan = log.header.plan.clone().expect("a run's log records its plan");
        // The scenario as the header names it, or (a log recorded in another
        // checkout) the one of that name under mocks/scenarios.
        let mut log = log;
        if let probecal::touch::log::Source::Simulation { scenario, .. } = &mut log.header.source {
            if !scenario.exists() {
                *scenario = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("mocks/scenarios").join(scenario.file_name().unwrap());
            }
        }
        let truth = Truth::of_log(&log, &nominal).expect("scenario readable").expect("a simulated run's log");
        let (cal, _) = split_holdout(&log.touch_set(), plan.holdout_fraction);
        let planes = PlaneOptions { model: PlaneModel::Fit, ball_radius_mm: log.header.ball_radius_mm };
        let opts = SolveOptions {
            reject_undetermined: true,
            prior: Some(Prior { length_mm: 1.0, angle_rad: 0.01 }),
            prior_widths: PriorWidths::Evidence,
            ..SolveOptions::default()
        };
        let report = identify_touches(&nominal, &set, &cal, &planes, &opts).expect("identifies");
        let identified = nominal.perturbed(&report.errors).expect("same set");
        // The true errors as the identified set orders them: the difference of
        // the true robot's parameters from nominal, read through the same set.
        let true_errors = {
            let (_, e) = probecal::sim::ScenarioWorld::load(&truth.scenario).unwrap().true_robot(&nominal, truth.seed, &truth.scenario).unwrap();
            e
        };
        let rho_true = DVector::from_iterator(n, set.iter().map(|id| true_errors.iter().find(|(t, _)| *t == id).map_or(0.0, |(_, v)| v)));
        let delta = DVector::from_row_slice(&report.errors.values) - &rho_true;
        let p = report.covariance.clone().expect("a covariance");
        let l = factor(&p);
        let widths: Vec<f64> = match &report.prior_sigmas {
            Some(w) => w.clone(),
            None => set.iter().map(|id| Prior { length_mm: 1.0, angle_rad: 0.01 }.sigma(id)).collect(),
        };
        let name = std::path::Path::new(&path).file_name().unwrap().to_string_lossy().to_string();
        for v in volumes(&log, &truth.robot, log.header.seed.unwrap_or(0)) {
            let big = v.configurations.len() as f64;
            let pg = aligned_tip_jacobian(&identified, &set, &v.configurations).unwrap();
            let e = &pg * &delta;
            let total = e.norm_squared();
            // Scale about the centroid, in tip space.
            let tips: Vec<_> = v.configurations.iter().map(|q| identified.fk(q).translation.vector).collect();
            let c = tips.iter().sum::<nalgebra::Vector3<f64>>() / big;
            let r = DVector::from_iterator(3 * tips.len(), tips.iter().flat_map(|t| { let d = t - c; [d.x, d.y, d.z] }));
            let r = &r / r.norm();
            let scale = r.dot(&e).powi(2) / total;
            let gd3 = pg.column(d3).into_owned();
            let d3_share = gd3.dot(&e).powi(2) / gd3.norm_squared() / total;
            let svd = (&pg * &l).svd(true, true);
            let u = svd.u.as_ref().unwrap();
            let vt = svd.v_t.as_ref().unwrap();
            let mut order: Vec<usize> = (0..svd.singular_values.len()).collect();
            order.sort_by(|&a, &b| svd.singular_values[b].total_cmp(&svd.singular_values[a]));
            let shares: Vec<f64> = order.iter().take(3).map(|&k| u.column(k).dot(&e).powi(2) / total).collect();
            let rest = 1.0 - shares.iter().sum::<f64>();
            let pred = (svd.singular_values.iter().map(|s| s * s).sum::<f64>() / big).sqrt();
            let nl = volumetric(&identified, &truth.robot, &v.configurations);
            // The combination of the first direction: L v, in units of each
            // parameter's prior width.
            let k0 = order[0];
            let comb = &l * vt.row(k0).transpose();
            let mut lead: Vec<(usize, f64)> = (0..n).map(|i| (i, comb[i] / widths[i])).collect();
            let norm = lead.iter().map(|(_, x)| x * x).sum::<f64>().sqrt();
            lead.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
            let names: Vec<String> = lead.iter().take(4).map(|(i, x)| format!("{:+.2}{}", x / norm, set.ids()[*i])).collect();
            println!(
                "{:<34} {:>6.3} {:>7.3} {:>7.3} {:>7.3} {:>5.0}% {:>5.0}% {:>5.0}% {:>5.0}% {:>5.0}% {:>5.0}%  {}  (dir1 pred {:.3} mm, true {:.3})",
                format!("{name} {}", v.name),
                pred,
                nl.rigid.rms,
                nl.similarity.rms,
                (total / big).sqrt(),
                100.0 * scale,
                100.0 * d3_share,
                100.0 * shares[0],
                100.0 * shares[1],
                100.0 * shares[2],
                100.0 * rest,
                names.join(" "),
                svd.singular_values[k0] / big.sqrt(),
                (u.column(k0).dot(&e).powi(2) / big).sqrt(),
            );
        }
    }
}
