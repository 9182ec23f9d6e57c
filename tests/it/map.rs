//! The MAP identifier (thesis Eq. 5.13's α made a prior): logs that see little
//! (one plate, two plates) converge with every solver and model, improve their
//! held-out touches and say what they could not see; the posterior covariance
//! predicts the spread of the identified errors over noise draws.

use probecal::identify::planes::holdout_deviations;
use probecal::identify::{PlaneModel, PlaneOptions, Prior, SolveOptions, Solver, identify_touches};
use probecal::study::planes::{self as study, StudyConfig};
use probecal::touch::TouchSet;

/// `probecal simulate --joint-noise-deg 0.002 --probe-noise-mm 0.001`'s data
/// (Table 5.4 protocol, seed 1) with only the planes named kept.
fn keep_planes(names: &[&str]) -> (study::StudyData, TouchSet, TouchSet) {
    let cfg = StudyConfig { joint_noise_deg: 0.002, probe_noise_mm: 0.001, ..StudyConfig::table_5_4(1) };
    let data = study::generate(&cfg).unwrap();
    let keep = |set: &TouchSet| {
        let mut s = set.with_touches(set.touches.iter().filter(|t| names.contains(&t.plane.as_str())).cloned().collect());
        s.planes.retain(|p| names.contains(&p.name.as_str()));
        s.references.clear();
        s
    };
    let (cal, test) = (keep(&data.calibration), keep(&data.test));
    (data, cal, test)
}

fn rms(v: &[(String, Vec<f64>)]) -> f64 {
    let all: Vec<f64> = v.iter().flat_map(|(_, d)| d.iter().copied()).collect();
    (all.iter().map(|x| x * x).sum::<f64>() / all.len() as f64).sqrt()
}

/// Every solver and model on the planes kept: a converged, bounded answer
/// (every error within 5 prior σ), better than nominal on the held-out touches,
/// with the parameters it could not see named. Before the prior and the trust
/// region a one-plate log diverged with every solver and model (the arm
/// reached hundreds of times its size).
fn converges_and_says_what_it_could_not_see(names: &[&str]) {
    let (data, cal, test) = keep_planes(names);
    let prior = Prior::default();
    for model in PlaneModel::ALL {
        for solver in Solver::ALL {
            let what = format!("{names:?}, {} model, {solver}", model.name());
            let opts = SolveOptions::default().with_solver(solver);
            let report = identify_touches(&data.nominal, &data.set, &cal, &PlaneOptions { model, ball_radius_mm: 0.0 }, &opts).unwrap_or_else(|e| panic!("{what}: {e}"));
            assert!(report.was_successful(), "{what}: {:?}", report.termination);
            for (id, v) in report.errors.iter() {
                assert!(v.abs() <= 5.0 * prior.sigma(id), "{what}: {id} = {v}");
            }
            let identified = data.nominal.perturbed(&report.errors).unwrap();
            let before = rms(&holdout_deviations(&data.nominal, &cal, &test, model));
            let after = rms(&holdout_deviations(&identified, &cal, &test, model));
            assert!(after < before, "{what}: held-out RMS {after} after, {before} before");
            assert!(!report.left_at_prior.is_empty(), "{what}: nothing reported left near nominal");
            assert!(report.noise_sigma_mm.is_some_and(|s| s > 0.0) && report.covariance.is_some(), "{what}");
        }
    }
}

#[test]
fn one_plate_converges_with_every_solver_and_model() {
    converges_and_says_what_it_could_not_see(&["z"]);
}

#[test]
fn two_plates_converge_with_every_solver_and_model() {
    converges_and_says_what_it_could_not_see(&["z", "x"]);
}

/// The posterior covariance predicts the spread of the identified errors about
/// the truth. The posterior `P = (HᵀH/σ² + Λ)⁻¹` is the expected square error
/// of the estimate when the truth is drawn from the prior, so: 24 seeds of the
/// Table 5.4 protocol with the errors drawn with the prior's variance (uniform
/// in ±√3 σ_p: 1 mm, 0.01 rad), the simulate study's noise (0.005° joints,
/// 0.001 mm probe), the fit model. For every parameter but d1 (an unseen
/// motion, held at nominal: its error is the truth's, its σ the prior's, and
/// checked the same way), the RMS error over the seeds is within a factor 2
/// of the RMS predicted σ for most (see the bound's comment for the rest),
/// the median within 1.5: 24 draws estimate an RMS to about ±15 % (1σ), and
/// the rows' noise is the joints' through each touch's Jacobian, which one σ
/// per row approximates.
#[test]
fn posterior_covariance_predicts_the_error_over_seeds() {
    let prior = Prior::default();
    let planes = PlaneOptions { model: PlaneModel::Fit, ball_radius_mm: 0.0 };
    let opts = SolveOptions::default().with_solver(Solver::Svd);
    let draws = 24;
    let mut n = 0;
    let mut square_error: Vec<f64> = Vec::new();
    let mut predicted: Vec<f64> = Vec::new();
    let mut set = None;
    for seed in 0..draws {
        let cfg = StudyConfig {
            linear_error_mm: 3f64.sqrt() * prior.length_mm,
            angular_error_rad: 3f64.sqrt() * prior.angle_rad,
            joint_noise_deg: 0.005,
            probe_noise_mm: 0.001,
            per_plane: 30,
            calibration_per_plane: 20,
            volume_points: 10,
            ..StudyConfig::table_5_4(100 + seed)
        };
        let data = study::generate(&cfg).unwrap();
        let report = identify_touches(&data.nominal, &data.set, &data.calibration, &planes, &opts).unwrap();
        let cov = report.covariance.as_ref().unwrap();
        if set.is_none() {
            n = data.set.len();
            square_error = vec![0.0; n];
            predicted = vec![0.0; n];
            set = Some(data.set.clone());
        }
        for i in 0..n {
            square_error[i] += (report.errors.values[i] - data.induced.values[i]).powi(2) / draws as f64;
            predicted[i] += cov[(i, i)] / draws as f64;
        }
    }
    let set = set.unwrap();
    let ratios: Vec<(String, f64)> = set.iter().enumerate().map(|(i, id)| (id.to_string(), (square_error[i] / predicted[i]).sqrt())).collect();
    let mut sorted: Vec<f64> = ratios.iter().map(|(_, r)| *r).collect();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    assert!((0.67..=1.5).contains(&median), "median RMS error over predicted σ {median:.2}; all: {ratios:?}");
    let outside: Vec<_> = ratios.iter().filter(|(_, r)| !(0.5..=2.0).contains(r)).collect();
    // Measured (seeds 100–123): 19 of 23 within [0.86, 1.75]; outside the
    // factor 2 are the four best-determined base tilts, alpha1 2.7, theta1 2.3,
    // beta2 2.2, alpha2 5.4 — their predicted σ (tens of µrad) is optimistic,
    // a shortfall of the one-σ-per-row noise model that this bound records
    // rather than hides: no more than these four, none beyond a factor 6.
    assert!(outside.len() <= 4 && outside.iter().all(|(_, r)| *r <= 6.0), "RMS error over predicted σ outside [0.5, 2]: {outside:?}; all: {ratios:?}");
}

/// The default `probecal run --sim` plan and scenario, world seeds 1–10 (their
/// touch logs recorded by `scripts/calibration-seeds.sh`, in
/// tests/data/run-sim-seeds), identified as `run` does (fit model, the plan's
/// hold-out, the prior's widths estimated from the touches), measured against
/// the true robot near the plates and over the touches' box after rigid
/// alignment. The figures are the README's ten-seed table, held within 10 %:
/// where the estimator changes, they are measured again
/// (`PROBECAL=target/release/probecal OUT=DIR scripts/calibration-seeds.sh 1 10`).
/// The logs are today's agent's, which checks each touch's straight lines as
/// the controller will make them before the approach (no attempt refused by
/// the controller on any seed; 52 redrawn by the check, 2 given up, 218
/// touches a seed). On the logs of the agent before that check (its touches
/// partly elsewhere) the same rule gave 0.06–0.28 mm near the plates and
/// 0.40–0.67 over the box; before the MAP rule those seeds gave 0.16–1.33 mm
/// near the plates. The goal, 0.20 mm near the plates and 0.50 mm over the box
/// on every seed, is not reached on these touches: one direction the touches
/// barely see (mostly d3) carries over half the predicted error
/// (`cargo run --release --example accuracy_decomposition`).
#[test]
fn run_sim_seeds_volumetric_accuracy_under_the_map_rule() {
    const MEASURED: [(f64, f64); 10] = [
        (0.323, 0.706),
        (0.192, 0.336),
        (0.247, 0.673),
        (0.129, 0.640),
        (0.147, 0.390),
        (0.141, 0.482),
        (0.126, 0.452),
        (0.225, 0.540),
        (0.157, 0.355),
        (0.177, 0.747),
    ];
    const PREDICTED_PLATES: [f64; 10] = [0.323, 0.314, 0.282, 0.317, 0.301, 0.358, 0.312, 0.312, 0.298, 0.328];
    ten_seeds_hold_their_figures("tests/data/run-sim-seeds", &MEASURED, &PREDICTED_PLATES);
    // What the logs say of the collection: the agent's check before each
    // approach redraws, the controller refuses none (the agent before the
    // check had about 40 *Joint limit* refusals a run).
    for seed in 1..=10 {
        let text = std::fs::read_to_string(format!("{}/tests/data/run-sim-seeds/seed-{seed}.jsonl", env!("CARGO_MANIFEST_DIR"))).unwrap();
        let failures: Vec<&str> = text.lines().filter(|l| l.contains("\"kind\":\"failure\"")).collect();
        assert!(failures.iter().all(|l| !l.contains("Joint limit")), "seed {seed}: {failures:#?}");
        assert!(text.lines().filter(|l| l.contains("\"kind\":\"touch\"")).count() >= 215, "seed {seed}");
    }
}

/// The designed plan (`scripts/plans/realistic-step-plate-designed.toml`, made
/// by `probecal design` from the default plan with the same 220 touches, under
/// thesis Table 5.6's prior widths, every touch's probe cycle checked 1°
/// inside the joint limits) on the same scenario and world seeds 1–10, its
/// logs recorded by `PROBECAL_ARGS="--plan
/// scripts/plans/realistic-step-plate-designed.toml" scripts/calibration-seeds.sh
/// 1 10` into tests/data/run-sim-designed: the README's table of the designed
/// plan, held within 10 % as above. Every seed collects all 220 touches (the
/// design before the cycle check gave up 10 a seed on the y plate, a probing
/// step refused with *Joint limit*). The prediction the design states in the
/// plan's header is within 15 % of the one each run makes from its own
/// touches (the design's under the identifier's given 1 mm / 0.01 rad said
/// 0.256 mm, 1.27 times the runs' lowest).
#[test]
fn designed_plan_seeds_volumetric_accuracy() {
    const MEASURED: [(f64, f64); 10] = [
        (0.086, 0.248),
        (0.230, 0.516),
        (0.112, 0.357),
        (0.282, 0.348),
        (0.092, 0.173),
        (0.113, 0.417),
        (0.069, 0.227),
        (0.083, 0.275),
        (0.136, 0.288),
        (0.079, 0.270),
    ];
    const PREDICTED_PLATES: [f64; 10] = [0.209, 0.198, 0.211, 0.216, 0.231, 0.211, 0.217, 0.208, 0.192, 0.228];
    let predicted = ten_seeds_hold_their_figures("tests/data/run-sim-designed", &MEASURED, &PREDICTED_PLATES);
    // The README: two of the ten pass the verdict's 0.2 mm (seeds 2 and 9);
    // seed 2's true error, held above within 10 % of 0.230, is above it.
    let passing: Vec<usize> = (1..=10).filter(|s| predicted[s - 1] < 0.2).collect();
    assert_eq!(passing, [2, 9], "the seeds whose prediction passes 0.2 mm: {predicted:?}");
    for seed in 1..=10 {
        let text = std::fs::read_to_string(format!("{}/tests/data/run-sim-designed/seed-{seed}.jsonl", env!("CARGO_MANIFEST_DIR"))).unwrap();
        let given_up: Vec<&str> = text.lines().filter(|l| l.contains("\"kind\":\"failure\"")).collect();
        assert!(given_up.is_empty(), "seed {seed}: {given_up:?}");
        assert_eq!(text.lines().filter(|l| l.contains("\"kind\":\"touch\"")).count(), 220, "seed {seed}");
    }
    let plan = std::fs::read_to_string(format!("{}/scripts/plans/realistic-step-plate-designed.toml", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let stated: f64 = plan.lines().find_map(|l| l.strip_prefix("# predicted_plates_rms_mm = ")).unwrap().trim().parse().unwrap();
    for (seed, run) in PREDICTED_PLATES.iter().enumerate() {
        assert!((stated / run - 1.0).abs() <= 0.15, "seed {}: the design states {stated} mm, the run predicts {run}", seed + 1);
    }
}

/// Re-identifies the ten logs `dir/seed-N.jsonl` as `run` does and holds the
/// true near-plate and box figures and the predicted near-plate one to 10 %
/// of the quoted ones.
/// Returns the ten predictions near the plates, mm.
fn ten_seeds_hold_their_figures(dir: &str, measured: &[(f64, f64); 10], predicted_plates: &[f64; 10]) -> Vec<f64> {
    use probecal::agent::plan::Plan;
    use probecal::identify::planes::split_holdout;
    use probecal::kinematics::ParamSet;
    use probecal::kinematics::presets::puma560_probe;
    use probecal::sim::ScenarioWorld;
    use probecal::study::volumetric::{Truth, VolumetricAccuracy};
    use probecal::touch::log::read_log;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let scenario = root.join("mocks/scenarios/realistic.toml");
    let world = ScenarioWorld::load(&scenario).unwrap();
    let nominal = puma560_probe();
    let mut predictions = Vec::new();
    for seed in 1..=10u64 {
        let log = read_log::<Plan>(&root.join(format!("{dir}/seed-{seed}.jsonl"))).unwrap();
        let plan = log.header.plan.clone().unwrap();
        let (cal, _) = split_holdout(&log.touch_set(), plan.holdout_fraction);
        let report = identify_touches(&nominal, &ParamSet::probe_position(), &cal, &PlaneOptions { model: PlaneModel::Fit, ball_radius_mm: log.header.ball_radius_mm }, &SolveOptions::default()).unwrap();
        let identified = nominal.perturbed(&report.errors).unwrap();
        let (robot, _) = world.true_robot(&nominal, seed, &scenario).unwrap();
        let truth = Truth { robot, scenario: scenario.clone(), seed };
        let v = VolumetricAccuracy::measure(&truth, &nominal, &identified, &log, log.header.seed.unwrap_or(0)).unwrap();
        let rigid = |name: &str| v.volumes.iter().find(|x| x.name == name).unwrap().after.rigid.rms;
        let (plates, cube) = measured[seed as usize - 1];
        assert!((rigid("plates") - plates).abs() <= 0.10 * plates, "seed {seed}: near the plates {} mm, the README says {plates}", rigid("plates"));
        assert!((rigid("box") - cube).abs() <= 0.10 * cube, "seed {seed}: over the box {} mm, the README says {cube}", rigid("box"));
        // The prediction the verdict reads, near the plates, as `identify`
        // makes it (the volumes around the identified model's tips).
        let volume_seed = log.header.seed.unwrap_or(0);
        let near = probecal::study::volumetric::volumes(&log, &identified, volume_seed).into_iter().find(|v| v.name == "plates").unwrap();
        let predicted = probecal::identify::predict::predict("plates", &identified, &report.errors.set, report.covariance.as_ref().unwrap(), &near.configurations, volume_seed).unwrap().rms_mm;
        let quoted = predicted_plates[seed as usize - 1];
        assert!((predicted - quoted).abs() <= 0.10 * quoted, "seed {seed}: predicted near the plates {predicted} mm, the README says {quoted}");
        predictions.push(predicted);
    }
    predictions
}

/// The two-arm designed plan (`scripts/plans/realistic-two-arms-designed.toml`,
/// `probecal design scripts/plans/realistic-two-arms.toml … --touches 220
/// --seed 11 --points mocks/scenarios/realistic-two-arms.toml --candidates
/// 3000`; with the default 1500 candidates the same ten seeds gave .049–.171
/// near the plates and .081–.273 over the box): the realistic
/// plan with the x plate touched with the LEFT arm too, tied to the RIGHT
/// arm's touches by a zero-separation reference. The scenario
/// `realistic-two-arms` is `realistic`'s world (same true robot) with one more
/// clear point. Logs recorded by `PROBECAL_ARGS="--scenario
/// mocks/scenarios/realistic-two-arms.toml --plan
/// scripts/plans/realistic-two-arms-designed.toml" scripts/calibration-seeds.sh
/// 1 10` into tests/data/run-sim-two-arms; the README's table, held within
/// 10 % as above. Why it is there: on the one-arm designed plan the shoulder
/// offset d3 carried 38–88 % of the true near-plate error and 57–76 % of the
/// box's on the worst seeds (examples/error_budget.rs); the two arms see it
/// with opposite signs. Every seed collects all 220 touches, every seed's
/// prediction passes 0.2 mm and so does its truth (no false pass, unlike
/// seed 2 of the one-arm plan). The design's stated prediction lies within
/// 20 % of each run's own (0.087 mm against 0.085–0.105).
#[test]
fn two_arm_designed_plan_seeds_volumetric_accuracy() {
    const MEASURED: [(f64, f64); 10] = [
        (0.056, 0.093),
        (0.103, 0.207),
        (0.081, 0.169),
        (0.100, 0.256),
        (0.069, 0.104),
        (0.074, 0.208),
        (0.052, 0.111),
        (0.101, 0.171),
        (0.045, 0.116),
        (0.103, 0.188),
    ];
    const PREDICTED_PLATES: [f64; 10] = [0.085, 0.100, 0.105, 0.086, 0.093, 0.091, 0.089, 0.098, 0.097, 0.096];
    let predicted = ten_seeds_hold_their_figures("tests/data/run-sim-two-arms", &MEASURED, &PREDICTED_PLATES);
    for (seed, p) in predicted.iter().enumerate() {
        assert!(*p < 0.2, "seed {}: predicted {p} mm does not pass 0.2 mm", seed + 1);
        assert!(MEASURED[seed].0 < 0.2, "seed {}: a pass whose truth is above 0.2 mm", seed + 1);
    }
    for seed in 1..=10 {
        let text = std::fs::read_to_string(format!("{}/tests/data/run-sim-two-arms/seed-{seed}.jsonl", env!("CARGO_MANIFEST_DIR"))).unwrap();
        let given_up: Vec<&str> = text.lines().filter(|l| l.contains("\"kind\":\"failure\"")).collect();
        assert!(given_up.is_empty(), "seed {seed}: {given_up:?}");
        assert_eq!(text.lines().filter(|l| l.contains("\"kind\":\"touch\"")).count(), 220, "seed {seed}");
        // Both arm configurations touched the x plate: J1 differs by about
        // 210° between them (ik: 75.8° RIGHT, −134.4° LEFT at the x start).
        let j1 = |plane: &str| -> Vec<f64> {
            text.lines()
                .filter(|l| l.contains("\"kind\":\"touch\"") && l.contains(&format!("\"plane\":\"{plane}\"")))
                .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap()["joints_deg"][0].as_f64().unwrap())
                .collect()
        };
        let (right, left) = (j1("x"), j1("x.left"));
        assert!(!right.is_empty() && !left.is_empty(), "seed {seed}: both arms on the x plate");
        assert!(right.iter().all(|j| *j > 0.0) && left.iter().all(|j| *j < -90.0), "seed {seed}: RIGHT {right:?} LEFT {left:?}");
    }
    let plan = std::fs::read_to_string(format!("{}/scripts/plans/realistic-two-arms-designed.toml", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let stated: f64 = plan.lines().find_map(|l| l.strip_prefix("# predicted_plates_rms_mm = ")).unwrap().trim().parse().unwrap();
    for (seed, run) in PREDICTED_PLATES.iter().enumerate() {
        assert!((stated / run - 1.0).abs() <= 0.20, "seed {}: the design states {stated} mm, the run predicts {run}", seed + 1);
    }
}
