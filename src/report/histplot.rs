//! Figures of a campaign: one histogram per metric (`histograms/<metric>.png`) and scatter
//! plots of a metric against a sampled parameter, as 900×500 PNGs meant to be pasted into a
//! report: DejaVu Sans text ([`super::font`]), axis titles with units, tick labels with at
//! most four significant digits (exponent form for very small or large magnitudes), a log x
//! axis for log-binned histograms, and the spec threshold and the p95 drawn as vertical lines
//! with a legend. The axes follow the data: a spec limit far from it is an arrow at the edge
//! with its value ([`super::axis`]), and a metric that is the same for every plant is said
//! in words ("all 1024 plants: 1.072e4 V") instead of drawn as one wide bar.
//!
//! PNG encoding goes through plotters' bitmap backend, which writes files; read the file back
//! (e.g. [`super::html::Figure::from_png_file`]) to embed it in the report.

use std::ops::Range;
use std::path::Path;

use plotters::coord::ranged1d::{Ranged, ValueFormatter};
use plotters::coord::types::{RangedCoordf64, RangedCoordu64};
use plotters::prelude::*;

use super::axis::{self, LimitMark};
use super::number::fmt_value;
use crate::stats::Histogram;

/// Width of every figure (px).
pub const WIDTH: u32 = 900;
/// Height of every figure (px).
pub const HEIGHT: u32 = 500;

const FONT: &str = "sans-serif";
const BAR: RGBColor = RGBColor(76, 114, 176);
const THRESHOLD: RGBColor = RGBColor(196, 30, 58);
const P95: RGBColor = RGBColor(221, 132, 20);
const POINT: RGBColor = RGBColor(76, 114, 176);

/// A figure that could not be drawn or written.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// Drawing or encoding failed (the message of the plotting backend).
    #[error("plot {path}: {message}")]
    Draw {
        /// The file being written.
        path: String,
        /// What went wrong.
        message: String,
    },
}

/// What to draw around a [`Histogram`].
#[derive(Clone, Debug, Default)]
pub struct HistogramPlot<'a> {
    /// Figure title, e.g. `"e_ult, joint 1"`.
    pub title: &'a str,
    /// Quantity on the x axis, e.g. `"ultimate error e_ult"`.
    pub quantity: &'a str,
    /// Unit, e.g. `"rad"` (empty for a dimensionless quantity).
    pub unit: &'a str,
    /// Spec threshold (pass when the metric is at most this), drawn as a red line.
    pub threshold: Option<f64>,
    /// 95th percentile, drawn as an orange dashed line.
    pub p95: Option<f64>,
    /// Values left out of the histogram because they were not finite (diverged plants).
    pub excluded: u64,
}

/// What to draw in a scatter plot of a metric (y) against a parameter (x).
#[derive(Clone, Debug, Default)]
pub struct ScatterPlot<'a> {
    /// Metric name, e.g. `"e_ult_1"`.
    pub metric: &'a str,
    /// Unit of the metric.
    pub metric_unit: &'a str,
    /// Parameter name, e.g. `"actual.mass_2"`.
    pub parameter: &'a str,
    /// Unit of the parameter (may be empty).
    pub parameter_unit: &'a str,
    /// Spearman ρ of the pair, shown in the title.
    pub rho: Option<f64>,
    /// Spec threshold of the metric, drawn as a red horizontal line.
    pub threshold: Option<f64>,
}

fn axis_title(quantity: &str, unit: &str) -> String {
    if unit.is_empty() {
        quantity.to_string()
    } else {
        format!("{quantity} ({unit})")
    }
}

fn draw_err<E: std::fmt::Debug>(path: &Path) -> impl FnOnce(E) -> PlotError + '_ {
    move |e| PlotError::Draw {
        path: path.display().to_string(),
        message: format!("{e:?}"),
    }
}

/// Range `lo..hi` padded by `frac` of its width (of its log width when `log`).
fn padded(lo: f64, hi: f64, frac: f64, log: bool) -> Range<f64> {
    if log {
        let f = 10f64.powf((hi / lo).log10() * frac);
        (lo / f)..(hi * f)
    } else {
        let w = hi - lo;
        (lo - w * frac)..(hi + w * frac)
    }
}

/// Position of `v` along an axis from `lo` to `hi` as a fraction in [0, 1].
fn axis_fraction(v: f64, lo: f64, hi: f64, log: bool) -> f64 {
    if log {
        (v / lo).ln() / (hi / lo).ln()
    } else {
        (v - lo) / (hi - lo)
    }
}

/// Writes the histogram figure to `path` (PNG, [`WIDTH`]×[`HEIGHT`]).
pub fn write_histogram_png(
    hist: &Histogram,
    plot: &HistogramPlot<'_>,
    path: &Path,
) -> Result<(), PlotError> {
    super::font::ensure_registered();
    let root = BitMapBackend::new(path, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err(path))?;
    if hist.counts.is_empty() {
        draw_empty(&root, plot.title, "no finite values to plot").map_err(draw_err(path))?;
        return root.present().map_err(draw_err(path));
    }
    if hist.counts.len() == 1 {
        // Only a constant column has one bin (every other has at least MIN_BINS).
        let v = plot.p95.unwrap_or((hist.edges[0] + hist.edges[1]) / 2.0);
        draw_constant(&root, plot, v, hist.total()).map_err(draw_err(path))?;
        return root.present().map_err(draw_err(path));
    }
    let mut lo = hist.edges[0];
    let mut hi = *hist.edges.last().unwrap();
    let log = hist.log_scale;
    let mark = axis::place_limit(lo, hi, plot.threshold, log);
    (lo, hi) = axis::include(lo, hi, mark);
    if let Some(t) = plot.p95.filter(|t| t.is_finite() && (!log || *t > 0.0)) {
        lo = lo.min(t);
        hi = hi.max(t);
    }
    let x = padded(lo, hi, 0.03, log);
    let ymax = hist.counts.iter().copied().max().unwrap_or(1).max(1);
    // Headroom for the legend above the tallest bar.
    let ytop = (ymax as f64 * 1.3).ceil() as u64 + 1;
    let x_title = axis_title(plot.quantity, plot.unit);
    let mut chart = ChartBuilder::on(&root);
    chart
        .caption(plot.title, (FONT, 24))
        .margin_top(12)
        .margin_left(16)
        .margin_right(28)
        .margin_bottom(10)
        .x_label_area_size(58)
        .y_label_area_size(70);
    if log {
        let c = chart
            .build_cartesian_2d(x.log_scale(), 0u64..ytop)
            .map_err(draw_err(path))?;
        draw_histogram_body(c, hist, plot, mark, &x_title, ytop).map_err(draw_err(path))?;
    } else {
        let c = chart
            .build_cartesian_2d(x, 0u64..ytop)
            .map_err(draw_err(path))?;
        draw_histogram_body(c, hist, plot, mark, &x_title, ytop).map_err(draw_err(path))?;
    }
    root.present().map_err(draw_err(path))
}

/// A constant column: its value in words, and where it stands against the limit.
fn draw_constant(
    root: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    plot: &HistogramPlot<'_>,
    v: f64,
    n: u64,
) -> DrawResult {
    let unit = if plot.unit.is_empty() {
        String::new()
    } else {
        format!(" {}", plot.unit)
    };
    let who = if plot.excluded > 0 {
        format!("all {n} plants that did not diverge")
    } else {
        format!("all {n} plants")
    };
    let mut lines = vec![format!("{who}: {}{unit}", fmt_value(v))];
    lines.push(format!("(exactly {v:?}{unit}; nothing to bin)"));
    if let Some(t) = plot.threshold {
        let side = if v <= t { "within" } else { "above" };
        lines.push(format!("{side} the spec limit {}{unit}", fmt_value(t)));
    }
    draw_message(root, plot.title, &lines)
}

type DrawResult =
    Result<(), DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>>;

/// The upper corner of the legend: over the lower bars.
fn legend_corner(hist: &Histogram, x_lo: f64, x_hi: f64) -> SeriesLabelPosition {
    let frac = |v: f64| axis_fraction(v, x_lo, x_hi, hist.log_scale);
    let (mut left, mut right) = (0u64, 0u64);
    for (i, &c) in hist.counts.iter().enumerate() {
        let (a, b) = (frac(hist.edges[i]), frac(hist.edges[i + 1]));
        if a < 0.45 {
            left = left.max(c);
        }
        if b > 0.55 {
            right = right.max(c);
        }
    }
    if right > left {
        SeriesLabelPosition::UpperLeft
    } else {
        SeriesLabelPosition::UpperRight
    }
}

fn draw_histogram_body<'a, X>(
    mut chart: ChartContext<'a, BitMapBackend<'a>, Cartesian2d<X, RangedCoordu64>>,
    hist: &Histogram,
    plot: &HistogramPlot<'_>,
    mark: LimitMark,
    x_title: &str,
    ytop: u64,
) -> DrawResult
where
    X: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    let n = hist.total();
    let legend_at = legend_corner(hist, chart.x_range().start, chart.x_range().end);
    chart
        .configure_mesh()
        .disable_x_mesh()
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .x_desc(x_title)
        .y_desc("plants per bin")
        .x_labels(10)
        .y_labels(8)
        .x_label_formatter(&|v| fmt_value(*v))
        .y_label_formatter(&|v| format!("{v}"))
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .draw()?;

    let label = if plot.excluded > 0 {
        format!("plants (n = {n}; {} non-finite left out)", plot.excluded)
    } else {
        format!("plants (n = {n})")
    };
    chart
        .draw_series(
            hist.counts
                .iter()
                .enumerate()
                .filter(|(_, &c)| c > 0)
                .map(|(i, &c)| {
                    Rectangle::new(
                        [(hist.edges[i], 0u64), (hist.edges[i + 1], c)],
                        BAR.filled(),
                    )
                }),
        )?
        .label(label)
        .legend(|(x, y)| Rectangle::new([(x, y - 6), (x + 16, y + 6)], BAR.filled()));
    // Thin white separators between bars.
    chart.draw_series(
        hist.counts
            .iter()
            .enumerate()
            .filter(|(_, &c)| c > 0)
            .map(|(i, &c)| {
                Rectangle::new(
                    [(hist.edges[i], 0u64), (hist.edges[i + 1], c)],
                    WHITE.stroke_width(1),
                )
            }),
    )?;

    if let Some(p) = plot.p95.filter(|v| v.is_finite()) {
        chart
            .draw_series(DashedLineSeries::new(
                [(p, 0u64), (p, ytop)],
                8,
                5,
                P95.stroke_width(2),
            ))?
            .label(format!("p95 = {}", fmt_value(p)))
            .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], P95.stroke_width(2)));
    }
    if let LimitMark::Inside(t) = mark {
        chart
            .draw_series(LineSeries::new(
                [(t, 0u64), (t, ytop)],
                THRESHOLD.stroke_width(3),
            ))?
            .label(format!("spec limit = {}", fmt_value(t)))
            .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], THRESHOLD.stroke_width(3)));
    }
    if let Some(t) = mark
        .value()
        .filter(|_| !matches!(mark, LimitMark::Inside(_)))
    {
        let area = chart.plotting_area().strip_coord_spec();
        // Between the legend and the tallest bar (the y axis reaches 1.3 × the tallest).
        axis::draw_offscale_x(
            &area,
            mark,
            &axis::offscale_label(t, plot.unit),
            THRESHOLD,
            0.19,
        )?;
    }
    chart
        .configure_series_labels()
        .position(legend_at)
        .margin(10)
        .label_font((FONT, 15))
        .background_style(WHITE)
        .border_style(BLACK.mix(0.4))
        .draw()?;
    Ok(())
}

fn draw_empty(
    root: &DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>,
    title: &str,
    message: &str,
) -> DrawResult {
    let style = TextStyle::from((FONT, 24).into_font()).color(&BLACK);
    root.draw_text(title, &style, (20, 16))?;
    let grey = BLACK.mix(0.6);
    let style = TextStyle::from((FONT, 18).into_font()).color(&grey);
    root.draw_text(message, &style, (20, (HEIGHT / 2) as i32))?;
    Ok(())
}

/// A figure that says something in words: the title, then `lines` (the first one large).
pub fn draw_message<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    lines: &[String],
) -> Result<(), DrawingAreaErrorKind<DB::ErrorType>> {
    let style = TextStyle::from((FONT, 24).into_font()).color(&BLACK);
    root.draw_text(title, &style, (20, 16))?;
    let (_, h) = root.dim_in_pixel();
    let mut y = (h / 2) as i32 - 40;
    for (i, line) in lines.iter().enumerate() {
        let (size, color) = if i == 0 {
            (30, BLACK.to_rgba())
        } else {
            (18, BLACK.mix(0.6))
        };
        let style = TextStyle::from((FONT, size).into_font()).color(&color);
        root.draw_text(line, &style, (40, y))?;
        y += size + 14;
    }
    Ok(())
}

/// Writes a scatter plot of `metric` (y) against `param` (x) to `path` (PNG,
/// [`WIDTH`]×[`HEIGHT`]). Rows where either value is non-finite are left out; the y axis is
/// logarithmic when every metric value is positive and they span more than two decades.
pub fn write_scatter_png(
    param: &[f64],
    metric: &[f64],
    plot: &ScatterPlot<'_>,
    path: &Path,
) -> Result<(), PlotError> {
    super::font::ensure_registered();
    let pts: Vec<(f64, f64)> = param
        .iter()
        .zip(metric)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| (*a, *b))
        .collect();
    let title = match plot.rho {
        Some(r) => format!(
            "{} vs {}  (Spearman ρ = {:+.2})",
            plot.metric, plot.parameter, r
        ),
        None => format!("{} vs {}", plot.metric, plot.parameter),
    };
    let root = BitMapBackend::new(path, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE).map_err(draw_err(path))?;
    if pts.is_empty() {
        draw_empty(&root, &title, "no finite values to plot").map_err(draw_err(path))?;
        return root.present().map_err(draw_err(path));
    }
    let (mut xlo, mut xhi) = (f64::INFINITY, f64::NEG_INFINITY);
    let (mut ylo, mut yhi) = (f64::INFINITY, f64::NEG_INFINITY);
    for &(x, y) in &pts {
        xlo = xlo.min(x);
        xhi = xhi.max(x);
        ylo = ylo.min(y);
        yhi = yhi.max(y);
    }
    let log_y = ylo > 0.0 && yhi / ylo > 100.0;
    let mark = axis::place_limit(ylo, yhi, plot.threshold, log_y);
    (ylo, yhi) = axis::include(ylo, yhi, mark);
    let widen = |lo: f64, hi: f64| {
        if lo == hi {
            let d = if lo == 0.0 { 0.5 } else { 0.05 * lo.abs() };
            (lo - d, hi + d)
        } else {
            (lo, hi)
        }
    };
    let (xlo, xhi) = widen(xlo, xhi);
    let (ylo, yhi) = widen(ylo, yhi);
    let x = padded(xlo, xhi, 0.03, false);
    let x_title = axis_title(plot.parameter, plot.parameter_unit);
    let y_title = axis_title(plot.metric, plot.metric_unit);
    let mut chart = ChartBuilder::on(&root);
    chart
        .caption(&title, (FONT, 24))
        .margin_top(12)
        .margin_left(16)
        .margin_right(28)
        .margin_bottom(10)
        .x_label_area_size(58)
        .y_label_area_size(86);
    if log_y {
        let y = padded(ylo, yhi, 0.04, true);
        let c = chart
            .build_cartesian_2d(x, y.log_scale())
            .map_err(draw_err(path))?;
        draw_scatter_body(c, &pts, log_y, plot, mark, &x_title, &y_title)
            .map_err(draw_err(path))?;
    } else {
        let y = padded(ylo, yhi, 0.04, false);
        let c = chart.build_cartesian_2d(x, y).map_err(draw_err(path))?;
        draw_scatter_body(c, &pts, log_y, plot, mark, &x_title, &y_title)
            .map_err(draw_err(path))?;
    }
    root.present().map_err(draw_err(path))
}

fn draw_scatter_body<'a, Y>(
    mut chart: ChartContext<'a, BitMapBackend<'a>, Cartesian2d<RangedCoordf64, Y>>,
    pts: &[(f64, f64)],
    log_y: bool,
    plot: &ScatterPlot<'_>,
    mark: LimitMark,
    x_title: &str,
    y_title: &str,
) -> DrawResult
where
    Y: Ranged<ValueType = f64> + ValueFormatter<f64>,
{
    chart
        .configure_mesh()
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .x_desc(x_title)
        .y_desc(y_title)
        .x_labels(10)
        .y_labels(8)
        .x_label_formatter(&|v| fmt_value(*v))
        .y_label_formatter(&|v| fmt_value(*v))
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .draw()?;
    // Legend in the less crowded upper corner.
    let (xr, yr) = (chart.x_range(), chart.y_range());
    let (mut left, mut right) = (0usize, 0usize);
    for &(x, y) in pts {
        if axis_fraction(y, yr.start, yr.end, log_y) > 0.7 {
            let fx = axis_fraction(x, xr.start, xr.end, false);
            if fx < 0.45 {
                left += 1;
            } else if fx > 0.55 {
                right += 1;
            }
        }
    }
    let legend_at = if right > left {
        SeriesLabelPosition::UpperLeft
    } else {
        SeriesLabelPosition::UpperRight
    };
    // Smaller, more transparent markers for big campaigns so density stays visible.
    let (r, alpha) = match pts.len() {
        0..=500 => (3, 0.7),
        501..=5000 => (2, 0.45),
        _ => (1, 0.25),
    };
    chart
        .draw_series(
            pts.iter()
                .map(|&(x, y)| Circle::new((x, y), r, POINT.mix(alpha).filled())),
        )?
        .label(format!("plants (n = {})", pts.len()))
        .legend(|(x, y)| Circle::new((x + 8, y), 4, POINT.filled()));
    if let LimitMark::Inside(t) = mark {
        chart
            .draw_series(LineSeries::new(
                [(xr.start, t), (xr.end, t)],
                THRESHOLD.stroke_width(3),
            ))?
            .label(format!("spec limit = {}", fmt_value(t)))
            .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], THRESHOLD.stroke_width(3)));
    }
    if let Some(t) = mark
        .value()
        .filter(|_| !matches!(mark, LimitMark::Inside(_)))
    {
        let area = chart.plotting_area().strip_coord_spec();
        let label = axis::offscale_label(t, plot.metric_unit);
        axis::draw_offscale_y(&area, mark, &label, THRESHOLD, 0.5)?;
    }
    chart
        .configure_series_labels()
        .position(legend_at)
        .margin(10)
        .label_font((FONT, 15))
        .background_style(WHITE)
        .border_style(BLACK.mix(0.4))
        .draw()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn is_png(path: &Path) -> bool {
        let b = std::fs::read(path).unwrap();
        b.len() > 1000 && b.starts_with(b"\x89PNG\r\n\x1a\n")
    }

    #[test]
    fn degenerate_figures_render() {
        // EDFJ_REPORT_OUT=DIR keeps the figures for a look.
        let tmp = tempfile::tempdir().unwrap();
        let dir = std::env::var_os("EDFJ_REPORT_OUT").map_or(tmp.path().to_path_buf(), |d| {
            let d = std::path::PathBuf::from(d).join("degenerate");
            std::fs::create_dir_all(&d).unwrap();
            d
        });
        let cases: [(&str, Vec<f64>, Option<f64>); 4] = [
            ("constant", vec![0.02; 50], Some(0.05)),
            ("empty", vec![f64::NAN; 5], Some(0.05)),
            (
                "signed",
                (0..200).map(|i| (i as f64 - 100.0) * 0.37).collect(),
                Some(-300.0),
            ),
            (
                "far-threshold",
                (1..300).map(|i| 1e-3 * i as f64 * i as f64).collect(),
                Some(1e4),
            ),
        ];
        for (name, values, threshold) in cases {
            let h = Histogram::auto(&values);
            let p = dir.join(format!("{name}.png"));
            let plot = HistogramPlot {
                title: name,
                quantity: "value",
                unit: "rad",
                threshold,
                p95: None,
                excluded: 0,
            };
            write_histogram_png(&h, &plot, &p).unwrap();
            assert!(is_png(&p), "{name}");
            let x: Vec<f64> = (0..values.len()).map(|i| i as f64).collect();
            let sp = ScatterPlot {
                metric: name,
                metric_unit: "rad",
                parameter: "index",
                parameter_unit: "",
                rho: None,
                threshold,
            };
            let q = dir.join(format!("{name}-scatter.png"));
            write_scatter_png(&x, &values, &sp, &q).unwrap();
            assert!(is_png(&q), "{name} scatter");
        }
    }
}
