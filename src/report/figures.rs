//! The paper's figures from a trace: Fig. 1 (tracking of each joint and its error),
//! Fig. 2 (each SRWNN's output and ĝ) and Fig. 3 (L2 norms of the weights), as PNG.

use super::number::axis_tick;
use crate::sim::run::TraceRow;
use plotters::prelude::*;
use std::io;
use std::path::{Path, PathBuf};

const JOINT_COLORS: [RGBColor; 3] = [
    RGBColor(31, 119, 180),
    RGBColor(214, 39, 40),
    RGBColor(44, 160, 44),
];
const FONT: &str = "sans-serif";

fn err<E: std::fmt::Display>(e: E) -> io::Error {
    io::Error::other(e.to_string())
}

/// One line of a panel.
struct Series {
    label: String,
    color: RGBColor,
    dashed: bool,
    points: Vec<(f64, f64)>,
}

fn y_range(series: &[Series]) -> (f64, f64) {
    let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &(_, y) in &s.points {
            if y.is_finite() {
                lo = lo.min(y);
                hi = hi.max(y);
            }
        }
    }
    if !lo.is_finite() {
        return (-1.0, 1.0);
    }
    let span = hi - lo;
    let pad = if span > 0.0 {
        0.08 * span
    } else {
        0.1 * lo.abs().max(1e-12)
    };
    (lo - pad, hi + pad)
}

fn panel<DB: DrawingBackend>(
    area: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    y_desc: &str,
    t_end: f64,
    series: &[Series],
) -> io::Result<()> {
    let (y0, y1) = y_range(series);
    let mut chart = ChartBuilder::on(area)
        .caption(title, (FONT, 20))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(84)
        .build_cartesian_2d(0.0..t_end, y0..y1)
        .map_err(err)?;
    chart
        .configure_mesh()
        .x_desc("t (s)")
        .y_desc(y_desc)
        .label_style((FONT, 14))
        .axis_desc_style((FONT, 15))
        .y_label_formatter(&|v| axis_tick(*v, y0, y1))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(err)?;
    for s in series {
        let style = ShapeStyle::from(&s.color).stroke_width(2);
        let color = s.color;
        if s.dashed {
            chart
                .draw_series(DashedLineSeries::new(s.points.iter().copied(), 7, 5, style))
                .map_err(err)?
                .label(s.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 22, y)], color.stroke_width(2))
                });
        } else {
            chart
                .draw_series(LineSeries::new(s.points.iter().copied(), style))
                .map_err(err)?
                .label(s.label.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 22, y)], color.stroke_width(2))
                });
        }
    }
    chart
        .configure_series_labels()
        .position(SeriesLabelPosition::UpperRight)
        .label_font((FONT, 14))
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .draw()
        .map_err(err)?;
    Ok(())
}

fn series_of(rows: &[TraceRow], f: impl Fn(&TraceRow) -> f64) -> Vec<(f64, f64)> {
    rows.iter().map(|r| (r.t, f(r))).collect()
}

fn per_joint(rows: &[TraceRow], name: &str, f: impl Fn(&TraceRow) -> [f64; 3]) -> Vec<Series> {
    (0..3)
        .map(|j| Series {
            label: format!("{name}, joint {}", j + 1),
            color: JOINT_COLORS[j],
            dashed: false,
            points: series_of(rows, |r| f(r)[j]),
        })
        .collect()
}

/// Writes `fig1_tracking.png`, `fig2_networks.png` and `fig3_weights.png` into `dir`.
pub fn write_figures(dir: &Path, rows: &[TraceRow], title: &str) -> io::Result<Vec<PathBuf>> {
    super::font::ensure_registered();
    if rows.len() < 2 {
        return Ok(Vec::new());
    }
    let t_end = rows.last().map(|r| r.t).unwrap_or(1.0).max(1e-9);
    let written = vec![
        dir.join("fig1_tracking.png"),
        dir.join("fig2_networks.png"),
        dir.join("fig3_weights.png"),
    ];
    fig1_tracking(&written[0], rows, title, t_end)?;
    fig2_networks(&written[1], rows, title, t_end)?;
    fig3_weights(&written[2], rows, title, t_end)?;
    Ok(written)
}

/// A white figure of `size` pixels with a title, split into `grid` (rows, columns) panels,
/// each drawn by `draw` from its cells.
fn figure(
    path: &Path,
    size: (u32, u32),
    title: &str,
    grid: (usize, usize),
    draw: impl FnOnce(&[DrawingArea<BitMapBackend<'_>, plotters::coord::Shift>]) -> io::Result<()>,
) -> io::Result<()> {
    let root = BitMapBackend::new(path, size).into_drawing_area();
    root.fill(&WHITE).map_err(err)?;
    let root = root.titled(title, (FONT, 26)).map_err(err)?;
    draw(&root.split_evenly(grid))?;
    root.present().map_err(err)
}

/// Fig. 1: q_i with q_d,i, and e_i.
fn fig1_tracking(path: &Path, rows: &[TraceRow], title: &str, t_end: f64) -> io::Result<()> {
    let heading = format!("Fig. 1 — tracking results and errors ({title})");
    figure(path, (1500, 1150), &heading, (3, 2), |cells| {
        for j in 0..3 {
            let track = [
                Series {
                    label: format!("q{}", j + 1),
                    color: JOINT_COLORS[j],
                    dashed: false,
                    points: series_of(rows, |r| r.q[j]),
                },
                Series {
                    label: format!("q_d{} (reference)", j + 1),
                    color: RGBColor(40, 40, 40),
                    dashed: true,
                    points: series_of(rows, |r| r.qd[j]),
                },
            ];
            panel(
                &cells[2 * j],
                &format!("Joint {}: position", j + 1),
                "angle (rad)",
                t_end,
                &track,
            )?;
            let e = [Series {
                label: format!("e{} = q{} − q_d{}", j + 1, j + 1, j + 1),
                color: JOINT_COLORS[j],
                dashed: false,
                points: series_of(rows, |r| r.e[j]),
            }];
            panel(
                &cells[2 * j + 1],
                &format!("Joint {}: tracking error", j + 1),
                "error (rad)",
                t_end,
                &e,
            )?;
        }
        Ok(())
    })
}

/// Fig. 2: network outputs and ĝ.
fn fig2_networks(path: &Path, rows: &[TraceRow], title: &str, t_end: f64) -> io::Result<()> {
    let heading = format!("Fig. 2 — SRWNN outputs and ĝ ({title})");
    figure(path, (1500, 1000), &heading, (2, 2), |cells| {
        panel(
            &cells[0],
            "(a) SRWNN1: estimate of Ξr (robot dynamics)",
            "output (rad/s²)",
            t_end,
            &per_joint(rows, "Ξr est.", |r| r.xi_r),
        )?;
        panel(
            &cells[1],
            "(b) SRWNN2: estimate of Ξa (joint flexibility)",
            "output (rad/s²)",
            t_end,
            &per_joint(rows, "Ξa est.", |r| r.xi_a),
        )?;
        panel(
            &cells[2],
            "(c) SRWNN3: estimate of Ξe (actuator)",
            "output (V)",
            t_end,
            &per_joint(rows, "Ξe est.", |r| r.xi_e),
        )?;
        panel(
            &cells[3],
            "(d) ĝ, estimate of the inductance L (H)",
            "ĝ (H)",
            t_end,
            &per_joint(rows, "ĝ", |r| r.g_hat),
        )
    })
}

/// Fig. 3: weight norms.
fn fig3_weights(path: &Path, rows: &[TraceRow], title: &str, t_end: f64) -> io::Result<()> {
    let heading = format!("Fig. 3 — L2 norms of the SRWNN weights ({title})");
    figure(path, (1500, 520), &heading, (1, 3), |cells| {
        panel(
            &cells[0],
            "(a) SRWNN1: ‖Ŵr‖",
            "L2 norm",
            t_end,
            &per_joint(rows, "‖Ŵr‖", |r| r.wr_norm),
        )?;
        panel(
            &cells[1],
            "(b) SRWNN2: ‖Ŵa‖",
            "L2 norm",
            t_end,
            &per_joint(rows, "‖Ŵa‖", |r| r.wa_norm),
        )?;
        panel(
            &cells[2],
            "(c) SRWNN3: ‖Ŵe‖",
            "L2 norm",
            t_end,
            &per_joint(rows, "‖Ŵe‖", |r| r.we_norm),
        )
    })
}
