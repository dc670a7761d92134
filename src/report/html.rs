//! `report.html`: one self-contained page per campaign — inline CSS, every figure embedded as
//! a base64 `data:` URI, no external fetches — that tells an engineer whether a gain set is
//! safe: the pass rate against the spec with its 95 % Wilson interval, the divergence count,
//! the summary statistics, every histogram, scatter plots against the most influential
//! parameters, the ranked sensitivities and the worst plants.
//!
//! The page is filled from [`ReportData`], plain owned data the campaign engine assembles. All
//! text is HTML-escaped. A small inline script sets `data-images-ok` (images decoded with a
//! non-zero natural width) and `data-images-total` on `<body>` after load, so a headless
//! browser can check that every figure renders.

use std::fmt::Write as _;
use std::io;
use std::path::Path;

use base64::Engine as _;

use super::number::fmt_value;
use super::summary::{PassRate, Summary};
use crate::stats::Sensitivity;

/// Sensitivities per metric shown in the main table (the rest are in a collapsed full table).
pub const SENSITIVITY_TOP: usize = 3;

/// Everything the report page shows: how the campaign ran, what it found (the contents of
/// `summary.json`) and the figures. Plain owned data; the engine fills it.
#[derive(Clone, Debug, Default)]
pub struct ReportData {
    /// How the campaign ran.
    pub run: RunInfo,
    /// What it found: headline, statistics (with the spec bound of each column), worst
    /// plants, sensitivities.
    pub summary: Summary,
    /// Histogram figures (one per metric and joint), in display order.
    pub histograms: Vec<Figure>,
    /// Scatter figures: each metric against its most influential parameter.
    pub scatters: Vec<Figure>,
    /// Free-form remarks shown under the header (e.g. "merged from 4 shards").
    pub notes: Vec<String>,
    /// Further sections, rendered by their producers ([`super::uq`]), in order.
    pub sections: Vec<Section>,
}

/// A section of the page rendered elsewhere: its anchor, its name in the navigation bar,
/// where it goes and its HTML (headed by an `<h2 id="{id}">`, text escaped by its producer).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Section {
    /// The anchor of its `<h2>`.
    pub id: String,
    /// Its link text in the navigation bar.
    pub nav: String,
    /// Where it goes.
    pub place: Place,
    /// The HTML.
    pub html: String,
}

/// Where a [`Section`] goes on the page.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Place {
    /// After the histograms.
    AfterHistograms,
    /// After the Spearman sensitivities.
    #[default]
    AfterSensitivity,
}

/// How a campaign ran: the page header.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunInfo {
    /// Scenario name (e.g. the file stem `paper-mc`); the page title.
    pub scenario: String,
    /// `edfj-mc` version that produced the campaign.
    pub tool_version: String,
    /// Backend that ran the plants, e.g. `cpu` or `gpu`.
    pub backend: String,
    /// Device description, e.g. `NVIDIA H100 (Vulkan)` or `16 threads`.
    pub device: String,
    /// Sampling seed.
    pub seed: u64,
    /// Sampling method: `random`, `lhs` or `sobol`.
    pub method: String,
    /// Wall time of the campaign (s; summed over shards after a merge).
    pub wall_time_s: f64,
    /// Remarks on how it ran (e.g. a sequential run's stopping rule), shown under the header.
    pub notes: Vec<String>,
}

/// An embedded figure.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Figure {
    /// Short title, used as the image's alt text and anchor.
    pub title: String,
    /// Caption under the image (may be empty).
    pub caption: String,
    /// The PNG file's bytes.
    pub png: Vec<u8>,
}

impl Figure {
    /// A figure from a PNG file (e.g. one written by [`super::histplot`]).
    pub fn from_png_file(title: &str, caption: &str, path: &Path) -> io::Result<Figure> {
        Ok(Figure {
            title: title.to_string(),
            caption: caption.to_string(),
            png: std::fs::read(path)?,
        })
    }
}

/// Escapes `s` for HTML text and attribute values.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            _ => out.push(c),
        }
    }
    out
}

fn num(v: Option<f64>) -> String {
    match v {
        Some(x) if x.is_finite() => escape(&fmt_value(x)),
        Some(x) => escape(&format!("{x}")),
        None => "—".to_string(),
    }
}

fn pct(p: f64, decimals: usize) -> String {
    format!("{:.*} %", decimals, 100.0 * p)
}

fn anchor(prefix: &str, title: &str) -> String {
    let slug: String = title
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() {
                c.to_ascii_lowercase()
            } else {
                '-'
            }
        })
        .collect();
    format!("{prefix}-{slug}")
}

/// The page style, shared by every report page.
pub const CSS: &str = r#"
:root { --ink:#1d232b; --muted:#5b6672; --line:#d8dde3; --bg:#f6f7f9; --ok:#1b7a3d; --bad:#b3261e; --warn:#a15c00; --accent:#3a5f9e; }
* { box-sizing: border-box; }
body { margin:0; font-family: "DejaVu Sans", "Segoe UI", Helvetica, Arial, sans-serif; color:var(--ink); background:var(--bg); line-height:1.45; }
main { max-width: 1860px; margin: 0 auto; padding: 24px 28px 60px; }
header.top { background:#fff; border:1px solid var(--line); border-radius:8px; padding:18px 22px; }
h1 { margin:0 0 6px; font-size:26px; }
h2 { margin:34px 0 10px; font-size:20px; border-bottom:2px solid var(--line); padding-bottom:4px; }
h3 { margin:18px 0 6px; font-size:16px; }
.meta { display:grid; grid-template-columns: repeat(auto-fill, minmax(220px, 1fr)); gap:6px 18px; margin:10px 0 0; }
.meta div { font-size:14px; } .meta dt { color:var(--muted); font-size:12px; text-transform:uppercase; letter-spacing:.04em; }
.meta dd { margin:0; font-weight:600; word-break:break-all; }
nav { margin-top:12px; font-size:14px; } nav a { margin-right:14px; color:var(--accent); }
.verdict { display:flex; flex-wrap:wrap; gap:16px; margin-top:18px; }
.card { background:#fff; border:1px solid var(--line); border-left:6px solid var(--accent); border-radius:8px; padding:14px 18px; min-width:260px; flex:1; }
.card .big { font-size:38px; font-weight:700; line-height:1.1; }
.card .label { color:var(--muted); font-size:13px; text-transform:uppercase; letter-spacing:.04em; }
.card .sub { font-size:14px; margin-top:4px; }
.card.ok { border-left-color:var(--ok); } .card.ok .big { color:var(--ok); }
.card.bad { border-left-color:var(--bad); } .card.bad .big { color:var(--bad); }
.card.warn { border-left-color:var(--warn); } .card.warn .big { color:var(--warn); }
.notes { color:var(--muted); font-size:14px; margin:8px 0 0; padding-left:18px; }
.tablewrap { overflow-x:auto; background:#fff; border:1px solid var(--line); border-radius:8px; }
table { border-collapse:collapse; font-size:13px; width:100%; }
th, td { padding:5px 9px; border-bottom:1px solid var(--line); text-align:right; white-space:nowrap; font-variant-numeric: tabular-nums; }
th { background:#eef1f5; font-weight:600; position:sticky; top:0; }
td.l, th.l { text-align:left; }
tr.group td { border-top:2px solid #b9c1cb; }
td.over { color:var(--bad); font-weight:700; }
td.nan { color:var(--muted); }
table.worst th:first-child, table.worst td:first-child { position:sticky; left:0; background:#fff; }
table.worst th:first-child { background:#eef1f5; }
.bar { display:inline-block; height:10px; background:var(--accent); vertical-align:middle; margin-right:6px; border-radius:2px; }
.bar.neg { background:#c0504d; }
.figs { display:grid; grid-template-columns: repeat(auto-fill, minmax(min(100%, 400px), 1fr)); gap:12px; }
figure { margin:0; background:#fff; border:1px solid var(--line); border-radius:8px; padding:8px; text-align:center; }
figure img { max-width:100%; height:auto; display:block; margin:0 auto; }
figcaption { font-size:13px; color:var(--muted); padding:4px 6px 2px; text-align:left; }
details summary { cursor:pointer; color:var(--accent); margin:10px 0 6px; }
.muted { color:var(--muted); }
"#;

/// The script that records on `<body>` how many images decoded (for headless checks).
pub const SCRIPT: &str = r#"<script>
window.addEventListener('load', function () {
  var imgs = document.images, ok = 0;
  for (var i = 0; i < imgs.length; i++) {
    if (imgs[i].complete && imgs[i].naturalWidth > 0) { ok++; }
  }
  document.body.dataset.imagesOk = String(ok);
  document.body.dataset.imagesTotal = String(imgs.length);
});
</script>"#;

/// Renders the page as a string (see [`write_report`]).
pub fn render_report(data: &ReportData) -> String {
    let mut h = String::with_capacity(
        64 * 1024
            + data
                .histograms
                .iter()
                .chain(&data.scatters)
                .map(|f| f.png.len() * 4 / 3 + 256)
                .sum::<usize>(),
    );
    let title = format!("edfj-mc campaign — {}", data.run.scenario);
    let _ = write!(
        h,
        "<!DOCTYPE html>\n<html lang=\"en\">\n<head>\n<meta charset=\"utf-8\">\n\
         <meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">\n\
         <title>{}</title>\n<style>{CSS}</style>\n</head>\n<body>\n<main>\n",
        escape(&title)
    );
    header(&mut h, data);
    verdict(&mut h, data);
    spec_section(&mut h, data);
    summary_section(&mut h, data);
    figures(
        &mut h,
        "histograms",
        "Histograms",
        &data.histograms,
        "No histograms.",
    );
    sections(&mut h, data, Place::AfterHistograms);
    figures(
        &mut h,
        "scatters",
        "Most influential parameter per metric",
        &data.scatters,
        "No scatter plots (no sensitivity could be computed).",
    );
    sensitivity_section(&mut h, &data.summary.sensitivity);
    sections(&mut h, data, Place::AfterSensitivity);
    worst_section(&mut h, &data.summary);
    h.push_str("</main>\n");
    h.push_str(SCRIPT);
    h.push_str("\n</body>\n</html>\n");
    h
}

fn sections(h: &mut String, data: &ReportData, place: Place) {
    for s in data.sections.iter().filter(|s| s.place == place) {
        h.push_str(&s.html);
    }
}

/// Writes the self-contained report page to `path`.
pub fn write_report(data: &ReportData, path: &Path) -> io::Result<()> {
    std::fs::write(path, render_report(data))
}

fn header(h: &mut String, data: &ReportData) {
    let d = &data.run;
    let plants = data.summary.headline.plants;
    let _ = write!(
        h,
        "<header class=\"top\">\n<h1>Monte Carlo campaign: {}</h1>\n<dl class=\"meta\">\n",
        escape(&d.scenario)
    );
    let wall = if d.wall_time_s.is_finite() {
        format_duration(d.wall_time_s)
    } else {
        "—".to_string()
    };
    let items: [(&str, String); 9] = [
        ("plants", plants.to_string()),
        ("backend", d.backend.clone()),
        ("device", d.device.clone()),
        ("seed", d.seed.to_string()),
        ("sampling method", d.method.clone()),
        ("wall time", wall),
        ("tool version", d.tool_version.clone()),
        ("scenario hash", data.summary.scenario_sha256.clone()),
        (
            "throughput",
            if d.wall_time_s > 0.0 {
                format!("{} plants/s", fmt_value(plants as f64 / d.wall_time_s))
            } else {
                "—".to_string()
            },
        ),
    ];
    for (k, v) in items {
        if v.is_empty() {
            continue;
        }
        let _ = writeln!(
            h,
            "<div><dt>{}</dt><dd>{}</dd></div>",
            escape(k),
            escape(&v)
        );
    }
    h.push_str("</dl>\n");
    if !data.notes.is_empty() || !d.notes.is_empty() {
        h.push_str("<ul class=\"notes\">\n");
        for n in d.notes.iter().chain(&data.notes) {
            let _ = writeln!(h, "<li>{}</li>", escape(n));
        }
        h.push_str("</ul>\n");
    }
    h.push_str("<nav><a href=\"#summary\">Summary</a><a href=\"#histograms\">Histograms</a>");
    let link = |h: &mut String, place: Place| {
        for s in data.sections.iter().filter(|s| s.place == place) {
            let _ = write!(h, "<a href=\"#{}\">{}</a>", escape(&s.id), escape(&s.nav));
        }
    };
    link(h, Place::AfterHistograms);
    h.push_str(
        "<a href=\"#scatters\">Influential parameters</a><a href=\"#sensitivity\">Sensitivity</a>",
    );
    link(h, Place::AfterSensitivity);
    h.push_str("<a href=\"#worst\">Worst plants</a></nav>\n</header>\n");
}

fn format_duration(s: f64) -> String {
    crate::report::number::duration_words(s)
}

fn verdict(h: &mut String, d: &ReportData) {
    h.push_str("<section class=\"verdict\" id=\"verdict\">\n");
    let headline = &d.summary.headline;
    match &headline.spec {
        Some(p) if p.evaluated > 0 => {
            let decimals = if p.evaluated >= 1000 { 2 } else { 1 };
            let class = if p.passes == p.evaluated {
                "ok"
            } else if p.pass_rate >= 0.99 {
                "warn"
            } else {
                "bad"
            };
            let _ = writeln!(
                h,
                "<div class=\"card {class}\" id=\"pass-rate\"><div class=\"label\">pass rate against spec</div>\
                 <div class=\"big\">{}</div>\
                 <div class=\"sub\">{} of {} plants pass · {} % Wilson interval <b>{} – {}</b></div></div>",
                pct(p.pass_rate, decimals),
                p.passes,
                p.evaluated,
                escape(&fmt_value(100.0 * PassRate::CONFIDENCE)),
                pct(p.interval95[0], decimals),
                pct(p.interval95[1], decimals),
            );
            let fails = p.evaluated - p.passes;
            let _ = writeln!(
                h,
                "<div class=\"card {}\"><div class=\"label\">failing plants</div>\
                 <div class=\"big\">{fails}</div><div class=\"sub\">violate at least one threshold \
                 (diverged plants included)</div></div>",
                if fails == 0 { "ok" } else { "bad" }
            );
        }
        Some(_) => {
            h.push_str(
                "<div class=\"card\" id=\"pass-rate\"><div class=\"label\">pass rate against spec</div>\
                 <div class=\"big\">—</div><div class=\"sub\">no plants in this output (an empty shard)</div></div>\n",
            );
        }
        None => {
            h.push_str(
                "<div class=\"card\" id=\"pass-rate\"><div class=\"label\">pass rate against spec</div>\
                 <div class=\"big\">—</div><div class=\"sub\">the scenario has no [spec] thresholds</div></div>\n",
            );
        }
    }
    let _ = writeln!(
        h,
        "<div class=\"card {}\" id=\"diverged\"><div class=\"label\">diverged runs</div>\
         <div class=\"big\">{}</div><div class=\"sub\">{} of {} plants ({})</div></div>",
        if headline.diverged == 0 { "ok" } else { "bad" },
        headline.diverged,
        headline.diverged,
        headline.plants,
        if headline.plants > 0 {
            pct(headline.diverged as f64 / headline.plants as f64, 2)
        } else {
            "—".to_string()
        }
    );
    h.push_str("</section>\n");
}

fn spec_section(h: &mut String, d: &ReportData) {
    let Some(pass) = d
        .summary
        .headline
        .spec
        .as_ref()
        .filter(|p| !p.thresholds.is_empty())
    else {
        return;
    };
    h.push_str("<h2 id=\"spec\">Spec</h2>\n<div class=\"tablewrap\"><table>\n<tr><th class=\"l\">metric</th><th>limit</th><th class=\"l\">unit</th><th class=\"l\">rule</th></tr>\n");
    for s in &pass.thresholds {
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">{}</td><td>{}</td><td class=\"l\">{}</td><td class=\"l\">pass when every joint's {} ≤ {}</td></tr>",
            escape(&s.key),
            num(Some(s.limit)),
            escape(&s.unit),
            escape(&s.key),
            num(Some(s.limit)),
        );
    }
    h.push_str("</table></div>\n");
}

fn summary_section(h: &mut String, d: &ReportData) {
    h.push_str("<h2 id=\"summary\">Summary statistics</h2>\n");
    if d.summary.metrics.is_empty() {
        h.push_str("<p class=\"muted\">No metrics.</p>\n");
        return;
    }
    h.push_str(
        "<p class=\"muted\">Over the finite values of each column (diverged plants may be left out; see count). \
         Quantiles interpolate linearly between order statistics (numpy's default); std uses n − 1. \
         Values above the spec limit are in red.</p>\n<div class=\"tablewrap\"><table>\n<tr><th class=\"l\">metric</th>\
         <th>joint</th><th class=\"l\">unit</th><th>count</th><th>mean</th><th>std</th><th>min</th>\
         <th>p50</th><th>p90</th><th>p95</th><th>p99</th><th>max</th></tr>\n",
    );
    let mut prev = None;
    for r in &d.summary.metrics {
        let s = &r.stats;
        let group = prev.is_some_and(|p| p != r.name.metric);
        prev = Some(r.name.metric);
        let cell = |v: Option<f64>, check: bool| -> String {
            let over = check && matches!((v, r.limit), (Some(x), Some(l)) if x > l);
            let class = if over {
                " class=\"over\""
            } else if v.is_none() {
                " class=\"nan\""
            } else {
                ""
            };
            format!("<td{class}>{}</td>", num(v))
        };
        let _ = writeln!(
            h,
            "<tr{}><td class=\"l\">{}</td><td>{}</td><td class=\"l\">{}</td><td>{}</td>{}{}{}{}{}{}{}{}</tr>",
            if group { " class=\"group\"" } else { "" },
            escape(r.name.metric.name()),
            r.name.joint,
            escape(&r.unit),
            s.count,
            cell(s.mean, true),
            cell(s.std, false),
            cell(s.min, true),
            cell(s.p50, true),
            cell(s.p90, true),
            cell(s.p95, true),
            cell(s.p99, true),
            cell(s.max, true),
        );
    }
    h.push_str("</table></div>\n");
}

fn figures(h: &mut String, id: &str, heading: &str, figs: &[Figure], empty: &str) {
    let _ = writeln!(h, "<h2 id=\"{id}\">{}</h2>", escape(heading));
    if figs.is_empty() {
        let _ = writeln!(h, "<p class=\"muted\">{}</p>", escape(empty));
        return;
    }
    h.push_str("<div class=\"figs\">\n");
    let engine = base64::engine::general_purpose::STANDARD;
    for f in figs {
        let _ = write!(
            h,
            "<figure id=\"{}\"><img alt=\"{}\" width=\"900\" height=\"500\" src=\"data:image/png;base64,",
            escape(&anchor(id, &f.title)),
            escape(&f.title)
        );
        engine.encode_string(&f.png, h);
        h.push_str("\">");
        if !f.caption.is_empty() {
            let _ = write!(h, "<figcaption>{}</figcaption>", escape(&f.caption));
        }
        h.push_str("</figure>\n");
    }
    h.push_str("</div>\n");
}

fn rho_cell(rho: f64) -> String {
    let w = (rho.abs() * 120.0).round();
    format!(
        "<td class=\"l\"><span class=\"bar{}\" style=\"width:{w}px\"></span>{:+.3}</td>",
        if rho < 0.0 { " neg" } else { "" },
        rho
    )
}

fn sensitivity_table(h: &mut String, rows: &[Sensitivity], top: Option<usize>) {
    h.push_str(
        "<div class=\"tablewrap\"><table>\n<tr><th class=\"l\">metric</th><th>rank</th>\
         <th class=\"l\">parameter</th><th class=\"l\">Spearman ρ</th></tr>\n",
    );
    let mut rank = 0;
    let mut written = 0;
    let mut prev: Option<&str> = None;
    for s in rows {
        let new_group = prev != Some(s.metric.as_str());
        if new_group {
            rank = 0;
        }
        rank += 1;
        prev = Some(&s.metric);
        if top.is_some_and(|t| rank > t) {
            continue;
        }
        let _ = writeln!(
            h,
            "<tr{}><td class=\"l\">{}</td><td>{rank}</td><td class=\"l\">{}</td>{}</tr>",
            if rank == 1 && written > 0 {
                " class=\"group\""
            } else {
                ""
            },
            escape(&s.metric),
            escape(&s.parameter),
            rho_cell(s.rho)
        );
        written += 1;
    }
    h.push_str("</table></div>\n");
}

fn sensitivity_section(h: &mut String, sensitivity: &[Sensitivity]) {
    h.push_str("<h2 id=\"sensitivity\">Sensitivity (Spearman rank correlation)</h2>\n");
    if sensitivity.is_empty() {
        h.push_str("<p class=\"muted\">No sensitivities could be computed.</p>\n");
        return;
    }
    let _ = writeln!(
        h,
        "<p class=\"muted\">Rank correlation of each metric with each sampled parameter over the plants \
         where both are finite; |ρ| near 1 means the metric rises (ρ &gt; 0) or falls (ρ &lt; 0) \
         monotonically with the parameter. Top {SENSITIVITY_TOP} per metric:</p>"
    );
    sensitivity_table(h, sensitivity, Some(SENSITIVITY_TOP));
    h.push_str("<details><summary>Full table</summary>\n");
    sensitivity_table(h, sensitivity, None);
    h.push_str("</details>\n");
}

fn worst_section(h: &mut String, d: &Summary) {
    let rows = &d.worst;
    h.push_str("<h2 id=\"worst\">Worst plants</h2>\n");
    let Some(first) = rows.first() else {
        h.push_str("<p class=\"muted\">No plants listed.</p>\n");
        return;
    };
    let _ = writeln!(
        h,
        "<p class=\"muted\">{}One column per plant, worst first; values above the spec limit are in red. \
         Re-simulate one with <code>edfj-mc replay DIR --plant K --out DIR2</code>.</p>",
        if d.worst_ranked_by.is_empty() {
            String::new()
        } else {
            format!("Ranked by {}. ", escape(&d.worst_ranked_by))
        }
    );
    // Transposed (a row per column of plants.csv) so that metrics and parameters both fit.
    h.push_str("<div class=\"tablewrap\"><table class=\"worst\">\n<tr><th class=\"l\">plant</th>");
    for r in rows {
        let _ = write!(h, "<th>{}</th>", r.plant);
    }
    h.push_str("</tr>\n<tr><td class=\"l\">diverged</td>");
    for r in rows {
        if r.diverged {
            let _ = write!(
                h,
                "<td class=\"over\">diverged at t = {} s</td>",
                num(r.t_diverged)
            );
        } else {
            h.push_str("<td>no</td>");
        }
    }
    h.push_str("</tr>\n");
    let cols = rows.len() + 1;
    let _ = writeln!(
        h,
        "<tr class=\"group\"><th class=\"l\" colspan=\"{cols}\">metrics</th></tr>"
    );
    for (i, (column, _)) in first.metrics.iter().enumerate() {
        let limit = d
            .metrics
            .iter()
            .find(|m| m.name == *column)
            .and_then(|m| m.limit);
        let _ = write!(h, "<tr><td class=\"l\">{}</td>", escape(&column.name()));
        for r in rows {
            if r.diverged {
                // A trajectory cut short has no metrics (its time is in the row above).
                h.push_str("<td class=\"nan\">—</td>");
                continue;
            }
            let v = r.metrics.get(i).and_then(|m| m.1).unwrap_or(f64::NAN);
            let class = if matches!(limit, Some(l) if v.is_finite() && v > l) {
                " class=\"over\""
            } else if !v.is_finite() {
                " class=\"nan\""
            } else {
                ""
            };
            let _ = write!(h, "<td{class}>{}</td>", num(Some(v)));
        }
        h.push_str("</tr>\n");
    }
    let _ = writeln!(
        h,
        "<tr class=\"group\"><th class=\"l\" colspan=\"{cols}\">sampled parameters</th></tr>"
    );
    for (i, (name, _)) in first.parameters.iter().enumerate() {
        let _ = write!(h, "<tr><td class=\"l\">{}</td>", escape(name));
        for r in rows {
            let v = r.parameters.get(i).map_or(f64::NAN, |p| p.1);
            let _ = write!(h, "<td>{}</td>", num(Some(v)));
        }
        h.push_str("</tr>\n");
    }
    h.push_str("</table></div>\n");
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::report::summary::Headline;

    #[test]
    fn escapes_everything() {
        assert_eq!(
            escape("<a href=\"x\">&'</a>"),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#39;&lt;/a&gt;"
        );
    }

    #[test]
    fn page_is_self_contained_and_escaped() {
        let data = ReportData {
            run: RunInfo {
                scenario: "<script>alert(1)</script>".into(),
                ..Default::default()
            },
            summary: Summary {
                headline: Headline {
                    plants: 10,
                    diverged: 0,
                    spec: Some(PassRate::new(Vec::new(), 8, 10)),
                },
                ..Default::default()
            },
            histograms: vec![Figure {
                title: "a\"b".into(),
                caption: "c<d".into(),
                png: vec![1, 2, 3],
            }],
            sections: vec![Section {
                id: "extra".into(),
                nav: "Extra & more".into(),
                place: Place::AfterHistograms,
                html: "<h2 id=\"extra\">Extra</h2>\n".into(),
            }],
            ..Default::default()
        };
        let page = render_report(&data);
        assert!(!page.contains("<script>alert"));
        assert!(page.contains("&lt;script&gt;alert(1)&lt;/script&gt;"));
        assert!(page.contains("data:image/png;base64,AQID"));
        assert!(page.contains("80.0 %"));
        assert!(page.contains("49.0 % – 94.3 %"));
        assert!(!page.contains("http://") && !page.contains("https://"));
        assert_eq!(page.matches("<img ").count(), 1);
        assert!(page.contains("<a href=\"#extra\">Extra &amp; more</a>"));
        let (hist, extra) = (
            page.find("id=\"histograms\"").unwrap(),
            page.find("id=\"extra\"").unwrap(),
        );
        assert!(
            hist < extra && extra < page.find("id=\"scatters\"").unwrap(),
            "section placed after the histograms"
        );
    }
}
