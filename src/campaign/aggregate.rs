//! From chunk files (or shard `plants.csv` files) to the campaign's outputs: `plants.csv`,
//! `summary.json`, `histograms/` and `report.html`.
//!
//! [`aggregate`] runs in stages:
//!
//! 1. **Stream** ([`stream`]): the rows are read once; each line is checked (plant indices
//!    contiguous, no duplicate, none missing), copied verbatim into `plants.csv` and split
//!    into one binary column file per numeric column, while divergences, passes and the
//!    worst plants are counted.
//! 2. **Statistics and figures**: per metric column, loaded alone from its file, the
//!    statistics and the histogram ([`column_statistics`]); then the Spearman ranking of
//!    every parameter against every metric ([`crate::stats::rank_parameters`], which holds
//!    the parameter and metric columns in memory together: 8 bytes × columns × plants) and a
//!    scatter plot of each metric against its most influential parameter
//!    ([`scatter_figures`]).
//! 3. **Summary** (`summary.json`) and **report** (`report.html`).
//!
//! Because everything is computed from the text of `plants.csv`, an unsharded run and a
//! merge of shards produce the same bytes.

use super::error::{file_err, io, CampaignError};
use super::spec::Spec;
use super::table::{self, Row};
use super::Campaign;
use crate::metric::{column_names, Metric, MetricColumn};
use crate::report::histplot::{self, HistogramPlot, ScatterPlot};
use crate::report::html::{self, Figure, ReportData, RunInfo};
use crate::report::number::fmt_value;
use crate::report::output::{fault, Staged};
use crate::report::summary::{ColumnStats, Headline, PassRate, SpecThreshold, Summary, WorstPlant};
use crate::scenario::schema;
use crate::stats::{self, Histogram, MetricSummary, Sensitivity};
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Number of worst plants kept in the summary and the report.
pub const WORST_PLANTS: usize = 10;
/// At most this many points are drawn in a scatter plot (an even subsample beyond).
pub const SCATTER_POINTS: usize = 20_000;
/// What ranks the worst plants of a campaign without a spec.
const UNSPECIFIED_RANKING: Metric = Metric::EUlt;

/// One source of rows.
pub struct Input {
    /// The file.
    pub path: PathBuf,
    /// Its first line is a `plants.csv` header (checked against the expected one).
    pub has_header: bool,
}

/// Streams `inputs` (the rows of plants `range`) into the staged `plants.csv` and writes
/// every aggregate (see the module docs). `info` heads the report.
pub fn aggregate(
    stage: &Staged,
    inputs: &[Input],
    c: &Campaign,
    range: Range<usize>,
    info: RunInfo,
) -> Result<Headline, CampaignError> {
    let spec = c.plan.spec();
    let params = c.plan.columns();
    let streamed = stream(stage, inputs, c, &range)?;
    fault::point("after-plants-csv");
    let cols = &streamed.columns;
    let n = range.len();
    let (metrics, histograms) = column_statistics(stage, cols, spec, n)?;
    let sensitivity = sensitivity(cols, &params)?;
    let scatters = scatter_figures(stage, cols, &params, &sensitivity, spec, n)?;
    let analysis = super::analysis::analyse(stage, cols, c, &range, &sensitivity)?;
    let summary = Summary {
        scenario_sha256: c.hash.clone(),
        first_plant: range.start,
        end_plant: range.end,
        headline: streamed.headline(spec, n),
        metrics,
        worst: streamed.worst.entries(&params),
        worst_ranked_by: ranked_by(spec),
        sensitivity,
        prcc_plants: analysis.prcc_plants,
        prcc: analysis.prcc,
    };
    let sp = stage.path("summary.json");
    let text =
        serde_json::to_string_pretty(&summary).map_err(super::error::encode_err("summary.json"))?;
    std::fs::write(&sp, text + "\n").map_err(io(&sp))?;
    let headline = summary.headline.clone();
    let report = ReportData {
        run: info,
        summary,
        histograms,
        scatters,
        notes: report_notes(c.plan.plants(), &range)
            .into_iter()
            .chain(analysis.notes)
            .collect(),
        sections: analysis.sections,
    };
    let rp = stage.path("report.html");
    html::write_report(&report, &rp).map_err(io(&rp))?;
    for d in [stage.path(COLUMNS_DIR), stage.path(SCATTER_DIR)] {
        std::fs::remove_dir_all(&d).map_err(io(&d))?;
    }
    Ok(headline)
}

/// Reads the headline numbers of a finished output.
pub fn read_summary(dir: &Path) -> Result<Headline, CampaignError> {
    let p = dir.join("summary.json");
    let bytes = std::fs::read(&p).map_err(io(&p))?;
    let s: Summary = serde_json::from_slice(&bytes).map_err(file_err(&p))?;
    Ok(s.headline)
}

// ---------------------------------------------------------------------------------------
// 1. Stream

/// Scratch directories of the staged output, removed at the end.
const COLUMNS_DIR: &str = ".columns";
const SCATTER_DIR: &str = ".scatter";

/// What streaming the rows found.
struct Streamed {
    columns: Columns,
    diverged: usize,
    passes: usize,
    worst: Worst,
}

impl Streamed {
    fn headline(&self, spec: &Spec, n: usize) -> Headline {
        let pass = (!spec.is_empty()).then(|| {
            let thresholds = spec
                .thresholds()
                .iter()
                .map(|t| SpecThreshold {
                    key: t.key(),
                    limit: t.limit,
                    unit: t.metric.unit().into(),
                })
                .collect();
            PassRate::new(thresholds, self.passes, n)
        });
        Headline {
            plants: n,
            diverged: self.diverged,
            spec: pass,
        }
    }
}

/// Copies the rows of `inputs` into the staged `plants.csv` and the column files, checking
/// that they are the plants of `range`, each once, in order.
fn stream(
    stage: &Staged,
    inputs: &[Input],
    c: &Campaign,
    range: &Range<usize>,
) -> Result<Streamed, CampaignError> {
    let params = &c.plan.columns();
    let spec = c.plan.spec();
    let design = c.plan.saltelli_base().is_some();
    let header = table::header_with_design(params, design);
    let plants_path = stage.path("plants.csv");
    fault::io("stage").map_err(io(&plants_path))?;
    let mut out = BufWriter::new(std::fs::File::create(&plants_path).map_err(io(&plants_path))?);
    writeln!(out, "{header}").map_err(io(&plants_path))?;
    let mut s = Streamed {
        columns: Columns::new(stage.path(COLUMNS_DIR), params.len())?,
        diverged: 0,
        passes: 0,
        worst: Worst { rows: Vec::new() },
    };
    let mut expected = range.start;
    for input in inputs {
        let f = std::fs::File::open(&input.path).map_err(io(&input.path))?;
        let mut lines = BufReader::new(f).lines();
        if input.has_header {
            check_header(&mut lines, &input.path, &header)?;
        }
        for (ln, line) in lines.enumerate() {
            let line = line.map_err(io(&input.path))?;
            if line.is_empty() {
                continue;
            }
            let row = table::parse_row_with_design(&line, params.len(), design).map_err(|e| {
                CampaignError::Mismatch(format!("{} line {}: {e}", input.path.display(), ln + 1))
            })?;
            check_plant(&row, expected, range, &input.path)?;
            check_row(&row, spec, &input.path)?;
            check_design(&row, c, &input.path)?;
            expected += 1;
            out.write_all(line.as_bytes())
                .and_then(|_| out.write_all(b"\n"))
                .map_err(io(&plants_path))?;
            s.columns.push(
                row.params
                    .iter()
                    .copied()
                    .chain(row.metrics.iter().copied()),
            )?;
            s.diverged += row.diverged as usize;
            if row.pass == Some(true) {
                s.passes += 1;
            }
            s.worst.offer(&row, score(&row, spec));
        }
    }
    if expected != range.end {
        return Err(CampaignError::Mismatch(format!(
            "plants {expected}..{} are missing",
            range.end
        )));
    }
    out.flush().map_err(io(&plants_path))?;
    s.columns.finish()?;
    Ok(s)
}

fn check_header(
    lines: &mut std::io::Lines<BufReader<std::fs::File>>,
    path: &Path,
    header: &str,
) -> Result<(), CampaignError> {
    let h = lines
        .next()
        .transpose()
        .map_err(io(path))?
        .unwrap_or_default();
    if h.trim_end() == header {
        Ok(())
    } else {
        Err(CampaignError::Mismatch(format!(
            "{}: its columns differ from this campaign's ({h} vs {header})",
            path.display()
        )))
    }
}

/// The next row must be plant `expected`, inside `range`.
fn check_plant(
    row: &Row,
    expected: usize,
    range: &Range<usize>,
    path: &Path,
) -> Result<(), CampaignError> {
    if row.plant < expected {
        return Err(CampaignError::Mismatch(format!(
            "plant {} appears twice (again in {})",
            row.plant,
            path.display()
        )));
    }
    if row.plant > expected {
        return Err(CampaignError::Mismatch(format!(
            "plants {expected}..{} are missing (next found: {} in {})",
            row.plant,
            row.plant,
            path.display()
        )));
    }
    if row.plant >= range.end {
        return Err(CampaignError::Mismatch(format!(
            "plant {} is outside the campaign's plants {}..{}",
            row.plant, range.start, range.end
        )));
    }
    Ok(())
}

/// A row must be consistent: a diverged plant has a divergence time and no metrics, any
/// other plant has no divergence time, and `pass` is what its metrics and the spec give.
fn check_row(row: &Row, spec: &Spec, path: &Path) -> Result<(), CampaignError> {
    let bad = |why: String| {
        CampaignError::Mismatch(format!(
            "{}: plant {}: {why}; the file was not written by edfj-mc or was edited",
            path.display(),
            row.plant
        ))
    };
    if row.diverged && row.metrics.iter().any(|v| !v.is_nan()) {
        return Err(bad("marked diverged but it has metrics".into()));
    }
    if row.diverged != row.t_diverged.is_some() {
        return Err(bad(format!(
            "diverged = {} but t_diverged is {}",
            row.diverged,
            if row.t_diverged.is_some() {
                "set"
            } else {
                "blank"
            }
        )));
    }
    let expected = (!spec.is_empty()).then(|| spec.passes_columns(&row.metrics, row.diverged));
    if row.pass != expected {
        let word = |p: Option<bool>| p.map_or("blank".to_string(), |b| b.to_string());
        return Err(bad(format!(
            "pass is {}, but its metrics and the scenario's [spec] give {}",
            word(row.pass),
            word(expected)
        )));
    }
    Ok(())
}

/// A `saltelli` row's `design` and `base` must be its plant's.
fn check_design(row: &Row, c: &Campaign, path: &Path) -> Result<(), CampaignError> {
    let want = c.plan.design(row.plant);
    if row.design == want {
        return Ok(());
    }
    Err(CampaignError::Mismatch(format!(
        "{}: plant {}: design {:?}, but the campaign's Saltelli design gives {:?}; the file was not written by edfj-mc or was edited",
        path.display(),
        row.plant,
        row.design,
        want
    )))
}

impl super::analysis::ColumnSource for Columns {
    fn param(&self, p: usize) -> Result<Vec<f64>, CampaignError> {
        Columns::param(self, p)
    }
    fn metric(&self, c: MetricColumn) -> Result<Vec<f64>, CampaignError> {
        Columns::metric(self, c)
    }
}

/// Column files of the numeric columns: the sampled parameters, then the metric columns.
struct Columns {
    dir: PathBuf,
    params: usize,
    writers: Vec<BufWriter<std::fs::File>>,
}

impl Columns {
    fn new(dir: PathBuf, params: usize) -> Result<Self, CampaignError> {
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let writers = (0..params + MetricColumn::COUNT)
            .map(|i| {
                let p = dir.join(format!("{i}.f64"));
                std::fs::File::create(&p)
                    .map(BufWriter::new)
                    .map_err(io(&p))
            })
            .collect::<Result<_, _>>()?;
        Ok(Self {
            dir,
            params,
            writers,
        })
    }
    fn push(&mut self, values: impl Iterator<Item = f64>) -> Result<(), CampaignError> {
        for (w, v) in self.writers.iter_mut().zip(values) {
            w.write_all(&v.to_le_bytes()).map_err(io(&self.dir))?;
        }
        Ok(())
    }
    fn finish(&mut self) -> Result<(), CampaignError> {
        for w in &mut self.writers {
            w.flush().map_err(io(&self.dir))?;
        }
        self.writers.clear();
        Ok(())
    }
    fn load(&self, i: usize) -> Result<Vec<f64>, CampaignError> {
        let p = self.dir.join(format!("{i}.f64"));
        let mut bytes = Vec::new();
        std::fs::File::open(&p)
            .and_then(|mut f| f.read_to_end(&mut bytes))
            .map_err(io(&p))?;
        Ok(bytes
            .chunks_exact(8)
            .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes")))
            .collect())
    }
    /// Sampled parameter `p` (in the order of the campaign's columns).
    fn param(&self, p: usize) -> Result<Vec<f64>, CampaignError> {
        self.load(p)
    }
    /// Metric column `c`.
    fn metric(&self, c: MetricColumn) -> Result<Vec<f64>, CampaignError> {
        self.load(self.params + c.index())
    }
}

/// The worst plants seen so far, worst first, with their scores.
struct Worst {
    rows: Vec<(Row, f64)>,
}

impl Worst {
    /// Orders worse-first: diverged plants by earliest divergence, then by score.
    fn worse(a: &(Row, f64), b: &(Row, f64)) -> bool {
        match (a.0.diverged, b.0.diverged) {
            (true, false) => true,
            (false, true) => false,
            (true, true) => a.0.t_diverged.unwrap_or(0.0) < b.0.t_diverged.unwrap_or(0.0),
            (false, false) => a.1 > b.1,
        }
    }
    fn offer(&mut self, row: &Row, score: f64) {
        let cand = (row.clone(), score);
        let pos = self
            .rows
            .iter()
            .position(|r| Self::worse(&cand, r))
            .unwrap_or(self.rows.len());
        if pos < WORST_PLANTS {
            self.rows.insert(pos, cand);
            self.rows.truncate(WORST_PLANTS);
        }
    }
    /// The summary's entries, parameters named by `params`.
    fn entries(&self, params: &[String]) -> Vec<WorstPlant> {
        self.rows
            .iter()
            .map(|(r, s)| WorstPlant {
                plant: r.plant,
                diverged: r.diverged,
                t_diverged: r.t_diverged,
                score: (!r.diverged && s.is_finite()).then_some(*s),
                parameters: params
                    .iter()
                    .cloned()
                    .zip(r.params.iter().copied())
                    .collect(),
                metrics: MetricColumn::all()
                    .zip(r.metrics.iter().map(|v| v.is_finite().then_some(*v)))
                    .collect(),
            })
            .collect()
    }
}

/// The worst-plant score: the largest metric/limit ratio over the spec's thresholds, or
/// without a spec the largest [`UNSPECIFIED_RANKING`] over the joints.
fn score(row: &Row, spec: &Spec) -> f64 {
    if spec.is_empty() {
        return UNSPECIFIED_RANKING
            .columns()
            .map(|c| row.metrics[c.index()])
            .fold(f64::NEG_INFINITY, f64::max);
    }
    let mut s = f64::NEG_INFINITY;
    for t in spec.thresholds() {
        for c in t.columns() {
            s = s.max(row.metrics[c.index()] / t.limit);
        }
    }
    s
}

fn ranked_by(spec: &Spec) -> String {
    if spec.is_empty() {
        format!(
            "diverged first (earliest first), then the largest {} over the joints",
            UNSPECIFIED_RANKING.name()
        )
    } else {
        "diverged first (earliest first), then the largest metric/limit ratio over the [spec] thresholds".into()
    }
}

// ---------------------------------------------------------------------------------------
// 2. Statistics and figures

/// Statistics, `histograms/<column>.csv` and `.png` of every metric column, one column in
/// memory at a time.
fn column_statistics(
    stage: &Staged,
    cols: &Columns,
    spec: &Spec,
    n: usize,
) -> Result<(Vec<ColumnStats>, Vec<Figure>), CampaignError> {
    let mut stats = Vec::with_capacity(MetricColumn::COUNT);
    let mut figures = Vec::with_capacity(MetricColumn::COUNT);
    for col in MetricColumn::all() {
        let v = cols.metric(col)?;
        let s = stats::summarize(&v);
        let limit = spec.limit_of(col);
        figures.push(histogram_figure(stage, col, &v, &s, limit, n)?);
        stats.push(ColumnStats::new(col, limit, s));
    }
    Ok((stats, figures))
}

fn histogram_figure(
    stage: &Staged,
    col: MetricColumn,
    values: &[f64],
    s: &MetricSummary,
    limit: Option<f64>,
    n: usize,
) -> Result<Figure, CampaignError> {
    let h = Histogram::auto(values);
    let base = format!("histograms/{col}");
    let csv_path = stage.path(&format!("{base}.csv"));
    h.write_csv_file(&csv_path).map_err(io(&csv_path))?;
    let png = stage.path(&format!("{base}.png"));
    let title = col.title();
    histplot::write_histogram_png(
        &h,
        &HistogramPlot {
            title: &title,
            quantity: &col.metric.quantity(),
            unit: col.unit(),
            threshold: limit,
            p95: s.p95,
            excluded: (n - s.count) as u64,
        },
        &png,
    )
    .map_err(file_err(&png))?;
    Figure::from_png_file(&title, &histogram_caption(s, n, col.unit()), &png).map_err(io(&png))
}

fn histogram_caption(s: &MetricSummary, n: usize, unit: &str) -> String {
    match (s.p50, s.p95, s.max) {
        (Some(p50), Some(p95), Some(max)) => format!(
            "{} of {n} plants; median {}, p95 {}, max {} {unit}",
            s.count,
            fmt_value(p50),
            fmt_value(p95),
            fmt_value(max)
        ),
        _ => format!("no finite values among {n} plants"),
    }
}

/// Spearman ρ of every parameter with every metric column, grouped by metric column and
/// ranked by |ρ|.
fn sensitivity(cols: &Columns, params: &[String]) -> Result<Vec<Sensitivity>, CampaignError> {
    let xs: Vec<Vec<f64>> = (0..params.len())
        .map(|p| cols.param(p))
        .collect::<Result<_, _>>()?;
    let ys: Vec<Vec<f64>> = MetricColumn::all()
        .map(|c| cols.metric(c))
        .collect::<Result<_, _>>()?;
    let names = column_names();
    let px: Vec<(&str, &[f64])> = params
        .iter()
        .map(String::as_str)
        .zip(xs.iter().map(Vec::as_slice))
        .collect();
    let my: Vec<(&str, &[f64])> = names
        .iter()
        .map(String::as_str)
        .zip(ys.iter().map(Vec::as_slice))
        .collect();
    Ok(stats::rank_parameters(&px, &my))
}

/// A scatter plot of each metric column against its most influential parameter.
fn scatter_figures(
    stage: &Staged,
    cols: &Columns,
    params: &[String],
    sensitivity: &[Sensitivity],
    spec: &Spec,
    n: usize,
) -> Result<Vec<Figure>, CampaignError> {
    let dir = stage.path(SCATTER_DIR);
    std::fs::create_dir_all(&dir).map_err(io(&dir))?;
    let stride = n.div_ceil(SCATTER_POINTS).max(1);
    let mut figures = Vec::new();
    for top in stats::most_influential(sensitivity) {
        let (Some(col), Some(p)) = (
            MetricColumn::parse(&top.metric),
            params.iter().position(|q| *q == top.parameter),
        ) else {
            continue;
        };
        let xs: Vec<f64> = cols.param(p)?.into_iter().step_by(stride).collect();
        let ms: Vec<f64> = cols.metric(col)?.into_iter().step_by(stride).collect();
        let png = dir.join(format!("{col}.png"));
        histplot::write_scatter_png(
            &xs,
            &ms,
            &ScatterPlot {
                metric: &top.metric,
                metric_unit: col.unit(),
                parameter: &top.parameter,
                parameter_unit: schema::column_unit(&top.parameter),
                rho: Some(top.rho),
                threshold: spec.limit_of(col),
            },
            &png,
        )
        .map_err(file_err(&png))?;
        let caption = if stride > 1 {
            format!("every {stride}th plant shown ({} of {n})", xs.len())
        } else {
            String::new()
        };
        let title = format!("{} vs {}", top.metric, top.parameter);
        figures.push(Figure::from_png_file(&title, &caption, &png).map_err(io(&png))?);
    }
    Ok(figures)
}

// ---------------------------------------------------------------------------------------
// 3. Report

fn report_notes(plants_total: usize, range: &Range<usize>) -> Vec<String> {
    let mut notes = Vec::new();
    if range.len() != plants_total {
        notes.push(format!(
            "This output covers plants {}..{} of a campaign of {} (one shard); `edfj-mc merge` combines shards.",
            range.start, range.end, plants_total
        ));
    }
    notes.push("Error statistics exclude diverged plants; a diverged plant fails the spec.".into());
    notes
}
