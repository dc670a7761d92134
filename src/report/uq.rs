//! The uncertainty-quantification parts of a campaign's outputs: `sobol.json` (the one
//! definition of that file, [`SobolFile`]) and the report sections on partial rank
//! correlation, Sobol' indices, exceedance curves and the scatter-plot matrix, rendered
//! into [`Section`]s that [`super::html`] places on the page. All text is escaped here.

use std::fmt::Write as _;

use base64::Engine as _;
use serde::{Deserialize, Serialize};

use super::html::{escape, Figure, Place, Section};
use super::number::fmt_value;
use super::summary::PassRate;
use crate::stats::sobol::Bootstrap;
use crate::stats::{PartialRank, Sensitivity};

/// `sobol.json`: the Sobol' indices of a `saltelli` campaign.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SobolFile {
    /// SHA-256 of the resolved scenario.
    pub scenario_sha256: String,
    /// Always `saltelli`.
    pub method: String,
    /// Base rows N.
    pub base: usize,
    /// Plants N·(d + 2).
    pub plants: usize,
    /// The d sampled parameters, in design order (AB_i takes parameter i from B).
    pub parameters: Vec<String>,
    /// How the indices are estimated, in words.
    pub estimators: Estimators,
    /// How the intervals are computed.
    pub bootstrap: Bootstrap,
    /// The pass rate over the N plants of block A (independent plants, unlike the whole
    /// design), with its Wilson interval; absent without a `[spec]`.
    pub pass_rate_a: Option<PassRate>,
    /// One entry per output: every metric column, then `pass` (with a `[spec]`).
    pub outputs: Vec<SobolOutput>,
}

/// The estimators, in words (fixed text).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimators {
    /// First order.
    pub first_order: String,
    /// Total order.
    pub total: String,
    /// Variance and centring.
    pub variance: String,
    /// Intervals.
    pub intervals: String,
}

impl Default for Estimators {
    fn default() -> Self {
        Estimators {
            first_order: "Saltelli et al. (2010): S_i = mean_j[(f(B)_j - c)(f(AB_i)_j - f(A)_j)] / V".into(),
            total: "Jansen (1999): ST_i = mean_j[(f(A)_j - f(AB_i)_j)^2] / (2V)".into(),
            variance: "c and V: mean and population variance of f(A) and f(B) together".into(),
            intervals: "percentile bootstrap over the N base rows (a row's A, B and AB_i outputs resampled together); every estimate recomputed per replicate".into(),
        }
    }
}

/// The indices of one output.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SobolOutput {
    /// The output: a metric column (`e_ult_1`) or `pass` (1 for a passing plant, else 0).
    pub output: String,
    /// Its unit (empty for `pass`).
    pub unit: String,
    /// Why it has no indices (`null` when it has them).
    pub undefined: Option<String>,
    /// Plants that diverged (their metrics are blank), the first 20.
    pub diverged_plants: Vec<usize>,
    /// Mean of f(A) ∪ f(B).
    pub mean: Option<f64>,
    /// Variance V of f(A) ∪ f(B) (unit²).
    pub variance: Option<f64>,
    /// Σ S_i.
    pub sum_s1: Option<f64>,
    /// Its bootstrap interval.
    pub sum_s1_interval: Option<[f64; 2]>,
    /// Replicates the intervals come from.
    pub replicates_used: Option<usize>,
    /// Per parameter, in design order.
    pub indices: Vec<SobolParam>,
}

/// The indices of one parameter for one output.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SobolParam {
    /// The parameter column.
    pub parameter: String,
    /// First-order index.
    pub s1: f64,
    /// Its interval.
    pub s1_interval: [f64; 2],
    /// Total-order index.
    pub st: f64,
    /// Its interval.
    pub st_interval: [f64; 2],
}

/// Figures in a grid of columns at least `min_px` wide (a column can be narrower only on a
/// narrower window), anchored `{prefix}-{n}`: wide multi-panel charts one per row, so that
/// their labels stay readable.
fn figure_grid(h: &mut String, prefix: &str, figs: &[Figure], min_px: u32) {
    let _ = writeln!(
        h,
        "<div class=\"figs\" style=\"grid-template-columns: repeat(auto-fill, minmax(min(100%, {min_px}px), 1fr))\">"
    );
    let engine = base64::engine::general_purpose::STANDARD;
    for (i, f) in figs.iter().enumerate() {
        let _ = write!(
            h,
            "<figure id=\"{prefix}-{i}\"><img alt=\"{}\" src=\"data:image/png;base64,",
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

/// Grid column widths (px): one figure per row; two per row on a wide window.
const WIDE: u32 = 1000;
const HALF: u32 = 560;

fn section(id: &str, nav: &str, place: Place, html: String) -> Section {
    Section {
        id: id.into(),
        nav: nav.into(),
        place,
        html,
    }
}

fn interval(v: [f64; 2]) -> String {
    format!("[{}, {}]", fmt_value(v[0]), fmt_value(v[1]))
}

/// The Sobol' section: what was estimated and how, the pass indicator's indices, a table per
/// metric (collapsed) and every undefined output with its reason.
pub fn sobol_section(file: &SobolFile, figures: &[Figure]) -> Section {
    let mut h = String::new();
    h.push_str("<h2 id=\"sobol\">Variance-based sensitivity (Sobol' indices)</h2>\n");
    let _ = writeln!(
        h,
        "<p class=\"muted\">Saltelli design over the {d} sampled parameters from a scrambled Sobol base of \
         N = {n} points: {p} plants (A, B and the {d} matrices AB<sub>i</sub>). S<sub>i</sub> (first order, \
         Saltelli 2010) is the share of the output's variance that parameter i explains alone; \
         ST<sub>i</sub> (total, Jansen) the share it takes part in, interactions included; \
         ST<sub>i</sub> − S<sub>i</sub> is its interactions. Intervals: {c} % percentile bootstrap over the \
         base rows ({r} replicates, seed {s}); they assume independent rows, so over a Sobol base they are \
         conservative. S<sub>i</sub> slightly below 0 is estimation noise around 0. Every index and \
         interval is in <code>sobol.json</code>.</p>",
        d = file.parameters.len(),
        n = file.base,
        p = file.plants,
        c = fmt_value(100.0 * file.bootstrap.confidence),
        r = file.bootstrap.replicates,
        s = file.bootstrap.seed
    );
    if let Some(pr) = &file.pass_rate_a {
        let _ = writeln!(
            h,
            "<p>Pass rate over the N plants of block A (independent plants): <b>{} %</b> ({} of {}), \
             95 % Wilson interval {} – {} %. The plants of the whole design are not independent \
             (an AB<sub>i</sub> row shares all but one parameter with its A row), so the headline \
             interval, which assumes they are, is too narrow for this campaign.</p>",
            fmt_value(100.0 * pr.pass_rate),
            pr.passes,
            pr.evaluated,
            fmt_value(100.0 * pr.interval95[0]),
            fmt_value(100.0 * pr.interval95[1])
        );
    }
    figure_grid(&mut h, "sobol", figures, WIDE);
    let undefined: Vec<&SobolOutput> = file
        .outputs
        .iter()
        .filter(|o| o.undefined.is_some())
        .collect();
    if !undefined.is_empty() {
        h.push_str("<h3>Outputs without indices</h3>\n<ul>\n");
        for o in undefined {
            let _ = writeln!(
                h,
                "<li><b>{}</b>: {}</li>",
                escape(&o.output),
                escape(o.undefined.as_deref().unwrap_or(""))
            );
        }
        h.push_str("</ul>\n");
    }
    for o in file.outputs.iter().filter(|o| o.undefined.is_none()) {
        let open = if o.output == "pass" { " open" } else { "" };
        let _ = writeln!(
            h,
            "<details{open}><summary>{} — Σ S<sub>i</sub> = {} {}</summary>",
            escape(&o.output),
            o.sum_s1.map_or("—".into(), fmt_value),
            o.sum_s1_interval.map_or(String::new(), interval)
        );
        sobol_table(&mut h, o);
        h.push_str("</details>\n");
    }
    section("sobol", "Sobol' indices", Place::AfterSensitivity, h)
}

fn sobol_table(h: &mut String, o: &SobolOutput) {
    h.push_str(
        "<div class=\"tablewrap\"><table>\n<tr><th class=\"l\">parameter</th><th>S<sub>i</sub></th>\
         <th>95 % interval</th><th>ST<sub>i</sub></th><th>95 % interval</th>\
         <th class=\"l\">ST<sub>i</sub></th></tr>\n",
    );
    let mut rows: Vec<&SobolParam> = o.indices.iter().collect();
    rows.sort_by(|a, b| b.st.total_cmp(&a.st));
    for p in rows {
        let w = (p.st.clamp(0.0, 1.0) * 160.0).round();
        let _ = writeln!(
            h,
            "<tr><td class=\"l\">{}</td><td>{}</td><td>{}</td><td>{}</td><td>{}</td>\
             <td class=\"l\"><span class=\"bar\" style=\"width:{w}px\"></span></td></tr>",
            escape(&p.parameter),
            fmt_value(p.s1),
            interval(p.s1_interval),
            fmt_value(p.st),
            interval(p.st_interval)
        );
    }
    h.push_str("</table></div>\n");
}

/// What the PRCC section shows besides the coefficients.
#[derive(Clone, Debug, Default)]
pub struct PrccInfo {
    /// Plants the PRCC are computed over (the first ones when the campaign is larger).
    pub rows: usize,
    /// Plants in the output.
    pub plants: usize,
    /// |PRCC| below this is not significant at 95 % (over all rows, every parameter).
    pub threshold: f64,
}

/// The PRCC section: tornado charts and a table of PRCC beside Spearman ρ.
pub fn prcc_section(
    prcc: &[PartialRank],
    spearman: &[Sensitivity],
    info: &PrccInfo,
    figures: &[Figure],
) -> Section {
    let mut h = String::new();
    h.push_str("<h2 id=\"prcc\">Partial rank correlation (PRCC)</h2>\n");
    let over = if info.rows < info.plants {
        format!("the first {} of the {} plants", info.rows, info.plants)
    } else {
        format!("the {} plants", info.rows)
    };
    let _ = writeln!(
        h,
        "<p class=\"muted\">PRCC: the rank correlation of a metric with one parameter once the other \
         parameters' (monotone) effects are regressed out, over {over} where the metric is finite. \
         Unlike Spearman's ρ it separates parameters that act together; both say nothing about \
         non-monotone effects. |PRCC| &lt; {} (grey band) is not significant at 95 %. Bars: PRCC; \
         diamonds: Spearman ρ.</p>",
        fmt_value(info.threshold)
    );
    figure_grid(&mut h, "prcc", figures, WIDE);
    let without: Vec<String> = crate::metric::MetricColumn::all()
        .map(|c| c.to_string())
        .filter(|c| !prcc.iter().any(|p| p.metric == *c))
        .collect();
    if !without.is_empty() && !prcc.is_empty() {
        let _ = writeln!(
            h,
            "<p class=\"muted\">No PRCC for {} (constant over the plants, or too few finite values).</p>",
            escape(&without.join(", "))
        );
    }
    if prcc.is_empty() {
        h.push_str("<p class=\"muted\">No PRCC could be computed (constant metrics or too few plants).</p>\n");
        return section("prcc", "PRCC", Place::AfterSensitivity, h);
    }
    h.push_str(
        "<details><summary>Table: PRCC and Spearman ρ of every parameter</summary>\n<div class=\"tablewrap\"><table>\n\
         <tr><th class=\"l\">metric</th><th class=\"l\">parameter</th><th>PRCC</th><th>Spearman ρ</th></tr>\n",
    );
    let mut prev = "";
    for p in prcc {
        let rho = spearman
            .iter()
            .find(|s| s.metric == p.metric && s.parameter == p.parameter)
            .map_or("—".to_string(), |s| format!("{:+.3}", s.rho));
        let group = if !prev.is_empty() && prev != p.metric {
            " class=\"group\""
        } else {
            ""
        };
        prev = &p.metric;
        let _ = writeln!(
            h,
            "<tr{group}><td class=\"l\">{}</td><td class=\"l\">{}</td><td>{:+.3}</td><td>{rho}</td></tr>",
            escape(&p.metric),
            escape(&p.parameter),
            p.prcc
        );
    }
    h.push_str("</table></div></details>\n");
    section("prcc", "PRCC", Place::AfterSensitivity, h)
}

/// The exceedance section.
pub fn exceedance_section(figures: &[Figure], n: usize, epsilon: f64) -> Section {
    let mut h = String::new();
    h.push_str("<h2 id=\"exceedance\">Exceedance curves</h2>\n");
    let _ = writeln!(
        h,
        "<p class=\"muted\">For each metric, the fraction of plants at or above each value (1 − ECDF, \
         log scale), with the Dvoretzky–Kiefer–Wolfowitz 95 % band (±{} for {n} plants; it holds for the \
         whole curve at once, and below it the data cannot tell a probability from 0). The legend gives the \
         fraction over the spec limit with its Wilson 95 % interval. Diverged plants have no metrics and \
         are left out (they fail the spec).</p>",
        fmt_value(epsilon)
    );
    figure_grid(&mut h, "exceedance", figures, HALF);
    section("exceedance", "Exceedance", Place::AfterHistograms, h)
}

/// The scatter-plot matrix section; `how` says how its parameters were chosen.
pub fn matrix_section(figure: Option<Figure>, how: &str) -> Section {
    let mut h = String::new();
    h.push_str("<h2 id=\"matrix\">Scatter-plot matrix</h2>\n");
    let _ = writeln!(h, "<p class=\"muted\">{}</p>", escape(how));
    if let Some(f) = figure {
        figure_grid(&mut h, "matrix", std::slice::from_ref(&f), WIDE);
    }
    section("matrix", "Scatter matrix", Place::AfterSensitivity, h)
}
