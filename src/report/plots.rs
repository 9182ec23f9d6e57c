//! The report's figures, drawn with plotters once as SVG (inline in the HTML)
//! and once into a bitmap encoded as PNG (beside it): each touch's deviation
//! from its plane before and after (thesis Figures 5.4 and 5.7), a plane as the
//! robot perceives it before and after (Figure 5.8), the network's states over
//! time (Figure 5.6) and the histogram of the residual errors (Figure 4.9).
//!
//! Bitmap text is drawn with DejaVu Sans, embedded from `fonts/` (its licence
//! beside it), so the PNGs need no system fonts.

use super::CalibrationReport;
use plotters::coord::Shift;
use plotters::prelude::*;
use std::error::Error;

type Res = Result<(), Box<dyn Error>>;

/// One figure in both formats.
pub struct Figure {
    /// File stem of the PNG, and the figure's id in the page.
    pub name: &'static str,
    pub caption: String,
    pub svg: String,
    pub png: Vec<u8>,
}

static FONT: &[u8] = include_bytes!("fonts/DejaVuSans.ttf");

fn register_font() -> anyhow::Result<()> {
    static ONCE: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
    let ok = *ONCE.get_or_init(|| plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_ok());
    if ok { Ok(()) } else { anyhow::bail!("the embedded font (src/report/fonts/DejaVuSans.ttf) could not be read") }
}

const BEFORE: RGBColor = RGBColor(214, 96, 40);
const AFTER: RGBColor = RGBColor(31, 102, 170);
const PALETTE: [RGBColor; 6] = [RGBColor(31, 119, 180), RGBColor(214, 39, 40), RGBColor(44, 160, 44), RGBColor(148, 103, 189), RGBColor(255, 127, 14), RGBColor(23, 190, 207)];

macro_rules! render {
    ($name:expr, $caption:expr, $draw:ident, $r:expr, $w:expr, $h:expr) => {{
        let (w, h): (u32, u32) = ($w, $h);
        let mut svg = String::new();
        {
            let root = SVGBackend::with_string(&mut svg, (w, h)).into_drawing_area();
            $draw(&root, $r).map_err(|e| anyhow::anyhow!("drawing {} (SVG): {e}", $name))?;
            root.present().map_err(|e| anyhow::anyhow!("drawing {} (SVG): {e}", $name))?;
        }
        let mut buf = vec![255u8; (w * h * 3) as usize];
        {
            let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
            $draw(&root, $r).map_err(|e| anyhow::anyhow!("drawing {} (PNG): {e}", $name))?;
            root.present().map_err(|e| anyhow::anyhow!("drawing {} (PNG): {e}", $name))?;
        }
        Figure { name: $name, caption: $caption, svg, png: encode_png(&buf, w, h)? }
    }};
}

/// All figures the report has data for.
pub fn figures(r: &CalibrationReport) -> anyhow::Result<Vec<Figure>> {
    register_font()?;
    let mut out = Vec::new();
    if !r.touches.is_empty() {
        out.push(render!(
            "deviations",
            "Figures 5.4 / 5.7: each touch's deviation from its plane (placed by the calibration touches), before and after calibration; filled: calibration touches, hollow: held-out test touches".to_string(),
            draw_deviations,
            r,
            1100,
            620
        ));
        if let Some(plane) = perceived_plane(r) {
            out.push(render!("plane", format!("Figure 5.8: plane {plane} as the robot perceives it, deviation over the plane's two other base coordinates, before and after calibration (one colour scale)"), draw_plane, r, 1100, 460));
        }
    }
    if r.rnn_figure.as_ref().is_some_and(|f| f.time_s.len() > 1) {
        out.push(render!("rnn", "Figure 5.6: the network's states during the first iteration (the parameters that move most; lengths in cm, angles in rad)".to_string(), draw_rnn, r, 1100, 440));
    }
    if !residuals(r).0.is_empty() {
        out.push(render!("residuals", format!("Figure 4.9: distribution of the residual deviations after calibration ({})", residuals(r).1), draw_histogram, r, 1100, 400));
    }
    Ok(out)
}

fn encode_png(rgb: &[u8], w: u32, h: u32) -> anyhow::Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut enc = png::Encoder::new(&mut out, w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Best);
        let mut writer = enc.write_header()?;
        writer.write_image_data(rgb)?;
    }
    Ok(out)
}

fn span(values: impl Iterator<Item = f64>) -> (f64, f64) {
    let (lo, hi) = values.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| (lo.min(v), hi.max(v)));
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let pad = ((hi - lo) * 0.08).max(hi.abs().max(lo.abs()) * 0.05).max(1e-6);
    (lo - pad, hi + pad)
}

/// Figures 5.4 / 5.7: touches in plane order along x, deviation before (top)
/// and after (bottom), each panel its own scale.
fn draw_deviations<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, r: &CalibrationReport) -> Res
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let panels = root.split_evenly((2, 1));
    let n = r.touches.len();
    let groups = plane_groups(r);
    let font = ("sans-serif", LABEL_PX).into_font().color(&BLACK);
    let width_px = |text: &str| root.estimate_text_size(text, &font).map(|(w, _)| w as f64).unwrap_or(text.len() as f64 * LABEL_PX * 0.6);
    for (k, area) in panels.iter().enumerate() {
        let (label, color, pick): (&str, RGBColor, fn(&super::TouchPoint) -> f64) = if k == 0 { ("before calibration (nominal model)", BEFORE, |t| t.before_mm) } else { ("after calibration (identified model)", AFTER, |t| t.after_mm) };
        let (lo, hi) = span(r.touches.iter().map(pick));
        // Head room above the points for the plane names, in as many rows as
        // the small groups (the step plate's faces) need so that no two names
        // overlap; the pixel layout is estimated here and redone exactly below.
        let (w, h) = area.dim_in_pixel();
        let (plot_x0, plot_w) = ((MARGIN + Y_LABELS) as f64, w as f64 - (2 * MARGIN + Y_LABELS) as f64);
        let rows = label_rows(&groups, n, plot_x0, plot_w, &width_px).iter().map(|l| l.row + 1).max().unwrap_or(0);
        let plot_h = (h as f64 - (2 * MARGIN + X_LABELS) as f64 - 30.0).max(50.0);
        let room = (rows as f64 * ROW_PX + 6.0) / plot_h;
        let hi_room = hi + (hi - lo) * room / (1.0 - room).max(0.2);
        let mut chart = ChartBuilder::on(area)
            .caption(format!("Deviation from the plane, {label}"), ("sans-serif", 18))
            .margin(MARGIN)
            .x_label_area_size(X_LABELS)
            .y_label_area_size(Y_LABELS)
            .build_cartesian_2d(-0.5f64..(n as f64 - 0.5), lo..hi_room)?;
        chart.configure_mesh().light_line_style(WHITE.mix(0.0)).x_desc("touch number (touches grouped by plane, in recorded order)").y_desc("deviation from the plane (mm)").y_label_formatter(&|v| format!("{:.3}", tidy(*v))).x_label_formatter(&|v| format!("{v:.0}")).draw()?;
        // Plane boundaries and names.
        for g in groups.iter().skip(1) {
            chart.draw_series(std::iter::once(PathElement::new(vec![(g.start as f64 - 0.5, lo), (g.start as f64 - 0.5, hi_room)], BLACK.mix(0.4))))?;
        }
        let (x0, y0) = chart.backend_coord(&(-0.5, hi_room));
        let (x1, _) = chart.backend_coord(&(n as f64 - 0.5, hi_room));
        for l in label_rows(&groups, n, x0 as f64, (x1 - x0) as f64, &width_px) {
            root.draw_text(&l.text, &font, (l.x.round() as i32, y0 + 3 + (l.row as f64 * ROW_PX) as i32))?;
        }
        chart.draw_series(std::iter::once(PathElement::new(vec![(-0.5, 0.0), (n as f64 - 0.5, 0.0)], BLACK.mix(0.3))))?;
        chart.draw_series(LineSeries::new(r.touches.iter().enumerate().map(|(i, t)| (i as f64, pick(t))), color.mix(0.35)))?;
        chart.draw_series(r.touches.iter().enumerate().map(|(i, t)| {
            let style = if t.test { color.stroke_width(2) } else { color.filled() };
            Circle::new((i as f64, pick(t)), 3, style)
        }))?;
    }
    Ok(())
}

const MARGIN: u32 = 8;
const X_LABELS: u32 = 36;
const Y_LABELS: u32 = 72;
/// The plane names' font size and row pitch, px.
const LABEL_PX: f64 = 14.0;
const ROW_PX: f64 = 16.0;

/// A run of consecutive touches on one plane: touches `start..end`.
#[derive(Debug, Clone, PartialEq)]
struct PlaneGroup {
    plane: String,
    start: usize,
    end: usize,
}

fn plane_groups(r: &CalibrationReport) -> Vec<PlaneGroup> {
    let mut out: Vec<PlaneGroup> = Vec::new();
    for (i, t) in r.touches.iter().enumerate() {
        match out.last_mut() {
            Some(g) if g.plane == t.plane => g.end = i + 1,
            _ => out.push(PlaneGroup { plane: t.plane.clone(), start: i, end: i + 1 }),
        }
    }
    out
}

/// A plane name placed above its group: left edge `x` (px) and text row (0 at top).
#[derive(Debug, Clone, PartialEq)]
struct PlacedLabel {
    text: String,
    x: f64,
    width: f64,
    row: usize,
}

/// The gap kept between two names on one row, px.
const LABEL_GAP_PX: f64 = 6.0;

/// Places each group's name at the left of its group (the plot spans `plot_w`
/// px from `x0` for `n` touches), on the first row where it clears the names
/// already there: the step plate's faces, a few touches wide each, would
/// otherwise print their names over each other. A name that would run past the
/// plot's right edge is moved left to end there.
fn label_rows(groups: &[PlaneGroup], n: usize, x0: f64, plot_w: f64, width_px: &dyn Fn(&str) -> f64) -> Vec<PlacedLabel> {
    let per_touch = plot_w / n.max(1) as f64;
    let mut row_ends: Vec<f64> = Vec::new();
    let mut out = Vec::new();
    for g in groups {
        let text = format!("plane {}", g.plane);
        let width = width_px(&text);
        let x = (x0 + g.start as f64 * per_touch + 3.0).min(x0 + plot_w - width - 2.0).max(x0);
        let row = row_ends.iter().position(|&end| end + LABEL_GAP_PX <= x).unwrap_or(row_ends.len());
        if row == row_ends.len() {
            row_ends.push(x + width);
        } else {
            row_ends[row] = x + width;
        }
        out.push(PlacedLabel { text, x, width, row });
    }
    out
}

/// The plane Figure 5.8 shows: the one perpendicular to z if there is one
/// (the thesis's), otherwise the plane with most touches.
fn perceived_plane(r: &CalibrationReport) -> Option<String> {
    let count = |p: &str| r.touches.iter().filter(|t| t.plane == p).count();
    let mut names: Vec<&str> = r.touches.iter().map(|t| t.plane.as_str()).collect();
    names.dedup();
    let z = names.iter().find(|n| n.eq_ignore_ascii_case("z")).copied();
    let pick = z.or_else(|| names.iter().copied().max_by_key(|n| count(n)))?;
    (count(pick) >= 3).then(|| pick.to_string())
}

/// The two base coordinates spanning a plane: the axes the touches spread over
/// most (for a z plane, x and y).
fn plane_axes(points: &[[f64; 3]]) -> (usize, usize) {
    let spread = |k: usize| {
        let (lo, hi) = span(points.iter().map(|p| p[k]));
        hi - lo
    };
    let mut axes = [0usize, 1, 2];
    axes.sort_by(|&a, &b| spread(b).total_cmp(&spread(a)));
    let (a, b) = (axes[0].min(axes[1]), axes[0].max(axes[1]));
    (a, b)
}

/// `v` with a rounding-level negative zero made zero, for axis labels.
fn tidy(v: f64) -> f64 {
    if v.abs() < 1e-12 { 0.0 } else { v }
}

/// Diverging colour for `v` in [−m, m]: blue, white, red.
fn diverging(v: f64, m: f64) -> RGBColor {
    let t = if m > 0.0 { (v / m).clamp(-1.0, 1.0) } else { 0.0 };
    let mix = |a: u8, b: u8, s: f64| (a as f64 + (b as f64 - a as f64) * s).round() as u8;
    if t >= 0.0 { RGBColor(mix(247, 178, t), mix(247, 24, t), mix(247, 43, t)) } else { RGBColor(mix(247, 33, -t), mix(247, 102, -t), mix(247, 172, -t)) }
}

/// Figure 5.8: the touches on one plane over its two spanning base
/// coordinates, coloured by deviation, before and after on one colour scale.
fn draw_plane<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, r: &CalibrationReport) -> Res
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let Some(plane) = perceived_plane(r) else { return Ok(()) };
    let pts: Vec<&super::TouchPoint> = r.touches.iter().filter(|t| t.plane == plane).collect();
    let xyz: Vec<[f64; 3]> = pts.iter().map(|t| t.nominal_mm).collect();
    let (ia, ib) = plane_axes(&xyz);
    let names = ["x", "y", "z"];
    let m = pts.iter().fold(0.0f64, |m, t| m.max(t.before_mm.abs()).max(t.after_mm.abs()));
    let (main, bar) = root.split_horizontally(root.dim_in_pixel().0 - 130);
    let halves = main.split_evenly((1, 2));
    let (xa, xb) = span(xyz.iter().map(|p| p[ia]));
    let (ya, yb) = span(xyz.iter().map(|p| p[ib]));
    for (k, area) in halves.iter().enumerate() {
        let (label, pick): (&str, fn(&super::TouchPoint) -> f64) = if k == 0 { ("before", |t| t.before_mm) } else { ("after", |t| t.after_mm) };
        let (lo, hi) = pts.iter().map(|t| pick(t)).fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| (a.min(v), b.max(v)));
        let mut chart = ChartBuilder::on(area)
            .caption(format!("plane {plane} {label} calibration: {lo:+.4} … {hi:+.4} mm"), ("sans-serif", 16))
            .margin(8)
            .x_label_area_size(36)
            .y_label_area_size(60)
            .build_cartesian_2d(xa..xb, ya..yb)?;
        chart.configure_mesh().light_line_style(WHITE.mix(0.0)).x_desc(format!("{} (mm)", names[ia])).y_desc(format!("{} (mm)", names[ib])).x_label_formatter(&|v| format!("{v:.0}")).y_label_formatter(&|v| format!("{v:.0}")).draw()?;
        chart.draw_series(pts.iter().map(|t| Circle::new((t.nominal_mm[ia], t.nominal_mm[ib]), 6, diverging(pick(t), m).filled())))?;
        chart.draw_series(pts.iter().map(|t| Circle::new((t.nominal_mm[ia], t.nominal_mm[ib]), 6, BLACK.mix(0.3))))?;
    }
    // Colour bar.
    let mut cb = ChartBuilder::on(&bar).caption("deviation (mm)", ("sans-serif", 14)).margin(12).margin_top(30).y_label_area_size(70).build_cartesian_2d(0.0f64..1.0, -m.max(1e-9)..m.max(1e-9))?;
    cb.configure_mesh().disable_x_mesh().disable_y_mesh().disable_x_axis().y_label_style(("sans-serif", 13)).y_label_formatter(&|v| format!("{:+.3}", tidy(*v))).draw()?;
    let steps = 60;
    cb.draw_series((0..steps).map(|i| {
        let a = -m + 2.0 * m * i as f64 / steps as f64;
        let b = -m + 2.0 * m * (i + 1) as f64 / steps as f64;
        Rectangle::new([(0.0, a), (1.0, b)], diverging((a + b) / 2.0, m).filled())
    }))?;
    Ok(())
}

/// Figure 5.6: the states of the first iteration's network over time, on a
/// logarithmic time axis (the trace's samples are log-spaced; t = 0 is left off).
fn draw_rnn<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, r: &CalibrationReport) -> Res
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let Some(f) = &r.rnn_figure else { return Ok(()) };
    let idx: Vec<usize> = (0..f.time_s.len()).filter(|&i| f.time_s[i] > 0.0).collect();
    if idx.is_empty() {
        return Ok(());
    }
    let t0 = f.time_s[idx[0]];
    let t1 = f.time_s[*idx.last().unwrap()].max(t0 * 10.0);
    let (lo, hi) = span(f.states.iter().flat_map(|s| s.iter().copied()));
    // Head room for the legend above the curves.
    let hi = hi + (hi - lo) * 0.5;
    let mut chart = ChartBuilder::on(root)
        .caption("Network states during identification (first iteration)", ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(72)
        .build_cartesian_2d((t0..t1).log_scale(), lo..hi)?;
    chart.configure_mesh().light_line_style(WHITE.mix(0.0)).x_desc("time t (s, logarithmic)").y_desc("state: parameter error (cm or rad)").x_label_formatter(&|v| format!("{v:.0e}")).y_label_formatter(&|v| format!("{:.3}", tidy(*v))).draw()?;
    for (k, (name, states)) in f.params.iter().zip(&f.states).enumerate() {
        let c = PALETTE[k % PALETTE.len()];
        chart
            .draw_series(LineSeries::new(idx.iter().map(|&i| (f.time_s[i], states[i])), c.stroke_width(2)))?
            .label(format!("Δ{name} ({})", f.units[k]))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], c.stroke_width(2)));
    }
    chart.configure_series_labels().position(SeriesLabelPosition::UpperRight).background_style(WHITE.mix(0.9)).border_style(BLACK.mix(0.5)).label_font(("sans-serif", 14)).draw()?;
    Ok(())
}

/// The residuals Figure 4.9 counts: |deviation after| of the held-out
/// touches, or of the calibration touches when none was held out.
fn residuals(r: &CalibrationReport) -> (Vec<f64>, &'static str) {
    let test: Vec<f64> = r.touches.iter().filter(|t| t.test).map(|t| t.after_mm.abs()).collect();
    if test.is_empty() { (r.touches.iter().map(|t| t.after_mm.abs()).collect(), "calibration touches: none was held out") } else { (test, "held-out test touches") }
}

/// Figure 4.9: how many touches fall in each band of |residual|.
fn draw_histogram<DB: DrawingBackend>(root: &DrawingArea<DB, Shift>, r: &CalibrationReport) -> Res
where
    DB::ErrorType: 'static,
{
    root.fill(&WHITE)?;
    let (v, _) = residuals(r);
    let top = v.iter().fold(0.0f64, |m, x| m.max(*x)).max(1e-9);
    let bins = 10usize;
    let width = top / bins as f64 * 1.0001;
    let mut counts = vec![0u32; bins];
    for x in &v {
        counts[((x / width) as usize).min(bins - 1)] += 1;
    }
    let ymax = counts.iter().copied().max().unwrap_or(1) as f64 * 1.15;
    let mut chart = ChartBuilder::on(root)
        .caption(format!("Residual deviation after calibration, {} touches", v.len()), ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..width * bins as f64, 0.0..ymax)?;
    chart.configure_mesh().light_line_style(WHITE.mix(0.0)).x_desc("|deviation from the plane| (mm)").y_desc("number of touches").x_label_formatter(&|v| format!("{v:.4}")).y_label_formatter(&|v| format!("{v:.0}")).draw()?;
    chart.draw_series(counts.iter().enumerate().map(|(i, &c)| {
        let x0 = i as f64 * width;
        Rectangle::new([(x0 + width * 0.05, 0.0), (x0 + width * 0.95, c as f64)], AFTER.mix(0.8).filled())
    }))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn overlapping(labels: &[PlacedLabel]) -> Option<(String, String)> {
        for (i, a) in labels.iter().enumerate() {
            for b in &labels[i + 1..] {
                if a.row == b.row && a.x < b.x + b.width && b.x < a.x + a.width {
                    return Some((a.text.clone(), b.text.clone()));
                }
            }
        }
        None
    }

    /// The default realistic run's groups (`probecal run --sim`: 58 touches on
    /// x after two were given up, 60 on z, 20 on each step face, 60 on y),
    /// measured in the embedded font at the figure's size: no two names
    /// overlap, and the step faces' names do need a second row.
    #[test]
    fn plane_names_do_not_overlap_in_the_realistic_run() {
        register_font().unwrap();
        let mut svg = String::new();
        let root = SVGBackend::with_string(&mut svg, (1100, 620)).into_drawing_area();
        let font = ("sans-serif", LABEL_PX).into_font().color(&BLACK);
        let width = |t: &str| root.estimate_text_size(t, &font).unwrap().0 as f64;
        let mut groups = Vec::new();
        let mut start = 0;
        for (plane, count) in [("x", 58), ("z", 60), ("step.low", 20), ("step.high", 20), ("y", 60)] {
            groups.push(PlaneGroup { plane: plane.into(), start, end: start + count });
            start += count;
        }
        let plot_w = 1100.0 - (2 * MARGIN + Y_LABELS) as f64;
        let labels = label_rows(&groups, start, 80.0, plot_w, &width);
        assert_eq!(overlapping(&labels), None, "{labels:?}");
        // "plane step.low" is wider than its 20 touches (about 92 px).
        assert!(labels.iter().any(|l| l.row > 0), "{labels:?}");
        // Every name stays inside the plot.
        assert!(labels.iter().all(|l| l.x >= 80.0 && l.x + l.width <= 80.0 + plot_w), "{labels:?}");
        // Many one-touch groups: still no overlap, in as many rows as needed.
        let tiny: Vec<PlaneGroup> = (0..8).map(|i| PlaneGroup { plane: format!("p{i}"), start: i, end: i + 1 }).collect();
        let labels = label_rows(&tiny, 8, 80.0, 200.0, &width);
        assert_eq!(overlapping(&labels), None, "{labels:?}");
    }
}
