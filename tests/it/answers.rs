//! Every solver's answer held to the answers recorded before the kinematics and
//! the linearisation were made allocation-free.
//!
//! The fixture `tests/fixtures/identify-answers.json` holds inputs and answers.
//! The inputs are the data sets the identifier tests draw (the §5.5.1 studies of
//! `identify.rs` by seed, with and without noise and a gauge block, the general
//! planes, the benchmark's 180 touches, the full-pose problems of Tables 4.2 and
//! 4.5), stored with their joint readings rounded to 1e-10° so that they do not
//! depend on the kinematics that generated them. The answers are recorded on
//! those stored inputs (`PROBECAL_RECORD_ANSWERS="<why>" cargo test --test it
//! answers::`; the fixture's `recorded_by` says why they were last recorded:
//! the unseen motions solved from the position Jacobian's SVD instead of its
//! normal equations, which left 108 of the 134 answers stable to 1e-10 mm
//! under a unit in the last place of the readings, against 84). A change
//! that means to change an answer (a new estimator) records them again the same
//! way, and says so in its commit.
//!
//! What is compared, and how closely. The recorder also solved each case again
//! with every joint reading moved by one unit in the last place (three ways), to
//! measure how reproducible the recorded identifier is by itself: any change of
//! arithmetic (another order of the same products) perturbs `H` and `ΔX` by as
//! much. Along the motions plane data cannot see (the z shift, the scale and,
//! for planes of unknown orientation, the rotation about z0) it is not: one
//! unit in the last place moves its parameters along them by up to millimetres
//! (what the recorder measured is in the fixture). So two things are compared,
//! neither of which those motions change: the parameters once any combination
//! of the unseen motions is taken out of the difference (angles counted at
//! 1000 mm), and the tips the identified model predicts at the touches after
//! the alignment the data cannot tell apart (similarity for planes, rigid with a
//! length reference, none for full poses). Each must be within 1e-9 mm where the
//! recorded identifier is stable by itself (moved less than 1e-10 mm), and
//! within ten times what it moved otherwise (Levenberg–Marquardt where its
//! stopping test flips); termination and iteration counts must match where they
//! did not flip.

use nalgebra::{DMatrix, DVector, Isometry3, Quaternion, Translation3, UnitQuaternion};
use probecal::study::planes::{self as study, StudyConfig};
use probecal::identify::{FullPoseProblem, PlaneModel, PlaneOptions, PlaneProblem, SolveOptions, Solver, solve};
use probecal::kinematics::presets::{puma560_modified_with_base, puma560_probe, puma560_standard};
use probecal::kinematics::{ParamSet, ParamVector, Robot};
use probecal::touch::{PlaneKind, PlaneSpec, ReferenceSpec, Touch, TouchSet};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

fn fixture_path() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/identify-answers.json")
}

/// Rounds to a grid, so that the stored value is what every later run reads.
fn round(x: f64, grid: f64) -> f64 {
    (x / grid).round() * grid
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct PlaneData {
    planes: Vec<PlaneSpec>,
    /// A reference's facing defaults to outward (the gauge block's) when the
    /// fixture omits it.
    references: Vec<ReferenceSpec>,
    ball_radius_mm: f64,
    /// Touches as (plane index, joints in degrees).
    touches: Vec<(usize, [f64; 6])>,
}

impl PlaneData {
    fn from_touches(ts: &TouchSet, ball_radius_mm: f64) -> Self {
        let touches = ts
            .touches
            .iter()
            .map(|t| (ts.planes.iter().position(|p| p.name == t.plane).unwrap(), t.joints_deg.map(|v| round(v, 1e-10))))
            .collect();
        PlaneData { planes: ts.planes.clone(), references: ts.references.clone(), ball_radius_mm, touches }
    }

    fn touch_set(&self) -> TouchSet {
        let touches = self
            .touches
            .iter()
            .enumerate()
            .map(|(i, (p, j))| Touch { index: i as u64, plane: self.planes[*p].name.clone(), joints_deg: *j, location: [0.0; 6] })
            .collect();
        TouchSet { planes: self.planes.clone(), spheres: Vec::new(), references: self.references.clone(), touches }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct PoseData {
    /// `standard` (Table 4.2's model and set) or `with-base` (Table 4.5's).
    robot: String,
    /// Joints (rad) and the measured pose: translation (mm) and unit quaternion
    /// (w, i, j, k).
    measurements: Vec<([f64; 6], [f64; 3], [f64; 4])>,
}

impl PoseData {
    fn nominal_and_set(&self) -> (Robot, ParamSet) {
        match self.robot.as_str() {
            "standard" => (puma560_standard(), ParamSet::full_pose_standard()),
            _ => (puma560_modified_with_base(), ParamSet::full_pose_with_base()),
        }
    }

    fn problem(&self) -> FullPoseProblem {
        let (_, set) = self.nominal_and_set();
        let meas = self
            .measurements
            .iter()
            .map(|(q, t, r)| {
                let rot = UnitQuaternion::from_quaternion(Quaternion::new(r[0], r[1], r[2], r[3]));
                (*q, Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), rot))
            })
            .collect();
        FullPoseProblem::new(set, meas, FullPoseProblem::TABLE_4_7_WEIGHTS)
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
enum Data {
    Planes(PlaneData),
    Poses(PoseData),
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Dataset {
    name: String,
    /// How it was drawn (for a reader; the data are what is stored).
    origin: String,
    data: Data,
}

/// One solve: which data, which model and set, which options.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
struct Case {
    dataset: String,
    /// Plane model name, or `full-pose`.
    model: String,
    solver: Solver,
    /// Parameters added to the data's set.
    extra_params: Vec<String>,
    fix_unseen_motions: bool,
    alpha_relative: Option<f64>,
    sigmoid_saturation: Option<f64>,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(rename_all = "kebab-case")]
enum Outcome {
    Solved {
        termination: String,
        iterations: usize,
        errors: Vec<(String, f64)>,
        /// The directions of the motions the report says the data cannot see.
        unseen: Vec<Vec<f64>>,
    },
    Refused { error: String },
}

/// How far the recorded identifier's own answer moved when the inputs moved by
/// one unit in the last place: the largest over three such perturbations.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Default)]
struct Reproducibility {
    /// Largest parameter change, angles counted at 1000 mm (mm).
    params_mm: f64,
    /// Largest change of a predicted tip after the alignment the data cannot
    /// tell apart (mm).
    tips_mm: f64,
    /// Termination and outer iterations were the same every time.
    iterations_stable: bool,
    /// The outcome (solved or refused) was the same every time.
    outcome_stable: bool,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
struct Answer {
    case: Case,
    outcome: Outcome,
    reproducibility: Reproducibility,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Fixture {
    recorded_by: String,
    datasets: Vec<Dataset>,
    answers: Vec<Answer>,
}

/// The data sets, drawn as the tests of `identify.rs` draw them.
fn draw_datasets() -> Vec<Dataset> {
    let mut out = Vec::new();
    let mut planes = |name: &str, origin: String, cfg: StudyConfig, general: bool| {
        let data = study::generate(&cfg).unwrap();
        let mut ts = data.calibration.clone();
        if general {
            // As `declared_general_planes_use_the_general_models`.
            for p in &mut ts.planes {
                let PlaneKind::Aligned { axis } = p.kind else { unreachable!() };
                let mut n = [0.05, -0.03, 0.02];
                n[axis.index()] = 1.0;
                p.kind = PlaneKind::General { normal: n };
            }
        }
        out.push(Dataset { name: name.into(), origin, data: Data::Planes(PlaneData::from_touches(&ts, cfg.ball_radius_mm)) });
    };
    let noisy = |c: StudyConfig| StudyConfig { probe_noise_mm: 0.001, joint_noise_deg: 0.005, ..c };
    planes("t54-11", "StudyConfig::table_5_4(11)".into(), StudyConfig::table_5_4(11), false);
    planes("t54-15", "StudyConfig::table_5_4(15)".into(), StudyConfig::table_5_4(15), false);
    planes("t54-19", "StudyConfig::table_5_4(19)".into(), StudyConfig::table_5_4(19), false);
    planes("t54-12-gauge", "table_5_4(12), length_reference_mm 100".into(), StudyConfig { length_reference_mm: Some(100.0), ..StudyConfig::table_5_4(12) }, false);
    planes("t52-13", "StudyConfig::table_5_2(13)".into(), StudyConfig::table_5_2(13), false);
    planes("t52-20-declared-general", "table_5_2(20), planes declared general".into(), StudyConfig::table_5_2(20), true);
    planes("t54-100-noisy", "table_5_4(100), 0.001 mm probe, 0.005° joint noise".into(), noisy(StudyConfig::table_5_4(100)), false);
    planes("t52-101-noisy", "table_5_2(101), 0.001 mm probe, 0.005° joint noise".into(), noisy(StudyConfig::table_5_2(101)), false);
    planes(
        "small-3-gauge",
        "per_plane 12, calibration 8, table_5_4(3), length_reference_mm 100".into(),
        StudyConfig { per_plane: 12, calibration_per_plane: 8, volume_points: 20, length_reference_mm: Some(100.0), ..StudyConfig::table_5_4(3) },
        false,
    );
    planes("bench-180", "per_plane 61, calibration 60, table_5_4(1) (benches/identify.rs)".into(), StudyConfig { per_plane: 61, calibration_per_plane: 60, volume_points: 1, ..StudyConfig::table_5_4(1) }, false);
    // The full-pose problems of identify.rs, drawn the same way.
    let mut poses = |name: &str, robot: &str, seed: u64, lin: f64, ang: f64| {
        let (nominal, set) = match robot {
            "standard" => (puma560_standard(), ParamSet::full_pose_standard()),
            _ => (puma560_modified_with_base(), ParamSet::full_pose_with_base()),
        };
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let actual = nominal.perturbed(&ParamVector::uniform(set, lin, ang, &mut rng)).unwrap();
        let measurements = (0..30)
            .map(|_| {
                let q: [f64; 6] = std::array::from_fn(|_| round(rng.random_range(-1.5..1.5), 1e-12));
                let pose = actual.fk(&q);
                let t = pose.translation.vector;
                let r = pose.rotation.into_inner().coords;
                (q, [t.x, t.y, t.z].map(|v| round(v, 1e-9)), [r.w, r.x, r.y, r.z].map(|v| round(v, 1e-14)))
            })
            .collect();
        out.push(Dataset { name: name.into(), origin: format!("{robot} model, seed {seed}, errors ±{lin} mm / ±{ang} rad, 30 poses"), data: Data::Poses(PoseData { robot: robot.into(), measurements }) });
    };
    poses("pose-with-base-45", "with-base", 45, 1.0, 0.005);
    poses("pose-standard-41", "standard", 41, 0.5, 0.005);
    out
}

fn base_case(dataset: &str, model: &str, solver: Solver) -> Case {
    Case { dataset: dataset.into(), model: model.into(), solver, extra_params: vec![], fix_unseen_motions: true, alpha_relative: None, sigmoid_saturation: None }
}

fn cases(datasets: &[Dataset]) -> Vec<Case> {
    let mut out = Vec::new();
    for d in datasets {
        let models: Vec<&str> = match d.data {
            Data::Planes(_) => PlaneModel::ALL.iter().map(|m| m.name()).collect(),
            Data::Poses(_) => vec!["full-pose"],
        };
        for m in models {
            for s in Solver::ALL {
                out.push(base_case(&d.name, m, s));
            }
        }
    }
    // The options the identify tests use beyond the defaults.
    for s in Solver::ALL {
        out.push(Case { fix_unseen_motions: false, ..base_case("t54-15", "difference", s) });
        out.push(Case { extra_params: vec!["d2".into()], ..base_case("t54-19", "difference", s) });
    }
    out.push(Case { fix_unseen_motions: false, alpha_relative: Some(1e-3), ..base_case("t54-15", "difference", Solver::Rnn) });
    out.push(Case { sigmoid_saturation: Some(1e5), ..base_case("t54-11", "difference", Solver::Rnn) });
    out
}

fn run_case(case: &Case, datasets: &[Dataset]) -> Outcome {
    run_case_with(case, datasets, false)
}

/// [`run_case`], with the trust region started from the prior and sized by the
/// gain ratio (`SolveOptions::trust_region_from_prior`) if asked.
fn run_case_with(case: &Case, datasets: &[Dataset], trust_region_from_prior: bool) -> Outcome {
    let d = datasets.iter().find(|d| d.name == case.dataset).expect("case names a data set");
    let mut opts = SolveOptions { fix_unseen_motions: case.fix_unseen_motions, trust_region_from_prior, ..SolveOptions::default().with_solver(case.solver) };
    if let Some(a) = case.alpha_relative {
        opts.rnn.alpha_relative = a;
    }
    opts.rnn.sigmoid_saturation = case.sigmoid_saturation;
    let extra: Vec<_> = case.extra_params.iter().map(|p| p.parse().unwrap()).collect();
    let result = match &d.data {
        Data::Planes(p) => {
            let nominal = puma560_probe();
            let set = ParamSet::probe_position().with(&extra);
            let model: PlaneModel = case.model.parse().unwrap();
            let opts_p = PlaneOptions { model, ball_radius_mm: p.ball_radius_mm };
            PlaneProblem::new(&p.touch_set(), &nominal, &set, &opts_p).and_then(|problem| solve(&problem, &nominal, &opts))
        }
        Data::Poses(p) => {
            let (nominal, _) = p.nominal_and_set();
            solve(&p.problem(), &nominal, &opts)
        }
    };
    match result {
        Ok(r) => Outcome::Solved {
            termination: format!("{:?}", r.termination),
            iterations: r.iterations,
            errors: r.errors.iter().map(|(id, v)| (id.to_string(), v)).collect(),
            unseen: r.unseen_motions.iter().map(|m| m.direction.values.clone()).collect(),
        },
        Err(e) => Outcome::Refused { error: e.to_string() },
    }
}

/// The data with every joint reading moved by one unit in the last place:
/// up (`way` 0), down (1), or alternately (2).
fn perturbed(datasets: &[Dataset], way: usize) -> Vec<Dataset> {
    let mut out = datasets.to_vec();
    let mut k = 0usize;
    let mut ulp = |v: &mut f64| {
        let up = match way {
            0 => true,
            1 => false,
            _ => k % 2 == 0,
        };
        k += 1;
        // Towards or away from zero by one unit, whichever is up or down.
        let bits = v.to_bits();
        *v = f64::from_bits(if (up == (*v >= 0.0)) && *v != 0.0 { bits + 1 } else if *v != 0.0 { bits - 1 } else { bits });
    };
    for d in &mut out {
        match &mut d.data {
            Data::Planes(p) => p.touches.iter_mut().flat_map(|t| t.1.iter_mut()).for_each(&mut ulp),
            Data::Poses(p) => p.measurements.iter_mut().flat_map(|m| m.0.iter_mut()).for_each(&mut ulp),
        }
    }
    out
}

/// How two solved outcomes of one case differ: the largest parameter change
/// once any combination of the motions the data cannot see (`unseen`, from the
/// recorded answer) is taken out, angles counted at 1000 mm; and the largest
/// change of a predicted tip at the data's own configurations after the
/// alignment the data cannot tell apart.
fn difference(case: &Case, datasets: &[Dataset], a: &[(String, f64)], b: &[(String, f64)], unseen: &[Vec<f64>]) -> (f64, f64) {
    let d = datasets.iter().find(|d| d.name == case.dataset).unwrap();
    let set = ParamSet::new(a.iter().map(|(n, _)| n.parse().unwrap()));
    let weight = DVector::from_iterator(set.len(), set.iter().map(|id| if id.is_length() { 1.0 } else { 1000.0 }));
    let diff = DVector::from_iterator(set.len(), a.iter().zip(b).map(|((_, x), (_, y))| y - x)).component_mul(&weight);
    let params = if unseen.is_empty() {
        diff.amax()
    } else {
        // Least squares over the unseen directions (in the same weighted units).
        let u = DMatrix::from_fn(set.len(), unseen.len(), |i, k| unseen[k][i] * weight[i]);
        let c = u.clone().svd(true, true).solve(&diff, 1e-12).unwrap();
        (diff - u * c).amax()
    };
    let (nominal, joints, alignment) = match &d.data {
        Data::Planes(p) => (puma560_probe(), p.touches.iter().map(|t| t.1.map(f64::to_radians)).collect::<Vec<_>>(), if p.references.is_empty() { "similarity" } else { "rigid" }),
        Data::Poses(p) => (p.nominal_and_set().0, p.measurements.iter().map(|m| m.0).collect(), "none"),
    };
    let model = |e: &[(String, f64)]| nominal.perturbed(&ParamVector::new(set.clone(), e.iter().map(|x| x.1).collect())).unwrap();
    let v = probecal::study::volumetric::volumetric(&model(b), &model(a), &joints);
    let tips = match alignment {
        "similarity" => v.similarity.max,
        "rigid" => v.rigid.max,
        _ => v.raw.max,
    };
    (params, tips)
}

fn refusal_kind(error: &str) -> &str {
    error.split(':').next().unwrap_or(error)
}

fn reproducibility(case: &Case, datasets: &[Dataset], outcome: &Outcome) -> Reproducibility {
    let mut r = Reproducibility { iterations_stable: true, outcome_stable: true, ..Reproducibility::default() };
    for way in 0..3 {
        let other = run_case(case, &perturbed(datasets, way));
        match (outcome, &other) {
            (Outcome::Solved { termination: t0, iterations: i0, errors: e0, unseen }, Outcome::Solved { termination: t1, iterations: i1, errors: e1, .. }) => {
                r.iterations_stable &= t0 == t1 && i0 == i1;
                let (p, t) = difference(case, datasets, e0, e1, unseen);
                r.params_mm = r.params_mm.max(p);
                r.tips_mm = r.tips_mm.max(t);
            }
            (Outcome::Refused { error: a }, Outcome::Refused { error: b }) => r.outcome_stable &= refusal_kind(a) == refusal_kind(b),
            _ => r.outcome_stable = false,
        }
    }
    r
}

/// One JSON value per line: a reviewable diff when answers are recorded again.
fn write_fixture(f: &Fixture) {
    let mut s = String::from("{\n");
    s += &format!("\"recorded_by\": {},\n\"datasets\": [\n", serde_json::to_string(&f.recorded_by).unwrap());
    let lines: Vec<String> = f.datasets.iter().map(|d| serde_json::to_string(d).unwrap()).collect();
    s += &lines.join(",\n");
    s += "\n],\n\"answers\": [\n";
    let lines: Vec<String> = f.answers.iter().map(|a| serde_json::to_string(a).unwrap()).collect();
    s += &lines.join(",\n");
    s += "\n]\n}\n";
    let path = fixture_path();
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    std::fs::write(&path, s).unwrap();
}

/// Stable to rounding: 1e-9 mm; otherwise ten times what the recorded
/// identifier moved by itself.
fn bound(moved_by_itself: f64) -> f64 {
    if moved_by_itself <= 1e-10 { 1e-9 } else { (10.0 * moved_by_itself).max(1e-9) }
}

#[test]
fn every_solver_gives_the_recorded_answers() {
    let path = fixture_path();
    let record = std::env::var_os("PROBECAL_RECORD_ANSWERS").is_some();
    let stored: Option<Fixture> = std::fs::read_to_string(&path).ok().map(|t| serde_json::from_str(&t).expect("fixture parses"));
    let datasets = match &stored {
        Some(f) => f.datasets.clone(),
        // Through JSON and back: the answers are recorded on the values a later
        // run reads (the parser need not return the very double it was given).
        None if record => serde_json::from_str(&serde_json::to_string(&draw_datasets()).unwrap()).unwrap(),
        None => panic!("{} is missing; record it with PROBECAL_RECORD_ANSWERS=1", path.display()),
    };
    let cases = cases(&datasets);
    if record {
        let answers = cases
            .iter()
            .map(|c| {
                let outcome = run_case(c, &datasets);
                let reproducibility = reproducibility(c, &datasets, &outcome);
                Answer { case: c.clone(), outcome, reproducibility }
            })
            .collect();
        let recorded_by = std::env::var("PROBECAL_RECORD_ANSWERS").unwrap();
        write_fixture(&Fixture { recorded_by, datasets, answers });
        return;
    }
    let fixture = stored.unwrap();
    assert_eq!(fixture.answers.iter().map(|a| &a.case).collect::<Vec<_>>(), cases.iter().collect::<Vec<_>>(), "the fixture's cases are this test's cases");
    let mut failures = Vec::new();
    let (mut exact, mut worst_params, mut worst_tips) = (0, 0.0f64, 0.0f64);
    for a in &fixture.answers {
        let got = run_case(&a.case, &datasets);
        let r = a.reproducibility;
        match (&a.outcome, &got) {
            (Outcome::Solved { termination: t0, iterations: i0, errors: e0, unseen }, Outcome::Solved { termination: t1, iterations: i1, errors: e1, .. }) => {
                if r.iterations_stable && (t0 != t1 || i0 != i1) {
                    failures.push(format!("{:?}: {t0} after {i0} iterations, now {t1} after {i1}", a.case));
                }
                let (params, tips) = difference(&a.case, &datasets, e0, e1, unseen);
                if params <= 1e-9 && tips <= 1e-9 {
                    exact += 1;
                } else {
                    eprintln!("{} {} {}: parameters moved {params:.1e} mm (bound {:.1e}), tips {tips:.1e} mm (bound {:.1e})", a.case.dataset, a.case.model, a.case.solver, bound(r.params_mm), bound(r.tips_mm));
                }
                worst_params = worst_params.max(params);
                worst_tips = worst_tips.max(tips);
                if !(params <= bound(r.params_mm)) || !(tips <= bound(r.tips_mm)) {
                    failures.push(format!(
                        "{:?}: parameters moved {params:e} mm (bound {:e}), tips {tips:e} mm (bound {:e})",
                        a.case,
                        bound(r.params_mm),
                        bound(r.tips_mm)
                    ));
                }
            }
            (Outcome::Refused { error: x }, Outcome::Refused { error: y }) if refusal_kind(x) == refusal_kind(y) => {}
            (x, y) if !r.outcome_stable => eprintln!("{:?}: was {x:?}, now {y:?} (the recorded identifier flips here by itself)", a.case),
            (x, y) => failures.push(format!("{:?}: was {x:?}, now {y:?}", a.case)),
        }
    }
    eprintln!("{} recorded answers: {exact} within 1e-9 mm of the recorded one (parameters up to the unseen motions, and tips); largest parameter change {worst_params:e} mm, largest tip change {worst_tips:e} mm", fixture.answers.len());
    assert!(failures.is_empty(), "{} of {} answers changed:\n{}", failures.len(), fixture.answers.len(), failures.join("\n"));
}

/// The trust region started from the prior's reach and sized by the gain ratio
/// (`SolveOptions::trust_region_from_prior`) reaches the recorded answers of the
/// benchmark's 180 touches (every plane model, RNN and SVD) within the
/// fixture's own bound, in fewer outer iterations than the recorded ones (7
/// there; the stated-bound region holds the first four steps to 2 mm of tip
/// motion). On the noisy Table 5.4/5.2 sets it moves answers beyond the
/// bound (up to 3e-3 mm: the evidence widths are re-estimated along another
/// path), which is why it is not the default.
#[test]
fn the_prior_trust_region_reaches_the_recorded_answers_in_fewer_iterations() {
    let fixture: Fixture = serde_json::from_str(&std::fs::read_to_string(fixture_path()).expect("fixture")).expect("fixture parses");
    let mut checked = 0;
    for a in fixture.answers.iter().filter(|a| a.case.dataset == "bench-180" && a.case.solver != Solver::Lm) {
        let got = run_case_with(&a.case, &fixture.datasets, true);
        let (Outcome::Solved { iterations: i0, errors: e0, unseen, .. }, Outcome::Solved { termination, iterations: i1, errors: e1, .. }) = (&a.outcome, &got) else {
            panic!("{:?}: was {:?}, now {got:?}", a.case, a.outcome);
        };
        assert_eq!(termination, "Converged", "{:?}", a.case);
        assert!(i1 < i0, "{:?}: {i1} iterations, recorded {i0}", a.case);
        let (params, tips) = difference(&a.case, &fixture.datasets, e0, e1, unseen);
        let r = a.reproducibility;
        assert!(params <= bound(r.params_mm) && tips <= bound(r.tips_mm), "{:?}: parameters moved {params:e} mm (bound {:e}), tips {tips:e} mm (bound {:e})", a.case, bound(r.params_mm), bound(r.tips_mm));
        checked += 1;
    }
    assert_eq!(checked, 8, "four plane models, two solvers");
}
