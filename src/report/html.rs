//! The report as one self-contained HTML page: no scripts, no external files,
//! the figures inline as SVG. Every number in its tables is wrapped in
//! `<span data-json="/json/pointer">`, naming the field of the `--json` output
//! it shows, so a test can check the page against the JSON.

use super::CalibrationReport;
use super::plots::Figure;
pub use super::escape::esc;
use std::fmt::Write;

/// A number from the JSON at `pointer`, shown with `decimals` decimals.
fn num(pointer: &str, v: f64, decimals: usize) -> String {
    format!("<span data-json=\"{}\">{v:.decimals$}</span>", esc(pointer))
}

const STYLE: &str = "body{font-family:'DejaVu Sans',Arial,sans-serif;max-width:1140px;margin:1.5em auto;padding:0 1em;color:#222}
h1{font-size:1.6em;margin-bottom:.2em}h2{font-size:1.25em;border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:1.6em}
table{border-collapse:collapse;margin:.6em 0}td,th{border:1px solid #ccc;padding:.25em .6em;text-align:right}th{background:#f2f2f2}
td.l,th.l{text-align:left}.sigma{color:#666;font-size:.85em}
.verdict{padding:.8em 1em;border-radius:6px;font-size:1.1em;margin:1em 0}.pass{background:#e3f4e1;border:2px solid #3a8f34}.fail{background:#fbe4e1;border:2px solid #b8342a}
figure{margin:1.2em 0}figure svg{max-width:100%;height:auto;border:1px solid #ddd}figcaption{color:#444;font-size:.9em;margin-top:.3em}
.warn{color:#8a5a00}";

/// The whole page.
pub fn page(r: &CalibrationReport, figures: &[Figure]) -> String {
    let mut s = String::new();
    let c = &r.context;
    let v = &r.verdict;
    let _ = write!(s, "<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>Calibration report: {}</title><style>{STYLE}</style></head><body>\n", esc(&c.plan));
    let _ = writeln!(s, "<h1>Calibration report</h1>");
    let _ = writeln!(s, "<table><tbody>");
    let seed = c.seed.map(|x| x.to_string()).unwrap_or_else(|| "not recorded".into());
    for (k, val) in [("robot", c.robot.clone()), ("plan", c.plan.clone()), ("seed", seed), ("scenario or port", c.source.clone()), ("touch log", c.log.clone()), ("date", c.date.clone()), ("solver, error model", format!("{}, {}", c.solver, c.model))] {
        let _ = writeln!(s, "<tr><th class=\"l\">{k}</th><td class=\"l\">{}</td></tr>", esc(&val));
    }
    let _ = writeln!(s, "</tbody></table>");

    // The verdict: what was measured, what is predicted, and in simulation
    // what is true.
    let _ = writeln!(s, "<h2>Verdict</h2>");
    let class = if v.passed { "pass" } else { "fail" };
    let word = if v.passed { "PASSED" } else { "NOT PASSED" };
    let _ = writeln!(s, "<div class=\"verdict {class}\" id=\"verdict\"><b>{word}</b>: {}</div>", esc(&v.statement));
    verdict_box(&mut s, r);
    let rep = &r.report;
    let _ = writeln!(
        s,
        "<p>Solver {} on the {} model: {} after {} iteration(s); {} calibration and {} test touches; residual RMS {} → {} mm; determined rank {} of {}; condition number {} (column-scaled).</p>",
        esc(rep.solver.name()),
        esc(&rep.model),
        if v.converged { "converged" } else { "did not converge" },
        rep.iterations,
        r.calibration_touches,
        r.test_touches,
        num("/report/residual_rms_initial", rep.residual_rms_initial, 6),
        num("/report/residual_rms_final", rep.residual_rms_final, 6),
        rep.determined_rank,
        rep.errors.set.len(),
        num("/report/condition_number", rep.condition_number, 1)
    );
    for w in &r.warnings {
        let _ = writeln!(s, "<p class=\"warn\">warning: {}</p>", esc(w));
    }

    collection(&mut s, r);

    // Table 5.6.
    let _ = writeln!(s, "<h2>Identified kinematic errors (Table 5.6)</h2>");
    let _ = writeln!(s, "<p>Each cell: the error, and below it its standard deviation σ. — : not identified (held at nominal).</p>");
    let cols = [("a", "Δa (mm)"), ("d", "Δd (mm)"), ("alpha", "Δα (rad)"), ("theta", "Δθ (rad)"), ("beta", "Δβ (rad)")];
    let _ = write!(s, "<table id=\"errors\"><thead><tr><th>link</th>");
    for (_, h) in cols {
        let _ = write!(s, "<th>{h}</th>");
    }
    let _ = writeln!(s, "</tr></thead><tbody>");
    let links: Vec<u8> = {
        let mut l: Vec<u8> = r.parameters.iter().filter_map(|p| p.link).collect();
        l.sort();
        l.dedup();
        l
    };
    for link in links {
        let _ = write!(s, "<tr><td>{link}</td>");
        for (col, _) in cols {
            match r.parameters.iter().enumerate().find(|(_, p)| p.link == Some(link) && p.column.as_deref() == Some(col)) {
                Some((i, p)) => {
                    let d = if p.unit == "mm" { 4 } else { 6 };
                    let sigma = p.sigma.map(|x| format!("({})", num(&format!("/parameters/{i}/sigma"), x, d))).unwrap_or_else(|| "(—)".into());
                    let _ = write!(s, "<td>{}<br><span class=\"sigma\">{sigma}</span></td>", num(&format!("/parameters/{i}/value"), p.value, d));
                }
                None => s.push_str("<td>—</td>"),
            }
        }
        let _ = writeln!(s, "</tr>");
    }
    let _ = writeln!(s, "</tbody></table>");
    let tool: Vec<(usize, &super::ParameterRow)> = r.parameters.iter().enumerate().filter(|(_, p)| p.link.is_none()).collect();
    if !tool.is_empty() {
        let _ = writeln!(s, "<table><thead><tr><th class=\"l\">tool parameter</th><th>error</th><th>σ</th></tr></thead><tbody>");
        for (i, p) in tool {
            let d = if p.unit == "mm" { 4 } else { 6 };
            let sigma = p.sigma.map(|x| num(&format!("/parameters/{i}/sigma"), x, d)).unwrap_or_else(|| "—".into());
            let _ = writeln!(s, "<tr><td class=\"l\">{} ({})</td><td>{}</td><td>{sigma}</td></tr>", esc(&p.id), esc(&p.unit), num(&format!("/parameters/{i}/value"), p.value, d));
        }
        let _ = writeln!(s, "</tbody></table>");
    }
    let _ = writeln!(s, "<h3>What the data cannot see</h3>");
    if rep.unseen_motions.is_empty() && rep.undetermined.is_empty() {
        let _ = writeln!(s, "<p>The data see every motion of the arm the parameters can express.</p>");
    } else {
        let _ = writeln!(s, "<p>Plane touches cannot detect these motions of the arm: along them the identified values above are not measured and may be off by any amount (in simulation, the volumetric accuracy below shows what that costs).</p><table id=\"unseen\"><thead><tr><th class=\"l\">motion</th><th>largest tip displacement (mm)</th><th class=\"l\">per</th><th class=\"l\">parameter combination</th></tr></thead><tbody>");
        for (i, m) in rep.unseen_motions.iter().enumerate() {
            let _ = writeln!(s, "<tr><td class=\"l\">{}</td><td>{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td></tr>", esc(&m.description), num(&format!("/report/unseen_motions/{i}/max_tip_displacement_mm"), m.max_tip_displacement_mm, 4), esc(&m.report_unit), esc(&m.combination()));
        }
        for d in &rep.undetermined {
            let _ = writeln!(s, "<tr><td class=\"l\" colspan=\"4\">undetermined by the data: {}</td></tr>", esc(&d.describe()));
        }
        let _ = writeln!(s, "</tbody></table>");
    }
    if !rep.correlated.is_empty() {
        let list: Vec<String> = rep.correlated.iter().enumerate().map(|(i, c)| format!("{} and {} ({})", c.a, c.b, num(&format!("/report/correlated/{i}/correlation"), c.correlation, 3))).collect();
        let _ = writeln!(s, "<p>Strongly correlated: {}.</p>", list.join("; "));
    }

    // Table 5.7.
    let _ = writeln!(s, "<h2>Accuracy on the held-out touches (Table 5.7)</h2>");
    if r.holdout.is_empty() {
        let _ = writeln!(s, "<p>No touches were held out: no test accuracy.</p>");
    } else {
        let _ = writeln!(s, "<p>Deviation (mm) of the {} held-out touches from the planes the {} calibration touches place, by the nominal model (before) and the identified one (after).</p>", r.test_touches, r.calibration_touches);
        let _ = write!(s, "<table id=\"holdout\"><thead><tr><th>(mm)</th>");
        for p in &r.holdout {
            let _ = write!(s, "<th>before d{}</th>", esc(&p.plane));
        }
        for p in &r.holdout {
            let _ = write!(s, "<th>after d{}</th>", esc(&p.plane));
        }
        let _ = writeln!(s, "</tr></thead><tbody>");
        for (label, key) in [("avg.", "avg"), ("stdev.", "stdev"), ("max.", "max")] {
            let _ = write!(s, "<tr><td class=\"l\">{label}</td>");
            for when in ["before", "after"] {
                for (i, p) in r.holdout.iter().enumerate() {
                    let st = if when == "before" { &p.before } else { &p.after };
                    let x = match key {
                        "avg" => st.avg,
                        "stdev" => st.stdev,
                        _ => st.max,
                    };
                    let _ = write!(s, "<td>{}</td>", num(&format!("/holdout/{i}/{when}/{key}"), x, 4));
                }
            }
            let _ = writeln!(s, "</tr>");
        }
        let _ = writeln!(s, "</tbody></table>");
    }

    volumetric(&mut s, r);
    super::designed::section(&mut s, r);

    let _ = writeln!(s, "<h2>Figures</h2>");
    if figures.is_empty() {
        let _ = writeln!(s, "<p>No data to plot.</p>");
    }
    for f in figures {
        let _ = writeln!(s, "<figure id=\"fig-{}\">{}<figcaption>{} (also {}.png beside this file)</figcaption></figure>", f.name, strip_xml_decl(&f.svg), esc(&f.caption), f.name);
    }
    let _ = writeln!(s, "<p class=\"sigma\">Made by probecal {}.</p></body></html>", env!("CARGO_PKG_VERSION"));
    s
}

fn strip_xml_decl(svg: &str) -> &str {
    match svg.find("<svg") {
        Some(i) => &svg[i..],
        None => svg,
    }
}

/// The agent's results: touches and failures per plate, strategy, timing,
/// probing resolution.
fn collection(s: &mut String, r: &CalibrationReport) {
    let c = &r.collection;
    let _ = writeln!(s, "<h2>Collection</h2>");
    let strategy = c.strategy.as_deref().map(|x| format!("strategy {}", esc(x))).unwrap_or_else(|| "strategy not recorded in the log".into());
    let target = c.edge_resolution_mm.map(|x| format!(", trigger edge sought to {} mm", num("/collection/edge_resolution_mm", x, 4))).unwrap_or_default();
    let _ = writeln!(s, "<p>Probing {strategy}{target}; {} touches recorded, {} touch indices given up. Probing resolution: the width of the last bracket around the trigger edge along the plate's normal.</p>", c.recorded, c.given_up);
    let _ = writeln!(s, "<table id=\"collection\"><thead><tr><th class=\"l\">plate</th><th>planned</th><th>recorded</th><th>given up</th><th>probing resolution, median (mm)</th><th>probing resolution, worst (mm)</th></tr></thead><tbody>");
    for (i, p) in c.plates.iter().enumerate() {
        let planned = p.planned.map(|x| x.to_string()).unwrap_or_else(|| "—".into());
        let res = |k: &str, x: Option<f64>| x.map(|x| num(&format!("/collection/plates/{i}/{k}"), x, 4)).unwrap_or_else(|| "—".into());
        let _ = writeln!(
            s,
            "<tr><td class=\"l\">{}</td><td>{planned}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td></tr>",
            esc(&p.plane),
            p.recorded,
            p.given_up,
            res("resolution_median_mm", p.resolution_median_mm),
            res("resolution_max_mm", p.resolution_max_mm)
        );
    }
    let _ = writeln!(s, "</tbody></table>");
    match &c.session {
        Some(t) => {
            let clock = match t.sim_time_scale {
                Some(x) if x <= 0.0 => " (simulated controller at time scale 0: its motions take no real time, so this is the host's and the serial line's time only)".to_string(),
                Some(x) => format!(" (simulated controller at time scale {x}: real seconds per simulated second)"),
                None => String::new(),
            };
            let _ = writeln!(
                s,
                "<p>The last collecting session: {} touches in {} s of wall time, {} s per touch{clock}; {} motions commanded.</p>",
                t.touches,
                num("/collection/session/wall_time_s", t.wall_time_s, 1),
                num("/collection/session/wall_s_per_touch", t.wall_s_per_touch, 2),
                t.motions
            );
            if let Some(c) = t.sim_s_per_touch {
                let _ = writeln!(s, "<p>On the controller's own clock: {} s per touch (locating the plates and moving between them included).</p>", num("/collection/session/sim_s_per_touch", c, 2));
            }
        }
        None => {
            let _ = writeln!(s, "<p>No session record (LOG.collection.json) beside the log: time per touch and probing resolution are not known.</p>");
        }
    }
    if !c.failures.is_empty() {
        let _ = writeln!(s, "<table id=\"failures\"><thead><tr><th>touch</th><th class=\"l\">plate</th><th class=\"l\">why it was given up</th></tr></thead><tbody>");
        for f in &c.failures {
            let _ = writeln!(s, "<tr><td>{}</td><td class=\"l\">{}</td><td class=\"l\">{}</td></tr>", f.index, esc(&f.plane), esc(&f.reason));
        }
        let _ = writeln!(s, "</tbody></table>");
    }
}

/// The verdict box's explanation and tables: the held-out touches (measured),
/// the predicted 3-D accuracy per volume, and the true figures beside it in
/// simulation.
fn verdict_box(s: &mut String, r: &CalibrationReport) {
    let v = &r.verdict;
    let cell = |p: &str, x: Option<f64>| x.map(|x| num(p, x, 4)).unwrap_or_else(|| "—".into());
    let _ = writeln!(s, "<h3>What was measured</h3>");
    match (v.after_rms_mm, v.before_rms_mm) {
        (Some(_), Some(_)) => {
            let _ = writeln!(
                s,
                "<p id=\"measured\">{} touches were kept out of the calibration and used to test it. After calibration they lie {} mm RMS from the plates the other touches place (with the robot's own model: {} mm). This checks the calibration across each plate only: it cannot see an error along the plates or in the arm's scale, so it does not decide the verdict; it checks that the prediction below can be trusted. {}</p>",
                v.held_out,
                cell("/verdict/after_rms_mm", v.after_rms_mm),
                cell("/verdict/before_rms_mm", v.before_rms_mm),
                if v.consistent { "They are consistent with it.".to_string() } else { format!("<b>They are not consistent with it</b>: {}.", esc(&v.consistency)) }
            );
        }
        _ => {
            let _ = writeln!(s, "<p id=\"measured\">No touches were kept out of the calibration, so nothing checks the prediction below.</p>");
        }
    }
    let _ = writeln!(s, "<table><thead><tr><th class=\"l\">held-out touches ({})</th><th>before (mm)</th><th>after (mm)</th></tr></thead><tbody>", v.held_out);
    let _ = writeln!(s, "<tr><td class=\"l\">largest |deviation| from the plate</td><td>{}</td><td>{}</td></tr>", cell("/verdict/before_max_mm", v.before_max_mm), cell("/verdict/after_max_mm", v.after_max_mm));
    let _ = writeln!(s, "<tr><td class=\"l\">RMS deviation from the plate</td><td>{}</td><td>{}</td></tr>", cell("/verdict/before_rms_mm", v.before_rms_mm), cell("/verdict/after_rms_mm", v.after_rms_mm));
    let _ = writeln!(s, "<tr><td class=\"l\">consistent with the prediction up to (RMS after)</td><td colspan=\"2\">{}</td></tr>", cell("/verdict/consistency_limit_mm", v.consistency_limit_mm));
    let _ = writeln!(s, "<tr><td class=\"l\">noise of one touch, estimated from the calibration</td><td colspan=\"2\">{}</td></tr>", cell("/verdict/noise_sigma_mm", v.noise_sigma_mm));
    let _ = writeln!(s, "</tbody></table>");
    let _ = writeln!(s, "<h3>What is predicted</h3>");
    if r.predicted_accuracy.is_empty() {
        let _ = writeln!(s, "<p id=\"predicted\">No 3-D accuracy could be predicted: the identification gave no estimate of how uncertain its errors are. The calibration cannot be judged, and does not pass.</p>");
    } else {
        let _ = writeln!(
            s,
            "<p id=\"predicted\">From the scatter of the touches, this is how far the calibrated robot will put the probe from where it is told, once its base is located (plane touches cannot see where the base stands, so a fixed shift and turn of the whole arm is left out). The expected RMS is what calibrations from touches like these give on average; one calibration may be worse, and with {} % confidence its RMS is at most the bound beside it. The verdict compares the bound near the plates with the pass threshold of {} mm{}</p>",
            r.predicted_accuracy.first().map_or(95.0, |p| (100.0 * p.confidence).round()),
            num("/verdict/pass_mm", v.pass_mm, 4),
            if r.volumetric.is_some() { "; this simulation knows the true robot, whose figures stand beside the predicted ones." } else { "." }
        );
        let truth = r.volumetric.as_ref();
        let _ = write!(s, "<table id=\"predicted-accuracy\"><thead><tr><th class=\"l\">3-D accuracy after calibration</th><th>expected RMS (mm)</th><th>RMS at most, {:.0} % confident (mm)</th><th>95 % of points within (mm)</th>", r.predicted_accuracy.first().map_or(95.0, |p| 100.0 * p.confidence));
        if truth.is_some() {
            let _ = write!(s, "<th>true RMS (mm)</th><th>true max. (mm)</th>");
        }
        let _ = writeln!(s, "</tr></thead><tbody>");
        for (i, p) in r.predicted_accuracy.iter().enumerate() {
            let label = match p.name.as_str() {
                "plates" => "near the plates",
                "box" => "in the touches' box, any hand pose",
                other => other,
            };
            let _ = write!(
                s,
                "<tr><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td>",
                esc(label),
                num(&format!("/predicted_accuracy/{i}/rms_mm"), p.rms_mm, 4),
                num(&format!("/predicted_accuracy/{i}/rms_bound_mm"), p.rms_bound_mm, 4),
                num(&format!("/predicted_accuracy/{i}/p95_mm"), p.p95_mm, 4)
            );
            if let Some(t) = truth {
                match t.volumes.iter().enumerate().find(|(_, f)| f.name == p.name) {
                    Some((j, f)) => {
                        let _ = write!(s, "<td>{}</td><td>{}</td>", num(&format!("/volumetric/volumes/{j}/after/rigid/rms"), f.after.rigid.rms, 4), num(&format!("/volumetric/volumes/{j}/after/rigid/max"), f.after.rigid.max, 4));
                    }
                    None => s.push_str("<td>—</td><td>—</td>"),
                }
            }
            let _ = writeln!(s, "</tr>");
        }
        let _ = writeln!(s, "</tbody></table>");
    }
    let _ = writeln!(s, "<table><tbody><tr><td class=\"l\">robot's repeatability</td><td>{}</td></tr><tr><td class=\"l\">pass threshold (the bound of the RMS near the plates)</td><td>{}</td></tr></tbody></table>", num("/verdict/repeatability_mm", v.repeatability_mm, 4), num("/verdict/pass_mm", v.pass_mm, 4));
}

/// The true volumetric accuracy, in simulation.
fn volumetric(s: &mut String, r: &CalibrationReport) {
    let Some(v) = &r.volumetric else { return };
    let _ = writeln!(s, "<h2>Volumetric accuracy (simulation: the true robot is known)</h2>");
    let _ = writeln!(
        s,
        "<p>Distance (mm) between the probe-ball centre the model predicts and the true one, over configurations drawn with seed {}; the true robot is scenario {}'s with seed {}.</p>",
        v.volume_seed,
        esc(&v.scenario),
        v.scenario_seed
    );
    let _ = writeln!(s, "<table id=\"volumetric\"><thead><tr><th class=\"l\">volume</th><th class=\"l\">(mm)</th><th>before RMS</th><th>before max.</th><th>after RMS</th><th>after max.</th></tr></thead><tbody>");
    for (i, vol) in v.volumes.iter().enumerate() {
        for (k, (label, key)) in [("raw", "raw"), ("best rigid alignment", "rigid"), ("best similarity alignment", "similarity")].into_iter().enumerate() {
            let _ = write!(s, "<tr>");
            if k == 0 {
                let _ = write!(s, "<td class=\"l\" rowspan=\"3\">{}<br><span class=\"sigma\">{} configurations</span></td>", esc(vol.label()), vol.configurations);
            }
            let _ = write!(s, "<td class=\"l\">{label}</td>");
            for (when, acc) in [("before", &vol.before), ("after", &vol.after)] {
                let a = match key {
                    "raw" => acc.raw,
                    "rigid" => acc.rigid,
                    _ => acc.similarity,
                };
                let _ = write!(s, "<td>{}</td><td>{}</td>", num(&format!("/volumetric/volumes/{i}/{when}/{key}/rms"), a.rms, 4), num(&format!("/volumetric/volumes/{i}/{when}/{key}/max"), a.max, 4));
            }
            let _ = writeln!(s, "</tr>");
        }
    }
    let _ = writeln!(s, "</tbody></table>");
    let _ = writeln!(s, "<ul>");
    for vol in &v.volumes {
        let _ = writeln!(s, "<li><b>{}</b>: {}.</li>", esc(vol.label()), esc(&vol.description));
    }
    let _ = writeln!(s, "</ul>");
    let _ = writeln!(
        s,
        "<p>Raw: where the arm would put the ball with this model. Best rigid alignment: after moving the model's base to fit best, which plate touches cannot fix (see what the data cannot see, above), so this is the fair measure of the calibration. Best similarity alignment: also after the best scale, which the step plate's length reference fixes. Plate touches check the model in the poses they were made in; with the hand turned to orientations the plan never touched with (the box volume), poorly determined parameters (large σ above) show as larger errors.</p>"
    );
}

