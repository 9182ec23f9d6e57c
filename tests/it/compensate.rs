//! Model-based compensation (thesis §7.3): the spiral path of
//! Eq. 7.22–7.27 and `probecal compensate`.

use probecal::compensate::path::{compensate_path, task_times};
use probecal::study::compensation::thesis_models;
use probecal::compensate::{RnnCompOptions, Stop};
use probecal::kinematics::presets::puma560_probe;
use probecal::kinematics::listing::Value;
use probecal::kinematics::{Listing, Location, ParamSet, ParamVector};
use std::process::{Command, Output};

/// §7.3.3: along the spiral (200 task points at 25 ms, RIGHT, ABOVE, UP), with
/// Table 4.2 as the calibrated model, Q = I and Λ = 0, the RNN brings every
/// point below 0.01 mm after two iterations ("decreased to near zero"). Here:
/// 4.13 mm at worst before, 0.10 mm after one, 0.0027 mm after two.
#[test]
fn rnn_path_compensation_below_0_01_mm_after_two_iterations() {
    let (nominal, calibrated) = thesis_models();
    let opts = RnnCompOptions::scalar(0.0, 1e6);
    let stop = Stop { max_iterations: 2, tol_mm: 0.0, tol_rad: 0.0, resolution_rad: 0.0 };
    let points = compensate_path(&nominal, &calibrated, &opts, &stop).expect("the spiral is reachable in RIGHT, ABOVE, UP");
    assert_eq!(points.len(), task_times().len());
    let worst = |k: usize| points.iter().map(|p| p.report.history[k].position_mm).fold(0.0, f64::max);
    let worst_rot = |k: usize| points.iter().map(|p| p.report.history[k].orientation_rad).fold(0.0, f64::max);
    assert!(worst(0) > 1.0, "the uncompensated path is millimetres off: {}", worst(0));
    assert!(worst(1) < 0.1 * worst(0), "one iteration: {}", worst(1));
    assert!(worst(2) < 0.01, "two iterations: {} mm", worst(2));
    // Orientation too: 0.043 rad before, below 1e-4 rad after two.
    assert!(worst_rot(2) < 1e-4 && worst_rot(0) > 1e-2, "{} {}", worst_rot(0), worst_rot(2));
}

fn probecal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_probecal")).args(args).output().expect("run probecal")
}

/// Errors of the kind an identification finds, on the probe model (§5.5): a few
/// tenths of a mm and mrad.
fn errors() -> ParamVector {
    let set = ParamSet::parse_list("a1,alpha1,theta2,a2,d3,alpha3,theta4,d4,alpha5,a6,d6,theta6").unwrap();
    ParamVector::new(set, vec![0.3, -0.0008, 0.0006, -0.4, 0.5, 0.0007, -0.0009, 0.6, 0.0005, 0.2, -0.3, 0.0010])
}

/// The identified errors as `probecal identify --json` writes them, and a
/// listing of two targets (each a transformation with its nominal precision
/// point) and one out of reach, in `dir`: `(params, listing, listing text)`.
fn compensate_inputs(dir: &std::path::Path) -> (std::path::PathBuf, std::path::PathBuf, String) {
    let params: serde_json::Map<String, serde_json::Value> = errors().iter().map(|(id, v)| (id.to_string(), serde_json::json!(v))).collect();
    let params_path = dir.join("params.json");
    std::fs::write(&params_path, serde_json::to_string(&serde_json::json!({"errors": params})).unwrap()).unwrap();
    let nominal = puma560_probe();
    let postures = [[10.0, -120.0, 150.0, 20.0, 40.0, 30.0], [-20.0, -70.0, 130.0, -15.0, -50.0, 60.0]];
    let mut text = String::from("; targets\n");
    for (k, p) in postures.iter().enumerate() {
        let loc = Location::from_pose(&nominal.fk(&p.map(f64::to_radians)));
        text += &format!("t{k} {loc}\n#t{k} {}\n", p.map(|v| v.to_string()).join(" "));
    }
    text += "far 2000 0 0 0 0 0\n";
    let listing_path = dir.join("targets.lst");
    std::fs::write(&listing_path, &text).unwrap();
    (params_path, listing_path, text)
}

/// The command writes precision points at which the calibrated robot reaches
/// the targets (to the listing's print resolution, 0.001° ≈ 0.015 mm at the
/// tool), reports the error before and after per point, and names the target
/// it cannot reach (exit 4) instead of passing it through.
#[test]
fn compensate_command_writes_a_loadable_listing_and_names_refusals() {
    let dir = tempfile::tempdir().unwrap();
    let (params_path, listing_path, text) = compensate_inputs(dir.path());
    let calibrated = puma560_probe().perturbed(&errors()).unwrap();
    let out_path = dir.path().join("out.lst");
    let o = probecal(&["compensate", "--params", params_path.to_str().unwrap(), listing_path.to_str().unwrap(), "-o", out_path.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(4), "{stdout}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(stdout.contains("far") && stdout.contains("unreachable"), "{stdout}");
    assert!(stdout.contains("not compensated (1): far"), "{stdout}");
    let out = Listing::parse(&std::fs::read_to_string(&out_path).unwrap()).expect("the output is a listing");
    assert_eq!(out.entries.len(), 2, "{out:?}");
    let targets = Listing::parse(&text).unwrap();
    for e in &out.entries {
        let Value::PrecisionPoint(j) = e.value else { panic!("precision points only: {e:?}") };
        let Some(Value::Transformation(loc)) = targets.entries.iter().find(|t| t.name == e.name && matches!(t.value, Value::Transformation(_))).map(|t| t.value) else { panic!() };
        let target = loc.to_pose();
        let reached = calibrated.fk(&j.to_rad());
        let before = calibrated.fk(&targets.entries.iter().find_map(|t| match t.value { Value::PrecisionPoint(p) if t.name == e.name => Some(p.to_rad()), _ => None }).unwrap());
        let d = (reached.translation.vector - target.translation.vector).norm();
        let d0 = (before.translation.vector - target.translation.vector).norm();
        assert!(d0 > 0.5 && d < 0.05, "{}: {d0} mm before, {d} mm after", e.name);
        // The table's row for the point says the same.
        let row = stdout.lines().find(|l| l.starts_with(&e.name)).unwrap();
        let cols: Vec<f64> = row.split_whitespace().skip(1).take(3).map(|v| v.parse().unwrap()).collect();
        assert!((cols[0] - d0).abs() < 0.05 && cols[2] < 0.01, "{row}");
    }
    // A correction limit below what the points need refuses them by name.
    let o = probecal(&["compensate", "--params", params_path.to_str().unwrap(), listing_path.to_str().unwrap(), "-o", out_path.to_str().unwrap(), "--max-correction-deg", "0.001"]);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(4));
    assert!(stdout.contains("t0") && stdout.contains("exceeds --max-correction-deg"), "{stdout}");
}

/// Bad input exits 2 and names the file and the line.
#[test]
fn compensate_bad_input_names_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let params = dir.path().join("p.json");
    let listing = dir.path().join("l.lst");
    std::fs::write(&params, "{\"errors\": {\"a2\": 0.1,\n \"a2x\": 3}}").unwrap();
    std::fs::write(&listing, "p1 1 2 3 4 5 6\np2 1 2 x 4 5 6\n").unwrap();
    let o = probecal(&["compensate", "--params", params.to_str().unwrap(), listing.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("p.json") && err.contains("a2x"), "{err}");
    std::fs::write(&params, "{\"errors\": {\"a2\": 0.1,\n oops}}").unwrap();
    let o = probecal(&["compensate", "--params", params.to_str().unwrap(), listing.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("p.json") && err.contains("line 2"), "{err}");
    std::fs::write(&params, "{\"errors\": {\"a2\": 0.1}}").unwrap();
    let o = probecal(&["compensate", "--params", params.to_str().unwrap(), listing.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("l.lst") && err.contains("line 2"), "{err}");
}

/// `compensate --json` prints one document built from the same reports as the
/// table: per target the same before/after errors (the table rounds to 4
/// decimals, hence the 5e-5 tolerance), the compensated joints of the listing
/// (written to `-o`, printed at 3 decimals), the refusal with its reason, and a
/// summary that names it.
#[test]
fn compensate_json_matches_the_table() {
    let dir = tempfile::tempdir().unwrap();
    let (params_path, listing_path, _) = compensate_inputs(dir.path());
    let (table_out, json_out) = (dir.path().join("a.lst"), dir.path().join("b.lst"));
    let args = |out: &std::path::Path| vec!["compensate".to_string(), "--params".into(), params_path.display().to_string(), listing_path.display().to_string(), "-o".into(), out.display().to_string()];
    let table = probecal(&args(&table_out).iter().map(String::as_str).collect::<Vec<_>>());
    let mut json_args = args(&json_out);
    json_args.push("--json".into());
    let json = probecal(&json_args.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(json.status.code(), Some(4), "a refusal exits 4 with --json too");
    let doc: serde_json::Value = serde_json::from_slice(&json.stdout).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&json.stdout)));
    let table = String::from_utf8_lossy(&table.stdout);
    assert_eq!(std::fs::read_to_string(&table_out).unwrap(), std::fs::read_to_string(&json_out).unwrap(), "same listing either way");
    let out = Listing::parse(&std::fs::read_to_string(&json_out).unwrap()).unwrap();
    let targets = doc["targets"].as_array().unwrap();
    assert_eq!(targets.len(), 3);
    for t in targets {
        let name = t["name"].as_str().unwrap();
        let row = table.lines().find(|l| l.split_whitespace().next() == Some(name)).unwrap_or_else(|| panic!("{name} in {table}"));
        match t["status"].as_str().unwrap() {
            "compensated" => {
                let cols: Vec<f64> = row.split_whitespace().skip(1).take(5).map(|v| v.parse().unwrap()).collect();
                let want = [&t["before"]["position_mm"], &t["before"]["orientation_deg"], &t["after"]["position_mm"], &t["after"]["orientation_deg"], &t["max_correction_deg"]];
                for (c, w) in cols.iter().zip(want) {
                    assert!((c - w.as_f64().unwrap()).abs() <= 5e-5, "{name}: table {row} vs JSON {t}");
                }
                let Some(Value::PrecisionPoint(j)) = out.entries.iter().find(|e| e.name == name).map(|e| e.value) else { panic!("{name} in the listing") };
                for (a, b) in j.0.iter().zip(t["compensated_joints_deg"].as_array().unwrap()) {
                    assert!((a - b.as_f64().unwrap()).abs() <= 5e-4, "{name}: {j:?} vs {t}");
                }
                assert_eq!(t["nominal_joints_deg"].as_array().unwrap().len(), 6);
            }
            "refused" => {
                assert_eq!(name, "far");
                assert!(t["reason"].as_str().unwrap().contains("unreachable") && row.contains("REFUSED"), "{t}");
                assert!(t["nominal_joints_deg"].is_null());
            }
            s => panic!("status {s}"),
        }
    }
    assert_eq!(doc["summary"]["targets"], 3);
    assert_eq!(doc["summary"]["compensated"], 2);
    assert_eq!(doc["summary"]["refused"], serde_json::json!(["far"]));
    assert!(doc["compensated_listing"].is_null(), "written to -o instead");
}
