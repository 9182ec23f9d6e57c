//! Full-pose calibration with the CMM measuring cube (thesis §4.4–4.5):
//! the session file, the cube's pose from more than three points per face, and
//! the study's claims on simulated data with Table 4.5's true errors.

use nalgebra::Vector3;
use probecal::identify::cmm::{CmmFileError, CmmSession, HEADER};
use probecal::study::cmm::{self as cmm_study, CmmModel, CmmStudyConfig, table_4_5_errors};
use probecal::identify::{FullPoseProblem, Solver};
use probecal::kinematics::transform::{rot_x, rot_y, rot_z, trans};
use probecal::kinematics::{LinkParam, ParamId, ParamVector, pose_error};
use probecal::identify::cube::{cube_pose, cube_pose_from_faces};
use probecal::sim::{Cmm, MeasuringCube};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

fn noise_free(seed: u64) -> CmmStudyConfig {
    CmmStudyConfig { cmm_accuracy_mm: 0.0, ..CmmStudyConfig::thesis(seed) }
}

/// §4.4's grid: 3 × 4 × 3 points in 200 × 400 × 200 mm, eight orientations.
#[test]
fn cmm_grid_is_288_poses_in_the_volume() {
    let g = cmm_study::measurement_grid();
    assert_eq!(g.len(), 288);
    let lo = g.iter().fold(Vector3::repeat(f64::INFINITY), |a, p| a.inf(&p.translation.vector));
    let hi = g.iter().fold(Vector3::repeat(f64::NEG_INFINITY), |a, p| a.sup(&p.translation.vector));
    assert!((hi - lo - Vector3::new(200.0, 400.0, 200.0)).norm() < 1e-9, "{lo} {hi}");
    // Eight distinct orientations at each point.
    let o = cmm_study::grid_orientations();
    for i in 0..8 {
        for j in i + 1..8 {
            assert!(o[i].rotation.angle_to(&o[j].rotation) > 0.1);
        }
    }
}

/// A session written and read back is the same session, and gives the same
/// measured poses as the simulated CMM did.
#[test]
fn cmm_session_round_trips() {
    let cfg = CmmStudyConfig::thesis(2);
    let data = cmm_study::generate(&cfg).unwrap();
    let session = data.session(cfg.cube_side_mm);
    let back = CmmSession::parse(&session.to_csv()).unwrap();
    assert_eq!(back, session);
    let m = back.measurements().unwrap();
    assert_eq!(m.len(), 288);
    for ((q, t), p) in m.iter().zip(&data.poses) {
        assert_eq!(*q, p.joints);
        assert!(pose_error(t, &p.measured).norm() < 1e-12);
    }
}

/// Each malformed file names the line at fault.
#[test]
fn cmm_session_errors_name_the_line() {
    let good = |p: &str, j: &str| {
        let mut s = String::new();
        for (f, pts) in [("n", [[25.0, 0.0, 0.0], [25.0, 0.0, 10.0], [25.0, 10.0, 10.0]]), ("s", [[0.0, 25.0, 0.0], [10.0, 25.0, 0.0], [10.0, 25.0, 10.0]]), ("o", [[0.0, 0.0, 25.0], [0.0, 10.0, 25.0], [10.0, 10.0, 25.0]])] {
            for r in pts {
                s += &format!("{p},{j},{f},{},{},{}\n", r[0], r[1], r[2]);
            }
        }
        s
    };
    let head = format!("# a comment\ncube_side_mm,50\n{HEADER}\n");
    let ok = format!("{head}{}", good("1", "0,-90,90,0,0,0"));
    let s = CmmSession::parse(&ok).unwrap();
    // Eq. 4.26–4.32 on a cube centred at the origin with faces on the axes,
    // touches in the order of Eq. 4.26 (outward normals): the identity pose.
    assert!(pose_error(&s.poses[0].measured_pose(50.0).unwrap(), &probecal::kinematics::Pose::identity()).norm() < 1e-12);
    let line_of = |text: &str| match CmmSession::parse(text) {
        Err(CmmFileError::Line { line, why }) => (line, why),
        other => panic!("expected a line error, got {other:?}"),
    };
    // Header missing: line 2 holds the first row instead.
    assert_eq!(line_of(&format!("cube_side_mm,50\n{}", good("1", "0,0,0,0,0,0"))).0, 2);
    // Not a number: line 4 (comment, side, header, first row).
    let bad = ok.replacen("0,-90,90", "0,-9x,90", 1);
    let (line, why) = line_of(&bad);
    assert_eq!(line, 4);
    assert!(why.contains("j2_deg"), "{why}");
    // A face name that is not n, s or o, on the fifth row: line 8.
    let mut rows: Vec<String> = ok.lines().map(str::to_string).collect();
    rows[7] = rows[7].replace(",s,", ",q,");
    let (line, why) = line_of(&rows.join("\n"));
    assert_eq!(line, 8, "{why}");
    // Joints that change within a pose: line 5.
    let mut rows: Vec<String> = ok.lines().map(str::to_string).collect();
    rows[4] = rows[4].replacen("0,-90", "1,-90", 1);
    assert_eq!(line_of(&rows.join("\n")).0, 5);
    // Too few points on a face: the pose's first line (4).
    let mut rows: Vec<String> = ok.lines().map(str::to_string).collect();
    rows.remove(11);
    let (line, why) = line_of(&rows.join("\n"));
    assert_eq!(line, 4);
    assert!(why.contains("face o has 2"), "{why}");
    // Wrong field count on line 6.
    let mut rows: Vec<String> = ok.lines().map(str::to_string).collect();
    rows[5] += ",7";
    assert_eq!(line_of(&rows.join("\n")).0, 6);
    // A pose split by another: the line where it comes back (line 13 + 9 = 22).
    let split = format!("{ok}{}{}", good("2", "1,2,3,4,5,6"), good("1", "0,-90,90,0,0,0"));
    let (line, why) = line_of(&split);
    assert_eq!(line, 22, "{why}");
    // Collinear touches: the pose's first line.
    let collinear = ok.replace("25,10,10", "25,0,20");
    assert_eq!(line_of(&collinear).0, 4);
}

/// More than three points per face, by least squares: noise-free they give the
/// pose exactly; with the CMM's 4 µm, nine points per face give a better
/// orientation on average than three (the normal's error falls with the spread
/// and number of points).
#[test]
fn cube_pose_from_more_points_per_face() {
    let cube = MeasuringCube { side_mm: 50.0 };
    let pose = trans(-300.0, 80.0, -150.0) * rot_z(0.4) * rot_y(-0.8) * rot_x(1.2);
    let r = pose.rotation.to_rotation_matrix().into_inner();
    let (ex, ey, ez) = (r.column(0).into_owned(), r.column(1).into_owned(), r.column(2).into_owned());
    let c = pose.translation.vector;
    let mut rng = ChaCha8Rng::seed_from_u64(8);
    use rand::Rng;
    let mut face = |e: Vector3<f64>, f: Vector3<f64>, g: Vector3<f64>, noise: f64| -> Vec<Vector3<f64>> {
        // A 3 × 3 grid 30 mm across, ordered so that the first three follow
        // Eq. 4.26's orientation (0, d·g, d·g + d·f).
        let mut pts = vec![(0.0, 0.0), (0.0, 1.0), (1.0, 1.0)];
        pts.extend([(1.0, 0.0), (2.0, 0.0), (2.0, 1.0), (2.0, 2.0), (1.0, 2.0), (0.0, 2.0)]);
        pts.iter()
            .map(|(i, j)| {
                let n = Vector3::from_fn(|_, _| if noise > 0.0 { rng.random_range(-noise..=noise) } else { 0.0 });
                c + e * 25.0 + f * (15.0 * (i - 1.0)) + g * (15.0 * (j - 1.0)) + n
            })
            .collect()
    };
    let exact = [face(ex, ey, ez, 0.0), face(ey, ez, ex, 0.0), face(ez, ex, ey, 0.0)];
    let p = cube_pose_from_faces([&exact[0], &exact[1], &exact[2]], cube.side_mm).unwrap();
    assert!(pose_error(&p, &pose).norm() < 1e-10);
    let (mut three, mut nine) = (0.0, 0.0);
    for _ in 0..200 {
        let f = [face(ex, ey, ez, 0.004), face(ey, ez, ex, 0.004), face(ez, ex, ey, 0.004)];
        let p9 = cube_pose_from_faces([&f[0], &f[1], &f[2]], cube.side_mm).unwrap();
        let p3 = cube_pose_from_faces([&f[0][..3], &f[1][..3], &f[2][..3]], cube.side_mm).unwrap();
        nine += pose_error(&p9, &pose).fixed_rows::<3>(3).norm();
        three += pose_error(&p3, &pose).fixed_rows::<3>(3).norm();
    }
    assert!(nine < 0.7 * three, "nine {nine} three {three}");
    // The three-point path is cube_pose, the one the simulated CMM measures with.
    let t = Cmm { accuracy_mm: 0.004 }.touch(&cube, &pose, &mut rng);
    let a = cube_pose(&t, 50.0).unwrap();
    let b = cube_pose_from_faces([&t.n, &t.s, &t.o], 50.0).unwrap();
    assert_eq!(a, b);
}

/// Noise-free, the modified model with the base (Table 4.4, 28 parameters)
/// recovers every error of Table 4.5 — full poses determine all 28, nothing is
/// left unseen — and brings the test poses under 0.01 mm (the required bounds:
/// 1e-6 mm and 1e-9 rad; the iteration converges quadratically on zero-residual
/// data, far below its 1 nm / 1e-9 rad step tolerance).
#[test]
fn cmm_modified_model_recovers_table_4_5_noise_free() {
    let cfg = noise_free(3);
    let data = cmm_study::generate(&cfg).unwrap();
    let truth = table_4_5_errors();
    for (table, weights) in [("4.6", [1.0; 6]), ("4.7", FullPoseProblem::TABLE_4_7_WEIGHTS)] {
        let c = cmm_study::run_case(&cfg, &data, table, CmmModel::ModifiedWithBase, weights, &data.calibration).unwrap();
        assert!(c.report.was_successful(), "{:?}", c.report.termination);
        assert!(c.report.unseen_motions.is_empty() && c.report.undetermined.is_empty(), "{:?} {:?}", c.report.unseen_motions, c.report.undetermined);
        assert_eq!(c.report.determined_rank, 28);
        for ((id, got), want) in c.report.errors.iter().zip(&truth.values) {
            let bound = if id.is_length() { 1e-6 } else { 1e-9 };
            assert!((got - want).abs() < bound, "{table} {id}: {got} vs {want}");
        }
        assert!(c.test_after.position_mm.max < 0.01, "{:?}", c.test_after);
        // Table 4.5's errors are large enough to show before (thesis: 3.30 mm).
        assert!(c.test_before.position_mm.avg > 1.0, "{:?}", c.test_before);
    }
}

fn with_only(keep: impl Fn(ParamId) -> bool) -> ParamVector {
    let t = table_4_5_errors();
    let values = t.iter().map(|(id, v)| if keep(id) { v } else { 0.0 }).collect();
    ParamVector::new(t.set.clone(), values)
}

/// The standard D-H model with the base taken as error-free leaves a large
/// residual (thesis Table 4.3: 0.68 mm average after calibration). Where it
/// comes from, measured by taking Table 4.5's true errors apart (noise-free):
///
/// * without the base errors and β2, the standard model represents the true
///   robot exactly (its links 1–6 are the modified model's with β = 0): the
///   residual vanishes;
/// * the base errors alone (link 0: translations along world x and z and
///   rotations about them; the standard model's frame 0 is fixed and only θ1, d1
///   act about and along z0) leave a residual no solver removes;
/// * β2 alone (joint 3's axis tilted about y2) is expressible in the standard
///   model only through its singularity for parallel axes (§3.3): |α2| ≈ |β2| with
///   the common normal metres away (|d2|, |d3| > 1 m). Levenberg–Marquardt on the
///   directions determined at the nominal model leaves it as a residual; an
///   iteration run long enough fits it, with that absurd model.
#[test]
fn cmm_standard_model_leaves_a_large_residual_and_why() {
    let run = |truth: &ParamVector, solver: Solver, iterations: usize| {
        let mut cfg = noise_free(4);
        cfg.solver = solver;
        cfg.standard_max_iterations = iterations;
        // The plain solvers of Table 4.3: without a prior, which would hold
        // the metres-long slide along the parallel-axis singularity this test
        // shows.
        cfg.solve.prior = None;
        let data = cmm_study::generate_with(&cfg, truth).unwrap();
        cmm_study::run_case(&cfg, &data, "4.3", CmmModel::Standard, [1.0; 6], &data.calibration)
    };
    let after = |c: &cmm_study::CmmCase| c.test_after.position_mm.avg;
    let base = |id: ParamId| matches!(id, ParamId::Link { link: 0, .. });
    let beta2 = |id: ParamId| id == ParamId::link(2, LinkParam::Beta);
    // Table 4.3's set-up: RNN, the thesis's three iterations.
    let full = run(&table_4_5_errors(), Solver::Rnn, 3).unwrap();
    let neither = after(&run(&with_only(|id| !base(id) && !beta2(id)), Solver::Rnn, 3).unwrap());
    let base_only: Vec<f64> = Solver::ALL.iter().map(|&s| after(&run(&with_only(base), s, 20).unwrap())).collect();
    let beta_lm = after(&run(&with_only(beta2), Solver::Lm, 20).unwrap());
    let beta_long = run(&with_only(beta2), Solver::Svd, 20).unwrap();
    let d = |c: &cmm_study::CmmCase, n: &str| c.report.errors.get(n.parse().unwrap()).unwrap();
    eprintln!(
        "standard model, test dr avg after: all errors {:.4} mm (before {:.4}); without base and β2 {neither:.2e}; base only (rnn, svd, lm) {base_only:.4?}; β2 only: lm {beta_lm:.4}, svd × 20 {:.2e} with d2 = {:.0}, d3 = {:.0} mm, α2 = {:.5}",
        after(&full), full.test_before.position_mm.avg, after(&beta_long), d(&beta_long, "d2"), d(&beta_long, "d3"), d(&beta_long, "alpha2")
    );
    // Large: more than ten times the modified model's 0.01 mm bound and at least
    // a tenth of the error before calibration.
    assert!(after(&full) > 0.1 && after(&full) > 0.1 * full.test_before.position_mm.avg, "{:?}", full.test_after);
    // Representable errors come back to the modified model's bound.
    assert!(neither < 0.01, "{neither}");
    // The base errors: a residual of the order of the thesis's Table 4.3 with
    // every solver.
    assert!(base_only.iter().all(|&r| r > 0.1), "{base_only:?}");
    // β2: left as a residual near nominal, fitted only far along the singularity.
    assert!(beta_lm > 0.1, "{beta_lm}");
    assert!(after(&beta_long) < 0.01 && d(&beta_long, "d2").abs() > 1000.0 && d(&beta_long, "d3").abs() > 1000.0, "{:?}", beta_long.report.errors);
    assert!((d(&beta_long, "alpha2").abs() - 0.011).abs() < 1e-3, "α2 takes β2's tilt (Table 4.5: Δβ2 = −0.011 rad)");
}

/// Figure 4.10 with the CMM's 4 µm: the test RMS falls with the number of
/// calibration poses and flattens at the noise floor — the RMS of the true robot
/// against the same measured test poses, the CMM's own error, which no model can
/// go below.
#[test]
fn cmm_observation_study_falls_and_flattens() {
    let cfg = CmmStudyConfig { observation_counts: vec![8, 20, 60, 188], observation_subsets: 3, ..CmmStudyConfig::thesis(5) };
    let data = cmm_study::generate(&cfg).unwrap();
    let floor = cmm_study::pose_stats(&data.actual, &data.measurements(&data.test)).position_rms_mm;
    let pts = cmm_study::observation_study(&cfg, &data).unwrap();
    let rms: Vec<f64> = pts.iter().map(|p| p.rms_mm).collect();
    eprintln!("Figure 4.10: {:?} (floor {floor:.5} mm)", pts.iter().map(|p| (p.observations, p.rms_mm)).collect::<Vec<_>>());
    assert!(rms.windows(2).all(|w| w[1] < w[0]), "{rms:?}");
    // Falls: few poses give several times the floor.
    assert!(rms[0] > 3.0 * floor, "{rms:?} floor {floor}");
    // Flattens: from 60 to 188 poses it gains less than a tenth of what 8 to 60
    // gained, and ends within 20 % of the floor.
    assert!(rms[2] - rms[3] < 0.1 * (rms[0] - rms[2]), "{rms:?}");
    assert!(rms[3] < 1.2 * floor && rms[3] >= floor * 0.9, "{rms:?} floor {floor}");
}

/// The example of `protocols/cmm.md` parses and gives the identity pose.
#[test]
fn cmm_protocol_example_parses() {
    let doc = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/protocols/cmm.md")).unwrap();
    let example: String = doc.split("## Example").nth(1).unwrap().lines().filter_map(|l| l.strip_prefix("    ")).map(|l| format!("{l}\n")).collect();
    let s = CmmSession::parse(&example).unwrap();
    assert_eq!(s.poses.len(), 1);
    assert!(pose_error(&s.poses[0].measured_pose(s.cube_side_mm).unwrap(), &probecal::kinematics::Pose::identity()).norm() < 1e-12);
}

/// `probecal simulate --protocol cmm --json` on a short Figure 4.10, with the
/// session written and read back.
#[test]
fn cmm_simulate_cli() {
    let dir = tempfile::tempdir().unwrap();
    let session = dir.path().join("session.csv");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_probecal"))
        .args(["simulate", "--protocol", "cmm", "--json", "--observations", "10,120", "--subsets", "1", "--write-session"])
        .arg(&session)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    for t in ["table_4_3", "table_4_6", "table_4_7"] {
        assert!(v[t]["test_before"]["position_mm"]["avg"].as_f64().unwrap() > 1.0, "{t}");
    }
    // With the CMM's 4 µm, the modified model lands at the micrometre level.
    assert!(v["table_4_6"]["test_after"]["position_mm"]["max"].as_f64().unwrap() < 0.01);
    assert_eq!(v["figure_4_10"].as_array().unwrap().len(), 2);
    assert_eq!(v["figure_4_9"].as_array().unwrap().iter().map(|b| b["count"].as_u64().unwrap()).sum::<u64>(), 100);
    assert_eq!(CmmSession::read(&session).unwrap().poses.len(), 288);
}
