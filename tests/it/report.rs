//! The calibration report: `probecal identify LOG --json --report DIR`
//! on a simulated touch log. The numbers in the HTML are the numbers in the
//! JSON; the figures are there as SVG and PNG; a failed threshold exits 4; and
//! headless Chromium loads the page and draws its plots.
//!
//! The browser test needs Debian's `chromium` (`.ci/run` installs it); without
//! it the test fails, unless `PROBECAL_SKIP_BROWSER=1` asks to skip it (for
//! developer machines without a browser; CI does not set it).

use std::path::{Path, PathBuf};
use std::process::Command;

const FIGURES: [&str; 4] = ["deviations", "plane", "rnn", "residuals"];

/// A simulated touch log (the thesis's Table 5.4 protocol, with probe noise),
/// 24 touches a plane of which 16 calibrate.
fn touch_log(dir: &Path) -> PathBuf {
    let log = dir.join("touches.jsonl");
    let o = Command::new(env!("CARGO_BIN_EXE_probecal"))
        .args(["simulate", "--per-plane", "24", "--calibration", "16", "--probe-noise-mm", "0.005", "--write-log"])
        .arg(&log)
        .output()
        .unwrap();
    assert!(o.status.success(), "simulate failed: {}", String::from_utf8_lossy(&o.stderr));
    log
}

/// A pass threshold the test log of [`touch_log`] passes (its predicted
/// near-plate RMS is about 0.7 mm), for the tests of the page rather than of
/// the verdict.
const PASSING_MM: &str = "2";

/// Runs `identify LOG --json --report DIR` plus `extra`; returns the exit code
/// and the JSON.
fn identify(log: &Path, report: &Path, extra: &[&str]) -> (Option<i32>, serde_json::Value) {
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).arg("identify").arg(log).arg("--json").arg("--report").arg(report).args(extra).output().unwrap();
    let json = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {} {}", String::from_utf8_lossy(&o.stdout), String::from_utf8_lossy(&o.stderr)));
    (o.status.code(), json)
}

/// Every `<span data-json="POINTER">TEXT</span>` of the page.
fn tagged_numbers(html: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut rest = html;
    while let Some(i) = rest.find("<span data-json=\"") {
        rest = &rest[i + 17..];
        let q = rest.find('"').unwrap();
        let pointer = rest[..q].to_string();
        let start = rest.find('>').unwrap() + 1;
        let end = rest.find("</span>").unwrap();
        out.push((pointer, rest[start..end].to_string()));
        rest = &rest[end..];
    }
    out
}

/// Checks every tagged number of the page against the JSON at its pointer,
/// to the decimals the page shows; returns them.
fn tagged_numbers_match_json(html: &str, json: &serde_json::Value) -> Vec<(String, String)> {
    let tagged = tagged_numbers(html);
    for (pointer, text) in &tagged {
        let v = json.pointer(pointer).unwrap_or_else(|| panic!("the page shows {pointer}, which is not in the JSON")).as_f64().unwrap_or_else(|| panic!("{pointer} is not a number in the JSON"));
        let decimals = text.split('.').nth(1).map_or(0, str::len);
        assert_eq!(text, &format!("{v:.decimals$}"), "{pointer}: page {text}, JSON {v}");
    }
    tagged
}

#[test]
fn report_numbers_are_the_json_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let log = touch_log(dir.path());
    let out = dir.path().join("report");
    // The page's numbers are under test, not the verdict: a threshold this
    // log passes. (Its predicted near-plate error is about 0.7 mm: Table 5.4's
    // errors, up to 2 mm and 0.02 rad, lie beyond the prior's 1 mm and
    // 0.01 rad, and no length reference fixes the scale.)
    let (code, json) = identify(&log, &out, &["--pass-mm", PASSING_MM]);
    assert_eq!(code, Some(0), "{}", json["verdict"]);
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    let tagged = tagged_numbers_match_json(&html, &json);
    // Everything the tables must show is among them: each plane's six
    // statistics, each parameter's value and σ, the verdict's accuracies.
    let shown = |p: &str| tagged.iter().any(|(q, _)| q == p);
    let planes = json["holdout"].as_array().unwrap();
    assert_eq!(planes.len(), 3);
    for i in 0..planes.len() {
        for when in ["before", "after"] {
            for k in ["avg", "stdev", "max"] {
                assert!(shown(&format!("/holdout/{i}/{when}/{k}")), "holdout {i} {when} {k} missing");
            }
        }
    }
    let params = json["parameters"].as_array().unwrap();
    assert_eq!(params.len(), json["errors"].as_object().unwrap().len());
    for (i, p) in params.iter().enumerate() {
        assert!(shown(&format!("/parameters/{i}/value")), "{p}");
        if !p["sigma"].is_null() {
            assert!(shown(&format!("/parameters/{i}/sigma")), "{p}");
        }
    }
    for k in ["before_max_mm", "after_max_mm", "before_rms_mm", "after_rms_mm", "pass_mm", "repeatability_mm", "noise_sigma_mm", "consistency_limit_mm"] {
        assert!(shown(&format!("/verdict/{k}")), "{k}");
    }
    // The verdict box's predicted rows: both volumes' expected RMS, its bound
    // and 95th percentile.
    for i in 0..2 {
        for k in ["rms_mm", "rms_bound_mm", "p95_mm"] {
            assert!(shown(&format!("/predicted_accuracy/{i}/{k}")), "predicted {i} {k}");
        }
    }
    assert!(html.contains("What was measured") && html.contains("What is predicted"));
    assert!(json["verdict"]["passed"].as_bool().unwrap());
    assert!(html.contains("PASSED"));
    // The unseen motions of a plane calibration (at least the shift along z0)
    // are listed.
    assert!(!json["report"]["unseen_motions"].as_array().unwrap().is_empty());
    assert!(shown("/report/unseen_motions/0/max_tip_displacement_mm"));
    // Each figure inline as SVG and beside the page as PNG.
    for f in FIGURES {
        assert!(html.contains(&format!("<figure id=\"fig-{f}\"><svg")), "figure {f} not inline");
        let png = std::fs::read(out.join(format!("{f}.png"))).unwrap_or_else(|e| panic!("{f}.png: {e}"));
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "{f}.png is not a PNG");
    }
    // Self-contained: nothing fetched from elsewhere.
    for bad in ["src=\"http", "href=\"http", "url(http", "<script", "<img", "<link"] {
        assert!(!html.contains(bad), "the page refers to {bad}");
    }
}

#[test]
fn a_failed_threshold_exits_4_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let log = touch_log(dir.path());
    let out = dir.path().join("report");
    // Probe noise of 5 µm leaves held-out deviations of micrometres: a
    // threshold of a tenth of a micrometre cannot be met.
    let (code, json) = identify(&log, &out, &["--pass-mm", "0.0001"]);
    assert_eq!(code, Some(4));
    assert!(!json["verdict"]["passed"].as_bool().unwrap());
    assert!(json["verdict"]["after_max_mm"].as_f64().unwrap() > 0.0001);
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    assert!(html.contains("NOT PASSED"));
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).arg("identify").arg(&log).args(["--pass-mm", "0"]).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--pass-mm"));
}

/// `--json`'s `predicted_accuracy`: a top-level list of `{name, rms_mm,
/// p95_mm, rms_bound_mm, confidence}` for the volumes `plates` and `box`, the
/// verdict's predicted figures the plates' entry; the terminal prints the
/// same rows and the verdict line says the bound in words.
#[test]
fn predicted_accuracy_json_shape_and_terminal_rows() {
    let dir = tempfile::tempdir().unwrap();
    let log = touch_log(dir.path());
    let (_, json) = identify(&log, &dir.path().join("report"), &[]);
    let list = json["predicted_accuracy"].as_array().unwrap_or_else(|| panic!("no predicted_accuracy list: {json}"));
    let names: Vec<&str> = list.iter().map(|p| p["name"].as_str().unwrap()).collect();
    assert_eq!(names, ["plates", "box"]);
    for p in list {
        let mut keys: Vec<&str> = p.as_object().unwrap().keys().map(String::as_str).collect();
        keys.sort();
        assert_eq!(keys, ["confidence", "name", "p95_mm", "rms_bound_mm", "rms_mm"], "{p}");
        let (rms, p95) = (p["rms_mm"].as_f64().unwrap(), p["p95_mm"].as_f64().unwrap());
        // A Gaussian tip error's 95 % point lies above its RMS (2.80 σ against
        // √3 σ per axis for an isotropic one); both are positive with noise.
        assert!(rms > 0.0 && p95 > rms && p95 < 3.0 * rms, "{p}");
        // The 95 % bound of one identification's RMS: above the expected RMS,
        // at most √(χ²₁'s 95 % point) = 1.96 times it (one direction carrying
        // all the error is the widest case; 2 allows the Monte Carlo its 1 %).
        let bound = p["rms_bound_mm"].as_f64().unwrap();
        assert!(bound > rms && bound <= 2.0 * rms, "{p}");
        assert_eq!(p["confidence"].as_f64(), Some(0.95), "{p}");
    }
    assert_eq!(json["verdict"]["predicted_rms_mm"], list[0]["rms_mm"]);
    assert_eq!(json["verdict"]["predicted_p95_mm"], list[0]["p95_mm"]);
    assert_eq!(json["verdict"]["predicted_rms_bound_mm"], list[0]["rms_bound_mm"]);
    assert_eq!(json["verdict"]["confidence"], list[0]["confidence"]);
    let statement = json["verdict"]["statement"].as_str().unwrap();
    assert!(statement.starts_with(&format!("95 % confident the 3-D error near the plates after calibration is at most {:.4} mm RMS", list[0]["rms_bound_mm"].as_f64().unwrap())), "{statement}");
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).arg("identify").arg(&log).output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    for (label, p) in [("near the plates", &list[0]), ("the touches' box, any hand pose", &list[1])] {
        let row = text.lines().find(|l| l.trim_start().starts_with(label) && l.contains(&format!("{:.4}", p["rms_mm"].as_f64().unwrap()))).unwrap_or_else(|| panic!("no predicted row {label}: {text}"));
        assert!(row.contains(&format!("{:.4}", p["p95_mm"].as_f64().unwrap())) && row.contains(&format!("{:.4}", p["rms_bound_mm"].as_f64().unwrap())), "{row}");
    }
    assert!(text.contains("What was measured") && text.contains("What is predicted"), "{text}");
}

/// The failure mode the verdict is there to catch: a threshold the held-out
/// plane deviation meets by a wide margin (it sees only each touch's error
/// across its plate) but the predicted 3-D accuracy near the plates does not.
/// The threshold is the geometric mean of the two figures of the same log, so
/// the held-out one is below it and the predicted one above it.
#[test]
fn a_tiny_plane_deviation_does_not_pass_a_large_predicted_error() {
    let dir = tempfile::tempdir().unwrap();
    let log = touch_log(dir.path());
    let (code, json) = identify(&log, &dir.path().join("first"), &["--pass-mm", PASSING_MM]);
    assert_eq!(code, Some(0), "{}", json["verdict"]);
    let held_out = json["verdict"]["after_max_mm"].as_f64().unwrap();
    let predicted = json["verdict"]["predicted_rms_mm"].as_f64().unwrap();
    assert!(predicted > 2.0 * held_out, "this log's predicted 3-D error {predicted} is not well above its held-out deviation {held_out}");
    let pass = format!("{}", (held_out * predicted).sqrt());
    let (code, json) = identify(&log, &dir.path().join("second"), &["--pass-mm", &pass]);
    assert_eq!(code, Some(4), "{}", json["verdict"]);
    let v = &json["verdict"];
    assert!(!v["passed"].as_bool().unwrap() && v["consistent"].as_bool().unwrap(), "{v}");
    assert!(v["after_max_mm"].as_f64().unwrap() < v["pass_mm"].as_f64().unwrap(), "{v}");
    assert!(v["statement"].as_str().unwrap().contains("beyond the pass threshold"), "{v}");
}

/// The browser: `$PROBECAL_CHROMIUM`, or `chromium` / `chromium-browser` on
/// PATH or in /usr/bin.
fn chromium() -> Result<PathBuf, String> {
    if let Some(p) = std::env::var_os("PROBECAL_CHROMIUM") {
        let p = PathBuf::from(p);
        return if p.is_file() { Ok(p) } else { Err(format!("PROBECAL_CHROMIUM={} is not a file", p.display())) };
    }
    let path = std::env::var_os("PATH").unwrap_or_default();
    std::env::split_paths(&path)
        .chain([PathBuf::from("/usr/bin")])
        .flat_map(|d| ["chromium", "chromium-browser"].map(|n| d.join(n)))
        .find(|p| p.is_file())
        .ok_or_else(|| "chromium is not installed (looked for chromium and chromium-browser on PATH and in /usr/bin)".to_string())
}

fn headless(browser: &Path, profile: &Path) -> Command {
    let mut c = Command::new(browser);
    c.args(["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update", "--disable-sync", "--no-first-run", "--hide-scrollbars"]).arg(format!("--user-data-dir={}", profile.display()));
    c
}

#[test]
fn report_renders_in_headless_chromium() {
    let browser = match chromium() {
        Ok(b) => b,
        Err(why) if std::env::var("PROBECAL_SKIP_BROWSER").as_deref() == Ok("1") => {
            eprintln!("NOTICE: report_renders_in_headless_chromium skipped (PROBECAL_SKIP_BROWSER=1): {why}");
            return;
        }
        Err(why) => panic!("{why}: `apt-get install -y chromium` (Debian), name another browser with PROBECAL_CHROMIUM, or set PROBECAL_SKIP_BROWSER=1 to skip this test on a developer machine"),
    };
    let dir = tempfile::tempdir().unwrap();
    let log = touch_log(dir.path());
    let out = dir.path().join("report");
    let (code, _) = identify(&log, &out, &["--pass-mm", PASSING_MM]);
    assert_eq!(code, Some(0));
    let url = format!("file://{}", out.join("report.html").display());

    // The DOM as the browser built it: the whole page is there, and each
    // figure's SVG holds drawn elements.
    let o = headless(&browser, &dir.path().join("profile-dom")).arg("--dump-dom").arg(&url).output().unwrap();
    assert!(o.status.success(), "chromium --dump-dom failed: {}", String::from_utf8_lossy(&o.stderr));
    let dom = String::from_utf8_lossy(&o.stdout);
    assert!(dom.contains("Made by probecal"), "the page did not load to its end: {}", &dom[..dom.len().min(500)]);
    for f in FIGURES {
        let start = dom.find(&format!("id=\"fig-{f}\"")).unwrap_or_else(|| panic!("figure {f} missing from the DOM"));
        let body = &dom[start..start + dom[start..].find("</figure>").unwrap()];
        assert!(body.contains("<svg"), "figure {f} has no SVG in the DOM");
        let marks = ["<circle", "<polyline", "<rect", "<path"].iter().map(|m| body.matches(m).count()).sum::<usize>();
        let labels = body.matches("<text").count();
        assert!(marks > 20 && labels > 5, "figure {f}: {marks} drawn elements, {labels} labels");
    }
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(!stderr.contains("CONSOLE") && !stderr.contains("net::ERR"), "the page logged errors: {stderr}");

    // A screenshot: the page is drawn, with the plots' colours in it.
    let shot = dir.path().join("report.png");
    let o = headless(&browser, &dir.path().join("profile-shot")).arg(format!("--screenshot={}", shot.display())).arg("--window-size=1200,5200").arg(&url).output().unwrap();
    assert!(o.status.success(), "chromium --screenshot failed: {}", String::from_utf8_lossy(&o.stderr));
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(&shot).unwrap()));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    let channels = info.color_type.samples();
    let px: Vec<&[u8]> = buf[..info.buffer_size()].chunks(channels).collect();
    let near = |p: &[u8], c: [u8; 3]| p.iter().zip(c).all(|(a, b)| (*a as i32 - b as i32).abs() < 24);
    let non_white = px.iter().filter(|p| p[..3].iter().any(|v| *v < 230)).count();
    // The before points (orange) and after points (blue) of Figures 5.4/5.7.
    let orange = px.iter().filter(|p| near(p, [214, 96, 40])).count();
    let blue = px.iter().filter(|p| near(p, [31, 102, 170])).count();
    assert!(non_white > px.len() / 50, "the screenshot is almost blank: {non_white} of {} pixels drawn", px.len());
    assert!(orange > 500 && blue > 500, "the plots' colours are missing from the screenshot: {orange} orange, {blue} blue pixels");
}

/// The default `probecal run --sim` (README's first command): the two-arm
/// designed plan (scripts/plans/realistic-two-arms-designed.toml) on the
/// realistic-two-arms world, scenario seed 56, plan seed 11. Every designed
/// touch is collected, and the run PASSES at the default 0.2 mm because its
/// 95 % bound is below it; the truth, known in simulation, lies within the
/// bound. Measured on this run (release build): true rigid-aligned RMS after
/// calibration 0.1022 mm near the plates and 0.1406 over the box, predicted
/// 0.1030 with its bound 0.1668 (on the simulator before, whose motions
/// stopped part-way kept 0.71 of the arm's repeatability: 0.056, 0.12, 0.080
/// and 0.13). The README quotes 0.10, 0.14, 0.10 and 0.17: held within 25 %.
#[test]
fn the_default_run_passes_on_the_designed_two_arm_plan() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).args(["run", "--sim", "--json"]).arg("--out").arg(&out).output().unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "the default run does not pass: {stderr}");
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stdout)));
    let c = &json["collection"];
    assert_eq!((c["recorded"].as_u64(), c["given_up"].as_u64()), (Some(220), Some(0)), "every designed touch: {c}");
    assert_eq!(json["volumetric"]["scenario_seed"], 56, "realistic-two-arms.toml's seed");
    let volumes = json["volumetric"]["volumes"].as_array().unwrap();
    let after = |i: usize| volumes[i]["after"]["rigid"]["rms"].as_f64().unwrap();
    let predicted = json["predicted_accuracy"].as_array().unwrap();
    assert_eq!(predicted[0]["name"], "plates");
    let (expected, bound) = (predicted[0]["rms_mm"].as_f64().unwrap(), predicted[0]["rms_bound_mm"].as_f64().unwrap());
    for (what, got, quoted) in [("true near the plates", after(0), 0.10), ("true over the box", after(1), 0.14), ("predicted near the plates", expected, 0.10), ("its 95 % bound", bound, 0.17)] {
        assert!((got - quoted).abs() <= 0.25 * quoted, "{what}: {got} mm, the README quotes {quoted}");
    }
    assert!(after(0) <= bound, "the truth {} mm lies beyond the bound {bound} mm the verdict passed on", after(0));
    assert_eq!(json["verdict"]["passed"], true, "{}", json["verdict"]);
    assert!(out.join("report.html").is_file() && out.join("params.json").is_file(), "no report or model in {}", out.display());
}

/// `probecal run --sim` on the random plan of Appendix 5 (the realistic
/// scenario and scripts/plans/realistic-step-plate.toml, 60 touches on each
/// plate and 20 on each step face): the report shows the true volumetric
/// accuracy and the collection, in the page, in `--json` and on the
/// terminal, and the page's numbers are the JSON's.
#[test]
fn run_sim_report_shows_volumetric_accuracy_and_collection() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let root = env!("CARGO_MANIFEST_DIR");
    let o = Command::new(env!("CARGO_BIN_EXE_probecal"))
        .args(["run", "--sim", "--json"])
        .arg("--scenario")
        .arg(format!("{root}/mocks/scenarios/realistic.toml"))
        .arg("--plan")
        .arg(format!("{root}/scripts/plans/realistic-step-plate.toml"))
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    // Collected and identified: 0 passed, 4 not passed (the verdict follows
    // the predicted accuracy, checked in run::run_sim_then_replay).
    assert!(matches!(o.status.code(), Some(0 | 4)), "run --sim failed: {stderr}");
    let json: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&o.stdout)));
    let html = std::fs::read_to_string(out.join("report.html")).unwrap();
    let tagged = tagged_numbers_match_json(&html, &json);
    let shown = |p: &str| tagged.iter().any(|(q, _)| q == p);
    // The verdict box: predicted RMS and 95 % per volume, the true rigid-aligned
    // RMS and maximum beside them.
    for i in 0..2 {
        for k in ["rms_mm", "rms_bound_mm", "p95_mm"] {
            assert!(shown(&format!("/predicted_accuracy/{i}/{k}")), "predicted {i} {k} not on the page");
        }
        for k in ["rms", "max"] {
            assert!(shown(&format!("/volumetric/volumes/{i}/after/rigid/{k}")), "true {i} {k} not on the page");
        }
    }
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(!text.contains("What is predicted"), "--json prints JSON only");

    let v = &json["volumetric"];
    assert!(v.is_object(), "no volumetric accuracy in a --sim run: {stderr}");
    assert_eq!(v["scenario_seed"], 56, "realistic.toml's seed");
    let volumes = v["volumes"].as_array().unwrap();
    assert_eq!(volumes.iter().map(|x| x["name"].as_str().unwrap()).collect::<Vec<_>>(), ["plates", "box"]);
    for (i, vol) in volumes.iter().enumerate() {
        assert!(vol["configurations"].as_u64().unwrap() >= 400, "{vol}");
        for when in ["before", "after"] {
            for kind in ["raw", "rigid", "similarity"] {
                for k in ["rms", "max"] {
                    assert!(shown(&format!("/volumetric/volumes/{i}/{when}/{kind}/{k}")), "{i} {when} {kind} {k} not on the page");
                }
            }
        }
    }
    let f = |i: usize, when: &str, kind: &str| volumes[i][when][kind]["rms"].as_f64().unwrap();
    for (i, vol) in volumes.iter().enumerate() {
        eprintln!("{} RMS (mm): before raw {:.4} rigid {:.4}; after raw {:.4} rigid {:.4} similarity {:.4}", vol["name"], f(i, "before", "raw"), f(i, "before", "rigid"), f(i, "after", "raw"), f(i, "after", "rigid"), f(i, "after", "similarity"));
    }
    // Measured on this run (seeds 56 and 11, RMS mm) under the MAP rule with
    // the prior's widths from the touches, the touches where the agent's
    // check before each approach lets them go: near the plates before rigid
    // 2.17; after rigid 0.112. Over the touches' box with any hand pose:
    // before rigid 5.63, after 0.659. (On the simulator before, whose motions
    // stopped part-way kept 0.71 of the arm's repeatability: 0.242 and
    // 0.422; with the touches of the check that let the controller refuse
    // approaches: 0.106 and 0.434; under the given prior 0.118 and 0.364;
    // before the MAP rule 0.33 and 0.98: each one draw of the noise, see the
    // README's ten-seed table, whose seeds give 0.11–0.34 near the plates.)
    // The README quotes 0.11 and 0.65: held within 25 % below.
    //
    // The raw figure after keeps an offset: a shift of every tip along z0 (d1)
    // is among what plate touches cannot see (the report lists it), and the
    // identified d1 lands anywhere within its σ of about 1.5 mm; so raw must
    // only beat raw before. The rigid alignment takes out such a base offset
    // and is the fair figure: it must drop to well below before — a third or
    // less (measured: a nineteenth near the plates, a ninth over the box) — and
    // near the plates below 0.6 mm (measured 0.11; what remains is the arm's
    // 0.002° joint noise, which 220 touches do not average out: 0.05 mm
    // without it, 0.10 mm with 440 touches, scripts/plans/realistic-thorough.toml).
    for (i, vol) in volumes.iter().enumerate() {
        assert!(f(i, "after", "raw") < f(i, "before", "raw"), "{vol}");
        assert!(f(i, "after", "rigid") < f(i, "before", "rigid") / 3.0, "{vol}");
        assert!(f(i, "after", "similarity") <= f(i, "after", "rigid") + 1e-9, "a similarity fits at least as well as a rigid motion: {vol}");
    }
    assert!(f(0, "after", "rigid") < 0.6, "{}", volumes[0]);
    for (i, quoted) in [(0, 0.11), (1, 0.65)] {
        let after = f(i, "after", "rigid");
        assert!((after - quoted).abs() <= 0.25 * quoted, "{}: {after} mm after, the README quotes {quoted}", volumes[i]["name"]);
    }
    // The predicted accuracy the verdict reads, near the plates: 0.303 mm RMS
    // on this run (README: 0.30), conservative against the true 0.112 here.
    let predicted = json["predicted_accuracy"][0]["rms_mm"].as_f64().unwrap();
    assert!((predicted - 0.30).abs() <= 0.25 * 0.30, "predicted {predicted} mm, the README quotes 0.30");
    // Its 95 % bound, which decides: 0.538 mm on this run (README: 0.54).
    let bound = json["predicted_accuracy"][0]["rms_bound_mm"].as_f64().unwrap();
    assert!((bound - 0.54).abs() <= 0.25 * 0.54, "the bound {bound} mm, the README quotes 0.54");
    // The unseen offset: raw after is well above rigid after near the plates.
    assert!(f(0, "after", "raw") > 2.0 * f(0, "after", "rigid"), "{}", volumes[0]);

    // The collection: every plate of the plan, its planned and recorded
    // touches, and the session's timing and edge brackets.
    let c = &json["collection"];
    assert_eq!(c["strategy"], "edge-search", "the plan's");
    let plates = c["plates"].as_array().unwrap();
    assert_eq!(plates.len(), 5, "{c}");
    let recorded: u64 = plates.iter().map(|p| p["recorded"].as_u64().unwrap()).sum();
    assert_eq!(recorded, c["recorded"].as_u64().unwrap());
    for p in plates {
        // scripts/plans/realistic-step-plate.toml: 60 a plate, 20 a step face.
        let planned = if p["plane"].as_str().unwrap().starts_with("step") { 20 } else { 60 };
        assert_eq!(p["planned"], planned, "{p}");
        assert_eq!(p["recorded"].as_u64().unwrap() + p["given_up"].as_u64().unwrap(), planned, "{p}");
        // The edge search brackets the trigger to the plan's 0.004 mm (a
        // touch whose bisection is cut short by noise may end wider).
        assert!(p["resolution_median_mm"].as_f64().unwrap() <= 0.004 + 1e-9, "{p}");
        assert!(p["resolution_max_mm"].as_f64().unwrap() >= p["resolution_median_mm"].as_f64().unwrap(), "{p}");
    }
    // The failure records are the indices given up and the redraws (an
    // attempt that failed before a new location was drawn, which says so).
    let given: std::collections::BTreeSet<u64> =
        c["failures"].as_array().unwrap().iter().filter(|f| !f["reason"].as_str().unwrap().contains("a new location is drawn")).map(|f| f["index"].as_u64().unwrap()).collect();
    assert_eq!(given.len() as u64, c["given_up"].as_u64().unwrap(), "{c}");
    // Before each approach the agent follows the touch's straight lines as
    // the controller will (from the arm's joints, the wrist solution nearest
    // them, down to the deepest the search may go, 1° inside the limits), and
    // redraws a location that fails without moving: the controller itself
    // refuses (almost) nothing. Measured from this run's log (failure
    // records whose reason is the controller's *Joint limit*): before that
    // check 40 attempts, 38 of the 42 redraws and both indices given up (35
    // approaches, 5 search steps; 34 on the x plate); with it 0 of the 52
    // redraws and 2 given up, every one the check's own.
    let log = std::fs::read_to_string(out.join("touches.jsonl")).unwrap();
    let reasons: Vec<&str> = log.lines().filter(|l| l.contains("\"kind\":\"failure\"")).collect();
    let refused = reasons.iter().filter(|l| l.contains("*Joint limit*")).count();
    let checked = reasons.iter().filter(|l| l.contains("is not reachable: the straight line")).count();
    assert!(refused <= 2, "{refused} attempts refused by the controller with *Joint limit* (measured 0): {reasons:#?}");
    assert!(checked > 0, "no location failed the agent's check, so the check is not what kept the controller from refusing: {reasons:#?}");
    let session = &c["session"];
    assert!(session["wall_s_per_touch"].as_f64().unwrap() > 0.0, "{c}");
    // The simulated controller's own clock over the session, per touch: above
    // the 2 s a touch cannot go below (an approach, one descent, a retract and
    // one reading, spec §7.1's costs) and below the thesis cycle's 11 s a
    // touch (`cargo bench --bench strategies`: 10.0 s the cycle, 11.0 with
    // locating the plates, for Appendix 5 on this plan).
    let sim = session["sim_s_per_touch"].as_f64().unwrap_or_else(|| panic!("no controller clock in {session}"));
    assert!(sim > 2.0 && sim < 11.0, "{sim} simulated s per touch");
    assert!(shown("/collection/session/wall_s_per_touch") && shown("/collection/session/sim_s_per_touch") && shown("/collection/plates/0/resolution_median_mm"));
    assert!(html.contains("<table id=\"collection\">") && html.contains("<table id=\"volumetric\">"));

    // The terminal's version of the same, from `identify` on the run's log.
    let o = Command::new(env!("CARGO_BIN_EXE_probecal")).arg("identify").arg(out.join("touches.jsonl")).output().unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("True volumetric accuracy") && stdout.contains("Collection: strategy edge-search"), "{stdout}");
    let rigid_after = format!("{:.4}", f(0, "after", "rigid"));
    assert!(stdout.lines().any(|l| l.starts_with("rigid") && l.contains(&rigid_after)), "{stdout}");
}

/// A reader that closes early (`probecal identify LOG --report DIR | head`)
/// ends the printing, not the command: no panic, the command's own exit code
/// (4: this log's prediction is not passed), and the report is still written.
#[test]
fn a_closed_pipe_still_writes_the_report() {
    let dir = tempfile::tempdir().unwrap();
    let report = dir.path().join("report");
    let log = format!("{}/tests/data/run-sim-seeds/seed-1.jsonl", env!("CARGO_MANIFEST_DIR"));
    let report_arg = report.display().to_string();
    let (code, stderr) = crate::probecal_with_stdout_closed(&["identify", &log, "--report", &report_arg]);
    assert_eq!(code, Some(4), "{stderr}");
    assert!(report.join("report.html").exists(), "{stderr}");
}
