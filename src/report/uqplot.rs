//! The figures of the uncertainty-quantification sections of the report, as PNG (same
//! style as [`super::histplot`]):
//!
//! - [`write_bar_panels`]: horizontal bars per parameter in up to three panels — Sobol'
//!   indices (S_i and ST_i with their interval whiskers) and PRCC tornado charts (a bar per
//!   parameter, Spearman ρ as a diamond, the 95 % significance band shaded);
//! - [`write_exceedance_png`]: exceedance curves 1 − ECDF of a metric per joint, on a log
//!   probability axis, with the DKW 95 % band and the spec limit (an arrow when off scale);
//! - [`write_scatter_matrix_png`]: a scatter-plot matrix of up to four parameters, plants
//!   coloured by pass/fail, the diagonal a histogram of each class.

use std::ops::Range;
use std::path::Path;

use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::axis::{self, LimitMark};
use super::histplot::{draw_message, PlotError};
use super::number::fmt_value;
use crate::stats::exceedance::ExceedancePoint;

/// Even sizes only: the vendored font rounds the baseline of odd sizes unevenly (a '.'
/// a pixel above its neighbours).
const FONT: &str = "sans-serif";
/// S_i, PRCC > 0, a passing plant.
pub const BLUE: RGBColor = RGBColor(76, 114, 176);
/// ST_i.
pub const ORANGE: RGBColor = RGBColor(221, 132, 20);
/// PRCC < 0, a failing plant, the spec limit.
pub const RED: RGBColor = RGBColor(196, 30, 58);
/// A passing plant.
pub const GREEN: RGBColor = RGBColor(44, 140, 60);
/// One colour per joint.
pub const JOINT: [RGBColor; 3] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
];

fn draw_err<E: std::fmt::Debug>(path: &Path) -> impl Fn(E) -> PlotError + '_ {
    move |e| PlotError::Draw {
        path: path.display().to_string(),
        message: format!("{e:?}"),
    }
}

type Area<'a> = DrawingArea<BitMapBackend<'a>, Shift>;
type DrawResult =
    Result<(), DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>;

/// One bar of a row.
#[derive(Clone, Debug)]
pub struct Bar {
    /// Its value.
    pub value: f64,
    /// A whisker, when there is an interval.
    pub interval: Option<[f64; 2]>,
    /// Its colour.
    pub color: RGBColor,
}

/// One row (a parameter) of a panel.
#[derive(Clone, Debug)]
pub struct BarRow {
    /// The parameter.
    pub label: String,
    /// One or two bars, drawn side by side within the row.
    pub bars: Vec<Bar>,
    /// A diamond marker (e.g. Spearman ρ beside a PRCC bar).
    pub marker: Option<f64>,
}

/// One panel of bars.
#[derive(Clone, Debug, Default)]
pub struct BarPanel {
    /// Its title (e.g. `joint 1`).
    pub title: String,
    /// Rows, top first.
    pub rows: Vec<BarRow>,
    /// Shaded band ±b around 0 (PRCC not significant inside).
    pub band: Option<f64>,
    /// Said in words instead of bars when there are none (why).
    pub message: String,
}

/// What [`write_bar_panels`] draws around the panels.
#[derive(Clone, Debug)]
pub struct BarFigure<'a> {
    /// The figure's title.
    pub title: &'a str,
    /// The x axis: its title and range.
    pub x_desc: &'a str,
    /// The x range.
    pub x_range: Range<f64>,
    /// Legend entries: (text, colour, is a marker).
    pub legend: Vec<(String, RGBColor, bool)>,
}

/// Height of one bar row (px).
const ROW_PX: u32 = 26;
/// Width of the parameter labels (px).
const LABEL_PX: u32 = 150;

/// Writes panels of horizontal bars side by side (module docs).
pub fn write_bar_panels(
    path: &Path,
    fig: &BarFigure<'_>,
    panels: &[BarPanel],
) -> Result<(), PlotError> {
    super::font::ensure_registered();
    let rows = panels
        .iter()
        .map(|p| p.rows.len())
        .max()
        .unwrap_or(0)
        .max(4) as u32;
    // One panel: wide enough for the figure's title and legend.
    let width = (450 * panels.len().max(1) as u32).max(720);
    let height = 150 + rows * ROW_PX;
    let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err(path))?;
    let root = root.titled(fig.title, (FONT, 22)).map_err(draw_err(path))?;
    let (_, h) = root.dim_in_pixel();
    let (body, foot) = root.split_vertically(h as i32 - 44);
    for (area, panel) in body
        .split_evenly((1, panels.len().max(1)))
        .iter()
        .zip(panels)
    {
        bar_panel(area, fig, panel).map_err(draw_err(path))?;
    }
    legend_row(&foot, &fig.legend).map_err(draw_err(path))?;
    root.present().map_err(draw_err(path))
}

fn bar_panel(area: &Area<'_>, fig: &BarFigure<'_>, panel: &BarPanel) -> DrawResult {
    if panel.rows.is_empty() {
        let lines = vec![panel.message.clone()];
        return draw_message_small(area, &panel.title, &lines);
    }
    let n = panel.rows.len();
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 16))
        .margin(8)
        .margin_right(16)
        .x_label_area_size(44)
        .y_label_area_size(LABEL_PX)
        .build_cartesian_2d(fig.x_range.clone(), -0.5..(n as f64 - 0.5))?;
    chart
        .configure_mesh()
        .disable_y_mesh()
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.1))
        .x_labels(6)
        .y_labels(0)
        .x_desc(fig.x_desc)
        .x_label_formatter(&|v| fmt_value(*v))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 14))
        .draw()?;
    if let Some(b) = panel.band {
        let band = Rectangle::new([(-b, -0.5), (b, n as f64 - 0.5)], BLACK.mix(0.08).filled());
        chart.draw_series([band])?;
    }
    let y0 = |i: usize| (n - 1 - i) as f64;
    chart.draw_series([PathElement::new(
        vec![(0.0, -0.5), (0.0, n as f64 - 0.5)],
        BLACK.mix(0.6).stroke_width(1),
    )])?;
    for (i, row) in panel.rows.iter().enumerate() {
        let k = row.bars.len().max(1) as f64;
        let h = 0.7 / k;
        for (b, bar) in row.bars.iter().enumerate() {
            let top = y0(i) + 0.35 - b as f64 * h;
            let (lo, hi) = (top - h * 0.9, top);
            let clip = |v: f64| v.clamp(fig.x_range.start, fig.x_range.end);
            chart.draw_series([Rectangle::new(
                [(0.0, lo), (clip(bar.value), hi)],
                bar.color.filled(),
            )])?;
            if let Some([a, z]) = bar.interval {
                let mid = (lo + hi) / 2.0;
                let st = BLACK.stroke_width(1);
                chart.draw_series([
                    PathElement::new(vec![(clip(a), mid), (clip(z), mid)], st),
                    PathElement::new(vec![(clip(a), lo), (clip(a), hi)], st),
                    PathElement::new(vec![(clip(z), lo), (clip(z), hi)], st),
                ])?;
            }
        }
        if let Some(m) = row.marker {
            let c = chart.backend_coord(&(m.clamp(fig.x_range.start, fig.x_range.end), y0(i)));
            let r = area.get_pixel_range();
            let (x, y) = (c.0 - r.0.start, c.1 - r.1.start);
            area.draw(&Polygon::new(
                vec![(x, y - 6), (x + 6, y), (x, y + 6), (x - 6, y)],
                BLACK.filled(),
            ))?;
        }
        let c = chart.backend_coord(&(fig.x_range.start, y0(i)));
        let r = area.get_pixel_range();
        let style = TextStyle::from((FONT, 14).into_font())
            .color(&BLACK)
            .pos(Pos::new(HPos::Right, VPos::Center));
        area.draw_text(&row.label, &style, (c.0 - r.0.start - 6, c.1 - r.1.start))?;
    }
    Ok(())
}

fn draw_message_small(area: &Area<'_>, title: &str, lines: &[String]) -> DrawResult {
    let style = TextStyle::from((FONT, 16).into_font()).color(&BLACK);
    area.draw_text(title, &style, (20, 10))?;
    let grey = BLACK.mix(0.6);
    let style = TextStyle::from((FONT, 14).into_font()).color(&grey);
    for (i, l) in lines.iter().enumerate() {
        area.draw_text(l, &style, (20, 60 + 24 * i as i32))?;
    }
    Ok(())
}

/// A row of legend entries along the bottom of a figure.
fn legend_row(area: &Area<'_>, entries: &[(String, RGBColor, bool)]) -> DrawResult {
    let style = TextStyle::from((FONT, 14).into_font()).color(&BLACK);
    let mut x = 20;
    for (text, color, marker) in entries {
        if *marker {
            area.draw(&Polygon::new(
                vec![(x + 8, 14), (x + 14, 20), (x + 8, 26), (x + 2, 20)],
                color.filled(),
            ))?;
        } else {
            area.draw(&Rectangle::new([(x, 13), (x + 18, 27)], color.filled()))?;
        }
        area.draw_text(text, &style, (x + 24, 13))?;
        let (w, _) = area.estimate_text_size(text, &style)?;
        x += 24 + w as i32 + 28;
    }
    Ok(())
}

/// One exceedance curve.
#[derive(Clone, Debug)]
pub struct Curve {
    /// Legend text.
    pub label: String,
    /// The curve ([`crate::stats::exceedance::exceedance_curve`]).
    pub points: Vec<ExceedancePoint>,
    /// ε of its DKW band.
    pub epsilon: f64,
    /// Its colour.
    pub color: RGBColor,
}

/// What [`write_exceedance_png`] draws.
#[derive(Clone, Debug)]
pub struct ExceedancePlot<'a> {
    /// Title.
    pub title: &'a str,
    /// x axis quantity (e.g. `ultimate tracking error e_ult`).
    pub quantity: &'a str,
    /// Its unit.
    pub unit: &'a str,
    /// The curves (one per joint with data).
    pub curves: Vec<Curve>,
    /// Lines for columns without a curve (e.g. `joint 1: all 1024 plants: 1.075e4 V`).
    pub remarks: Vec<String>,
    /// The spec limit.
    pub limit: Option<f64>,
    /// Lowest probability on the axis (about 1/(2n)).
    pub p_floor: f64,
}

/// Writes exceedance curves with their DKW bands (module docs), 900×500.
pub fn write_exceedance_png(path: &Path, plot: &ExceedancePlot<'_>) -> Result<(), PlotError> {
    super::font::ensure_registered();
    let root = BitMapBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err(path))?;
    let pts = plot.curves.iter().flat_map(|c| c.points.iter());
    let (lo, hi) = pts.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
        (a.min(p.x), b.max(p.x))
    });
    if !lo.is_finite() {
        let mut lines = plot.remarks.clone();
        if lines.is_empty() {
            lines.push("no finite values to plot".into());
        }
        draw_message(&root, plot.title, &lines).map_err(draw_err(path))?;
        return root.present().map_err(draw_err(path));
    }
    let log = lo > 0.0 && hi / lo > 100.0;
    let mark = axis::place_limit(lo, hi, plot.limit, log);
    let (lo, hi) = axis::include(lo, hi, mark);
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else {
        (
            lo - 0.05 * lo.abs().max(1e-9),
            hi + 0.05 * hi.abs().max(1e-9),
        )
    };
    let x = if log {
        let f = (hi / lo).powf(0.03);
        (lo / f)..(hi * f)
    } else {
        (lo - 0.03 * (hi - lo))..(hi + 0.03 * (hi - lo))
    };
    let mut chart = ChartBuilder::on(&root);
    chart
        .caption(plot.title, (FONT, 22))
        .margin(12)
        .margin_right(28)
        .x_label_area_size(54)
        .y_label_area_size(80);
    let y = (plot.p_floor..1.2).log_scale();
    if log {
        let c = chart
            .build_cartesian_2d(x.log_scale(), y)
            .map_err(draw_err(path))?;
        exceedance_body(c, plot, mark).map_err(draw_err(path))?;
    } else {
        let c = chart.build_cartesian_2d(x, y).map_err(draw_err(path))?;
        exceedance_body(c, plot, mark).map_err(draw_err(path))?;
    }
    root.present().map_err(draw_err(path))
}

/// The staircase of a curve, its probabilities mapped by `f` and kept above `floor`: the
/// level between two values is the exceedance of the upper one (P(X > x) = P(X ≥ xᵢ) for
/// xᵢ₋₁ ≤ x < xᵢ), dropping at each value to the next level and after the last to 0.
fn staircase(points: &[ExceedancePoint], f: impl Fn(f64) -> f64, floor: f64) -> Vec<(f64, f64)> {
    let mut v = Vec::with_capacity(2 * points.len());
    for (i, pt) in points.iter().enumerate() {
        let next = points.get(i + 1).map_or(0.0, |q| q.p);
        v.push((pt.x, f(pt.p).max(floor)));
        v.push((pt.x, f(next).max(floor)));
    }
    v
}

fn exceedance_body<'a, X, Y>(
    mut chart: ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, Y>>,
    plot: &ExceedancePlot<'_>,
    mark: LimitMark,
) -> DrawResult
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let x_desc = if plot.unit.is_empty() {
        plot.quantity.to_string()
    } else {
        format!("{} ({})", plot.quantity, plot.unit)
    };
    chart
        .configure_mesh()
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.1))
        .x_desc(x_desc)
        .y_desc("P(metric ≥ value)")
        .x_labels(10)
        .y_labels(8)
        .x_label_formatter(&|v| fmt_value(*v))
        .y_label_formatter(&|v| fmt_value(*v))
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 16))
        .draw()?;
    let floor = plot.p_floor;
    for c in &plot.curves {
        let up = staircase(&c.points, |p| (p + c.epsilon).min(1.0), floor);
        let down = staircase(&c.points, |p| p - c.epsilon, floor);
        let mut poly = up.clone();
        poly.extend(down.iter().rev());
        chart.draw_series([Polygon::new(poly, c.color.mix(0.15).filled())])?;
        let line = staircase(&c.points, |p| p, floor);
        let color = c.color;
        chart
            .draw_series([PathElement::new(line, color.stroke_width(2))])?
            .label(c.label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 18, y)], color.stroke_width(2))
            });
    }
    if let LimitMark::Inside(t) = mark {
        chart
            .draw_series([PathElement::new(
                vec![(t, floor), (t, 1.2)],
                RED.stroke_width(3),
            )])?
            .label(format!("spec limit = {}", fmt_value(t)))
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 18, y)], RED.stroke_width(3)));
    }
    for r in &plot.remarks {
        chart
            .draw_series(std::iter::empty::<Circle<(f64, f64), i32>>())?
            .label(r.clone());
    }
    if let Some(t) = mark
        .value()
        .filter(|_| !matches!(mark, LimitMark::Inside(_)))
    {
        let area = chart.plotting_area().strip_coord_spec();
        axis::draw_offscale_x(&area, mark, &axis::offscale_label(t, plot.unit), RED, 0.3)?;
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::LowerLeft)
        .margin(10)
        .label_font((FONT, 14))
        .background_style(WHITE)
        .border_style(BLACK.mix(0.4))
        .draw()?;
    Ok(())
}

/// What [`write_scatter_matrix_png`] draws.
#[derive(Clone, Debug)]
pub struct MatrixPlot<'a> {
    /// Title.
    pub title: &'a str,
    /// Parameter names (up to 4) with their units.
    pub names: Vec<(String, String)>,
    /// Their values, one column per name.
    pub columns: Vec<Vec<f64>>,
    /// Each plant passed.
    pub pass: Vec<bool>,
}

/// Writes a scatter-plot matrix (module docs), 1100×1100.
pub fn write_scatter_matrix_png(path: &Path, plot: &MatrixPlot<'_>) -> Result<(), PlotError> {
    super::font::ensure_registered();
    let k = plot.names.len();
    let root = BitMapBackend::new(path, (1100, 1100)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err(path))?;
    let root = root
        .titled(plot.title, (FONT, 22))
        .map_err(draw_err(path))?;
    if k == 0 {
        let lines = vec!["no sampled parameters".to_string()];
        draw_message(&root, "", &lines).map_err(draw_err(path))?;
        return root.present().map_err(draw_err(path));
    }
    let (_, h) = root.dim_in_pixel();
    let (body, foot) = root.split_vertically(h as i32 - 44);
    let passes = plot.pass.iter().filter(|&&p| p).count();
    let legend = vec![
        (format!("pass ({passes} plants)"), GREEN, true),
        (
            format!("fail ({} plants)", plot.pass.len() - passes),
            RED,
            true,
        ),
    ];
    let cells = body.split_evenly((k, k));
    for i in 0..k {
        for j in 0..k {
            matrix_cell(&cells[i * k + j], plot, i, j).map_err(draw_err(path))?;
        }
    }
    legend_row(&foot, &legend).map_err(draw_err(path))?;
    root.present().map_err(draw_err(path))
}

fn span(v: &[f64]) -> Range<f64> {
    let (lo, hi) = v
        .iter()
        .filter(|x| x.is_finite())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    if !lo.is_finite() {
        return 0.0..1.0;
    }
    let w = if hi > lo {
        hi - lo
    } else {
        lo.abs().max(1.0) * 0.05
    };
    (lo - 0.04 * w)..(hi + 0.04 * w)
}

fn matrix_cell(area: &Area<'_>, plot: &MatrixPlot<'_>, i: usize, j: usize) -> DrawResult {
    let k = plot.names.len();
    let (xs, ys) = (&plot.columns[j], &plot.columns[i]);
    let label = |(n, u): &(String, String)| {
        if u.is_empty() {
            n.clone()
        } else {
            format!("{n} ({u})")
        }
    };
    let mut b = ChartBuilder::on(area);
    b.margin(6)
        .x_label_area_size(if i + 1 == k { 46 } else { 20 })
        .y_label_area_size(if j == 0 { 62 } else { 34 });
    if i == j {
        let bins = 20;
        let r = span(xs);
        let w = (r.end - r.start) / bins as f64;
        let count = |want: bool| {
            let mut c = vec![0u32; bins];
            for (x, p) in xs.iter().zip(&plot.pass) {
                if *p == want && x.is_finite() {
                    c[(((x - r.start) / w) as usize).min(bins - 1)] += 1;
                }
            }
            c
        };
        let (cp, cf) = (count(true), count(false));
        let top = cp.iter().chain(&cf).copied().max().unwrap_or(1).max(1) as f64 * 1.1;
        let mut c = b.build_cartesian_2d(r.clone(), 0.0..top)?;
        mesh(
            &mut c,
            if i + 1 == k {
                label(&plot.names[j])
            } else {
                String::new()
            },
            // The row's name at the left edge, as in the other rows (the axis counts plants).
            if j == 0 {
                label(&plot.names[i])
            } else {
                String::new()
            },
        )?;
        for (counts, color) in [(cf, RED), (cp, GREEN)] {
            c.draw_series(
                counts
                    .iter()
                    .enumerate()
                    .filter(|(_, &n)| n > 0)
                    .map(|(t, &n)| {
                        let x0 = r.start + t as f64 * w;
                        Rectangle::new([(x0, 0.0), (x0 + w, n as f64)], color.mix(0.45).filled())
                    }),
            )?;
        }
        return Ok(());
    }
    let mut c = b.build_cartesian_2d(span(xs), span(ys))?;
    let xd = if i + 1 == k {
        label(&plot.names[j])
    } else {
        String::new()
    };
    let yd = if j == 0 {
        label(&plot.names[i])
    } else {
        String::new()
    };
    mesh(&mut c, xd, yd)?;
    // Solid colours (no blending) keep the PNG small; failures drawn over passes.
    for want in [true, false] {
        let color = if want { GREEN } else { RED };
        c.draw_series(
            xs.iter()
                .zip(ys)
                .zip(&plot.pass)
                .filter(|(_, &p)| p == want)
                .map(|((&x, &y), _)| Circle::new((x, y), 2, color.filled())),
        )?;
    }
    Ok(())
}

fn mesh<'a>(
    c: &mut ChartContext<'a, BitMapBackend<'a>, Cartesian2d<RangedCoordf64, RangedCoordf64>>,
    x_desc: String,
    y_desc: String,
) -> DrawResult {
    c.configure_mesh()
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.08))
        .x_labels(4)
        .y_labels(4)
        .x_desc(x_desc)
        .y_desc(y_desc)
        .x_label_formatter(&|v| fmt_value(*v))
        .y_label_formatter(&|v| fmt_value(*v))
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 14))
        .draw()
}
