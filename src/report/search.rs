//! The pages and figure of the worst-case search (`worst`, `margin`): a `report.html` in the
//! form of a campaign's (same style, figures embedded, no external fetches), filled from
//! [`SearchPage`], plain owned data — a header of facts, verdict cards, remarks, figures and
//! tables — and the convergence figure (objective of every evaluation and the worst so far
//! against the number of simulated plants, the phases marked).

use std::fmt::Write as _;
use std::path::Path;

use plotters::prelude::*;

use super::histplot::{PlotError, HEIGHT, WIDTH};
use super::html::{escape, Figure, CSS, SCRIPT};
use super::number::fmt_value;

const FONT: &str = "sans-serif";
const POINT: RGBColor = RGBColor(76, 114, 176);
const WORST: RGBColor = RGBColor(196, 30, 58);
const PHASE: RGBColor = RGBColor(120, 120, 120);
const LIMIT: RGBColor = RGBColor(221, 132, 20);

/// One verdict card.
#[derive(Clone, Debug, Default)]
pub struct Card {
    /// `ok`, `bad`, `warn` or empty.
    pub class: String,
    /// The small label above.
    pub label: String,
    /// The big value.
    pub big: String,
    /// The line under it.
    pub sub: String,
}

/// One table cell.
#[derive(Clone, Debug, Default)]
pub struct Cell {
    /// Its text.
    pub text: String,
    /// CSS class: `l` (left-aligned), `over` (a violated bound), or empty.
    pub class: &'static str,
}

impl Cell {
    /// A right-aligned cell.
    pub fn num(text: impl Into<String>) -> Cell {
        Cell {
            text: text.into(),
            class: "",
        }
    }
    /// A left-aligned cell.
    pub fn left(text: impl Into<String>) -> Cell {
        Cell {
            text: text.into(),
            class: "l",
        }
    }
}

/// One table.
#[derive(Clone, Debug, Default)]
pub struct Table {
    /// Its heading and anchor.
    pub title: String,
    /// A remark under the heading.
    pub caption: String,
    /// Column headers.
    pub header: Vec<String>,
    /// Rows.
    pub rows: Vec<Vec<Cell>>,
}

/// A search page.
#[derive(Clone, Debug, Default)]
pub struct SearchPage {
    /// The page title and heading.
    pub title: String,
    /// Facts in the header: (name, value).
    pub meta: Vec<(String, String)>,
    /// Verdict cards.
    pub cards: Vec<Card>,
    /// Remarks under the header.
    pub notes: Vec<String>,
    /// Figures.
    pub figures: Vec<Figure>,
    /// Tables, after the figures.
    pub tables: Vec<Table>,
}

fn slug(s: &str) -> String {
    s.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect()
}

/// Renders the page.
pub fn render(p: &SearchPage) -> String {
    let mut h = String::with_capacity(
        32 * 1024 + p.figures.iter().map(|f| f.png.len() * 4 / 3).sum::<usize>(),
    );
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>{}</title>\n<style>{CSS}</style>\n</head>\n<body>\n<main>\n\
         <header class=\"top\">\n<h1>{}</h1>\n<dl class=\"meta\">\n",
        escape(&p.title),
        escape(&p.title)
    );
    for (k, v) in &p.meta {
        let _ = writeln!(h, "<div><dt>{}</dt><dd>{}</dd></div>", escape(k), escape(v));
    }
    h.push_str("</dl>\n");
    if !p.notes.is_empty() {
        h.push_str("<ul class=\"notes\">\n");
        for n in &p.notes {
            let _ = writeln!(h, "<li>{}</li>", escape(n));
        }
        h.push_str("</ul>\n");
    }
    h.push_str("</header>\n<section class=\"verdict\">\n");
    for c in &p.cards {
        let _ = writeln!(
            h,
            "<div class=\"card {}\"><div class=\"label\">{}</div><div class=\"big\">{}</div><div class=\"sub\">{}</div></div>",
            escape(&c.class),
            escape(&c.label),
            escape(&c.big),
            escape(&c.sub)
        );
    }
    h.push_str("</section>\n");
    if !p.figures.is_empty() {
        // One figure per row, at its natural width (900 px).
        h.push_str(
            "<h2 id=\"figures\">Figures</h2>\n<div class=\"figs\" style=\"grid-template-columns: repeat(auto-fill, minmax(min(100%, 900px), 1fr))\">\n",
        );
        for f in &p.figures {
            let b64 = base64::engine::general_purpose::STANDARD.encode(&f.png);
            let _ = writeln!(
                h,
                "<figure id=\"fig-{}\"><img alt=\"{}\" src=\"data:image/png;base64,{b64}\"><figcaption>{}</figcaption></figure>",
                slug(&f.title),
                escape(&f.title),
                escape(&f.caption)
            );
        }
        h.push_str("</div>\n");
    }
    for t in &p.tables {
        table(&mut h, t);
    }
    h.push_str("</main>\n");
    h.push_str(SCRIPT);
    h.push_str("\n</body>\n</html>\n");
    h
}

use base64::Engine as _;

fn table(h: &mut String, t: &Table) {
    let _ = writeln!(h, "<h2 id=\"{}\">{}</h2>", slug(&t.title), escape(&t.title));
    if !t.caption.is_empty() {
        let _ = writeln!(h, "<p class=\"muted\">{}</p>", escape(&t.caption));
    }
    h.push_str("<div class=\"tablewrap\"><table>\n<tr>");
    for (i, c) in t.header.iter().enumerate() {
        // Aligned like the column's cells.
        let left = t
            .rows
            .first()
            .and_then(|r| r.get(i))
            .map_or(i == 0, |c| c.class == "l");
        let class = if left { " class=\"l\"" } else { "" };
        let _ = write!(h, "<th{class}>{}</th>", escape(c));
    }
    h.push_str("</tr>\n");
    for r in &t.rows {
        h.push_str("<tr>");
        for c in r {
            if c.class.is_empty() {
                let _ = write!(h, "<td>{}</td>", escape(&c.text));
            } else {
                let _ = write!(h, "<td class=\"{}\">{}</td>", c.class, escape(&c.text));
            }
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table></div>\n");
}

/// Writes the page to `path`.
pub fn write(p: &SearchPage, path: &Path) -> std::io::Result<()> {
    std::fs::write(path, render(p))
}

/// What the convergence figure shows.
#[derive(Clone, Debug)]
pub struct ConvergencePlot<'a> {
    /// Figure title.
    pub title: &'a str,
    /// The objective, for the y axis (`spec margin`, `e_ult_3`).
    pub objective: &'a str,
    /// Its unit (empty if dimensionless).
    pub unit: &'a str,
    /// Lower is worse (the margin) rather than higher.
    pub minimise: bool,
    /// The objective of every evaluation, in order (non-finite values are left out of the
    /// points; the worst-so-far line keeps its last finite value).
    pub values: &'a [f64],
    /// Where each phase starts: (name, first evaluation).
    pub phases: &'a [(String, usize)],
    /// A horizontal reference line (e.g. the spec boundary, margin 0): (label, value).
    pub reference: Option<(&'a str, f64)>,
}

/// The worst value after each evaluation.
pub fn worst_so_far(values: &[f64], minimise: bool) -> Vec<f64> {
    let mut w = if minimise {
        f64::INFINITY
    } else {
        f64::NEG_INFINITY
    };
    values
        .iter()
        .map(|&v| {
            w = if minimise { w.min(v) } else { w.max(v) };
            w
        })
        .collect()
}

/// Writes the convergence figure (PNG, [`WIDTH`]×[`HEIGHT`]).
pub fn write_convergence_png(plot: &ConvergencePlot<'_>, path: &Path) -> Result<(), PlotError> {
    super::font::ensure_registered();
    let err = |e: &dyn std::fmt::Debug| PlotError::Draw {
        path: path.display().to_string(),
        message: format!("{e:?}"),
    };
    let worst = worst_so_far(plot.values, plot.minimise);
    let pts: Vec<(f64, f64)> = plot
        .values
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .map(|(i, &v)| ((i + 1) as f64, v))
        .collect();
    let line: Vec<(f64, f64)> = worst
        .iter()
        .enumerate()
        .filter(|(_, v)| v.is_finite())
        .map(|(i, &v)| ((i + 1) as f64, v))
        .collect();
    let mut ys: Vec<f64> = pts.iter().map(|p| p.1).collect();
    ys.extend(plot.reference.map(|r| r.1));
    let (mut lo, mut hi) = ys
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    if !lo.is_finite() {
        (lo, hi) = (0.0, 1.0);
    }
    if lo == hi {
        (lo, hi) = (lo - 0.5 * lo.abs().max(1e-9), hi + 0.5 * hi.abs().max(1e-9));
    }
    let pad = 0.05 * (hi - lo);
    let (lo, hi) = (lo - pad, hi + pad);
    let n = plot.values.len().max(1) as f64;
    let root = BitMapBackend::new(path, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(plot.title, (FONT, 24))
        .margin_top(12)
        .margin_left(16)
        .margin_right(28)
        .margin_bottom(10)
        .x_label_area_size(58)
        .y_label_area_size(86)
        .build_cartesian_2d(0.0..n + 1.0, lo..hi)
        .map_err(|e| err(&e))?;
    let y_desc = if plot.unit.is_empty() {
        plot.objective.to_string()
    } else {
        format!("{} ({})", plot.objective, plot.unit)
    };
    chart
        .configure_mesh()
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .x_desc("simulated plants")
        .y_desc(y_desc)
        .x_labels(10)
        .y_labels(8)
        .x_label_formatter(&|v| fmt_value(*v))
        .y_label_formatter(&|v| fmt_value(*v))
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .draw()
        .map_err(|e| err(&e))?;
    draw_series(&mut chart, plot, &pts, &line, (lo, hi)).map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}

type Chart<'a> = ChartContext<
    'a,
    BitMapBackend<'a>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

fn draw_series(
    chart: &mut Chart<'_>,
    plot: &ConvergencePlot<'_>,
    pts: &[(f64, f64)],
    line: &[(f64, f64)],
    (lo, hi): (f64, f64),
) -> Result<(), DrawingAreaErrorKind<<BitMapBackend<'static> as DrawingBackend>::ErrorType>> {
    for (name, start) in plot.phases.iter().skip(1) {
        let x = *start as f64 + 0.5;
        chart.draw_series(DashedLineSeries::new(
            [(x, lo), (x, hi)],
            6,
            4,
            PHASE.stroke_width(1),
        ))?;
        chart.draw_series(std::iter::once(Text::new(
            format!(" {name}"),
            (x, hi),
            (FONT, 14).into_font().color(&PHASE),
        )))?;
    }
    if let Some((label, v)) = plot.reference {
        let n = plot.values.len() as f64 + 1.0;
        chart
            .draw_series(LineSeries::new([(0.0, v), (n, v)], LIMIT.stroke_width(2)))?
            .label(format!("{label} = {}", fmt_value(v)))
            .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], LIMIT.stroke_width(2)));
    }
    chart
        .draw_series(
            pts.iter()
                .map(|&p| Circle::new(p, 2, POINT.mix(0.45).filled())),
        )?
        .label(format!("each simulated plant (n = {})", plot.values.len()))
        .legend(|(x, y)| Circle::new((x + 8, y), 4, POINT.filled()));
    chart
        .draw_series(LineSeries::new(line.iter().copied(), WORST.stroke_width(3)))?
        .label("worst so far")
        .legend(|(x, y)| PathElement::new([(x, y), (x + 16, y)], WORST.stroke_width(3)));
    chart
        .configure_series_labels()
        .position(if plot.minimise {
            SeriesLabelPosition::UpperRight
        } else {
            SeriesLabelPosition::LowerRight
        })
        .margin(10)
        .label_font((FONT, 15))
        .background_style(WHITE)
        .border_style(BLACK.mix(0.4))
        .draw()?;
    Ok(())
}

/// What the margin figure shows: each level's worst margin against its scale k.
#[derive(Clone, Debug)]
pub struct LevelsPlot<'a> {
    /// Figure title.
    pub title: &'a str,
    /// (k, worst margin, failed) of every level; non-finite margins are drawn at the bottom.
    pub levels: &'a [(f64, f64, bool)],
    /// The bracket [k_pass, k_fail], drawn as vertical lines where known.
    pub bracket: (Option<f64>, Option<f64>),
}

/// Writes the margin figure (PNG, [`WIDTH`]×[`HEIGHT`]; k on a log axis).
pub fn write_levels_png(plot: &LevelsPlot<'_>, path: &Path) -> Result<(), PlotError> {
    super::font::ensure_registered();
    let err = |e: &dyn std::fmt::Debug| PlotError::Draw {
        path: path.display().to_string(),
        message: format!("{e:?}"),
    };
    let finite: Vec<f64> = plot
        .levels
        .iter()
        .map(|l| l.1)
        .filter(|v| v.is_finite())
        .collect();
    let lo = finite.iter().copied().fold(0.0f64, f64::min);
    let hi = finite.iter().copied().fold(0.0f64, f64::max);
    let pad = 0.08 * (hi - lo).max(1e-6);
    let (lo, hi) = (lo - pad, hi + pad);
    // k on a log axis: x = log2 k on a linear axis, labelled with k.
    let xs = plot.levels.iter().map(|l| l.0.max(1e-12).log2());
    let x0 = xs.clone().fold(f64::INFINITY, f64::min);
    let x1 = xs.fold(f64::NEG_INFINITY, f64::max);
    let xpad = 0.08 * (x1 - x0).max(0.1);
    let (x0, x1) = (x0 - xpad, x1 + xpad);
    let root = BitMapBackend::new(path, (WIDTH, HEIGHT)).into_drawing_area();
    root.fill(&WHITE).map_err(|e| err(&e))?;
    let mut chart = ChartBuilder::on(&root)
        .caption(plot.title, (FONT, 24))
        .margin_top(12)
        .margin_left(16)
        .margin_right(28)
        .margin_bottom(10)
        .x_label_area_size(58)
        .y_label_area_size(86)
        .build_cartesian_2d(x0..x1, lo..hi)
        .map_err(|e| err(&e))?;
    chart
        .configure_mesh()
        .light_line_style(WHITE.mix(0.0))
        .bold_line_style(BLACK.mix(0.12))
        .x_desc("uncertainty scale k (log axis)")
        .y_desc("worst spec margin found")
        .x_labels(8)
        .x_label_formatter(&|v| fmt_value(2f64.powf(*v)))
        .y_label_formatter(&|v| fmt_value(*v))
        .label_style((FONT, 15))
        .axis_desc_style((FONT, 17))
        .draw()
        .map_err(|e| err(&e))?;
    chart
        .draw_series(LineSeries::new(
            [(x0, 0.0), (x1, 0.0)],
            LIMIT.stroke_width(2),
        ))
        .map_err(|e| err(&e))?;
    for k in [plot.bracket.0, plot.bracket.1].into_iter().flatten() {
        let x = k.log2();
        chart
            .draw_series(DashedLineSeries::new(
                [(x, lo), (x, hi)],
                6,
                4,
                PHASE.stroke_width(1),
            ))
            .map_err(|e| err(&e))?;
    }
    chart
        .draw_series(plot.levels.iter().map(|&(k, m, failed)| {
            let y = if m.is_finite() { m } else { lo };
            let c = if failed { WORST } else { POINT };
            Circle::new((k.max(1e-12).log2(), y), 6, c.filled())
        }))
        .map_err(|e| err(&e))?;
    root.present().map_err(|e| err(&e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn page_escapes_text_and_the_figure_renders() {
        let dir = tempfile::tempdir().unwrap();
        let png = dir.path().join("c.png");
        let values = [0.3, 0.2, f64::NEG_INFINITY, 0.25, -0.1];
        write_convergence_png(
            &ConvergencePlot {
                title: "convergence",
                objective: "spec margin",
                unit: "",
                minimise: true,
                values: &values,
                phases: &[("screen".into(), 0), ("cma".into(), 2)],
                reference: Some(("spec boundary", 0.0)),
            },
            &png,
        )
        .unwrap();
        let bytes = std::fs::read(&png).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "a PNG file");
        assert_eq!(worst_so_far(&values, true)[4], f64::NEG_INFINITY);
        let page = SearchPage {
            title: "worst <case>".into(),
            tables: vec![Table {
                title: "t".into(),
                header: vec!["a".into()],
                rows: vec![vec![Cell::num("1 < 2")]],
                ..Table::default()
            }],
            figures: vec![Figure {
                title: "c".into(),
                caption: String::new(),
                png: bytes,
            }],
            ..SearchPage::default()
        };
        let html = render(&page);
        assert!(
            html.contains("worst &lt;case&gt;") && html.contains("1 &lt; 2"),
            "escaped"
        );
        assert!(html.contains("data:image/png;base64,"), "figure embedded");
    }
}
