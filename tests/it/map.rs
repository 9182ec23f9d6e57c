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

/// Appendix 5's random plan on the realistic scenario (scripts/plans/
/// realistic-step-plate.toml, `run --sim`'s default before the two-arm
/// designed plan), world seeds 1–10 (their touch logs recorded by
/// `scripts/calibration-seeds.sh`, in tests/data/run-sim-seeds), identified as `run` does (fit model, the plan's
/// hold-out, the prior's widths estimated from the touches), measured against
/// the true robot near the plates and over the touches' box after rigid
/// alignment. The figures are the README's ten-seed table, held within 10 %:
/// where the estimator changes, they are measured again
/// (`PROBECAL=target/release/probecal PROBECAL_ARGS="--scenario
/// mocks/scenarios/realistic.toml --plan scripts/plans/realistic-step-plate.toml"
/// OUT=DIR scripts/calibration-seeds.sh 1 10`).
/// The logs are today's agent's, which checks each touch's straight lines as
/// the controller will make them before the approach (no attempt refused by
/// the controller on any seed; 52 redrawn by the check, 2 given up, 218
/// touches a seed). Recorded with the simulator whose motions stopped
/// part-way settle with the arm's full repeatability (a stop on the trigger,
/// an edge search's step); with the 0.71 σ a linear blend left them the same
/// seeds gave 0.13–0.32 mm near the plates. On the logs of the agent before that check (its touches
/// partly elsewhere) the same rule gave 0.06–0.28 mm near the plates and
/// 0.40–0.67 over the box; before the MAP rule those seeds gave 0.16–1.33 mm
/// near the plates. The goal, 0.20 mm near the plates and 0.50 mm over the box
/// on every seed, is not reached on these touches: one direction the touches
/// barely see (mostly d3) carries over half the predicted error
/// (`cargo run --release --example accuracy_decomposition`).
#[test]
fn run_sim_seeds_volumetric_accuracy_under_the_map_rule() {
    const MEASURED: [(f64, f64); 10] = [
        (0.309, 0.713),
        (0.110, 0.302),
        (0.121, 0.446),
        (0.176, 0.483),
        (0.245, 0.547),
        (0.287, 0.592),
        (0.341, 0.863),
        (0.255, 0.565),
        (0.182, 0.575),
        (0.255, 0.599),
    ];
    const PREDICTED_PLATES: [f64; 10] = [0.318, 0.316, 0.298, 0.306, 0.322, 0.331, 0.301, 0.317, 0.295, 0.328];
    // The 95 % bound the verdict reads (scripts/calibration-seeds.sh's
    // bound-plates column): 1.8 times the expected RMS, every seed beyond 0.2 mm.
    const BOUND_PLATES: [f64; 10] = [0.568, 0.564, 0.534, 0.542, 0.575, 0.594, 0.544, 0.568, 0.527, 0.587];
    ten_seeds_hold_their_figures(SEEDS, &MEASURED, &PREDICTED_PLATES, &BOUND_PLATES);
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
        (0.150, 0.152),
        (0.224, 0.438),
        (0.193, 0.472),
        (0.195, 0.644),
        (0.155, 0.289),
        (0.091, 0.364),
        (0.044, 0.254),
        (0.162, 0.245),
        (0.069, 0.260),
        (0.027, 0.132),
    ];
    const PREDICTED_PLATES: [f64; 10] = [0.214, 0.216, 0.226, 0.225, 0.226, 0.205, 0.229, 0.245, 0.212, 0.222];
    const BOUND_PLATES: [f64; 10] = [0.393, 0.391, 0.413, 0.413, 0.413, 0.376, 0.420, 0.449, 0.389, 0.406];
    // Seed 2's truth, held above within 10 % of 0.224, is above the verdict's
    // 0.2 mm while its expected RMS, 0.216, is barely above it: a verdict on
    // the expected RMS would pass a run like it (on the logs of the kinder
    // simulator before, seeds 2 and 9 predicted 0.198 and 0.192 and seed 2's
    // truth was 0.230: it did). The verdict reads the 95 % bound instead
    // (`no_stored_run_passes_a_robot_whose_true_error_is_beyond_the_threshold`).
    ten_seeds_hold_their_figures(DESIGNED, &MEASURED, &PREDICTED_PLATES, &BOUND_PLATES);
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

/// Holds the true near-plate and box figures and the predicted near-plate
/// ones (expected RMS and its 95 % bound) of the stored logs
/// `dir/seed-N.jsonl`, N = 1–10, identified as `run` does ([`stored_runs`]),
/// to 10 % of the quoted ones.
fn ten_seeds_hold_their_figures(dir: &str, measured: &[(f64, f64); 10], predicted_plates: &[f64; 10], bound_plates: &[f64; 10]) {
    let runs = stored_runs(dir);
    for seed in 1..=10u64 {
        let run = runs.iter().find(|r| r.seed == seed).unwrap_or_else(|| panic!("{dir}: no seed-{seed}.jsonl"));
        let (plates, cube) = measured[seed as usize - 1];
        assert!((run.true_plates - plates).abs() <= 0.10 * plates, "seed {seed}: near the plates {} mm, the README says {plates}", run.true_plates);
        assert!((run.true_box - cube).abs() <= 0.10 * cube, "seed {seed}: over the box {} mm, the README says {cube}", run.true_box);
        let predicted = run.plates().rms_mm;
        let quoted = predicted_plates[seed as usize - 1];
        assert!((predicted - quoted).abs() <= 0.10 * quoted, "seed {seed}: predicted near the plates {predicted} mm, the README says {quoted}");
        let (bound, quoted) = (run.plates().rms_bound_mm, bound_plates[seed as usize - 1]);
        assert!((bound - quoted).abs() <= 0.10 * quoted, "seed {seed}: the 95 % bound near the plates {bound} mm, the README says {quoted}");
    }
}

/// The stored runs: the default plan's, the designed plan's and the two-arm
/// designed plan's ten seeds.
const SEEDS: &str = "tests/data/run-sim-seeds";
const DESIGNED: &str = "tests/data/run-sim-designed";
const TWO_ARMS: &str = "tests/data/run-sim-two-arms";
const GAUGE: &str = "tests/data/run-sim-gauge";
const GAUGE_GUARDED: &str = "tests/data/run-sim-gauge-guarded";

/// One stored simulated run identified and judged as `identify` judges it
/// (cli/identify.rs: the plan's hold-out, fit model, the default estimator,
/// the held-out check, the prediction over the volumes around the identified
/// model's tips), with its truth from the scenario's true robot.
struct StoredRun {
    seed: u64,
    /// True rigid-aligned RMS after calibration near the plates and over the
    /// box, mm.
    true_plates: f64,
    true_box: f64,
    predicted: Vec<probecal::identify::predict::PredictedAccuracy>,
    held_out: probecal::identify::holdout::HeldOut,
    converged: bool,
    noise_sigma_mm: Option<f64>,
}

impl StoredRun {
    fn plates(&self) -> &probecal::identify::predict::PredictedAccuracy {
        self.predicted.iter().find(|p| p.name == "plates").expect("a prediction near the plates")
    }

    /// The verdict at `pass_mm`, with `identify`'s default repeatability.
    fn verdict(&self, pass_mm: f64) -> probecal::identify::holdout::Verdict {
        self.held_out.verdict(self.converged, 0.1, pass_mm, &self.predicted, self.noise_sigma_mm)
    }
}

/// Every `seed-N.jsonl` in `dir`, identified and judged once per test
/// process (the tests below share them), in seed order.
fn stored_runs(dir: &str) -> &'static [StoredRun] {
    use std::sync::OnceLock;
    static RUNS: [OnceLock<Vec<StoredRun>>; 5] = [OnceLock::new(), OnceLock::new(), OnceLock::new(), OnceLock::new(), OnceLock::new()];
    let slot = match dir {
        SEEDS => &RUNS[0],
        DESIGNED => &RUNS[1],
        TWO_ARMS => &RUNS[2],
        GAUGE => &RUNS[3],
        GAUGE_GUARDED => &RUNS[4],
        other => panic!("no stored runs {other}"),
    };
    slot.get_or_init(|| judge_every_log(dir))
}

fn judge_every_log(dir: &str) -> Vec<StoredRun> {
    use probecal::agent::plan::Plan;
    use probecal::identify::holdout::HeldOut;
    use probecal::identify::planes::split_holdout;
    use probecal::identify::predict::predict;
    use probecal::kinematics::ParamSet;
    use probecal::kinematics::presets::puma560_probe;
    use probecal::sim::ScenarioWorld;
    use probecal::study::volumetric::{Truth, VolumetricAccuracy, volumes};
    use probecal::touch::log::{Source, read_log};
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let nominal = puma560_probe();
    let mut runs = Vec::new();
    for entry in std::fs::read_dir(root.join(dir)).unwrap() {
        let path = entry.unwrap().path();
        let Some(seed) = path.file_name().and_then(|n| n.to_str()).and_then(|n| n.strip_prefix("seed-")?.strip_suffix(".jsonl")?.parse::<u64>().ok()) else { continue };
        let log = read_log::<Plan>(&path).unwrap();
        // The log names the scenario where it was recorded (another checkout's
        // path, for some); the scenario of that name in this one is the same file.
        let Source::Simulation { scenario: recorded, scenario_seed, .. } = &log.header.source else { panic!("{}: not a simulated run", path.display()) };
        assert_eq!(*scenario_seed, Some(seed), "{}", path.display());
        let scenario = root.join("mocks/scenarios").join(recorded.file_name().unwrap());
        let world = ScenarioWorld::load(&scenario).unwrap();
        let plan = log.header.plan.clone().unwrap();
        let (cal, test) = split_holdout(&log.touch_set(), plan.holdout_fraction);
        let model = PlaneModel::Fit;
        let report = identify_touches(&nominal, &ParamSet::probe_position(), &cal, &PlaneOptions { model, ball_radius_mm: log.header.ball_radius_mm }, &SolveOptions::default()).unwrap();
        let identified = nominal.perturbed(&report.errors).unwrap();
        let (robot, _) = world.true_robot(&nominal, seed, &scenario).unwrap();
        let volume_seed = log.header.seed.unwrap_or(0);
        let truth = Truth { robot, scenario: scenario.clone(), seed };
        let v = VolumetricAccuracy::measure(&truth, &nominal, &identified, &log, volume_seed).unwrap();
        let rigid = |name: &str| v.volumes.iter().find(|x| x.name == name).unwrap().after.rigid.rms;
        let covariance = report.covariance.as_ref().unwrap();
        let predicted = volumes(&log, &identified, volume_seed).iter().map(|v| predict(&v.name, &identified, &report.errors.set, covariance, &v.configurations, volume_seed).unwrap()).collect();
        runs.push(StoredRun {
            seed,
            true_plates: rigid("plates"),
            true_box: rigid("box"),
            predicted,
            held_out: HeldOut::measure(&nominal, &identified, &cal, &test, model),
            converged: report.was_successful(),
            noise_sigma_mm: report.noise_sigma_mm,
        });
    }
    runs.sort_by_key(|r| r.seed);
    runs
}

/// The worst thing the product can print is PASSED for a robot that is not
/// accurate. On every stored run of both plans, at the default threshold and
/// at wider ones (where the verdict passes some runs, so the property is
/// exercised), no run passes whose true rigid-aligned RMS near the plates is
/// beyond the threshold. A verdict on the predicted (expected) RMS failed
/// this: the designed plan's seed 2 predicted 0.198 mm, passed 0.2 mm, and is
/// 0.230 mm off.
#[test]
fn no_stored_run_passes_a_robot_whose_true_error_is_beyond_the_threshold() {
    for dir in [SEEDS, DESIGNED, TWO_ARMS] {
        let runs = stored_runs(dir);
        assert!(runs.len() >= 10, "{dir}: {} runs", runs.len());
        let mut passes = 0;
        for pass_mm in [probecal::cli::identify::DEFAULT_PASS_MM, 0.3, 0.4, 0.5, 0.6, 0.8] {
            for r in runs {
                let v = r.verdict(pass_mm);
                if v.passed {
                    passes += 1;
                    assert!(r.true_plates <= pass_mm, "{dir} seed {}: PASSED at {pass_mm} mm with a true error near the plates of {:.4} mm: {}", r.seed, r.true_plates, v.statement);
                }
            }
        }
        assert!(passes > 0, "{dir}: no run passes any threshold up to 0.8 mm, the property is not exercised");
    }
}

/// The bound the verdict reads ("95 % confident the RMS near the plates is
/// at most U") covers the true RMS on at least nine in ten stored runs of
/// each plan. If the bound is right each run is covered with probability
/// 0.95, so ten runs miss two or more with probability 8.6 % (binomial); the
/// expected RMS the verdict read before covered eight of the designed plan's
/// ten (seeds 2 and 4 lie above it).
#[test]
fn the_bound_covers_the_true_error_near_the_plates_on_nine_runs_in_ten() {
    for dir in [SEEDS, DESIGNED, TWO_ARMS] {
        let runs = stored_runs(dir);
        assert!(runs.len() >= 10, "{dir}: {} runs", runs.len());
        let table: Vec<String> = runs.iter().map(|r| format!("seed {}: true {:.4} expected {:.4} bound {:.4} mm", r.seed, r.true_plates, r.plates().rms_mm, r.plates().rms_bound_mm)).collect();
        let covered = runs.iter().filter(|r| r.true_plates <= r.plates().rms_bound_mm).count();
        assert!(10 * covered >= 9 * runs.len(), "{dir}: the bound covers {covered} of {}:\n{}", runs.len(), table.join("\n"));
    }
    for r in [SEEDS, DESIGNED, TWO_ARMS].into_iter().flat_map(stored_runs) {
        assert_eq!(r.plates().confidence, probecal::identify::predict::CONFIDENCE);
        assert!(r.plates().rms_bound_mm > r.plates().rms_mm, "seed {}", r.seed);
    }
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
/// 20 % of each run's own (0.087 mm against 0.085–0.108), and every seed
/// PASSES at the default 0.2 mm: its 95 % bound is below it. The bound
/// covers the truth on nine seeds; seed 1's truth, 0.139 mm, is just beyond
/// its 0.137 (the five first seeds' truths are above their expected RMS:
/// the prediction is one draw's expectation, not a ceiling).
#[test]
fn two_arm_designed_plan_seeds_volumetric_accuracy() {
    const MEASURED: [(f64, f64); 10] = [
        (0.139, 0.130),
        (0.115, 0.262),
        (0.116, 0.164),
        (0.120, 0.225),
        (0.108, 0.212),
        (0.065, 0.164),
        (0.048, 0.204),
        (0.043, 0.093),
        (0.056, 0.099),
        (0.094, 0.237),
    ];
    const PREDICTED_PLATES: [f64; 10] = [0.085, 0.094, 0.095, 0.089, 0.101, 0.092, 0.100, 0.108, 0.102, 0.087];
    const BOUND_PLATES: [f64; 10] = [0.137, 0.153, 0.155, 0.144, 0.163, 0.148, 0.162, 0.175, 0.166, 0.141];
    ten_seeds_hold_their_figures(TWO_ARMS, &MEASURED, &PREDICTED_PLATES, &BOUND_PLATES);
    for r in stored_runs(TWO_ARMS) {
        let v = r.verdict(probecal::cli::identify::DEFAULT_PASS_MM);
        assert!(v.passed, "seed {}: {}", r.seed, v.statement);
        assert!(r.true_plates < probecal::cli::identify::DEFAULT_PASS_MM, "seed {}: a pass whose truth is {} mm", r.seed, r.true_plates);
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
    design_states_the_rms_of_the_seeds_truths(TWO_ARMS, stated);
}

/// What a design states (`# predicted_plates_rms_mm` in its plan's header) is
/// an expected RMS: the root of the mean square tip error over the draws of
/// noise and of what the touches cannot see (`identify::predict`), so it is
/// judged against the root mean square of the stored seeds' truths, within
/// the factor 1.5 the design is asked to meet. One seed's truth is one draw of
/// a mean square with few effective degrees of freedom (about 2–3 on the
/// designed plans, `RigidTipSpread::effective_dof`), whose 5–95 % range spans
/// more than 1.5× either way: no prediction can be within 1.5× of every seed.
fn design_states_the_rms_of_the_seeds_truths(dir: &str, stated: f64) {
    let runs = stored_runs(dir);
    assert!(runs.len() >= 10, "{dir}: {} stored seeds", runs.len());
    let rms_truth = (runs.iter().map(|r| r.true_plates * r.true_plates).sum::<f64>() / runs.len() as f64).sqrt();
    assert!(stated / rms_truth <= 1.5 && rms_truth / stated <= 1.5, "{dir}: the design states {stated} mm near the plates; the seeds' truths have an RMS of {rms_truth:.4} mm");
}

/// The gauge plan's design (`scripts/plans/realistic-gauge-designed.toml`,
/// `probecal design scripts/plans/realistic-gauge.toml -o … --touches 220
/// --seed 11 --candidates 3000 --points mocks/scenarios/realistic-gauge.toml`,
/// the two-arm design's options): the two-arm plan with a riser block on the
/// table whose top is the table's plane 300 mm higher (a length reference
/// twelve times the step's), edge-search strategy (its guarded design,
/// `scripts/plans/realistic-gauge-guarded-designed.toml`, leaves 0.072 mm
/// median and 0.135 mm worst near the plates on the same seeds, against
/// 0.075 and 0.098 here: three of its seeds are beyond 0.13). Logs recorded by
/// `PROBECAL_ARGS="--scenario mocks/scenarios/realistic-gauge.toml --plan
/// scripts/plans/realistic-gauge-designed.toml" scripts/calibration-seeds.sh
/// 1 10` into tests/data/run-sim-gauge; figures held within 10 %. Why: on the
/// two-arm plan's worst seeds the arm's length scale (d6 + a2 + d4 − a1)
/// carried up to 66 % of the true near-plate error (examples/error_budget.rs).
/// Every seed collects all 220 touches (37 on the riser's top), no touch given
/// up, every seed's truth lies under its 95 % bound and passes 0.1 mm near
/// the plates, and every seed PASSES at the default 0.2 mm.
#[test]
fn gauge_designed_plan_seeds_volumetric_accuracy() {
    const MEASURED: [(f64, f64); 10] = [
        (0.051, 0.115),
        (0.071, 0.137),
        (0.080, 0.132),
        (0.073, 0.118),
        (0.050, 0.166),
        (0.085, 0.191),
        (0.093, 0.179),
        (0.078, 0.128),
        (0.025, 0.070),
        (0.098, 0.234),
    ];
    const PREDICTED_PLATES: [f64; 10] = [0.061, 0.075, 0.074, 0.065, 0.065, 0.073, 0.076, 0.066, 0.079, 0.072];
    const BOUND_PLATES: [f64; 10] = [0.096, 0.118, 0.117, 0.103, 0.103, 0.116, 0.121, 0.104, 0.124, 0.114];
    ten_seeds_hold_their_figures(GAUGE, &MEASURED, &PREDICTED_PLATES, &BOUND_PLATES);
    for r in stored_runs(GAUGE) {
        assert!(r.true_plates <= r.plates().rms_bound_mm, "seed {}: true {} mm above its bound {}", r.seed, r.true_plates, r.plates().rms_bound_mm);
        assert!(r.true_plates <= 0.10, "seed {}: near the plates {} mm", r.seed, r.true_plates);
        let v = r.verdict(probecal::cli::identify::DEFAULT_PASS_MM);
        assert!(v.passed, "seed {}: {}", r.seed, v.statement);
    }
    for seed in 1..=10 {
        let text = std::fs::read_to_string(format!("{}/{GAUGE}/seed-{seed}.jsonl", env!("CARGO_MANIFEST_DIR"))).unwrap();
        let given_up: Vec<&str> = text.lines().filter(|l| l.contains("\"kind\":\"failure\"")).collect();
        assert!(given_up.is_empty(), "seed {seed}: {given_up:?}");
        assert_eq!(text.lines().filter(|l| l.contains("\"kind\":\"touch\"")).count(), 220, "seed {seed}");
        assert_eq!(text.lines().filter(|l| l.contains("\"kind\":\"touch\"") && l.contains("\"plane\":\"riser.top\"")).count(), 37, "seed {seed}");
        assert!(text.lines().next().unwrap().contains("\"strategy\":\"edge-search\""), "seed {seed}: the edge search");
    }
    let plan = std::fs::read_to_string(format!("{}/scripts/plans/realistic-gauge-designed.toml", env!("CARGO_MANIFEST_DIR"))).unwrap();
    let stated: f64 = plan.lines().find_map(|l| l.strip_prefix("# predicted_plates_rms_mm = ")).unwrap().trim().parse().unwrap();
    design_states_the_rms_of_the_seeds_truths(GAUGE, stated);
}

/// The gauge plan designed for the guarded cycle
/// (`scripts/plans/realistic-gauge-guarded-designed.toml`, the design of
/// `scripts/plans/realistic-gauge.toml` with its strategy set to guarded) on
/// the same ten world seeds, logs recorded by `PROBECAL_ARGS="--scenario
/// mocks/scenarios/realistic-gauge.toml --plan
/// scripts/plans/realistic-gauge-guarded-designed.toml"
/// scripts/calibration-seeds.sh 1 10` into tests/data/run-sim-gauge-guarded;
/// figures held within 10 %. It is why the gauge plan keeps the edge search:
/// its median near the plates is the edge search's (0.072 against 0.075 mm)
/// but its worst is 1.4 times it (0.135 against 0.098), three seeds beyond
/// 0.13 mm. Each guarded reading carries the whole servo deviation of the
/// one stop it is taken at: their scatter about each face on the true robot
/// is 1.00 σ of that deviation along the face's normal, the edge search's,
/// decided by several noisy steps, 0.65 σ (touch-weighted over the ten
/// seeds' per-face figures of `cargo run --release --example
/// reading_errors -- LOG…`, on these logs and on tests/data/run-sim-gauge).
/// Every seed still collects all 220 touches and PASSES.
#[test]
fn gauge_guarded_design_seeds_volumetric_accuracy() {
    const MEASURED: [(f64, f64); 10] = [
        (0.065, 0.161),
        (0.134, 0.288),
        (0.073, 0.180),
        (0.072, 0.210),
        (0.098, 0.232),
        (0.135, 0.332),
        (0.054, 0.170),
        (0.062, 0.123),
        (0.130, 0.231),
        (0.070, 0.150),
    ];
    const PREDICTED_PLATES: [f64; 10] = [0.091, 0.099, 0.093, 0.089, 0.103, 0.094, 0.101, 0.104, 0.099, 0.107];
    const BOUND_PLATES: [f64; 10] = [0.141, 0.153, 0.145, 0.139, 0.160, 0.146, 0.158, 0.162, 0.154, 0.167];
    ten_seeds_hold_their_figures(GAUGE_GUARDED, &MEASURED, &PREDICTED_PLATES, &BOUND_PLATES);
    for r in stored_runs(GAUGE_GUARDED) {
        let v = r.verdict(probecal::cli::identify::DEFAULT_PASS_MM);
        assert!(v.passed, "seed {}: {}", r.seed, v.statement);
    }
    for seed in 1..=10 {
        let text = std::fs::read_to_string(format!("{}/{GAUGE_GUARDED}/seed-{seed}.jsonl", env!("CARGO_MANIFEST_DIR"))).unwrap();
        assert_eq!(text.lines().filter(|l| l.contains("\"kind\":\"touch\"")).count(), 220, "seed {seed}");
        assert!(text.lines().next().unwrap().contains("\"strategy\":\"guarded\""), "seed {seed}: the guarded cycle");
    }
    // The comparison the gauge plan's strategy rests on.
    let median_worst = |dir: &str| {
        let mut t: Vec<f64> = stored_runs(dir).iter().map(|r| r.true_plates).collect();
        t.sort_by(f64::total_cmp);
        ((t[4] + t[5]) / 2.0, t[9])
    };
    let (guarded, edge) = (median_worst(GAUGE_GUARDED), median_worst(GAUGE));
    assert!((guarded.0 - edge.0).abs() <= 0.01, "medians: guarded {:.3}, edge search {:.3}", guarded.0, edge.0);
    assert!(guarded.1 >= 1.3 * edge.1, "worst: guarded {:.3}, edge search {:.3}", guarded.1, edge.1);
}

/// The identified errors are a smooth function of the readings: a 1e-9° change
/// to one joint reading of the stored random-plan run (world seed 2, whose
/// prior widths and MAP step the default plan's touches barely determine)
/// moves no parameter by more than 1e-6 mm or rad, as a linear response of
/// the errors' posterior σ over the touches' noise would (a5: σ about 0.4 mm,
/// noise 0.011 mm a touch, so 1e-8 mm of tip motion moves it about 3e-8 mm).
/// The unseen shift along z0 is solved from the position Jacobian's SVD as
/// Δd1 alone; solved from its normal equations it carried 3e-7 mm of a5 and
/// d5 that changed with the last bits of the data, and the same change moved
/// a5 from −0.879 to −0.676 mm (a 2-ulp change to the joints' sines did the
/// same), and the true error over the box 13 %.
#[test]
fn one_reading_moved_by_1e_9_degrees_moves_no_parameter_by_more_than_1e_6() {
    use probecal::agent::plan::Plan;
    use probecal::identify::planes::split_holdout;
    use probecal::kinematics::ParamSet;
    use probecal::kinematics::presets::puma560_probe;
    use probecal::touch::log::read_log;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(SEEDS).join("seed-2.jsonl");
    let log = read_log::<Plan>(&path).unwrap();
    let nominal = puma560_probe();
    let solve = |touches: &TouchSet| {
        let (cal, _) = split_holdout(touches, log.header.plan.as_ref().unwrap().holdout_fraction);
        identify_touches(&nominal, &ParamSet::probe_position(), &cal, &PlaneOptions { model: PlaneModel::Fit, ball_radius_mm: log.header.ball_radius_mm }, &SolveOptions::default()).unwrap()
    };
    let stored = log.touch_set();
    let mut moved = stored.clone();
    moved.touches[0].joints_deg[0] += 1e-9;
    assert_ne!(moved.touches[0].joints_deg[0], stored.touches[0].joints_deg[0], "the reading did move");
    let (a, b) = (solve(&stored), solve(&moved));
    for ((id, x), y) in a.errors.set.iter().zip(&a.errors.values).zip(&b.errors.values) {
        assert!((x - y).abs() <= 1e-6, "{id}: {x} and {y} after a 1e-9° change to one reading");
    }
    let shift_z = a.unseen_motions.iter().find(|m| m.description.contains("along z0")).expect("the plates cannot see a shift along z0");
    let named: Vec<_> = shift_z.direction.set.iter().zip(&shift_z.direction.values).filter(|(_, v)| **v != 0.0).map(|(id, _)| id.to_string()).collect();
    assert_eq!(named, ["d1"], "{:?}", shift_z.direction);
}

/// The README's "U is about 1.8 times R on the random and the one-arm designed
/// plans, 1.6 times on the default two-arm plan, at most 1.96 times": the 95 %
/// bound over the expected RMS near the plates on every stored run. The ratio
/// is the weighted χ²'s 95 % point over its mean (identify::predict): 1.96
/// when one direction carries all the error (χ²₁), less the more directions
/// share it; the two arms see d3 with opposite signs, so it carries less.
#[test]
fn the_bound_over_the_expected_rms_is_what_the_readme_says() {
    for (dir, low, high) in [(SEEDS, 1.75, 1.86), (DESIGNED, 1.75, 1.86), (TWO_ARMS, 1.58, 1.66)] {
        for r in stored_runs(dir) {
            let ratio = r.plates().rms_bound_mm / r.plates().rms_mm;
            assert!((low..=high).contains(&ratio), "{dir} seed {}: U/R = {ratio:.4}, the README says {low}–{high}", r.seed);
            assert!(ratio <= 1.96 + 1e-3, "{dir} seed {}: U/R = {ratio:.4} beyond χ²₁'s 1.96", r.seed);
        }
    }
}
