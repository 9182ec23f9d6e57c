//! The identifier against the thesis's simulation protocols (§5.5.1) and the
//! required bounds; every analytic `H` against central finite differences.

use nalgebra::DVector;
use probecal::study::planes::{self as study, StudyConfig};
use probecal::study::volumetric;
use probecal::identify::{
    ErrorModel, FullPoseProblem, IdentifyError, Motion, PlaneModel, PlaneOptions, PlaneProblem, SolveOptions, Solver, identify_touches, solve,
};
use probecal::kinematics::presets::{puma560_modified_with_base, puma560_probe, puma560_standard};
use probecal::kinematics::{ParamSet, ParamVector, Robot};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn small(seed: u64) -> StudyConfig {
    StudyConfig { per_plane: 12, calibration_per_plane: 8, volume_points: 20, ..StudyConfig::table_5_4(seed) }
}

/// Central differences of ΔX against H at a perturbed model. Steps 1e-4 mm and
/// 1e-6 rad (as the kinematics tests): truncation and rounding both far below
/// the 1e-6 relative bound. Columns the constraints cannot see are zero up to
/// rounding, amplified in the plane fit by the eigenvalue gaps of its scatter
/// matrix; they get an absolute floor of 1e-8 of the largest column.
fn check_h(problem: &dyn ErrorModel, at: &Robot) {
    let set = problem.parameters().clone();
    let sys = problem.linearise(at);
    let largest = (0..set.len()).map(|k| sys.h.column(k).norm()).fold(0.0, f64::max);
    for (k, id) in set.iter().enumerate() {
        let h = if id.is_length() { 1e-4 } else { 1e-6 };
        let mut v = vec![0.0; set.len()];
        v[k] = h;
        let plus = problem.linearise(&at.perturbed(&ParamVector::new(set.clone(), v.clone())).unwrap()).dx;
        v[k] = -h;
        let minus = problem.linearise(&at.perturbed(&ParamVector::new(set.clone(), v)).unwrap()).dx;
        let fd: DVector<f64> = (plus - minus) / (2.0 * h);
        let an = sys.h.column(k);
        let err = (&fd - an).norm();
        let scale = fd.norm().max(an.norm());
        assert!(err <= 1e-6 * scale + 1e-8 * largest, "{} column {id}: |fd − H| = {err:e}, |H| = {scale:e}", problem.name());
    }
}

#[test]
fn every_plane_model_jacobian_matches_finite_differences() {
    let cfg = StudyConfig { length_reference_mm: Some(100.0), ..small(3) };
    let data = study::generate(&cfg).unwrap();
    // Linearise away from both the nominal and the actual model.
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let at = data.nominal.perturbed(&ParamVector::uniform(data.set.clone(), 1.0, 0.01, &mut rng)).unwrap();
    for model in PlaneModel::ALL {
        let opts = PlaneOptions { model, ball_radius_mm: 3.0 };
        let p = PlaneProblem::new(&data.calibration, &data.nominal, &data.set, &opts).unwrap();
        check_h(&p, &at);
    }
    let _ = rng.random::<u8>();
}

#[test]
fn full_pose_jacobian_matches_finite_differences_and_recovers_table_4_5_errors() {
    let nominal = puma560_modified_with_base();
    let set = ParamSet::full_pose_with_base();
    let mut rng = ChaCha8Rng::seed_from_u64(45);
    let induced = ParamVector::uniform(set.clone(), 1.0, 0.005, &mut rng);
    let actual = nominal.perturbed(&induced).unwrap();
    let meas = (0..30)
        .map(|_| {
            let q: [f64; 6] = std::array::from_fn(|_| rng.random_range(-1.5..1.5));
            (q, actual.fk(&q))
        })
        .collect();
    let p = FullPoseProblem::new(set.clone(), meas, FullPoseProblem::TABLE_4_7_WEIGHTS);
    // Eq. 4.10's J is the derivative of the pose error where that error vanishes
    // (away from it the rotation vector's log map adds second-order terms).
    check_h(&p, &actual);
    for solver in Solver::ALL {
        let r = solve(&p, &nominal, &SolveOptions::default().with_solver(solver)).unwrap();
        // Full poses see every motion of the base: nothing left at nominal.
        assert!(r.unseen_motions.is_empty(), "{:?}", r.unseen_motions);
        let worst = r.errors.values.iter().zip(&induced.values).map(|(a, b)| (a - b).abs()).fold(0.0, f64::max);
        // Noise-free data and a full-rank model: the errors come back to rounding
        // of the nonlinear iteration (1e-6 of a millimetre or of a radian).
        assert!(worst < 1e-6, "{solver:?}: worst error {worst:e}");
    }
}

/// Table 4.1's standard D-H model is singular for full-pose identification
/// (joints 2 and 3 are parallel; the thesis quotes a condition number of
/// 3.2e17): the SVD path reports the undetermined combination, and the RNN's α
/// keeps its answer bounded.
#[test]
fn standard_dh_singularity_is_reported_and_rnn_stays_bounded() {
    let nominal = puma560_standard();
    let set = ParamSet::full_pose_standard();
    let mut rng = ChaCha8Rng::seed_from_u64(41);
    let actual = nominal.perturbed(&ParamVector::uniform(set.clone(), 0.5, 0.005, &mut rng)).unwrap();
    let meas: Vec<_> = (0..30)
        .map(|_| {
            let q: [f64; 6] = std::array::from_fn(|_| rng.random_range(-1.5..1.5));
            (q, actual.fk(&q))
        })
        .collect();
    let p = FullPoseProblem::new(set.clone(), meas, FullPoseProblem::TABLE_4_7_WEIGHTS);
    let svd = solve(&p, &nominal, &SolveOptions::default().with_solver(Solver::Svd)).unwrap();
    assert!(!svd.undetermined.is_empty(), "the SVD path must report the singularity");
    let names: Vec<String> = svd.undetermined[0].combination.iter().map(|(id, _)| id.to_string()).collect();
    assert!(names.contains(&"d2".to_string()) && names.contains(&"d3".to_string()), "{names:?}");
    let at_nominal = probecal::kinematics::Identifiability::analyse(&p.linearise(&nominal).h, &set, 1e-8);
    assert!(at_nominal.condition_number > 1e12, "{}", at_nominal.condition_number);
    // Without a prior the solver refuses; under one the prior holds the
    // singular combination and nothing is refused.
    let opts = SolveOptions { reject_undetermined: true, prior: None, ..SolveOptions::default() };
    assert!(matches!(solve(&p, &nominal, &opts), Err(IdentifyError::Undetermined { .. })));
    let rnn = solve(&p, &nominal, &SolveOptions::default().with_solver(Solver::Rnn)).unwrap();
    let max = rnn.errors.values.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    // Bounded: no parameter error beyond the induced range (0.5 mm) by more than
    // the part of d2/d3 the data cannot split.
    assert!(max.is_finite() && max < 5.0, "{max}");
}

fn names(motions: &[probecal::identify::UnseenMotion]) -> Vec<Motion> {
    motions.iter().map(|m| m.motion).collect()
}

/// Table 5.4 protocol, noise-free, aligned model.
#[test]
fn aligned_model_table_5_4_noise_free() {
    let r = study::run(&StudyConfig::table_5_4(11)).unwrap();
    assert!(r.report.was_successful(), "{:?}", r.report.termination);
    let unseen = names(&r.report.unseen_motions);
    assert!(unseen.contains(&Motion::ShiftZ) && unseen.contains(&Motion::Scale) && unseen.len() == 2, "{unseen:?}");
    // The required bound: 0.01 mm once each plane's parallel offset is removed
    // (the thesis reached 0.12 mm, Table 5.5).
    for row in &r.test {
        assert!(row.after.max_offset_removed < 0.01, "{}: {:?}", row.plane, row.after);
        assert!(row.before.max_offset_removed > 1.0, "errors this size must show before: {:?}", row.before);
    }
    assert!(r.volumetric_after.similarity.max < 0.01, "{:?}", r.volumetric_after);
    assert!(r.volumetric_before.similarity.max > 1.0, "{:?}", r.volumetric_before);
}

/// With a gauge block the scale is determined: rigid alignment suffices.
#[test]
fn length_reference_determines_the_scale() {
    let cfg = StudyConfig { length_reference_mm: Some(100.0), ..StudyConfig::table_5_4(12) };
    let r = study::run(&cfg).unwrap();
    let unseen = names(&r.report.unseen_motions);
    assert_eq!(unseen, vec![Motion::ShiftZ]);
    assert!(r.volumetric_after.rigid.max < 0.01, "{:?}", r.volumetric_after);
}

/// Table 5.2 protocol, noise-free, general model: rotation about z0 unseen too.
#[test]
fn general_model_table_5_2_noise_free() {
    let r = study::run(&StudyConfig::table_5_2(13)).unwrap();
    let unseen = names(&r.report.unseen_motions);
    assert!(unseen.contains(&Motion::RotationZ) && unseen.contains(&Motion::ShiftZ) && unseen.contains(&Motion::Scale), "{unseen:?}");
    for row in &r.test {
        assert!(row.after.max_from_fitted_plane < 0.02, "{}: {:?}", row.plane, row.after);
    }
    assert!(r.volumetric_after.similarity.max < 0.02, "{:?}", r.volumetric_after);
}

/// RNN, SVD and LM agree on what the data determine: their models predict the
/// same tips up to the unseen similarity.
#[test]
fn solvers_agree_on_what_the_data_determine() {
    let cfg = StudyConfig::table_5_4(14);
    let data = study::generate(&cfg).unwrap();
    let opts = PlaneOptions::default();
    let models: Vec<Robot> = Solver::ALL
        .iter()
        .map(|&s| {
            let r = identify_touches(&data.nominal, &data.set, &data.calibration, &opts, &SolveOptions::default().with_solver(s)).unwrap();
            assert!(r.was_successful(), "{s:?}: {:?}", r.termination);
            data.nominal.perturbed(&r.errors).unwrap()
        })
        .collect();
    // All three converge to the 1 nm step tolerance; 0.1 µm leaves room for
    // what that tolerance and the RNN's α bias on the weakest directions allow,
    // and is a hundredth of the 0.01 mm accuracy bound.
    for m in &models[1..] {
        let v = volumetric::volumetric(m, &models[0], &data.volume);
        assert!(v.similarity.max < 1e-4, "{v:?}");
    }
}

/// A plain solve without fixing the unseen motions must not return a collapsed
/// arm: it either stays near nominal size or is refused.
#[test]
fn no_solver_returns_a_collapsed_arm() {
    let data = study::generate(&StudyConfig::table_5_4(15)).unwrap();
    for solver in Solver::ALL {
        let opts = SolveOptions { fix_unseen_motions: false, ..SolveOptions::default().with_solver(solver) };
        match identify_touches(&data.nominal, &data.set, &data.calibration, &PlaneOptions::default(), &opts) {
            Ok(r) => {
                let m = data.nominal.perturbed(&r.errors).unwrap();
                let v = volumetric::volumetric(&m, &data.nominal, &data.volume);
                eprintln!("{solver:?} without fixing unseen motions: {:?}, scale − 1 = {:.3e}", r.termination, v.similarity_scale_minus_one);
                assert!(v.similarity_scale_minus_one.abs() < 2e-3, "{solver:?}: scale off by more than 0.2 %, the 0.15 % the regulariser alone leaves (thesis_regularisation_alone_avoids_the_collapse) plus a third: {v:?}");
            }
            Err(e @ IdentifyError::Diverged { .. }) => eprintln!("{solver:?} without fixing unseen motions: refused: {e}"),
            Err(e) => panic!("{solver:?}: {e}"),
        }
    }
}

#[test]
fn too_few_touches_say_how_many_more() {
    let cfg = StudyConfig { per_plane: 8, calibration_per_plane: 6, ..small(16) };
    let data = study::generate(&cfg).unwrap();
    let err = identify_touches(&data.nominal, &data.set, &data.calibration, &PlaneOptions::default(), &SolveOptions::default()).unwrap_err();
    // 3 planes × 5 differences = 15 equations for 23 − 2 determinable parameters.
    assert_eq!(err, IdentifyError::TooFewTouches { detail: err_detail(&err), more_needed: 6 });
    let mut ts = data.calibration.clone();
    ts.touches[0].plane = "nowhere".into();
    let err = identify_touches(&data.nominal, &data.set, &ts, &PlaneOptions::default(), &SolveOptions::default()).unwrap_err();
    assert!(err.to_string().contains("nowhere"), "{err}");
    let _ = puma560_probe();
}

fn err_detail(e: &IdentifyError) -> String {
    match e {
        IdentifyError::TooFewTouches { detail, .. } => detail.clone(),
        _ => String::new(),
    }
}


/// Mean over `seeds` of the test residual and of the noise floor for one model.
fn noisy_residuals(base: impl Fn(u64) -> StudyConfig, model: PlaneModel, seeds: std::ops::Range<u64>) -> (f64, f64) {
    let (mut fit, mut floor) = (0.0, 0.0);
    let n = seeds.end - seeds.start;
    for seed in seeds {
        let cfg = StudyConfig { model, probe_noise_mm: 0.001, joint_noise_deg: 0.005, ..base(seed) };
        let r = study::run(&cfg).unwrap();
        let (a, b) = r.test_residual();
        fit += a;
        floor += b;
    }
    (fit / n as f64, floor / n as f64)
}

/// The required noise bound: with 1 µm probe noise and 0.005° joint noise, over
/// 10 seeds, the mean test residual of the better plane formulation is within
/// 1.3× the residual the noise alone gives (the actual robot on the same data).
/// Both formulations are measured, for the aligned (Table 5.4) and the general
/// (Table 5.2) protocol.
#[test]
fn noisy_data_reach_the_noise_floor() {
    for (protocol, base, pair) in [
        ("Table 5.4", StudyConfig::table_5_4 as fn(u64) -> StudyConfig, [PlaneModel::Difference, PlaneModel::Fit]),
        ("Table 5.2", StudyConfig::table_5_2 as fn(u64) -> StudyConfig, [PlaneModel::General, PlaneModel::FitGeneral]),
    ] {
        let results: Vec<(PlaneModel, f64, f64)> = pair
            .iter()
            .map(|&m| {
                let (fit, floor) = noisy_residuals(base, m, 100..110);
                (m, fit, floor)
            })
            .collect();
        for (m, fit, floor) in &results {
            eprintln!("{protocol} {:>12}: test residual {:.5} mm, noise floor {:.5} mm, ratio {:.3}", m.name(), fit, floor, fit / floor);
        }
        let best = results.iter().map(|(_, f, n)| f / n).fold(f64::INFINITY, f64::min);
        assert!(best < 1.3, "{protocol}: best ratio {best}");
    }
}

mod cli {
    use std::process::Command;

    fn probecal(args: &[&str]) -> std::process::Output {
        Command::new(env!("CARGO_BIN_EXE_probecal")).args(args).output().expect("run probecal")
    }

    /// A log that records no plan is judged over its own touches'
    /// configurations, at most `VOLUME_CONFIGURATIONS` of them taken evenly
    /// in log order: a log of 1 203 touches (`simulate --per-plane 401`)
    /// gives every 3rd, 401 configurations, the first touch's among them.
    /// Predicting over all of a 46 000-touch log took most of its
    /// identification (1.2 s of the whole process against 0.76 s with the
    /// stride, perf: `RigidTipSpread::percentile_mm`).
    #[test]
    fn a_planless_log_is_judged_over_at_most_the_volume_size_of_its_touches() {
        use probecal::study::volumetric::{VOLUME_CONFIGURATIONS, volumes};
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("touches.jsonl");
        let out = probecal(&["simulate", "--seed", "5", "--per-plane", "401", "--calibration", "400", "--write-log", log.to_str().unwrap()]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let read = probecal::touch::log::read_log::<probecal::agent::Plan>(&log).unwrap();
        assert!(read.header.plan.is_none() && read.touches.len() > 2 * VOLUME_CONFIGURATIONS, "{} touches", read.touches.len());
        let vols = volumes(&read, &probecal::kinematics::presets::puma560_probe(), 1);
        let plates = vols.iter().find(|v| v.name == "plates").unwrap();
        let stride = read.touches.len().div_ceil(VOLUME_CONFIGURATIONS);
        assert_eq!(plates.configurations.len(), read.touches.len().div_ceil(stride), "{}", plates.description);
        assert!(plates.configurations.len() <= VOLUME_CONFIGURATIONS);
        assert_eq!(plates.configurations[0], read.touches[0].joints_rad());
        assert_eq!(plates.configurations[1], read.touches[stride].joints_rad());
        assert!(plates.description.contains(&format!("every {stride}th")), "{}", plates.description);
    }

    /// `simulate --write-log` then `identify LOG`: the log round-trips through the
    /// command line, and held-out touches end up near their planes.
    #[test]
    fn simulate_writes_a_log_that_identify_reads() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("touches.jsonl");
        let log_s = log.to_str().unwrap();
        let out = probecal(&["simulate", "--seed", "5", "--write-log", log_s]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(text.contains("uniform scale of the arm"), "{text}");
        let out = probecal(&["identify", log_s, "--json"]);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        assert_eq!(v["calibration_touches"], 120);
        assert_eq!(v["test_touches"], 60);
        for row in v["holdout"].as_array().unwrap() {
            // Noise-free data: held-out touches on the calibrated planes to well
            // below the 0.01 mm of the study's bound.
            let max = row["after"]["max"].as_f64().unwrap();
            assert!(max < 0.01, "{row}");
        }
        assert!(v["errors"]["a2"].is_number());
        for solver in ["svd", "lm"] {
            let out = probecal(&["identify", log_s, "--solver", solver, "--model", "difference"]);
            assert!(out.status.success(), "{solver}: {}", String::from_utf8_lossy(&out.stderr));
            assert!(String::from_utf8_lossy(&out.stdout).contains("Table 5.7"));
        }
    }

    #[test]
    fn bad_logs_are_reported_with_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let log = dir.path().join("touches.jsonl");
        let log_s = log.to_str().unwrap();
        assert!(probecal(&["simulate", "--seed", "6", "--write-log", log_s]).status.success());
        let text = std::fs::read_to_string(&log).unwrap();
        let mut lines: Vec<&str> = text.lines().collect();
        lines[5] = "{\"kind\":\"touch\",\"index\":oops}";
        std::fs::write(&log, lines.join("\n") + "\n").unwrap();
        let out = probecal(&["identify", log_s]);
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("line 6") && err.contains("touches.jsonl") && err.contains("--keep-partial"), "{err}");
        // With --keep-partial the 4 touches before it are too few, and the error
        // says how many more are needed.
        let out = probecal(&["identify", log_s, "--keep-partial"]);
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("more touches needed"), "{err}");
        let out = probecal(&["identify", dir.path().join("missing.jsonl").to_str().unwrap()]);
        assert_eq!(out.status.code(), Some(2));
    }
}

/// The sigmoid-neuron network of Eq. 4.7–4.8, integrated numerically, reaches
/// the linear network's answer when its saturation is well above the states
/// (scaled states here are of order 10³ at most).
#[test]
fn sigmoid_network_identifies_like_the_linear_one() {
    let data = study::generate(&StudyConfig::table_5_4(17)).unwrap();
    let linear = identify_touches(&data.nominal, &data.set, &data.calibration, &PlaneOptions::default(), &SolveOptions::default()).unwrap();
    let mut opts = SolveOptions { trace_samples: 20, ..SolveOptions::default() };
    opts.rnn.sigmoid_saturation = Some(1e5);
    let sigmoid = identify_touches(&data.nominal, &data.set, &data.calibration, &PlaneOptions::default(), &opts).unwrap();
    assert!(sigmoid.was_successful(), "{:?}", sigmoid.termination);
    let run = sigmoid.rnn.as_ref().unwrap();
    assert!(run.steps > 0 && run.final_energy < run.initial_energy, "{run:?}");
    let a = data.nominal.perturbed(&linear.errors).unwrap();
    let b = data.nominal.perturbed(&sigmoid.errors).unwrap();
    let v = volumetric::volumetric(&b, &a, &data.volume);
    assert!(v.similarity.max < 1e-4, "{v:?}");
}

/// Plane-data identifiability: at a model that fits the data (the
/// actual robot, where every residual vanishes), the singular values of the
/// plane model's H find the directions plane differences cannot see — two for
/// aligned planes (a shift along z0, a uniform scale), three for general ones
/// (also a rotation about z0) — and the unseen-motion analysis names them.
#[test]
fn singular_values_find_what_plane_data_cannot_see() {
    let data = study::generate(&StudyConfig::table_5_4(18)).unwrap();
    for (model, count) in [(PlaneModel::Difference, 2), (PlaneModel::Fit, 2), (PlaneModel::General, 3), (PlaneModel::FitGeneral, 3)] {
        let p = PlaneProblem::new(&data.calibration, &data.nominal, &data.set, &PlaneOptions { model, ..PlaneOptions::default() }).unwrap();
        let sys = p.linearise(&data.actual);
        let id = probecal::identify::solve::identifiability(&sys.h, &data.set, 1e-8);
        assert_eq!(id.rank, data.set.len() - count, "{model:?}: {:?}", id.singular_values);
        let shift = id.unseen.iter().any(|u| u.combination.len() == 1 && u.combination[0].0.to_string() == "d1");
        let motions = names(&probecal::identify::gauge::unseen_motions(&data.set, &sys));
        assert!(motions.contains(&Motion::ShiftZ) && motions.contains(&Motion::Scale), "{model:?}: {motions:?}");
        assert_eq!(motions.len(), count, "{model:?}: {motions:?}");
        assert!(shift || id.unseen.len() == count, "{model:?}");
    }
}

/// d2 beside d3 (parallel axes) cannot be told apart by any data: the error names
/// the combination and asks to fix one.
#[test]
fn undeterminable_parameters_are_named() {
    let data = study::generate(&StudyConfig::table_5_4(19)).unwrap();
    let set = data.set.with(&["d2".parse().unwrap()]);
    // The refusal is the plain solver's (without a prior).
    let opts = SolveOptions { reject_undetermined: true, prior: None, ..SolveOptions::default() };
    let err = identify_touches(&data.nominal, &set, &data.calibration, &PlaneOptions::default(), &opts).unwrap_err();
    let text = err.to_string();
    assert!(text.contains("d2") && text.contains("d3") && text.contains("fix"), "{text}");
}

/// Eq. 5.13's own remedy: without fixing the unseen motions, a regulariser α
/// (here 1e-3 of the largest eigenvalue) only slows the slide along the scale:
/// each outer iteration moves a little further, it never converges, and 20
/// iterations leave the arm 0.15 % smaller (seed 15) — not collapsed, but not
/// the answer either; fixing the unseen motions converges in four or five.
#[test]
fn thesis_regularisation_alone_avoids_the_collapse() {
    let data = study::generate(&StudyConfig::table_5_4(15)).unwrap();
    // The thesis's α alone: no prior.
    let mut opts = SolveOptions { fix_unseen_motions: false, prior: None, ..SolveOptions::default() };
    opts.rnn.alpha_relative = 1e-3;
    let r = identify_touches(&data.nominal, &data.set, &data.calibration, &PlaneOptions::default(), &opts).unwrap();
    let m = data.nominal.perturbed(&r.errors).unwrap();
    let v = volumetric::volumetric(&m, &data.actual, &data.volume);
    eprintln!("α = 1e-3 λmax, unseen motions not fixed: {:?} after {} iterations, volumetric after similarity {:?}, scale − 1 = {:.3e}", r.termination, r.iterations, v.similarity, v.similarity_scale_minus_one);
    assert!((v.similarity_scale_minus_one - 1.5e-3).abs() < 0.375e-3, "the arm 0.15 % smaller (s − 1 = +1.5e-3, ±25 %): {v:?}");
    assert!(!r.was_successful(), "the slide along the unseen scale does not stop: {:?}", r.history.last());
}

/// Planes declared of unknown orientation (`PlaneKind::General`, with only an
/// approximate normal) get the general treatment under the declared-kind
/// models: rotation about z0 unseen too, touches back on flat planes.
#[test]
fn declared_general_planes_use_the_general_models() {
    use probecal::touch::PlaneKind;
    let data = study::generate(&StudyConfig::table_5_2(20)).unwrap();
    let mut ts = data.calibration.clone();
    for p in &mut ts.planes {
        let PlaneKind::Aligned { axis } = p.kind else { unreachable!() };
        let mut n = [0.05, -0.03, 0.02];
        n[axis.index()] = 1.0;
        p.kind = PlaneKind::General { normal: n };
    }
    for model in [PlaneModel::Difference, PlaneModel::Fit] {
        let r = identify_touches(&data.nominal, &data.set, &ts, &PlaneOptions { model, ..PlaneOptions::default() }, &SolveOptions::default()).unwrap();
        assert!(r.was_successful(), "{model:?}: {:?}", r.termination);
        assert!(names(&r.unseen_motions).contains(&Motion::RotationZ), "{model:?}");
        let m = data.nominal.perturbed(&r.errors).unwrap();
        for (name, plane) in &data.planes {
            let d = study::deviation(&m, &data.test, name, plane);
            assert!(d.max_from_fitted_plane < 0.02, "{model:?} {name}: {d:?}");
        }
    }
}
