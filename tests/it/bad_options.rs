//! Values no command can use are refused with exit 2 and a message naming the
//! flag, never a panic (exit 101) and never a result computed from them: the
//! cases a review of every command's options found handled badly.

use std::path::Path;
use std::process::{Command, Output};

fn probecal(args: &[&str]) -> Output {
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).args(args).output().expect("run probecal");
    assert!(!String::from_utf8_lossy(&o.stderr).contains("panicked"), "{args:?} panicked: {}", String::from_utf8_lossy(&o.stderr));
    o
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// The 180-touch log of the benchmarks (`simulate --per-plane 61 --calibration 60`).
fn log_in(dir: &Path) -> String {
    let log = dir.join("touches.jsonl");
    let o = probecal(&["simulate", "--per-plane", "61", "--calibration", "60", "--write-log", log.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    log.to_str().unwrap().to_string()
}

/// The parameter file `identify --write-model` writes for that log: the
/// params.json `compensate` and `export` read.
fn params_in(dir: &Path) -> std::path::PathBuf {
    let log = log_in(dir);
    let model = dir.join("model");
    let o = probecal(&["identify", &log, "--write-model", model.to_str().unwrap()]);
    assert!(matches!(o.status.code(), Some(0 | 4)), "{}", stderr(&o));
    model.join("params.json")
}

#[test]
fn identify_refuses_a_prior_too_narrow_to_mean_anything() {
    let dir = tempfile::tempdir().unwrap();
    let log = log_in(dir.path());
    // Below the evidence loop's floor of 1e-9 these panicked (clamp with
    // min > max) under every solver.
    for (flag, v) in [("--prior-mm", "1e-10"), ("--prior-deg", "1e-8")] {
        let o = probecal(&["identify", &log, flag, v]);
        assert_eq!(o.status.code(), Some(2), "{flag} {v}: {}", stderr(&o));
        assert!(stderr(&o).contains(&format!("{flag} must be at least")), "{}", stderr(&o));
    }
}

#[test]
fn identify_refuses_a_set_the_touches_cannot_see_at_all() {
    let dir = tempfile::tempdir().unwrap();
    let log = log_in(dir.path());
    // d1 alone is the shift along z0 no plate touch sees (the report names it
    // an unseen motion): nothing is left to identify. The RNN and the SVD
    // panicked on the empty matrix; LM printed "condition number inf".
    for solver in ["rnn", "svd", "lm"] {
        let o = probecal(&["identify", &log, "--params", "d1", "--solver", solver]);
        assert_eq!(o.status.code(), Some(2), "{solver}: {}", stderr(&o));
        assert!(stderr(&o).contains("nothing to identify") && stderr(&o).contains("d1"), "{solver}: {}", stderr(&o));
    }
}

#[test]
fn simulate_refuses_noise_it_would_have_to_bend() {
    let dir = tempfile::tempdir().unwrap();
    // NaN was simulated as no noise and recorded as null (a log that did not
    // read back); a negative σ likewise, recorded as given; inf panicked.
    for (flag, v) in [("--probe-noise-mm", "NaN"), ("--probe-noise-mm", "-1"), ("--probe-noise-mm", "inf"), ("--joint-noise-deg", "inf"), ("--length-reference-mm", "NaN")] {
        let log = dir.path().join("L.jsonl");
        let o = probecal(&["simulate", &format!("{flag}={v}"), "--write-log", log.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{flag} {v}: {}", stderr(&o));
        assert!(stderr(&o).contains(flag), "{flag} {v}: {}", stderr(&o));
        assert!(!log.exists(), "{flag} {v}: a log was written");
    }
}

/// A report that cannot be written (its directory is a file) costs the report,
/// not the identified model: params.json and the URDF and YAML are written
/// first.
#[test]
fn a_report_that_cannot_be_written_leaves_the_model_written() {
    let dir = tempfile::tempdir().unwrap();
    let log = log_in(dir.path());
    let not_a_dir = dir.path().join("not-a-dir");
    std::fs::write(&not_a_dir, "").unwrap();
    let model = dir.path().join("model");
    let o = probecal(&["identify", &log, "--report", not_a_dir.to_str().unwrap(), "--write-model", model.to_str().unwrap()]);
    assert_ne!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("writing the calibration report"), "{}", stderr(&o));
    for f in ["params.json", "calibrated.urdf", "calibrated.yaml"] {
        assert!(model.join(f).is_file(), "{f} not written: {}", stderr(&o));
    }
}

#[test]
fn compensate_refuses_what_does_not_compensate() {
    let dir = tempfile::tempdir().unwrap();
    let params = params_in(dir.path());
    let params = params.to_str().unwrap();
    let targets = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/listings/targets.lst");
    // Options under which no target can be compensated: refused outright.
    // Before, --mu inf diverged at every target and each was reported "ok",
    // exit 0, the listing holding the nominal joints as "compensated".
    for bad in [&["--mu", "inf"][..], &["--lambda", "inf"], &["--iterations", "0"]] {
        let mut args = vec!["compensate", "--params", params, targets];
        args.extend_from_slice(bad);
        let o = probecal(&args);
        assert_eq!(o.status.code(), Some(2), "{bad:?}: {}", stderr(&o));
    }
    // A step too small to move any target (μ 1e-300): every target refused as
    // not compensated, exit 4, and the written listing holds none of them.
    let out = dir.path().join("out.lst");
    let o = probecal(&["compensate", "--params", params, targets, "--mu", "1e-300", "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(4), "{}", stderr(&o));
    let table = String::from_utf8_lossy(&o.stdout);
    assert!(table.contains("REFUSED: not compensated") && !table.contains(" ok\n"), "{table}");
    let listing = std::fs::read_to_string(&out).unwrap();
    // Its precision points are the `#name` lines under the column heading.
    assert!(!listing.lines().any(|l| l.starts_with('#')), "uncompensated targets written: {listing}");
    // The defaults compensate them.
    let o = probecal(&["compensate", "--params", params, targets]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}

#[test]
fn export_refuses_to_write_one_file_over_another() {
    let dir = tempfile::tempdir().unwrap();
    let params = params_in(dir.path());
    let before = std::fs::read(&params).unwrap();
    let p = params.to_str().unwrap();
    let o = probecal(&["export", "--params", p, "--urdf", p]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("--params and --urdf name the same file"), "{}", stderr(&o));
    assert_eq!(std::fs::read(&params).unwrap(), before, "params.json was overwritten");
}

/// A touch repeated under a new index (a copy-paste into the log) is named by
/// the log's indices (it was named by its position among the calibration
/// touches, which the user cannot find in the file).
#[test]
fn identify_names_a_repeated_touch_by_its_indices() {
    let dir = tempfile::tempdir().unwrap();
    let log = log_in(dir.path());
    let text = std::fs::read_to_string(&log).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    assert!(lines[1].contains("\"index\":0,"), "{}", lines[1]);
    let copy = lines[1].replacen("\"index\":0,", "\"index\":100000,", 1);
    lines.insert(2, copy);
    std::fs::write(&log, lines.join("\n") + "\n").unwrap();
    let o = probecal(&["identify", &log]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("the touches of index 0 and 100000") && stderr(&o).contains("fit model"), "{}", stderr(&o));
}

/// A parameter file whose values no kinematic error can have (an angle in
/// degrees where radians belong, 1e300 mm) or with no error at all is refused
/// by compensate and export, naming the parameter: it was exported as a
/// "calibrated" robot, and compensate blamed every target as singular.
#[test]
fn implausible_or_empty_parameter_files_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let targets = concat!(env!("CARGO_MANIFEST_DIR"), "/scripts/listings/targets.lst");
    for (doc, says) in [(r#"{"errors":{"a2":0.3,"theta2":30.0}}"#, "errors.theta2 is 30 rad"), (r#"{"errors":{"a2":1e300}}"#, "errors.a2 is 1e300 mm"), (r#"{"errors":{}}"#, "is empty")] {
        let params = dir.path().join("p.json");
        std::fs::write(&params, doc).unwrap();
        let p = params.to_str().unwrap();
        let urdf = dir.path().join("c.urdf");
        for args in [vec!["compensate", "--params", p, targets], vec!["export", "--params", p, "--urdf", urdf.to_str().unwrap()]] {
            let o = probecal(&args);
            assert_eq!(o.status.code(), Some(2), "{doc} {args:?}: {}", stderr(&o));
            assert!(stderr(&o).contains(says), "{doc} {args:?}: {}", stderr(&o));
        }
        assert!(!urdf.exists(), "{doc}: a URDF was written");
    }
    // A real identification's file is read (the limits are far beyond it).
    let params = params_in(dir.path());
    let o = probecal(&["export", "--params", params.to_str().unwrap(), "--urdf", dir.path().join("ok.urdf").to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
}
