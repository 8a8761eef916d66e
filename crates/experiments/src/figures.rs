//! The paper's figures, drawn with plotters into PNG and SVG.
//!
//! - [`fig2`]: success rate against environment steps, one curve per agent (mean over seeds,
//!   95% bootstrap band), with the experts' final levels as thin dashed reference lines. Every
//!   row has its own [`RowStyle`] (hue, line pattern, marker) and its name written at the end
//!   of its curve, so that every row is told apart without the legend;
//! - [`fig4`]: panels of the 41 × 41 belief (x = right bump, y = left bump) along one
//!   trajectory, with the cart and the true bumps marked and one colour bar.
//!
//! Text is rendered with the DejaVu Sans font shipped in `assets/`, so a fresh machine
//! without system fonts draws the same PNG.
//!
//! Each file is drawn under a temporary name and renamed over the old one
//! ([`durable::write_with`]), so that a kill while a figure is drawn leaves the previous figure.

use std::path::Path;
use std::sync::Once;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::{durable, registry, stats};

static FONT: Once = Once::new();
const FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

pub(crate) fn register_font() {
    FONT.call_once(|| {
        // The bytes are compiled in and known good; a failure would only lose text.
        for style in [FontStyle::Normal, FontStyle::Bold] {
            let _ = plotters::style::register_font("sans-serif", style, FONT_BYTES);
        }
    });
}

pub(crate) fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing failed: {e}")
}

/// A line pattern.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Dash {
    /// A continuous line: the paper's rows and the experts.
    Solid,
    /// Long dashes: a row's full-history variant (the same hue as the row).
    Dashed,
    /// Short dashes.
    Dotted,
}

/// A marker drawn along a curve (and in its legend entry).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Marker {
    /// An octagon, near enough a circle.
    Circle,
    /// An upward triangle.
    Triangle,
    /// A square.
    Square,
    /// A diagonal cross.
    Cross,
}

/// How one row of Fig. 2 is drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct RowStyle {
    /// The hue, sRGB.
    pub rgb: (u8, u8, u8),
    /// The line pattern.
    pub dash: Dash,
    /// The marker.
    pub marker: Marker,
}

impl RowStyle {
    fn color(&self) -> RGBColor {
        RGBColor(self.rgb.0, self.rgb.1, self.rgb.2)
    }
}

// The hues: far apart for colour-blind and colour-seeing readers (Okabe–Ito's blue,
// vermillion, bluish green, reddish purple and orange, with black, a dark grey and a violet
// instead of Okabe–Ito's sky blue and yellow, which sit too close to blue and vanish on
// white; then a crimson and an olive for further rows). Any two rows of a figure differ by a
// CIE76 ΔE of at least 30 (a test checks it).
/// Okabe–Ito blue (the POMDP expert).
pub const BLUE: (u8, u8, u8) = (0, 114, 178);
/// Okabe–Ito vermillion (the MDP expert).
pub const VERMILLION: (u8, u8, u8) = (213, 94, 0);
/// Okabe–Ito bluish green (DAgger from the POMDP expert).
pub const GREEN: (u8, u8, u8) = (0, 158, 115);
/// Okabe–Ito reddish purple (DAgger from the MDP expert).
pub const PURPLE: (u8, u8, u8) = (204, 121, 167);
/// Okabe–Ito orange (the belief critic).
pub const ORANGE: (u8, u8, u8) = (230, 159, 0);
/// Black (the state critic).
pub const BLACK_RGB: (u8, u8, u8) = (0, 0, 0);
/// A dark grey (the history-state critic, and rows nobody listed).
pub const GREY: (u8, u8, u8) = (100, 100, 100);
/// A violet (DRQN).
pub const VIOLET: (u8, u8, u8) = (110, 60, 170);
/// A crimson (the ninth agent of a domain).
pub const CRIMSON: (u8, u8, u8) = (140, 30, 40);
/// An olive (the tenth).
pub const OLIVE: (u8, u8, u8) = (120, 110, 0);

const fn style(rgb: (u8, u8, u8), dash: Dash, marker: Marker) -> RowStyle {
    RowStyle { rgb, dash, marker }
}

/// The style of each agent by its place in its domain's legend (the registry's order): the
/// first agent of every domain is drawn like the POMDP expert, and so on.
pub const PALETTE: [RowStyle; 10] = [
    style(BLUE, Dash::Solid, Marker::Circle),
    style(VERMILLION, Dash::Solid, Marker::Square),
    style(GREEN, Dash::Solid, Marker::Triangle),
    style(ORANGE, Dash::Solid, Marker::Circle),
    style(BLACK_RGB, Dash::Solid, Marker::Square),
    style(GREY, Dash::Dotted, Marker::Triangle),
    style(VIOLET, Dash::Dotted, Marker::Circle),
    style(PURPLE, Dash::Solid, Marker::Triangle),
    style(CRIMSON, Dash::Dotted, Marker::Square),
    style(OLIVE, Dash::Solid, Marker::Cross),
];

/// The style of a row by its name, derived from the registry, never written per row: an
/// agent's own row takes the [`PALETTE`] entry of the agent's place among its domain's agents,
/// and its full-history row the same hue, dashed, with crosses. A row nobody listed gets a
/// grey dotted line. (A domain with more agents than the palette has entries reuses them, and
/// the test that rows are told apart fails until a hue is added.)
pub fn style_of(row: &str) -> RowStyle {
    let unlisted = style(GREY, Dash::Dotted, Marker::Cross);
    let Some((agent, r)) = registry::row(row) else { return unlisted };
    let Some(place) = registry::agents_of(agent.domain()).position(|a| a == agent) else { return unlisted };
    let own = PALETTE[place % PALETTE.len()];
    if r.full_history { style(own.rgb, Dash::Dashed, Marker::Cross) } else { own }
}

/// The marker's outline, in pixels around its centre.
fn marker_path(m: Marker) -> Vec<(i32, i32)> {
    let r = 6;
    match m {
        Marker::Circle => {
            vec![(-3, -6), (3, -6), (6, -3), (6, 3), (3, 6), (-3, 6), (-6, 3), (-6, -3), (-3, -6)]
        }
        Marker::Triangle => vec![(0, -r - 1), (r, r - 1), (-r, r - 1), (0, -r - 1)],
        Marker::Square => vec![(-5, -5), (5, -5), (5, 5), (-5, 5), (-5, -5)],
        Marker::Cross => vec![(-r, -r), (r, r), (0, 0), (r, -r), (-r, r)],
    }
}

/// The vertical pixel positions of labels wanted at `(x, y)` (pixels), moved apart so that
/// two labels closer than `min_dx` horizontally are at least `min_dy` apart vertically; each
/// moves as little as it can, in the order of the wanted heights.
pub fn spread_labels(wanted: &[(i32, i32)], min_dx: i32, min_dy: i32) -> Vec<i32> {
    let mut order: Vec<usize> = (0..wanted.len()).collect();
    order.sort_by_key(|&i| (wanted[i].1, wanted[i].0));
    let mut placed: Vec<(i32, i32)> = Vec::new();
    let mut out = vec![0; wanted.len()];
    for i in order {
        let (x, mut y) = wanted[i];
        // Push down below every label already placed that it would touch.
        loop {
            let clash = placed.iter().find(|&&(px, py)| (px - x).abs() < min_dx && (py - y).abs() < min_dy);
            match clash {
                Some(&(_, py)) => y = py + min_dy,
                None => break,
            }
        }
        placed.push((x, y));
        out[i] = y;
    }
    out
}

/// One agent's curves: one `(env_steps, success)` sequence per seed.
#[derive(Clone, Debug)]
pub struct AgentCurves {
    /// The legend label (and the label at the curve's end).
    pub label: String,
    /// How the row is drawn ([`style_of`]).
    pub style: RowStyle,
    /// One curve per seed, sorted by env steps.
    pub runs: Vec<Vec<(f64, f64)>>,
}

/// A horizontal reference line (an expert's final success).
#[derive(Clone, Debug)]
pub struct Reference {
    /// The legend label.
    pub label: String,
    /// The style of the expert's row (its hue).
    pub style: RowStyle,
    /// The level, a success rate.
    pub level: f64,
}

/// The left end of Fig. 2's logarithmic step axis: the untrained point (step 0) of every curve
/// is drawn here.
pub const X_MIN: f64 = 1e3;

/// Mean and 95% bootstrap band of an agent's runs on a logarithmic grid of env steps from
/// [`X_MIN`] (or the latest first point) to the shortest run's end, so every point averages
/// all seeds. Each run is interpolated linearly between its evaluations.
pub fn mean_band(runs: &[Vec<(f64, f64)>], n_points: usize) -> Vec<(f64, f64, f64, f64)> {
    // The untrained point (step 0) has no place on a logarithmic axis, and a line from it to
    // the first evaluation would draw values nobody measured: each curve starts at its first
    // evaluation after training began.
    let trained: Vec<Vec<(f64, f64)>> =
        runs.iter().map(|r| r.iter().copied().filter(|p| p.0 > 0.0).collect()).collect();
    let runs = &trained;
    let end = runs.iter().filter_map(|r| r.last().map(|p| p.0)).fold(f64::INFINITY, f64::min);
    let start = runs.iter().filter_map(|r| r.first().map(|p| p.0)).fold(f64::NEG_INFINITY, f64::max);
    if !end.is_finite() || !start.is_finite() || end < start {
        return Vec::new();
    }
    let lo = start.max(X_MIN).min(end);
    (0..n_points)
        .map(|i| {
            let x = if n_points == 1 || end <= lo {
                end
            } else {
                lo * (end / lo).powf(i as f64 / (n_points - 1) as f64)
            };
            let ys: Vec<f64> = runs.iter().filter_map(|r| stats::interp_at(r, x)).collect();
            let m = stats::mean(&ys);
            let (lo, hi) = stats::bootstrap_mean_ci(&ys, 0.05, 1000, i as u64);
            (x, m, lo, hi)
        })
        .collect()
}

/// `12000` → `12k`, `3500000` → `3.5M`: the tick labels of the step axis.
fn steps_label(v: f64) -> String {
    let (x, unit) = if v >= 1e6 {
        (v / 1e6, "M")
    } else if v >= 1e3 {
        (v / 1e3, "k")
    } else {
        (v, "")
    };
    let digits = if (x - x.round()).abs() < 1e-9 { 0 } else { 1 };
    format!("{x:.digits$}{unit}")
}

/// The vertical axis of a learning-curve figure (Fig. 2: the success rate; RockSample's: the
/// discounted return), how its reference lines are named in the legend, and where the legend
/// goes.
#[derive(Clone, Copy, Debug)]
pub struct YAxis {
    /// The axis label.
    pub desc: &'static str,
    /// The drawn range, `(low, high)`.
    pub range: (f64, f64),
    /// The legend entry of a reference line.
    pub reference_label: fn(&Reference) -> String,
    /// The corner of the plot the legend fills.
    pub legend: LegendCorner,
}

/// Where a learning-curve figure puts its legend.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LegendCorner {
    /// Top left (Fig. 2: the curves start low on the left and end high on the right).
    UpperLeft,
    /// Bottom right.
    LowerRight,
}

impl LegendCorner {
    fn position(self) -> SeriesLabelPosition {
        match self {
            LegendCorner::UpperLeft => SeriesLabelPosition::UpperLeft,
            LegendCorner::LowerRight => SeriesLabelPosition::LowerRight,
        }
    }
}

/// Fig. 2's axis: success rate from 0 to 1, the experts' final levels in percent.
pub const SUCCESS_AXIS: YAxis = YAxis {
    desc: "success rate",
    range: (0.0, 1.02),
    reference_label: |r| format!("{} final {:.1}%", r.label, 100.0 * r.level),
    legend: LegendCorner::UpperLeft,
};

fn draw_fig2<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    axis: &YAxis,
    agents: &[AgentCurves],
    references: &[Reference],
) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let x_max = agents
        .iter()
        .flat_map(|a| a.runs.iter().filter_map(|r| r.last().map(|p| p.0)))
        .fold(1.0f64, f64::max);
    let x_max = x_max.max(2.0 * X_MIN);
    // Logarithmic steps: the experts train for millions of steps, the imitation agents for
    // a hundred thousand, and both must be readable on one axis.
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 30))
        .margin(20)
        // Room for the labels of the curves that end at the right edge.
        .margin_right(230)
        .x_label_area_size(60)
        .y_label_area_size(70)
        .build_cartesian_2d((X_MIN..x_max).log_scale(), axis.range.0..axis.range.1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("environment steps (log scale)")
        .y_desc(axis.desc)
        .x_label_formatter(&|v| steps_label(*v))
        .label_style(("sans-serif", 20))
        .axis_desc_style(("sans-serif", 24))
        .light_line_style(RGBColor(245, 245, 245))
        .bold_line_style(RGBColor(215, 215, 215))
        .x_max_light_lines(1)
        .y_max_light_lines(1)
        .draw()
        .map_err(err)?;
    for r in references {
        // Thin and faint, so that it is not mistaken for a dashed curve.
        let c = r.style.color().mix(0.7);
        chart
            .draw_series(DashedLineSeries::new(
                [(X_MIN, r.level), (x_max, r.level)],
                10,
                6,
                c.stroke_width(1),
            ))
            .map_err(err)?
            .label((axis.reference_label)(r))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(1)));
    }
    // One seed count for every agent goes into the caption (set by the caller); otherwise each
    // label says its own.
    let same_seeds = agents.windows(2).all(|w| w[0].runs.len() == w[1].runs.len());
    let mut ends: Vec<(String, RGBColor, (f64, f64))> = Vec::new();
    for (k, a) in agents.iter().enumerate() {
        let c = a.style.color();
        let band = mean_band(&a.runs, 120);
        if band.is_empty() {
            continue;
        }
        let mut poly: Vec<(f64, f64)> = band.iter().map(|p| (p.0, p.3)).collect();
        poly.extend(band.iter().rev().map(|p| (p.0, p.2)));
        chart.draw_series(std::iter::once(Polygon::new(poly, c.mix(0.12).filled()))).map_err(err)?;
        let n = a.runs.len();
        let line = band.iter().map(|p| (p.0, p.1));
        let stroke = c.stroke_width(3);
        let series = match a.style.dash {
            Dash::Solid => chart.draw_series(LineSeries::new(line, stroke)),
            Dash::Dashed => chart.draw_series(DashedLineSeries::new(line, 14, 8, stroke)),
            Dash::Dotted => chart.draw_series(DashedLineSeries::new(line, 4, 6, stroke)),
        }
        .map_err(err)?;
        let path = marker_path(a.style.marker);
        let legend_path = path.clone();
        series.label(if same_seeds { a.label.clone() } else { format!("{} ({n} seeds)", a.label) }).legend(
            // The legend shows the hue and the marker; the pattern is on the curve, whose name
            // is written at its end.
            move |(x, y)| {
                EmptyElement::at((x, y))
                    + PathElement::new(vec![(-4, 0), (18, 0)], stroke)
                    + PathElement::new(
                        legend_path.iter().map(|&(u, v)| (u + 7, v)).collect::<Vec<_>>(),
                        stroke,
                    )
            },
        );
        // Markers every 15 points of the curve, offset per row so that overlapping curves
        // do not hide each other's markers.
        let marks = band.iter().enumerate().filter(|(i, _)| (i + 2 * k) % 15 == 0).map(|(_, p)| (p.0, p.1));
        chart
            .draw_series(
                marks.map(|p| EmptyElement::at(p) + PathElement::new(path.clone(), c.stroke_width(2))),
            )
            .map_err(err)?;
        if let Some(last) = band.last() {
            ends.push((a.label.clone(), c, (last.0, last.1)));
        }
    }
    // Each curve's name at its end, in its colour, moved apart where ends crowd.
    let pixels: Vec<(i32, i32)> = ends.iter().map(|(_, _, p)| chart.backend_coord(p)).collect();
    let ys = spread_labels(&pixels, 200, 19);
    for ((label, c, _), (&(x, _), y)) in ends.iter().zip(pixels.iter().zip(ys)) {
        let style = TextStyle::from(("sans-serif", 17).into_font()).color(c);
        root.draw(&Text::new(label.clone(), (x + 10, y - 9), style)).map_err(err)?;
    }
    chart
        .configure_series_labels()
        .position(axis.legend.position())
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", 18))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Draws into an RGB buffer of `size` and writes it to `path` as a PNG (8-bit RGB), through
/// [`durable::write_with`]. Plotters can encode PNG itself, but only through the `image` crate
/// and a JPEG decoder we would compile for nothing; the `png` crate it would call is ours.
pub(crate) fn write_png(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(DrawingArea<BitMapBackend<'_>, Shift>) -> Result<()>,
) -> Result<()> {
    let mut rgb = vec![0u8; size.0 as usize * size.1 as usize * 3];
    {
        let area = BitMapBackend::with_buffer(&mut rgb, size).into_drawing_area();
        draw(area)?;
    }
    durable::write_with(path, |tmp| {
        let file = std::io::BufWriter::new(std::fs::File::create(tmp)?);
        let mut encoder = png::Encoder::new(file, size.0, size.1);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header()?;
        writer.write_image_data(&rgb)?;
        writer.finish()?;
        Ok(())
    })
}

/// Draws Fig. 2 to `<stem>.png` and `<stem>.svg`.
pub fn fig2(stem: &Path, title: &str, agents: &[AgentCurves], references: &[Reference]) -> Result<()> {
    learning_curves(stem, title, &SUCCESS_AXIS, agents, references)
}

/// Draws a figure like Fig. 2 on another vertical axis to `<stem>.png` and `<stem>.svg`: the
/// same steps axis, bands, styles and reference lines.
pub fn learning_curves(
    stem: &Path,
    title: &str,
    axis: &YAxis,
    agents: &[AgentCurves],
    references: &[Reference],
) -> Result<()> {
    register_font();
    let size = (1400, 900);
    write_png(&stem.with_extension("png"), size, |area| draw_fig2(area, title, axis, agents, references))?;
    durable::write_with(&stem.with_extension("svg"), |svg| {
        draw_fig2(SVGBackend::new(svg, size).into_drawing_area(), title, axis, agents, references)
    })
}

/// One panel of Fig. 4.
#[derive(Clone, Debug)]
pub struct BeliefPanel {
    /// The panel's title (the moment of the trajectory).
    pub title: String,
    /// The belief, row-major over `(x_l, x_r)`: `grid[l * 41 + r]`.
    pub grid: Vec<f64>,
    /// The cart position at that moment.
    pub cart: u8,
    /// The true `(x_l, x_r)`.
    pub bumps: (u8, u8),
}

/// Viridis, sampled at nine points and interpolated linearly.
fn viridis(t: f64) -> RGBColor {
    const STOPS: [(u8, u8, u8); 9] = [
        (68, 1, 84),
        (71, 44, 122),
        (59, 81, 139),
        (44, 113, 142),
        (33, 144, 141),
        (39, 173, 129),
        (92, 200, 99),
        (170, 220, 50),
        (253, 231, 37),
    ];
    let t = t.clamp(0.0, 1.0) * (STOPS.len() - 1) as f64;
    let i = (t.floor() as usize).min(STOPS.len() - 2);
    let f = t - i as f64;
    let lerp = |a: u8, b: u8| (f64::from(a) + (f64::from(b) - f64::from(a)) * f).round() as u8;
    let (a, b) = (STOPS[i], STOPS[i + 1]);
    RGBColor(lerp(a.0, b.0), lerp(a.1, b.1), lerp(a.2, b.2))
}

/// Colour scale of Fig. 4: log10 of the probability, from `LOG_MIN` (1/1000) to 0.
const LOG_MIN: f64 = -3.0;

fn colour_of(p: f64) -> RGBColor {
    viridis((p.log10() - LOG_MIN) / -LOG_MIN)
}

fn draw_panel<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &BeliefPanel) -> Result<()> {
    let n = finger_sim::GRID as i32;
    let support = panel.grid.iter().filter(|&&p| p > 0.0).count();
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{}  (support {support})", panel.title), ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(45)
        .y_label_area_size(50)
        .build_cartesian_2d(0..n, 0..n)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .x_desc("right bump x_r")
        .y_desc("left bump x_l")
        .x_labels(9)
        .y_labels(9)
        .label_style(("sans-serif", 16))
        .axis_desc_style(("sans-serif", 18))
        .draw()
        .map_err(err)?;
    // Cells that cannot hold the bumps at all are drawn light grey, cells ruled out by the
    // observations so far white, so the reader sees both the legal set and the support.
    let legal: std::collections::HashSet<usize> =
        finger_sim::legal_pairs().iter().map(|p| p.cell()).collect();
    chart
        .draw_series((0..n).flat_map(|l| (0..n).map(move |r| (l, r))).map(|(l, r)| {
            let idx = (l * n + r) as usize;
            let p = panel.grid.get(idx).copied().unwrap_or(0.0);
            let colour = if p > 0.0 {
                colour_of(p)
            } else if legal.contains(&idx) {
                WHITE
            } else {
                RGBColor(225, 225, 225)
            };
            Rectangle::new([(r, l), (r + 1, l + 1)], colour.filled())
        }))
        .map_err(err)?;
    let c = i32::from(panel.cart);
    let cart_style = RGBColor(213, 94, 0).stroke_width(2);
    chart.draw_series(DashedLineSeries::new([(c, 0), (c, n)], 6, 4, cart_style)).map_err(err)?;
    chart.draw_series(DashedLineSeries::new([(0, c), (n, c)], 6, 4, cart_style)).map_err(err)?;
    let (bl, br) = (i32::from(panel.bumps.0), i32::from(panel.bumps.1));
    chart
        .draw_series(std::iter::once(Circle::new((br, bl), 9, RGBColor(230, 0, 0).stroke_width(3))))
        .map_err(err)?;
    Ok(())
}

fn draw_colour_bar<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>) -> Result<()> {
    let mut chart = ChartBuilder::on(area)
        .margin_top(50)
        .margin_bottom(55)
        .margin_right(40)
        .y_label_area_size(55)
        .caption("probability (log)", ("sans-serif", 16))
        .build_cartesian_2d(0.0..1.0, LOG_MIN..0.0)
        .map_err(err)?;
    chart
        .configure_mesh()
        .disable_mesh()
        .disable_x_axis()
        .y_labels(4)
        .y_label_formatter(&|v| format!("{}", 10f64.powf(*v)))
        .label_style(("sans-serif", 16))
        .draw()
        .map_err(err)?;
    let steps = 100;
    chart
        .draw_series((0..steps).map(|i| {
            let lo = LOG_MIN + (-LOG_MIN) * i as f64 / steps as f64;
            let hi = LOG_MIN + (-LOG_MIN) * (i + 1) as f64 / steps as f64;
            Rectangle::new([(0.0, lo), (1.0, hi)], viridis(i as f64 / steps as f64).filled())
        }))
        .map_err(err)?;
    Ok(())
}

fn draw_fig4<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
    panels: &[BeliefPanel],
) -> Result<()> {
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, ("sans-serif", 28)).map_err(err)?;
    let (w, h) = root.dim_in_pixel();
    let (main, legend_area) = root.split_vertically(h.saturating_sub(40));
    let (grid_area, bar_area) = main.split_horizontally(w.saturating_sub(150));
    let cols = panels.len().clamp(1, 4);
    let rows = panels.len().div_ceil(cols).max(1);
    for (area, panel) in grid_area.split_evenly((rows, cols)).iter().zip(panels) {
        draw_panel(area, panel)?;
    }
    draw_colour_bar(&bar_area)?;
    let legend = "red circle: true bumps   dashed: cart position (on both axes)   white: ruled out   grey: never legal";
    legend_area.draw(&Text::new(legend, (60, 8), ("sans-serif", 18))).map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Draws Fig. 4 to `<stem>.png` and `<stem>.svg`.
pub fn fig4(stem: &Path, title: &str, panels: &[BeliefPanel]) -> Result<()> {
    register_font();
    let cols = panels.len().clamp(1, 4) as u32;
    let size = (cols * 430 + 150, 520 * (panels.len() as u32).div_ceil(cols).max(1) + 90);
    write_png(&stem.with_extension("png"), size, |area| draw_fig4(area, title, panels))?;
    durable::write_with(&stem.with_extension("svg"), |svg| {
        draw_fig4(SVGBackend::new(svg, size).into_drawing_area(), title, panels)
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::finger::FINGER;

    fn tmp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("fig-test-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn decode_png(path: &Path) -> (u32, u32) {
        let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
        let reader = decoder.read_info().unwrap();
        let info = reader.info();
        (info.width, info.height)
    }

    #[test]
    fn fig2_writes_a_png_and_an_svg() {
        let d = tmp("fig2");
        let runs = (0..3)
            .map(|s| {
                (0..=20).map(|i| (i as f64 * 1e4, (i as f64 / 20.0).powf(0.5 + 0.1 * s as f64))).collect()
            })
            .collect();
        let agents =
            vec![AgentCurves { label: "dagger-pomdp".into(), style: style_of("dagger-pomdp"), runs }];
        let refs =
            vec![Reference { label: "pomdp-expert".into(), style: style_of("pomdp-expert"), level: 0.99 }];
        fig2(&d.join("fig2"), "test", &agents, &refs).unwrap();
        assert_eq!(decode_png(&d.join("fig2.png")), (1400, 900));
        let svg = std::fs::read_to_string(d.join("fig2.svg")).unwrap();
        assert!(
            svg.starts_with("<svg") && svg.contains("dagger-pomdp") && svg.trim_end().ends_with("</svg>")
        );
        if std::env::var_os("KEEP_TEST_FIGURES").is_none() {
            std::fs::remove_dir_all(&d).unwrap();
        }
    }

    #[test]
    fn fig2_draws_every_row_with_its_name_at_its_end() {
        let d = tmp("fig2-rows");
        let rows: Vec<&str> = registry::legend(&FINGER).iter().map(|r| r.name).collect();
        let agents: Vec<AgentCurves> = rows
            .iter()
            .enumerate()
            .map(|(k, row)| {
                let end = if row.ends_with("expert") { 8e6 } else { 1e5 + 5e4 * (k % 3) as f64 };
                let top = 0.3 + 0.07 * k as f64;
                let runs = (0..2)
                    .map(|s| {
                        (0..=20)
                            .map(|i| {
                                let f = i as f64 / 20.0;
                                (end * f, (top * f.powf(0.5) + 0.01 * s as f64).min(1.0))
                            })
                            .collect()
                    })
                    .collect();
                AgentCurves { label: row.to_string(), style: style_of(row), runs }
            })
            .collect();
        let refs =
            vec![Reference { label: "pomdp-expert".into(), style: style_of("pomdp-expert"), level: 0.99 }];
        fig2(&d.join("fig2"), "every row", &agents, &refs).unwrap();
        let svg = std::fs::read_to_string(d.join("fig2.svg")).unwrap();
        for row in &rows {
            // In the legend and at the end of the curve.
            let n = svg.lines().filter(|l| l.trim() == *row).count();
            assert!(n >= 2, "{row} is written {n} times");
        }
        if std::env::var_os("KEEP_TEST_FIGURES").is_none() {
            std::fs::remove_dir_all(&d).unwrap();
        }
    }

    /// CIE76 ΔE between two sRGB colours.
    fn delta_e(a: (u8, u8, u8), b: (u8, u8, u8)) -> f64 {
        fn lab(c: (u8, u8, u8)) -> [f64; 3] {
            let lin = |u: u8| {
                let u = f64::from(u) / 255.0;
                if u <= 0.04045 { u / 12.92 } else { ((u + 0.055) / 1.055).powf(2.4) }
            };
            let (r, g, b) = (lin(c.0), lin(c.1), lin(c.2));
            let x = (0.4124 * r + 0.3576 * g + 0.1805 * b) / 0.95047;
            let y = 0.2126 * r + 0.7152 * g + 0.0722 * b;
            let z = (0.0193 * r + 0.1192 * g + 0.9505 * b) / 1.08883;
            let f = |t: f64| if t > 0.008856 { t.cbrt() } else { 7.787 * t + 16.0 / 116.0 };
            [116.0 * f(y) - 16.0, 500.0 * (f(x) - f(y)), 200.0 * (f(y) - f(z))]
        }
        let (p, q) = (lab(a), lab(b));
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
    }

    #[test]
    fn every_row_of_fig2_is_told_apart_without_the_legend() {
        // A regression test: the history-state critic's light blue passed for the POMDP expert's blue,
        // and dagger-mdp-full-history's brown for the MDP expert's orange.
        for &domain in registry::DOMAINS {
            rows_told_apart(&registry::legend(domain).iter().map(|r| r.name).collect::<Vec<_>>());
        }
        assert_eq!(registry::legend(&FINGER).len(), registry::rows_of(&FINGER).count());
    }

    fn rows_told_apart(rows: &[&str]) {
        let styles: Vec<RowStyle> = rows.iter().map(|r| style_of(r)).collect();
        for (i, a) in rows.iter().enumerate() {
            for (j, b) in rows.iter().enumerate().skip(i + 1) {
                let (s, t) = (styles[i], styles[j]);
                let variants =
                    a.strip_suffix("-full-history") == Some(b) || b.strip_suffix("-full-history") == Some(a);
                if variants {
                    assert_eq!(s.rgb, t.rgb, "{a} and {b} share a hue");
                    assert!(s.dash != t.dash && s.marker != t.marker, "{a} and {b}: {s:?} {t:?}");
                } else {
                    let d = delta_e(s.rgb, t.rgb);
                    assert!(d >= 30.0, "{a} and {b} are only ΔE {d:.1} apart: {s:?} {t:?}");
                }
            }
        }
    }

    #[test]
    fn crowded_labels_are_moved_apart_and_lone_ones_stay() {
        // Three curves ending at 100% on the right edge, one far left at the same height.
        let ys = spread_labels(&[(1000, 50), (1000, 50), (1005, 55), (300, 50)], 200, 19);
        assert_eq!(ys[3], 50);
        let mut right = [ys[0], ys[1], ys[2]];
        right.sort();
        assert!(right.windows(2).all(|w| w[1] - w[0] >= 19), "{ys:?}");
        assert_eq!(right[0], 50);
        assert_eq!(spread_labels(&[(10, 10), (10, 100)], 200, 19), vec![10, 100]);
    }

    #[test]
    fn step_labels_are_short() {
        assert_eq!(steps_label(1e3), "1k");
        assert_eq!(steps_label(1.5e4), "15k");
        assert_eq!(steps_label(8e6), "8M");
        assert_eq!(steps_label(2.5e6), "2.5M");
    }

    #[test]
    fn the_band_covers_the_mean_and_stops_at_the_shortest_run() {
        let runs = vec![vec![(0.0, 0.0), (2.0, 0.5), (10.0, 1.0)], vec![(0.0, 0.2), (3.0, 0.3), (5.0, 0.6)]];
        let band = mean_band(&runs, 6);
        assert_eq!(band.last().unwrap().0, 5.0);
        let runs = vec![vec![(0.0, 0.0), (1e3, 0.1), (1e5, 1.0)], vec![(0.0, 0.2), (2e3, 0.3), (5e4, 0.6)]];
        let band = mean_band(&runs, 3);
        assert_eq!(band.iter().map(|p| p.0.round()).collect::<Vec<_>>(), vec![2e3, 1e4, 5e4]);
        for (_, m, lo, hi) in band {
            assert!(lo <= m && m <= hi);
        }
    }

    #[test]
    fn fig4_writes_four_panels() {
        let d = tmp("fig4");
        let mut grid = vec![0.0; 41 * 41];
        for p in finger_sim::legal_pairs().iter().take(100) {
            grid[p.cell()] = 0.01;
        }
        let panel = BeliefPanel { title: "start".into(), grid, cart: 5, bumps: (2, 10) };
        fig4(&d.join("fig4"), "test", &vec![panel; 4]).unwrap();
        let (w, h) = decode_png(&d.join("fig4.png"));
        assert!(w > 1000 && h > 400);
        if std::env::var_os("KEEP_TEST_FIGURES").is_none() {
            std::fs::remove_dir_all(&d).unwrap();
        }
    }
}
