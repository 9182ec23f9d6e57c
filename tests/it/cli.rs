//! The kinematics commands of the `probecal` binary: `fk`, `ik` and
//! `check-listing`, their output in the controller's units and their exit codes
//! (0 success, 1 no solution, 2 bad input; see `src/cli/mod.rs`).

use std::path::Path;
use std::process::{Command, Output};

fn probecal(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_probecal")).args(args).output().expect("run probecal")
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The example listing, relative to the package root (tests run there).
const LISTING: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/listings/probe_tool_fit.lst");
/// The TOOL offset the example listing was generated with (its comment lines).
const LISTING_TOOL: [f64; 3] = [4.75, -0.62, 301.86];

/// READY with the standard model (Table 4.1, TOOL (0, 0, 55)): the flange is at
/// (a3, d2, a2 + d4 + d6) = (−20.32, 149.09, 921.12) (derivation in
/// `presets::tests::ready_points_straight_up`), the tool 55 mm above it, and the
/// chain's rotation is the identity, which VAL writes O = 90, A = −90, T = 0.
#[test]
fn fk_of_ready() {
    let o = probecal(&["fk", "0", "-90", "90", "0", "0", "0", "--model", "standard"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let values: Vec<String> = stdout(&o).lines().nth(1).unwrap().split_whitespace().map(String::from).collect();
    assert_eq!(values, ["-20.32", "149.09", "976.12", "90.000", "-90.000", "0.000"]);
}

/// `ik` inverts what `fk` prints, to the print resolution (0.01 mm moves a joint
/// by about 0.01 mm / 400 mm = 0.0014°). The posture is LEFT, ABOVE, UP by the
/// indicators of `kinematics::inverse`: u = 431.8 cos(−60°) − 20.32 cos(100°) +
/// 433.07 sin(100°) = 646 mm > 0 (LEFT); ARM · (d4 c3 − a3 s3) = −(433.07 cos 160°
/// + 20.32 sin 160°) = 400 > 0 (ABOVE); cos J6 = cos 100° < 0 (UP).
#[test]
fn ik_inverts_fk() {
    let joints = ["25", "-60", "160", "-30", "40", "100"];
    let mut args = vec!["fk"];
    args.extend(joints);
    args.extend(["--tool", "1,2,150"]);
    let location = stdout(&probecal(&args)).lines().nth(1).unwrap().to_string();
    let mut args: Vec<&str> = vec!["ik", "--tool", "1,2,150", "--config", "LEFT,ABOVE,UP", "--"];
    args.extend(location.split_whitespace());
    let o = probecal(&args);
    assert!(o.status.success(), "{}", stderr(&o));
    let back: Vec<f64> = stdout(&o).lines().nth(2).unwrap().split_whitespace().map(|v| v.parse().unwrap()).collect();
    for (b, j) in back.iter().zip(joints) {
        assert!((b - j.parse::<f64>().unwrap()).abs() < 0.01, "{back:?} vs {joints:?}");
    }
}

/// A location 2 m away is out of reach in every configuration: exit 1, each line
/// says why.
#[test]
fn ik_all_of_an_unreachable_location() {
    let o = probecal(&["ik", "--all", "2000", "0", "0", "0", "90", "0"]);
    assert_eq!(o.status.code(), Some(1));
    let out = stdout(&o);
    assert_eq!(out.lines().count(), 8, "{out}");
    assert!(out.lines().all(|l| l.contains("no solution: out of reach")), "{out}");
}

#[test]
fn bad_input_exits_2() {
    for args in [
        &["fk", "1", "2", "3"][..],
        &["fk", "1", "2", "3", "4", "5", "nan"],
        &["ik", "1", "2", "3", "4", "5", "6", "--config", "RIGHT,UP"],
        &["ik", "1", "2", "3", "4", "5", "6", "--near", "1,2,x,4,5,6"],
        &["fk", "0", "0", "0", "0", "0", "0", "--tool", "1,2"],
        // A tool offset beyond 5 m (it printed inf).
        &["fk", "0", "0", "0", "0", "0", "0", "--tool", "1e308,0,0"],
        &["check-listing", "/nonexistent/listing.lst"],
    ] {
        let o = probecal(args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
    }
}

/// A malformed listing line: exit 2, the message names the file and the line.
#[test]
fn check_listing_names_the_bad_line() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.lst");
    std::fs::write(&path, "; two good lines, then a short one\np 1 2 3 4 5 6\n#p 0 -90 90 0 0 0\nq 1 2 3\n").unwrap();
    let o = probecal(&["check-listing", path.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = stderr(&o);
    assert!(err.contains(&format!("bad listing {}", path.display())) && err.contains("line 4: q needs 6 values (X Y Z O A T), found 3"), "{err}");
}

fn json(args: &[&str]) -> serde_json::Value {
    let o = probecal(args);
    assert!(o.status.success(), "{args:?}: {}", stderr(&o));
    serde_json::from_slice(&o.stdout).unwrap()
}

fn f(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap()
}

/// The example listing was made with TOOL (4.75, −0.62, 301.86) and print rounding
/// only. `--fit-tool` must recover that offset: print rounding is uniform in
/// ±0.005 mm (σ = 0.01/√12 = 0.0029 mm a coordinate), so over 24 pairs the fit's σ
/// is about 0.0029/√24 = 0.0006 mm; allow 0.005 mm and 5 reported σ.
#[test]
fn check_listing_fit_tool_recovers_the_offset() {
    let summary = json(&["check-listing", LISTING, "--fit-tool", "--json"]);
    assert_eq!(summary["pairs"], 24);
    let fit = &summary["fitted_tool"];
    for i in 0..3 {
        let (t, s) = (f(&fit["translation_mm"][i]), f(&fit["std_mm"][i]));
        assert!((t - LISTING_TOOL[i]).abs() < 0.005 && (t - LISTING_TOOL[i]).abs() < 5.0 * s, "component {i}: {t} ± {s}");
        assert!(s > 0.0002 && s < 0.002, "σ {s} is not what rounding gives");
    }
    // Residuals are the rounding alone: ≤ √3 · 0.005 mm per point.
    assert!(f(&summary["position_max_mm"]) < 0.0087, "{summary}");
    assert!(f(&summary["orientation_max_deg"]) < 0.002, "{summary}");
}

/// Against the model's own TOOL (5, 0, 302.34) every pair is off by the TOOL
/// difference turned by R6: |(0.25, 0.62, 0.48)| = 0.823 mm, within rounding.
#[test]
fn check_listing_with_the_wrong_tool_shows_the_difference() {
    let summary = json(&["check-listing", LISTING, "--json"]);
    let expected = (0.25f64.powi(2) + 0.62f64.powi(2) + 0.48f64.powi(2)).sqrt();
    assert!((f(&summary["position_rms_mm"]) - expected).abs() < 0.009, "{}", summary["position_rms_mm"]);
    assert!(summary["fitted_tool"].is_null());
    // And with `--tool` set to the true offset the discrepancy is rounding only.
    let summary = json(&["check-listing", LISTING, "--tool", "4.75,-0.62,301.86", "--json"]);
    assert!(f(&summary["position_max_mm"]) < 0.0087, "{summary}");
}

/// The thesis's real PUMA listing (Appendix 5, six pairs), through the binary:
/// `--fit-tool` finds a TOOL near (4.95, −0.03, 302.2) mm and every pair is then
/// reproduced to ≤ 0.12 mm and ≤ 0.02° (bounds and their sources in
/// `val2_convention.rs`, which checks the library functions the same way). The
/// text output says the same as the JSON.
#[test]
fn check_listing_reproduces_the_real_puma_listing() {
    use crate::val2_convention::{APPENDIX5, APPENDIX5_MAX_DEG, APPENDIX5_MAX_MM, APPENDIX5_TOOL_MM, APPENDIX5_TOOL_TOL_MM};
    let summary = json(&["check-listing", APPENDIX5, "--fit-tool", "--json"]);
    assert_eq!(summary["pairs"], 6);
    for i in 0..3 {
        let t = f(&summary["fitted_tool"]["translation_mm"][i]);
        assert!((t - APPENDIX5_TOOL_MM[i]).abs() < APPENDIX5_TOOL_TOL_MM, "TOOL component {i}: {t}");
        assert_eq!(f(&summary["tool_mm"][i]), t, "the check uses the fitted TOOL");
    }
    let per_pair = summary["per_pair"].as_array().unwrap();
    assert_eq!(per_pair.len(), 6);
    for d in per_pair {
        assert!(f(&d["position_mm"]) <= APPENDIX5_MAX_MM && f(&d["orientation_deg"]) <= APPENDIX5_MAX_DEG, "{d}");
    }
    let o = probecal(&["check-listing", APPENDIX5, "--fit-tool"]);
    assert!(o.status.success(), "{}", stderr(&o));
    let text = stdout(&o);
    let summary_line = text.lines().find(|l| l.starts_with("summary:")).unwrap_or_else(|| panic!("{text}"));
    let max_mm: f64 = summary_line.split("max ").nth(1).and_then(|s| s.split_whitespace().next()).unwrap().parse().unwrap();
    assert!(max_mm <= APPENDIX5_MAX_MM, "{summary_line}");
}

/// A location without its partner is reported, not fatal.
#[test]
fn check_listing_reports_unpaired_locations() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("partial.lst");
    let text = std::fs::read_to_string(Path::new(LISTING)).unwrap();
    let kept: String = text.lines().filter(|l| !l.starts_with("#loc[3]") && !l.starts_with("loc[5]")).map(|l| format!("{l}\n")).collect();
    std::fs::write(&path, kept).unwrap();
    let summary = json(&["check-listing", path.to_str().unwrap(), "--json"]);
    assert_eq!(summary["pairs"], 22);
    let unpaired: Vec<&str> = summary["unpaired"].as_array().unwrap().iter().map(|u| u["name"].as_str().unwrap()).collect();
    assert_eq!(unpaired, ["loc[3]", "#loc[5]"]);
    let o = probecal(&["check-listing", path.to_str().unwrap()]);
    assert!(stdout(&o).contains("unpaired: loc[3] (line"), "{}", stdout(&o));
}

/// Every option and argument of every subcommand says what it is in `--help`
/// (an option without a line of help is one a technician has to guess at).
#[test]
fn every_option_has_help() {
    use clap::CommandFactory;
    fn walk(cmd: &clap::Command, path: &str, missing: &mut Vec<String>) {
        for arg in cmd.get_arguments() {
            let builtin = matches!(arg.get_id().as_str(), "help" | "version");
            if !builtin && arg.get_help().is_none() && arg.get_long_help().is_none() {
                missing.push(format!("{path} {}", arg.get_long().map(|l| format!("--{l}")).unwrap_or_else(|| arg.get_id().to_string())));
            }
        }
        for sub in cmd.get_subcommands() {
            walk(sub, &format!("{path} {}", sub.get_name()), missing);
        }
    }
    let mut missing = Vec::new();
    walk(&probecal::cli::Cli::command(), "probecal", &mut missing);
    assert!(missing.is_empty(), "options without help: {missing:?}");
}

/// The defaults `simulate --help` states for the networks' training are the
/// ones the studies use (`study::accuracy_model`, `study::inverse_compensation`).
#[test]
fn simulate_help_states_the_training_defaults() {
    let help = stdout(&probecal(&["simulate", "--help"]));
    let pisigma = probecal::study::accuracy_model::AccuracyModelConfig::thesis(1).pisigma.epochs;
    let backprop = probecal::study::accuracy_model::AccuracyModelConfig::thesis(1).backprop.epochs;
    let inverse = probecal::study::inverse_compensation::InverseCompConfig::thesis(1).epochs;
    for (flag, epochs) in [("--pisigma-epochs", pisigma), ("--backprop-epochs", backprop), ("--epochs", inverse)] {
        let line = help.split(&format!("{flag} <")).nth(1).unwrap_or_else(|| panic!("{flag} not in {help}"));
        let text: String = line.split("\n  -").next().unwrap().split_whitespace().collect::<Vec<_>>().join(" ");
        assert!(text.contains(&format!("(default {epochs}")), "{flag}: {text}");
    }
}
