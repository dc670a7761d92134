//! From chunk files (or shard `plants.csv` files) to the campaign's outputs: `plants.csv`,
//! `plants.parquet`, `summary.json`, `histograms/` and `report.html`.
//!
//! [`aggregate`] runs in stages:
//!
//! 1. **Stream** ([`super::rows`]): the rows are read once, copied into `plants.csv` and
//!    split into one binary column file per numeric column, while divergences, passes and
//!    the worst plants are counted (a run's chunks without parsing text; a shard's rows
//!    parsed and checked, and written into `plants.parquet` on a thread of its own). A
//!    run's `plants.parquet` is written from its chunks' files by a thread of its own
//!    beside stage 2 ([`rows::ParquetJob`]).
//! 2. **Statistics and figures**, as a task graph: each metric column, loaded alone from
//!    its file, is sorted once; its quantiles, histogram and ranks come from that sort
//!    ([`column_statistics`], columns in parallel as far as [`ranking::AGGREGATE_MEMORY`]
//!    allows); then the Spearman ranking of every parameter against every metric from the
//!    rank files, one column in memory at a time ([`super::ranking`]), beside the
//!    exceedance figures. Beside these, when both fit in that memory, the PRCC
//!    ([`super::analysis::correlations`]) followed by what needs only it: the Sobol'
//!    indices and the scatter-plot matrix ([`super::analysis::design_part`]). Then the
//!    scatter plots of each metric against its most influential parameter
//!    ([`scatter_figures`]) beside the tornado charts ([`super::analysis::finish`]). At a
//!    million plants the same steps one after the other where memory needs it.
//! 3. **Summary** (`summary.json`) and **report** (`report.html`).
//!
//! `plants.parquet` holds the same values as `plants.csv` (read back and compared cell by
//! cell in `tests/parquet.rs`); the summary and the report come from the CSV's numbers.
//!
//! Because everything is computed from the numbers of `plants.csv` (shortest round-trip
//! text), an unsharded run and a merge of shards produce the same bytes.

use super::analysis::ColumnTail;
use super::error::{file_err, io, CampaignError};
use super::ranking::{self, Mask, MetricRanks};
use super::rows::{self, Columns};
use super::spec::Spec;
use super::Campaign;
use crate::metric::MetricColumn;
use crate::report::histplot::{self, HistogramPlot, ScatterPlot};
use crate::report::html::{self, Figure, ReportData, RunInfo};
use crate::report::number::fmt_value;
use crate::report::output::fsops::release_freed_memory;
use crate::report::output::{fault, Staged};
use crate::report::summary::{ColumnStats, Headline, Summary};
use crate::scenario::schema;
use crate::stats::{self, Histogram, MetricSummary, Sensitivity};
use rayon::prelude::*;
use std::ops::Range;
use std::path::Path;

pub use rows::{Input, WORST_PLANTS};

/// Allocations of at least this many bytes are mapped on their own during the aggregation
/// ([`crate::report::output::fsops::map_large_allocations`]).
const LARGE_ALLOCATION: usize = 1 << 20;

/// At most this many points are drawn in a scatter plot (an even subsample beyond).
pub const SCATTER_POINTS: usize = 20_000;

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
    let dir = stage.path(COLUMNS_DIR);
    crate::report::output::fsops::map_large_allocations(LARGE_ALLOCATION);
    let mut streamed = rows::stream(stage, dir, inputs, &c.plan, &range)?;
    fault::point("after-plants-csv");
    release_freed_memory();
    let parquet_job = streamed.parquet.take();
    let cols = &streamed.columns;
    let n = range.len();
    let plan = &c.plan;
    std::thread::scope(|scope| -> Result<Headline, CampaignError> {
        // plants.parquet beside the statistics (a run's chunks; a shard's rows were written
        // with the stream).
        let mut parquet = parquet_job.map(|job| scope.spawn(move || job.run(plan)));
        let scratch = super::analysis::scratch(stage)?;
        // Both branches below at once when they fit in memory (not at a million plants:
        // one after the other there, each on every core).
        let beside = ranking::BYTES_PER_PLANT * ranking::columns_at_once(n)
            + super::analysis::correlation_bytes_per_plant(params.len());
        let beside = beside.saturating_mul(n) <= ranking::AGGREGATE_MEMORY;
        // The column statistics, then the exceedance curves beside the Spearman ranking
        // (at a million plants with the other figures, after the sorts).
        let statistics = || -> Result<_, CampaignError> {
            let (metrics, histograms, ranks, tails) = column_statistics(stage, cols, spec, n)?;
            release_freed_memory();
            if !beside {
                let sensitivity = ranking::rank_parameters(cols, &params, &ranks)?;
                return Ok((metrics, histograms, Err(tails), sensitivity));
            }
            let (exceedance, sensitivity) = rayon::join(
                || super::analysis::exceedance(&scratch, &tails, spec, n),
                || ranking::rank_parameters(cols, &params, &ranks),
            );
            Ok((metrics, histograms, Ok(exceedance?), sensitivity?))
        };
        // The PRCC, then what needs only it (the Sobol' indices and the scatter-plot
        // matrix). One metric at a time at a million plants (the parameters' ranks are
        // held meanwhile).
        let correlations =
            || super::analysis::correlations(cols, c, &range, ranking::columns_at_once(n));
        let draw_design = |corr: &super::analysis::Correlations| {
            super::analysis::design_part(stage, &scratch, cols, c, &range, corr)
        };
        let (stats, corr, design) = if beside {
            let (stats, corr) = rayon::join(statistics, || {
                let corr = correlations()?;
                let d = draw_design(&corr)?;
                Ok::<_, CampaignError>((corr, d))
            });
            let (corr, d) = corr?;
            (stats?, corr, Some(d))
        } else {
            let stats = statistics()?;
            // Done before the PRCC's memory is taken, and what it and the figures freed
            // returned first.
            join(&mut parquet)?;
            release_freed_memory();
            // One thread for the PRCC too: its parameters' ranks, built in parallel, would
            // hold several columns more at once.
            let corr = match rayon::ThreadPoolBuilder::new().num_threads(1).build() {
                Ok(pool) => pool.install(correlations),
                Err(_) => correlations(),
            }?;
            (stats, corr, None)
        };
        let (metrics, histograms, exceedance, sensitivity) = stats;
        release_freed_memory();
        // The figures left, in parallel (the matrix and the exceedance curves too, when
        // not drawn yet).
        let (scatters, analysis) = rayon::join(
            || scatter_figures(stage, cols, &params, &sensitivity, spec, n),
            || {
                let d = match design {
                    Some(d) => d,
                    None => draw_design(&corr)?,
                };
                let exceedance = match exceedance {
                    Ok(e) => e,
                    Err(tails) => super::analysis::exceedance(&scratch, &tails, spec, n)?,
                };
                super::analysis::finish(stage, c, &range, corr, d, exceedance, &sensitivity)
            },
        );
        let (scatters, analysis) = (scatters?, analysis?);
        release_freed_memory();
        join(&mut parquet)?;
        write_summary(
            stage,
            c,
            &range,
            &streamed,
            metrics,
            histograms,
            scatters,
            analysis,
            sensitivity,
            info,
        )
    })
}

/// Waits for the `plants.parquet` thread (once).
fn join(
    h: &mut Option<std::thread::ScopedJoinHandle<'_, Result<(), CampaignError>>>,
) -> Result<(), CampaignError> {
    match h.take() {
        Some(h) => h.join().expect("the Parquet writer does not panic"),
        None => Ok(()),
    }
}

/// `summary.json` and `report.html` from the statistics and the analyses; the headline.
#[allow(clippy::too_many_arguments)]
fn write_summary(
    stage: &Staged,
    c: &Campaign,
    range: &Range<usize>,
    streamed: &rows::Streamed,
    metrics: Vec<ColumnStats>,
    histograms: Vec<Figure>,
    scatters: Vec<Figure>,
    analysis: super::analysis::Analysis,
    sensitivity: Vec<Sensitivity>,
    info: RunInfo,
) -> Result<Headline, CampaignError> {
    let spec = c.plan.spec();
    let params = c.plan.columns();
    let n = range.len();
    let summary = Summary {
        scenario_sha256: c.hash.clone(),
        first_plant: range.start,
        end_plant: range.end,
        headline: streamed.headline(spec, n),
        metrics,
        worst: streamed.worst.entries(&params),
        worst_ranked_by: rows::ranked_by(spec),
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
        notes: report_notes(c.plan.plants(), range)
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

/// Scratch directories of the staged output, removed at the end.
const COLUMNS_DIR: &str = ".columns";
const SCATTER_DIR: &str = ".scatter";

/// Reads the headline numbers of a finished output.
pub fn read_summary(dir: &Path) -> Result<Headline, CampaignError> {
    let p = dir.join("summary.json");
    let bytes = std::fs::read(&p).map_err(io(&p))?;
    let s: Summary = serde_json::from_slice(&bytes).map_err(file_err(&p))?;
    Ok(s.headline)
}

// ---------------------------------------------------------------------------------------
// 2. Statistics and figures

/// Statistics, `histograms/<column>.csv` and `.png`, the rank file and the exceedance
/// curve of every metric column, each column sorted once and loaded alone; as many columns
/// at a time as [`ranking::AGGREGATE_MEMORY`] allows.
#[allow(clippy::type_complexity)]
fn column_statistics(
    stage: &Staged,
    cols: &Columns,
    spec: &Spec,
    n: usize,
) -> Result<
    (
        Vec<ColumnStats>,
        Vec<Figure>,
        Vec<MetricRanks>,
        Vec<ColumnTail>,
    ),
    CampaignError,
> {
    let at_once = ranking::columns_at_once(n);
    let all: Vec<MetricColumn> = MetricColumn::all().collect();
    let mut out = Vec::with_capacity(all.len());
    for group in all.chunks(at_once) {
        let done: Vec<_> = group
            .par_iter()
            .map(|&col| one_column(stage, cols, spec, n, col))
            .collect::<Result<_, _>>()?;
        out.extend(done);
        release_freed_memory();
    }
    let mut stats = Vec::with_capacity(out.len());
    let mut figures = Vec::with_capacity(out.len());
    let mut ranks = Vec::with_capacity(out.len());
    let mut tails = Vec::with_capacity(out.len());
    for (s, f, r, t) in out {
        stats.push(s);
        figures.push(f);
        ranks.push(r);
        tails.push(t);
    }
    Ok((stats, figures, ranks, tails))
}

/// One metric column: statistics, histogram, ranks and exceedance curve from one sort.
fn one_column(
    stage: &Staged,
    cols: &Columns,
    spec: &Spec,
    n: usize,
    col: MetricColumn,
) -> Result<(ColumnStats, Figure, MetricRanks, ColumnTail), CampaignError> {
    // At most 28 bytes per plant at once: the column and its sort keys, then the keys, the
    // sorted values and their positions.
    let mut finite = cols.metric(col)?;
    let mask = Mask::finite(&finite);
    finite.retain(|x| x.is_finite());
    let (mean, std) = stats::summary::mean_std(&finite);
    let keyed = ranking::sort_keys(&finite, ranking::columns_at_once(n) == 1);
    drop(finite);
    let (order, sorted) = ranking::split_sorted(keyed);
    let s = stats::summary::with_order_statistics(mean, std, &sorted);
    let file = cols.dir().join(format!("rank-m{}.f64", col.index()));
    let mean = ranking::write_ranks(&file, &order, &sorted)?;
    drop(order);
    let limit = spec.limit_of(col);
    let tail = ColumnTail::from_sorted(col, &sorted, limit);
    let figure = histogram_figure(stage, col, &sorted, &s, limit, n)?;
    let ranks = MetricRanks {
        column: col,
        mask,
        count: sorted.len(),
        mean: mean.unwrap_or(f64::NAN),
        file: mean.map(|_| file),
    };
    Ok((ColumnStats::new(col, limit, s), figure, ranks, tail))
}

/// The histogram of a column from its sorted finite values.
fn histogram_figure(
    stage: &Staged,
    col: MetricColumn,
    sorted: &[f64],
    s: &MetricSummary,
    limit: Option<f64>,
    n: usize,
) -> Result<Figure, CampaignError> {
    let h = Histogram::from_sorted(sorted);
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

/// A scatter plot of each metric column against its most influential parameter, the
/// figures drawn in parallel (each reads only its subsample of two columns).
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
    let tops: Vec<(&Sensitivity, MetricColumn, usize)> = stats::most_influential(sensitivity)
        .into_iter()
        .filter_map(|top| {
            Some((
                top,
                MetricColumn::parse(&top.metric)?,
                params.iter().position(|q| *q == top.parameter)?,
            ))
        })
        .collect();
    tops.par_iter()
        .map(|&(top, col, p)| {
            let xs = cols.param_strided(p, stride)?;
            let ms = cols.metric_strided(col, stride)?;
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
            // Only embedded (never a file of the output): re-encoded small, which keeps the
            // report of 10⁵ plants and more under 5 MB (20 000 points compress poorly fast).
            crate::report::pngopt::recompress(&png).map_err(io(&png))?;
            Figure::from_png_file(&title, &caption, &png).map_err(io(&png))
        })
        .collect()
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
