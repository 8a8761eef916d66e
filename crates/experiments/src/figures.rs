//! The paper's figures, drawn with plotters into PNG and SVG.
//!
//! - [`fig2`]: success rate against environment steps, one curve per agent (mean over seeds,
//!   95% bootstrap band), with the experts' final levels as dashed reference lines;
//! - [`fig4`]: panels of the 41 × 41 belief (x = right bump, y = left bump) along one
//!   trajectory, with the cart and the true bumps marked and one colour bar.
//!
//! Text is rendered with the DejaVu Sans font shipped in `assets/`, so a fresh machine
//! without system fonts draws the same PNG.

use std::path::Path;
use std::sync::Once;

use anyhow::{Result, anyhow};
use plotters::coord::Shift;
use plotters::prelude::*;

use crate::stats;

static FONT: Once = Once::new();
const FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

fn register_font() {
    FONT.call_once(|| {
        // The bytes are compiled in and known good; a failure would only lose text.
        for style in [FontStyle::Normal, FontStyle::Bold] {
            let _ = plotters::style::register_font("sans-serif", style, FONT_BYTES);
        }
    });
}

fn err<E: std::fmt::Display>(e: E) -> anyhow::Error {
    anyhow!("drawing failed: {e}")
}

/// A colour-blind-friendly palette (Okabe–Ito), one colour per agent in a fixed order.
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(0, 114, 178),   // blue
    RGBColor(213, 94, 0),    // vermillion
    RGBColor(0, 158, 115),   // bluish green
    RGBColor(204, 121, 167), // reddish purple
    RGBColor(230, 159, 0),   // orange
    RGBColor(86, 180, 233),  // sky blue
    RGBColor(120, 120, 120), // grey
    RGBColor(0, 0, 0),       // black
    RGBColor(0, 90, 50),     // dark green (the full-history variant of the row in bluish green)
    RGBColor(140, 60, 0),    // brown
];

/// One agent's curves: one `(env_steps, success)` sequence per seed.
#[derive(Clone, Debug)]
pub struct AgentCurves {
    /// The legend label.
    pub label: String,
    /// Index into [`PALETTE`].
    pub color: usize,
    /// One curve per seed, sorted by env steps.
    pub runs: Vec<Vec<(f64, f64)>>,
}

/// A horizontal reference line (an expert's final success).
#[derive(Clone, Debug)]
pub struct Reference {
    /// The legend label.
    pub label: String,
    /// Index into [`PALETTE`].
    pub color: usize,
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

fn draw_fig2<DB: DrawingBackend>(
    root: DrawingArea<DB, Shift>,
    title: &str,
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
        .x_label_area_size(60)
        .y_label_area_size(70)
        .build_cartesian_2d((X_MIN..x_max).log_scale(), 0.0..1.02)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("environment steps (log scale)")
        .y_desc("success rate")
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
        let c = PALETTE[r.color % PALETTE.len()];
        chart
            .draw_series(DashedLineSeries::new(
                [(X_MIN, r.level), (x_max, r.level)],
                10,
                6,
                c.stroke_width(2),
            ))
            .map_err(err)?
            .label(format!("{} final {:.1}%", r.label, 100.0 * r.level))
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 12, y)], c.stroke_width(2)));
    }
    // One seed count for every agent goes into the caption (set by the caller); otherwise each
    // label says its own.
    let same_seeds = agents.windows(2).all(|w| w[0].runs.len() == w[1].runs.len());
    for a in agents {
        let c = PALETTE[a.color % PALETTE.len()];
        let band = mean_band(&a.runs, 120);
        if band.is_empty() {
            continue;
        }
        let mut poly: Vec<(f64, f64)> = band.iter().map(|p| (p.0, p.3)).collect();
        poly.extend(band.iter().rev().map(|p| (p.0, p.2)));
        chart.draw_series(std::iter::once(Polygon::new(poly, c.mix(0.18).filled()))).map_err(err)?;
        let n = a.runs.len();
        chart
            .draw_series(LineSeries::new(band.iter().map(|p| (p.0, p.1)), c.stroke_width(3)))
            .map_err(err)?
            .label(if same_seeds { a.label.clone() } else { format!("{} ({n} seeds)", a.label) })
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 12, y)], c.stroke_width(3)));
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperLeft)
        .background_style(WHITE.mix(0.9))
        .border_style(BLACK)
        .label_font(("sans-serif", 18))
        .draw()
        .map_err(err)?;
    root.present().map_err(err)?;
    Ok(())
}

/// Draws Fig. 2 to `<stem>.png` and `<stem>.svg`.
pub fn fig2(stem: &Path, title: &str, agents: &[AgentCurves], references: &[Reference]) -> Result<()> {
    register_font();
    let size = (1400, 900);
    let png = stem.with_extension("png");
    draw_fig2(BitMapBackend::new(&png, size).into_drawing_area(), title, agents, references)?;
    let svg = stem.with_extension("svg");
    draw_fig2(SVGBackend::new(&svg, size).into_drawing_area(), title, agents, references)?;
    Ok(())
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
    let png = stem.with_extension("png");
    draw_fig4(BitMapBackend::new(&png, size).into_drawing_area(), title, panels)?;
    let svg = stem.with_extension("svg");
    draw_fig4(SVGBackend::new(&svg, size).into_drawing_area(), title, panels)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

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
        let agents = vec![AgentCurves { label: "dagger-pomdp".into(), color: 0, runs }];
        let refs = vec![Reference { label: "pomdp-expert".into(), color: 7, level: 0.99 }];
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
