//! One full identification per solver: 180 touches (60 on each plane of §5.5.1),
//! the 23 parameters of §5.5, iterated to convergence (Table 5.4's protocol).

use probecal::study::planes::{self as study, StudyConfig};
use probecal::identify::{PlaneModel, PlaneOptions, PlaneProblem, SolveOptions, Solver, solve};

fn main() {
    // `PROBECAL_PROFILE=rnn|svd|lm` runs one solve of the aligned difference model
    // instead of the benchmarks, for a profiler (callgrind counts instructions,
    // repeatable on a shared machine):
    //   PROBECAL_PROFILE=rnn PROBECAL_PROFILE_REPEAT=1000 perf record target/release/deps/identify-…
    //   PROBECAL_PROFILE=rnn valgrind --tool=callgrind \
    //     --toggle-collect='probecal::identify::solve::solve' target/release/deps/identify-…
    if let Ok(solver) = std::env::var("PROBECAL_PROFILE") {
        let solver: Solver = solver.parse().expect("PROBECAL_PROFILE names a solver");
        // `PROBECAL_PROFILE_REPEAT=N` solves N times (for a sampling profiler:
        // `perf record`).
        let repeat: usize = std::env::var("PROBECAL_PROFILE_REPEAT").ok().map_or(1, |v| v.parse().expect("PROBECAL_PROFILE_REPEAT is a count"));
        let (data, p) = problem(PlaneModel::Difference);
        // `PROBECAL_PROFILE_TRUST=prior`: the trust region from the prior's reach.
        let opts = SolveOptions { trust_region_from_prior: std::env::var("PROBECAL_PROFILE_TRUST").is_ok_and(|v| v == "prior"), ..SolveOptions::default().with_solver(solver) };
        let start = std::time::Instant::now();
        let mut r = solve(&p, &data.nominal, &opts).expect("solve");
        for _ in 1..repeat {
            r = solve(divan::black_box(&p), &data.nominal, &opts).expect("solve");
        }
        let each = start.elapsed().as_secs_f64() / repeat as f64;
        println!("{solver}: {:?} after {} iterations, {} evaluations; {:.3} ms a solve over {repeat}", r.termination, r.iterations, r.evaluations, each * 1e3);
        for (k, h) in r.history.iter().enumerate() {
            println!("  iteration {}: residual RMS {:.6e} mm, step {:.3e} mm, {:.3e} rad", k + 1, h.residual_rms, h.max_length_step_mm, h.max_angle_step_rad);
        }
        return;
    }
    divan::main();
}

/// The 180 touches: drawn as `probecal simulate --per-plane 61 --calibration 60`
/// draws them, or, with `PROBECAL_BENCH_LOG=FILE`, the first 60 touches of each
/// plane of that touch log (what `scripts/bench-scipy.sh`, through
/// `scripts/bench/scipy_lm.py`, times scipy on).
fn problem(model: PlaneModel) -> (study::StudyData, PlaneProblem) {
    let cfg = StudyConfig { per_plane: 61, calibration_per_plane: 60, volume_points: 1, ..StudyConfig::table_5_4(1) };
    let mut data = study::generate(&cfg).expect("study data");
    if let Some(path) = std::env::var_os("PROBECAL_BENCH_LOG") {
        let log = probecal::touch::log::read_log::<probecal::agent::Plan>(&path).expect("PROBECAL_BENCH_LOG names a touch log");
        let all = log.touch_set();
        let mut cal = all.with_touches(Vec::new());
        for spec in &all.planes {
            cal.touches.extend(all.on_plane(&spec.name).take(cfg.calibration_per_plane).cloned());
        }
        data.calibration = cal;
    }
    assert_eq!(data.calibration.touches.len(), 180);
    let p = PlaneProblem::new(&data.calibration, &data.nominal, &data.set, &PlaneOptions { model, ..PlaneOptions::default() }).expect("problem");
    (data, p)
}

#[divan::bench(args = [Solver::Rnn, Solver::Svd, Solver::Lm])]
fn aligned_difference_model(bencher: divan::Bencher, solver: Solver) {
    let (data, p) = problem(PlaneModel::Difference);
    let opts = SolveOptions::default().with_solver(solver);
    bencher.bench(|| {
        let r = solve(divan::black_box(&p), &data.nominal, &opts).expect("solve");
        assert!(r.was_successful());
        r
    });
}

/// The aligned difference model with the trust region started from the prior's reach and sized by
/// the gain ratio (`SolveOptions::trust_region_from_prior`); named apart from
/// `aligned_difference_model`, which scripts/bench-scipy.sh selects by substring.
#[divan::bench(args = [Solver::Rnn, Solver::Svd])]
fn prior_trust_region_difference_model(bencher: divan::Bencher, solver: Solver) {
    let (data, p) = problem(PlaneModel::Difference);
    let opts = SolveOptions { trust_region_from_prior: true, ..SolveOptions::default().with_solver(solver) };
    bencher.bench(|| {
        let r = solve(divan::black_box(&p), &data.nominal, &opts).expect("solve");
        assert!(r.was_successful());
        r
    });
}

#[divan::bench(args = [Solver::Rnn, Solver::Svd, Solver::Lm])]
fn per_touch_fit_model(bencher: divan::Bencher, solver: Solver) {
    let (data, p) = problem(PlaneModel::Fit);
    let opts = SolveOptions::default().with_solver(solver);
    bencher.bench(|| {
        let r = solve(divan::black_box(&p), &data.nominal, &opts).expect("solve");
        assert!(r.was_successful());
        r
    });
}

/// The parts of one outer iteration, to see where the time goes.
mod parts {
    use super::*;
    use probecal::identify::{gauge, rnn};

    #[divan::bench]
    fn linearise_180_touches(bencher: divan::Bencher) {
        let (data, p) = problem(PlaneModel::Difference);
        bencher.bench(|| p.linearise(divan::black_box(&data.nominal)));
    }

    #[divan::bench]
    fn unseen_motions(bencher: divan::Bencher) {
        let (data, p) = problem(PlaneModel::Difference);
        let sys = p.linearise(&data.nominal);
        bencher.bench(|| gauge::unseen_motions(&data.set, divan::black_box(&sys)));
    }

    #[divan::bench]
    fn hopfield_network(bencher: divan::Bencher) {
        let (data, p) = problem(PlaneModel::Difference);
        let sys = p.linearise(&data.nominal);
        let mut h = sys.h.clone();
        for mut c in h.column_iter_mut() {
            let n = c.norm().max(1e-12);
            c /= n;
        }
        bencher.bench(|| rnn::run(divan::black_box(&h), &sys.dx, &rnn::RnnOptions::default()));
    }

    #[divan::bench]
    fn fk_and_special_jacobian(bencher: divan::Bencher) {
        let (data, p) = problem(PlaneModel::Difference);
        let q = p.all_joints()[0];
        bencher.bench(|| {
            let r = &data.nominal;
            (r.fk(divan::black_box(&q)), r.special_jacobian(&q, &data.set))
        });
    }
}

/// One outer iteration with the report around it: the fixed cost of a solve.
#[divan::bench]
fn rnn_single_iteration(bencher: divan::Bencher) {
    let (data, p) = problem(PlaneModel::Difference);
    let opts = SolveOptions::default().with_max_iterations(1);
    bencher.bench(|| solve(divan::black_box(&p), &data.nominal, &opts).expect("solve"));
}
