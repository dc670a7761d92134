//! The analyses of a campaign beyond its summary statistics, computed by the aggregation
//! from the columns of `plants.csv` (so a merge of shards gives the same numbers):
//!
//! - **PRCC** ([`crate::stats::prcc()`]) of every parameter with every metric column, over
//!   the first [`PRCC_MAX_PLANTS`] plants (a prefix: for `sobol` a balanced point set, for
//!   `random` a random sample; a strided subsample of Sobol points would not be), into
//!   `summary.json` and tornado charts;
//! - **Sobol' indices** of a whole `saltelli` campaign ([`crate::stats::sobol`]) for every
//!   metric column and for the pass indicator, into `sobol.json` and bar charts. A diverged
//!   plant has no metrics, so every metric's indices are undefined when one diverged — they
//!   are reported as such, with the plants. Dropping the diverged plants' base rows would
//!   estimate the indices of a different, conditioned population. The pass indicator is
//!   defined for every plant (a diverged plant fails) and keeps its indices;
//! - **exceedance curves** with their DKW band, one figure per metric (per column when the
//!   joints' spec limits differ);
//! - a **scatter-plot matrix** of the four parameters with the most influence on pass/fail
//!   (their ST for a `saltelli` campaign, else |PRCC| with the pass indicator, else the
//!   largest |PRCC| over the bounded metrics), plants coloured by pass/fail.
//!
//! Figures are drawn into a scratch directory of the stage, read back and removed; the
//! report sections come from [`crate::report::uq`]. Memory: one column at a time, except
//! the PRCC (8 bytes × (parameters + 2) × min(plants, [`PRCC_MAX_PLANTS`]) and the ranks).

use super::error::{encode_err, file_err, io, CampaignError};
use super::saltelli::{self, Block};
use super::spec::Spec;
use super::Campaign;
use crate::metric::{Metric, MetricColumn};
use crate::report::html::{Figure, Section};
use crate::report::output::Staged;
use crate::report::summary::{PassRate, SpecThreshold};
use crate::report::uq::{self, PrccInfo, SobolFile, SobolOutput, SobolParam};
use crate::report::uqplot::{self, Bar, BarFigure, BarPanel, BarRow, Curve, ExceedancePlot};
use crate::scenario::schema;
use crate::stats::exceedance::{
    curve_from_sorted, dkw_epsilon, exceeding_sorted, ExceedancePoint, Exceeding,
};
use crate::stats::prcc::Prcc;
use crate::stats::sobol::{self, Bootstrap, DesignOutputs};
use crate::stats::{PartialRank, Sensitivity};
use rayon::prelude::*;
use std::ops::Range;
use std::path::{Path, PathBuf};

/// PRCC use at most this many plants (the first ones).
pub const PRCC_MAX_PLANTS: usize = 1 << 17;
/// Points per exceedance curve (the tail kept in full).
const CURVE_POINTS: usize = 2000;
/// Plants drawn in the scatter-plot matrix (the first ones).
const MATRIX_POINTS: usize = 2000;
/// Parameters in the scatter-plot matrix.
const MATRIX_PARAMS: usize = 4;
/// Parameters per panel of a bar chart.
const BAR_ROWS: usize = 10;
/// Diverged plants named per undefined output.
const NAMED: usize = 20;
/// The file of a `saltelli` campaign's indices.
pub const SOBOL_FILE: &str = "sobol.json";
const SCRATCH: &str = ".uq";
const TAG_BOOTSTRAP_SEED: u64 = 0xb007;

/// What the exceedance figure of a metric column needs, taken from the column's one sort in
/// the aggregation (so the column is not sorted again).
#[derive(Clone, Debug)]
pub struct ColumnTail {
    /// The column.
    pub column: MetricColumn,
    /// Its exceedance curve (at most about [`CURVE_POINTS`] points).
    pub points: Vec<ExceedancePoint>,
    /// Its finite values.
    pub finite: usize,
    /// How many exceed its spec limit (with one).
    pub over: Option<Exceeding>,
}

impl ColumnTail {
    /// From the column's finite values sorted ascending and its spec limit.
    pub fn from_sorted(column: MetricColumn, sorted: &[f64], limit: Option<f64>) -> ColumnTail {
        ColumnTail {
            column,
            points: curve_from_sorted(sorted, CURVE_POINTS),
            finite: sorted.len(),
            over: limit.map(|l| exceeding_sorted(sorted, l)),
        }
    }
}

/// The numeric columns of the rows being aggregated, in plant order.
pub trait ColumnSource: Sync {
    /// Sampled parameter `p` (in the order of the campaign's columns).
    fn param(&self, p: usize) -> Result<Vec<f64>, CampaignError>;
    /// Metric column `c` (NaN where blank).
    fn metric(&self, c: MetricColumn) -> Result<Vec<f64>, CampaignError>;
    /// The first `rows` values of sampled parameter `p`, in memory of their own size.
    fn param_prefix(&self, p: usize, rows: usize) -> Result<Vec<f64>, CampaignError> {
        self.param(p).map(|v| prefix(v, rows))
    }
    /// The first `rows` values of metric column `c`, in memory of their own size.
    fn metric_prefix(&self, c: MetricColumn, rows: usize) -> Result<Vec<f64>, CampaignError> {
        self.metric(c).map(|v| prefix(v, rows))
    }
}

/// What the analyses add to the summary and the report.
pub struct Analysis {
    /// PRCC, grouped by metric and ranked by |PRCC|.
    pub prcc: Vec<PartialRank>,
    /// Plants they are computed over.
    pub prcc_plants: usize,
    /// Report sections.
    pub sections: Vec<Section>,
    /// Report notes.
    pub notes: Vec<String>,
}

/// The analyses' numbers that need neither the Spearman ranking nor the column
/// statistics ([`correlations`]), so that they can be computed beside them.
pub struct Correlations {
    /// The pass indicator of every plant (`None` without a spec).
    pass: Option<Vec<bool>>,
    /// PRCC with the metric columns.
    prcc: Vec<PartialRank>,
    /// PRCC with the pass indicator (when passing and failing plants are both present).
    prcc_pass: Option<Vec<PartialRank>>,
    /// Plants they are computed over.
    prcc_plants: usize,
}

/// Bytes per plant that [`correlations`] holds at most (the parameters' prefixes and
/// their ranks, a metric column and its ranks), for `params` sampled parameters.
pub fn correlation_bytes_per_plant(params: usize) -> usize {
    8 * (2 * params + 3)
}

/// The pass indicator and the PRCC of the rows of plants `range`, the metric columns
/// loaded `metrics_at_once` at a time.
pub fn correlations(
    cols: &dyn ColumnSource,
    c: &Campaign,
    range: &Range<usize>,
    metrics_at_once: usize,
) -> Result<Correlations, CampaignError> {
    let names = c.plan.columns();
    let n = range.len();
    let pass = pass_column(cols, c.plan.spec(), n)?;
    let both = pass
        .as_deref()
        .is_some_and(|p| p.iter().any(|&x| x) && p.iter().any(|&x| !x));
    let (prcc, prcc_pass) = prcc_all(
        cols,
        &names,
        n,
        metrics_at_once,
        pass.as_deref().filter(|_| both),
    )?;
    let prcc_plants = n.min(PRCC_MAX_PLANTS);
    Ok(Correlations {
        pass,
        prcc,
        prcc_pass,
        prcc_plants,
    })
}

/// The scratch directory of the analyses' figures in `stage` (created; [`finish`] removes
/// it).
pub fn scratch(stage: &Staged) -> Result<PathBuf, CampaignError> {
    let scratch = stage.path(SCRATCH);
    std::fs::create_dir_all(&scratch).map_err(io(&scratch))?;
    Ok(scratch)
}

/// What needs only the [`Correlations`] (so it can be drawn beside the column statistics
/// and the Spearman ranking): the Sobol' indices of a whole `saltelli` campaign
/// (`sobol.json` and their section) and the scatter-plot matrix.
pub struct DesignPart {
    notes: Vec<String>,
    sobol: Option<Section>,
    matrix: Section,
}

/// The [`DesignPart`] of the rows of plants `range`; writes `sobol.json` into `stage` for
/// a whole `saltelli` campaign; figures into `scratch` ([`scratch`]).
pub fn design_part(
    stage: &Staged,
    scratch: &Path,
    cols: &dyn ColumnSource,
    c: &Campaign,
    range: &Range<usize>,
    corr: &Correlations,
) -> Result<DesignPart, CampaignError> {
    let pass = corr.pass.as_deref();
    let mut notes = Vec::new();
    let mut sobol = None;
    if let Some(base) = c.plan.saltelli_base() {
        if range.start == 0 && range.end == c.plan.plants() {
            let file = sobol_all(cols, c, base, pass)?;
            let sp = stage.path(SOBOL_FILE);
            let text = serde_json::to_string_pretty(&file).map_err(encode_err(SOBOL_FILE))?;
            std::fs::write(&sp, text + "\n").map_err(io(&sp))?;
            let figs = sobol_figures(scratch, &file)?;
            sobol = Some((uq::sobol_section(&file, &figs), file));
        } else {
            notes.push("Sobol' indices need the whole Saltelli design: merge the shards (`edfj-mc merge`) for sobol.json.".into());
        }
        notes.push("A Saltelli design's plants are not independent (an AB_i row shares all but one parameter with its A row): the statistics are unbiased, but the pass rate's interval, which assumes independent plants, is too narrow; see the Sobol' section for the pass rate over block A.".into());
    }
    let matrix = matrix(
        scratch,
        cols,
        c,
        pass,
        (&corr.prcc, corr.prcc_pass.as_deref()),
        sobol.as_ref().map(|(_, f)| f),
    )?;
    Ok(DesignPart {
        notes,
        sobol: sobol.map(|(s, _)| s),
        matrix,
    })
}

/// The analyses' result (module docs) over the rows of plants `range` from their
/// [`correlations`], [`design_part`], exceedance section ([`exceedance`]) and Spearman
/// ranking: draws the tornado charts and removes the scratch directory.
pub fn finish(
    stage: &Staged,
    c: &Campaign,
    range: &Range<usize>,
    corr: Correlations,
    design: DesignPart,
    exceedance: Section,
    spearman: &[Sensitivity],
) -> Result<Analysis, CampaignError> {
    let scratch = stage.path(SCRATCH);
    let names = c.plan.columns();
    let Correlations {
        prcc, prcc_plants, ..
    } = corr;
    let rows = prcc_plants;
    let threshold = crate::stats::prcc::significance95(rows, names.len());
    let info = PrccInfo {
        rows,
        plants: range.len(),
        threshold,
    };
    let tornado = tornado_figures(&scratch, &prcc, spearman, threshold)?;
    let DesignPart {
        notes,
        sobol,
        matrix,
    } = design;
    let mut sections = vec![exceedance];
    sections.extend(sobol);
    sections.push(uq::prcc_section(&prcc, spearman, &info, &tornado));
    sections.push(matrix);
    std::fs::remove_dir_all(&scratch).map_err(io(&scratch))?;
    Ok(Analysis {
        prcc,
        prcc_plants,
        sections,
        notes,
    })
}

/// The pass indicator of every plant, recomputed from the metric columns and the spec
/// exactly as [`Spec::passes_columns`] does (NaN — a diverged plant — fails); `None`
/// without a spec.
fn pass_column(
    cols: &dyn ColumnSource,
    spec: &Spec,
    n: usize,
) -> Result<Option<Vec<bool>>, CampaignError> {
    if spec.is_empty() {
        return Ok(None);
    }
    // A diverged plant's metric cells are all blank (NaN).
    let mut pass = vec![true; n];
    let mut blank = vec![0usize; n];
    for col in MetricColumn::all() {
        let v = cols.metric(col)?;
        for (k, x) in v.iter().enumerate() {
            blank[k] += usize::from(x.is_nan());
            if let Some(l) = spec.limit_of(col) {
                pass[k] &= *x <= l;
            }
        }
    }
    let diverged = |k: usize| blank[k] == MetricColumn::COUNT;
    Ok(Some((0..n).map(|k| pass[k] && !diverged(k)).collect()))
}

/// The first `rows` values of a column, in memory of their own size (a truncated vector
/// would keep the whole column's allocation: 8 MB per column at 10⁶ plants).
fn prefix(v: Vec<f64>, rows: usize) -> Vec<f64> {
    let mut v = v;
    v.truncate(rows);
    v.shrink_to_fit();
    v
}

/// PRCC of every parameter with every metric column over the first [`PRCC_MAX_PLANTS`],
/// and with the pass indicator when `pass` is given (passing and failing plants both
/// present: the scatter-plot matrix's choice, [`influential`]). The parameters' ranks are
/// computed once for all of them ([`Prcc`]); the metric columns are loaded `at_once` at a
/// time.
fn prcc_all(
    cols: &dyn ColumnSource,
    names: &[String],
    n: usize,
    at_once: usize,
    pass: Option<&[bool]>,
) -> Result<(Vec<PartialRank>, Option<Vec<PartialRank>>), CampaignError> {
    let rows = n.min(PRCC_MAX_PLANTS);
    let xs: Vec<Vec<f64>> = (0..names.len())
        .map(|p| cols.param_prefix(p, rows))
        .collect::<Result<_, _>>()?;
    let px: Vec<(&str, &[f64])> = names
        .iter()
        .map(String::as_str)
        .zip(xs.iter().map(Vec::as_slice))
        .collect();
    let mut ranker = Prcc::new(&px);
    let mut out = Vec::new();
    let all: Vec<MetricColumn> = MetricColumn::all().collect();
    for group in all.chunks(at_once.max(1)) {
        let ys: Vec<(String, Vec<f64>)> = group
            .iter()
            .map(|&col| Ok((col.to_string(), cols.metric_prefix(col, rows)?)))
            .collect::<Result<_, CampaignError>>()?;
        let my: Vec<(&str, &[f64])> = ys.iter().map(|(m, y)| (m.as_str(), y.as_slice())).collect();
        out.extend(ranker.metrics(&my));
        crate::report::output::fsops::release_freed_memory();
    }
    let with_pass = pass.map(|p| {
        let y: Vec<f64> = p[..rows].iter().map(|&b| f64::from(u8::from(b))).collect();
        ranker.metrics(&[("pass", &y)])
    });
    Ok((out, with_pass))
}

/// A figure of the report, re-encoded small first ([`crate::report::pngopt`]).
fn read_figure(path: &Path, title: &str, caption: &str) -> Result<Figure, CampaignError> {
    crate::report::pngopt::recompress(path).map_err(io(path))?;
    Figure::from_png_file(title, caption, path).map_err(io(path))
}

fn unit_suffix(unit: &str) -> String {
    if unit.is_empty() {
        String::new()
    } else {
        format!(" {unit}")
    }
}

/// Exceedance figures: one per metric, or one per column where the joints' limits differ
/// (into `dir`, the [`scratch`] directory).
pub fn exceedance(
    dir: &Path,
    tails: &[ColumnTail],
    spec: &Spec,
    n: usize,
) -> Result<Section, CampaignError> {
    let mut which = Vec::new();
    for m in Metric::ALL {
        let columns: Vec<MetricColumn> = m.columns().collect();
        let limits: Vec<Option<f64>> = columns.iter().map(|c| spec.limit_of(*c)).collect();
        if limits.windows(2).all(|w| w[0] == w[1]) {
            which.push((m, columns));
        } else {
            which.extend(columns.into_iter().map(|c| (m, vec![c])));
        }
    }
    let figs: Vec<Figure> = which
        .par_iter()
        .map(|(m, g)| exceedance_figure(dir, tails, spec, *m, g, n))
        .collect::<Result<_, _>>()?;
    Ok(uq::exceedance_section(
        &figs,
        n,
        dkw_epsilon(n.max(1), 0.95),
    ))
}

fn exceedance_figure(
    dir: &Path,
    tails: &[ColumnTail],
    spec: &Spec,
    m: Metric,
    group: &[MetricColumn],
    n: usize,
) -> Result<Figure, CampaignError> {
    let limit = spec.limit_of(group[0]);
    let unit = m.unit();
    let (mut curves, mut remarks) = (Vec::new(), Vec::new());
    for col in group {
        let Some(tail) = tails.iter().find(|t| t.column == *col) else {
            continue;
        };
        let (points, finite) = (tail.points.clone(), tail.finite);
        let who = format!("joint {}", col.joint);
        if points.len() == 1 {
            remarks.push(format!(
                "{who}: all {finite} plants: {}{}",
                crate::report::number::fmt_value(points[0].x),
                unit_suffix(unit)
            ));
            continue;
        }
        if points.is_empty() {
            remarks.push(format!("{who}: no finite values"));
            continue;
        }
        let label = match tail.over {
            Some(e) => {
                format!(
                    "{who}: {} of {} over the limit, 95 % [{}, {}] %",
                    e.over,
                    e.n,
                    crate::report::number::fmt_value(100.0 * e.interval.0),
                    crate::report::number::fmt_value(100.0 * e.interval.1)
                )
            }
            None => format!("{who} (n = {finite})"),
        };
        curves.push(Curve {
            label,
            points,
            epsilon: dkw_epsilon(finite, 0.95),
            color: uqplot::JOINT[(col.joint - 1) % 3],
        });
    }
    let name = if group.len() == 1 {
        group[0].to_string()
    } else {
        m.name().to_string()
    };
    let title = format!("{name}: exceedance, 1 − ECDF with DKW 95 % band");
    let path = dir.join(format!("exceedance-{name}.png"));
    uqplot::write_exceedance_png(
        &path,
        &ExceedancePlot {
            title: &title,
            quantity: &m.quantity(),
            unit,
            curves,
            remarks,
            limit,
            p_floor: 0.5 / n.max(1) as f64,
        },
    )
    .map_err(file_err(&path))?;
    let caption = match limit {
        Some(l) => format!(
            "spec limit {}{}",
            crate::report::number::fmt_value(l),
            unit_suffix(unit)
        ),
        None => "no spec limit on this metric".into(),
    };
    read_figure(&path, &title, &caption)
}

/// The indices of every metric column and of the pass indicator of a whole design.
fn sobol_all(
    cols: &dyn ColumnSource,
    c: &Campaign,
    base: usize,
    pass: Option<&[bool]>,
) -> Result<SobolFile, CampaignError> {
    let names = c.plan.columns();
    let d = names.len();
    let boot = Bootstrap {
        replicates: sobol::DEFAULT_REPLICATES,
        seed: crate::stats::hash::hash4(c.plan.seed(), TAG_BOOTSTRAP_SEED, 0, 0),
        confidence: 0.95,
    };
    let mut outputs = Vec::new();
    for col in MetricColumn::all() {
        let y = cols.metric(col)?;
        outputs.push(sobol_output(
            &col.to_string(),
            col.unit(),
            &y,
            base,
            &names,
            &boot,
        ));
    }
    let mut pass_rate_a = None;
    if let Some(p) = pass {
        let y: Vec<f64> = p.iter().map(|&b| f64::from(u8::from(b))).collect();
        outputs.push(sobol_output("pass", "", &y, base, &names, &boot));
        let passes = (0..base)
            .filter(|&j| p[saltelli::plant_of(j, Block::A, d)])
            .count();
        pass_rate_a = Some(PassRate::new(thresholds(c.plan.spec()), passes, base));
    }
    Ok(SobolFile {
        scenario_sha256: c.hash.clone(),
        method: c.plan.method().as_str().into(),
        base,
        plants: c.plan.plants(),
        parameters: names,
        estimators: uq::Estimators::default(),
        bootstrap: boot,
        pass_rate_a,
        outputs,
    })
}

fn thresholds(spec: &Spec) -> Vec<SpecThreshold> {
    spec.thresholds()
        .iter()
        .map(|t| SpecThreshold {
            key: t.key(),
            limit: t.limit,
            unit: t.metric.unit().into(),
        })
        .collect()
}

/// One output's indices from its column `y` (plant order) of a design of `base` rows.
fn sobol_output(
    name: &str,
    unit: &str,
    y: &[f64],
    base: usize,
    params: &[String],
    boot: &Bootstrap,
) -> SobolOutput {
    let d = params.len();
    let block =
        |b: Block| -> Vec<f64> { (0..base).map(|j| y[saltelli::plant_of(j, b, d)]).collect() };
    let (a, b) = (block(Block::A), block(Block::B));
    let ab: Vec<Vec<f64>> = (0..d).map(|i| block(Block::AB(i))).collect();
    let diverged: Vec<usize> = (0..y.len()).filter(|&k| y[k].is_nan()).collect();
    let mut out = SobolOutput {
        output: name.into(),
        unit: unit.into(),
        undefined: None,
        diverged_plants: diverged.iter().copied().take(NAMED).collect(),
        mean: None,
        variance: None,
        sum_s1: None,
        sum_s1_interval: None,
        replicates_used: None,
        indices: Vec::new(),
    };
    match sobol::sobol_indices(
        &DesignOutputs {
            a: &a,
            b: &b,
            ab: &ab,
        },
        boot,
    ) {
        Ok(s) => {
            out.mean = Some(s.mean);
            out.variance = Some(s.variance);
            out.sum_s1 = Some(s.sum_s1);
            out.sum_s1_interval = Some(s.sum_s1_interval);
            out.replicates_used = Some(s.replicates_used);
            out.indices = params
                .iter()
                .zip(s.indices)
                .map(|(p, x)| SobolParam {
                    parameter: p.clone(),
                    s1: x.s1,
                    s1_interval: x.s1_interval,
                    st: x.st,
                    st_interval: x.st_interval,
                })
                .collect();
        }
        Err(sobol::Undefined::NonFinite(_)) => {
            out.undefined = Some(format!(
                "{} plants diverged (no metrics){}: the indices of a metric need every plant of the design, and dropping their base rows would describe a conditioned population; the pass indicator keeps its indices",
                diverged.len(),
                if diverged.is_empty() {
                    String::new()
                } else {
                    format!(
                        ", plants {}",
                        diverged.iter().take(NAMED).map(|k| k.to_string()).collect::<Vec<_>>().join(", ")
                    )
                }
            ));
        }
        Err(e) => out.undefined = Some(e.to_string()),
    }
    out
}

fn sobol_panel(title: String, o: &SobolOutput) -> BarPanel {
    let mut rows: Vec<&SobolParam> = o.indices.iter().collect();
    rows.sort_by(|a, b| b.st.total_cmp(&a.st));
    let rows = rows
        .into_iter()
        .take(BAR_ROWS)
        .map(|p| BarRow {
            label: p.parameter.clone(),
            bars: vec![
                Bar {
                    value: p.s1,
                    interval: Some(p.s1_interval),
                    color: uqplot::BLUE,
                },
                Bar {
                    value: p.st,
                    interval: Some(p.st_interval),
                    color: uqplot::ORANGE,
                },
            ],
            marker: None,
        })
        .collect();
    BarPanel {
        title,
        rows,
        band: None,
        message: o.undefined.clone().unwrap_or_default(),
    }
}

/// Bar charts: the pass indicator, then one figure per metric (a panel per joint).
fn sobol_figures(dir: &Path, file: &SobolFile) -> Result<Vec<Figure>, CampaignError> {
    let legend = vec![
        ("first order S_i".to_string(), uqplot::BLUE, false),
        (
            "total ST_i (whiskers: 95 % bootstrap intervals)".to_string(),
            uqplot::ORANGE,
            false,
        ),
    ];
    let find = |name: &str| file.outputs.iter().find(|o| o.output == name);
    let mut groups: Vec<(String, Vec<&SobolOutput>)> = Vec::new();
    if let Some(p) = find("pass") {
        groups.push(("pass".into(), vec![p]));
    }
    for m in Metric::ALL {
        let outs: Vec<&SobolOutput> = m.columns().filter_map(|c| find(&c.to_string())).collect();
        groups.push((m.name().into(), outs));
    }
    let figs: Vec<Option<Figure>> = groups
        .par_iter()
        .map(|(name, outs)| {
            let panels: Vec<BarPanel> = outs
                .iter()
                .map(|o| sobol_panel(o.output.clone(), o))
                .collect();
            if panels.iter().all(|p| p.rows.is_empty()) {
                return Ok(None);
            }
            let title = format!("Sobol' indices of {name} (top {BAR_ROWS} parameters by ST)");
            let path = dir.join(format!("sobol-{name}.png"));
            let fig = BarFigure {
                title: &title,
                x_desc: "fraction of the output's variance",
                x_range: -0.1..1.05,
                legend: legend.clone(),
            };
            bar_figure(&path, &fig, &panels).map(Some)
        })
        .collect::<Result<_, CampaignError>>()?;
    Ok(figs.into_iter().flatten().collect())
}

/// A bar chart of panels written to `path` and read back as a report figure.
fn bar_figure(
    path: &Path,
    fig: &BarFigure<'_>,
    panels: &[BarPanel],
) -> Result<Figure, CampaignError> {
    uqplot::write_bar_panels(path, fig, panels).map_err(file_err(path))?;
    read_figure(path, fig.title, "")
}

/// Tornado charts of the PRCC: one figure per metric, a panel per joint.
fn tornado_figures(
    dir: &Path,
    prcc: &[PartialRank],
    spearman: &[Sensitivity],
    threshold: f64,
) -> Result<Vec<Figure>, CampaignError> {
    let legend = vec![
        ("PRCC > 0".to_string(), uqplot::BLUE, false),
        ("PRCC < 0".to_string(), uqplot::RED, false),
        ("Spearman ρ".to_string(), plotters::style::BLACK, true),
        (
            "not significant (95 %)".to_string(),
            plotters::style::RGBColor(235, 235, 235),
            false,
        ),
    ];
    let figs: Vec<Option<Figure>> = Metric::ALL
        .par_iter()
        .map(|m| {
            let panels: Vec<BarPanel> = m
                .columns()
                .map(|col| {
                    let name = col.to_string();
                    let rows = prcc
                        .iter()
                        .filter(|p| p.metric == name)
                        .take(BAR_ROWS)
                        .map(|p| BarRow {
                            label: p.parameter.clone(),
                            bars: vec![Bar {
                                value: p.prcc,
                                interval: None,
                                color: if p.prcc < 0.0 {
                                    uqplot::RED
                                } else {
                                    uqplot::BLUE
                                },
                            }],
                            marker: spearman
                                .iter()
                                .find(|s| s.metric == name && s.parameter == p.parameter)
                                .map(|s| s.rho),
                        })
                        .collect();
                    BarPanel {
                        title: name,
                        rows,
                        band: Some(threshold),
                        message: "no PRCC: the metric is constant or undefined".into(),
                    }
                })
                .collect();
            if panels.iter().all(|p| p.rows.is_empty()) {
                return Ok(None);
            }
            let title = format!("PRCC of {} (top {BAR_ROWS} parameters by |PRCC|)", m.name());
            let path = dir.join(format!("prcc-{}.png", m.name()));
            let fig = BarFigure {
                title: &title,
                x_desc: "PRCC",
                x_range: -1.05..1.05,
                legend: legend.clone(),
            };
            bar_figure(&path, &fig, &panels).map(Some)
        })
        .collect::<Result<_, CampaignError>>()?;
    Ok(figs.into_iter().flatten().collect())
}

/// The four parameters with the most influence on pass/fail, and how they were chosen;
/// `prcc`: the PRCC with the metrics, and with the pass indicator when passing and failing
/// plants are both present.
fn influential(
    c: &Campaign,
    pass: Option<&[bool]>,
    prcc: (&[PartialRank], Option<&[PartialRank]>),
    sobol: Option<&SobolFile>,
) -> (Vec<usize>, String) {
    let (prcc_metrics, prcc_pass) = prcc;
    let names = c.plan.columns();
    let mut score = vec![f64::NEG_INFINITY; names.len()];
    let how;
    let pass_sobol = sobol.and_then(|f| {
        f.outputs
            .iter()
            .find(|o| o.output == "pass" && o.undefined.is_none())
    });
    let both = pass.is_some_and(|p| p.iter().any(|&x| x) && p.iter().any(|&x| !x));
    if let Some(o) = pass_sobol {
        for (i, p) in o.indices.iter().enumerate() {
            score[i] = p.st;
        }
        how = "the largest total Sobol' indices ST of the pass indicator".to_string();
    } else if let (true, Some(with_pass)) = (both, prcc_pass) {
        for r in with_pass {
            if let Some(i) = names.iter().position(|n| *n == r.parameter) {
                score[i] = r.prcc.abs();
            }
        }
        how = "the largest |PRCC| with the pass indicator".to_string();
    } else {
        let spec = c.plan.spec();
        for r in prcc_metrics {
            let bounded = MetricColumn::parse(&r.metric)
                .is_some_and(|m| spec.is_empty() || spec.limit_of(m).is_some());
            if let (true, Some(i)) = (bounded, names.iter().position(|n| *n == r.parameter)) {
                score[i] = score[i].max(r.prcc.abs());
            }
        }
        how = if spec.is_empty() {
            "the largest |PRCC| over the metrics (no [spec]: every plant that did not diverge passes)".to_string()
        } else {
            "the largest |PRCC| over the metrics the spec bounds (every plant passes, or every plant fails)".to_string()
        };
    }
    let mut order: Vec<usize> = (0..names.len()).filter(|&i| score[i].is_finite()).collect();
    order.sort_by(|&a, &b| score[b].total_cmp(&score[a]).then(a.cmp(&b)));
    if order.is_empty() {
        order = (0..names.len()).collect();
    }
    order.truncate(MATRIX_PARAMS);
    (order, how)
}

fn matrix(
    dir: &Path,
    cols: &dyn ColumnSource,
    c: &Campaign,
    pass: Option<&[bool]>,
    prcc: (&[PartialRank], Option<&[PartialRank]>),
    sobol: Option<&SobolFile>,
) -> Result<Section, CampaignError> {
    let (chosen, how) = influential(c, pass, prcc, sobol);
    let names = c.plan.columns();
    if chosen.is_empty() {
        return Ok(uq::matrix_section(None, "No sampled parameters."));
    }
    let columns: Vec<Vec<f64>> = chosen
        .iter()
        .map(|&i| cols.param_prefix(i, MATRIX_POINTS))
        .collect::<Result<_, _>>()?;
    let shown = columns[0].len();
    let pass_shown: Vec<bool> = match pass {
        Some(p) => p[..shown].to_vec(),
        None => {
            let v = cols.metric_prefix(MetricColumn::all().next().expect("a metric"), shown)?;
            v.iter().map(|x| !x.is_nan()).collect()
        }
    };
    let path: PathBuf = dir.join("matrix.png");
    let title = "Most influential parameters on pass/fail".to_string();
    uqplot::write_scatter_matrix_png(
        &path,
        &uqplot::MatrixPlot {
            title: &title,
            names: chosen
                .iter()
                .map(|&i| (names[i].clone(), schema::column_unit(&names[i]).to_string()))
                .collect(),
            columns,
            pass: pass_shown,
        },
    )
    .map_err(file_err(&path))?;
    let caption =
        format!("the first {shown} plants; green: pass, red: fail (a diverged plant fails)");
    let fig = read_figure(&path, &title, &caption)?;
    let text = format!(
        "The {} parameters with {how}, pairwise, over the first {shown} plants; the diagonal shows each parameter's distribution among passing and failing plants.",
        chosen.len()
    );
    Ok(uq::matrix_section(Some(fig), &text))
}
