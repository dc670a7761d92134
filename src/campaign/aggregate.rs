//! From chunk files (or shard `plants.csv` files) to the campaign's outputs: `plants.csv`,
//! `summary.json`, `histograms/` and `report.html`.
//!
//! The rows are streamed once: each line is checked (plant indices contiguous, no duplicate,
//! none missing), copied verbatim into `plants.csv` and split into one binary column file per
//! numeric column, while pass counts and the worst plants are tracked. Statistics are then
//! computed one column at a time from those files, so memory stays bounded by a few columns
//! whatever the number of plants. Because everything is computed from the text of
//! `plants.csv`, an unsharded run and a merge of shards produce the same bytes.

use super::engine::{io, CampaignError};
use super::spec::Spec;
use super::table::{self, Row};
use super::CampaignPlan;
use crate::metric::{Metric, MetricColumn};
use crate::report::histplot::{self, HistogramPlot, ScatterPlot};
use crate::report::html::{
    self, Figure, PassRate, ReportData, SpecLimit, SummaryRow, WorstPlant, WorstPlants,
};
use crate::report::output::Staged;
use crate::stats::{self, Histogram, MetricSummary, Sensitivity};
use serde::{Deserialize, Serialize};
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Number of worst plants kept in the summary and the report.
pub const WORST_PLANTS: usize = 10;
/// At most this many points are drawn in a scatter plot (an even subsample beyond).
pub const SCATTER_POINTS: usize = 20_000;

/// One source of rows.
pub struct Input {
    /// The file.
    pub path: PathBuf,
    /// Its first line is a `plants.csv` header (checked against the expected one).
    pub has_header: bool,
}

/// Identity of the run, for the report and manifest (not part of `summary.json`).
pub struct RunInfo {
    /// Scenario name.
    pub name: String,
    /// Scenario hash.
    pub scenario_hash: String,
    /// Sampling seed.
    pub seed: u64,
    /// Sampling method.
    pub method: String,
    /// Backend.
    pub backend: String,
    /// Device.
    pub device: String,
    /// Plants of the whole campaign.
    pub plants_total: usize,
    /// Wall time so far (s).
    pub wall_time_s: f64,
}

/// Headline numbers of a campaign (a subset of `summary.json`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Aggregated {
    /// Plants covered.
    pub plants: usize,
    /// Plants that diverged.
    pub diverged: usize,
    /// Pass rate against the spec, if there is one.
    pub spec: Option<SpecResult>,
}

/// Pass rate against `[spec]`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SpecResult {
    /// The thresholds, as `key ≤ limit unit`.
    pub thresholds: Vec<SpecThreshold>,
    /// Plants that passed (a diverged plant fails).
    pub passes: usize,
    /// Plants evaluated.
    pub evaluated: usize,
    /// passes / evaluated.
    pub pass_rate: f64,
    /// 95 % Wilson score interval of the pass rate.
    pub interval95: [f64; 2],
}

/// One threshold in `summary.json`.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SpecThreshold {
    /// `e_ult` or `e_ult_2`.
    pub key: String,
    /// Upper bound.
    pub limit: f64,
    /// Unit.
    pub unit: String,
}

/// `summary.json`.
#[derive(Serialize, Deserialize)]
pub struct SummaryFile {
    /// SHA-256 of the resolved scenario.
    pub scenario_sha256: String,
    /// First plant covered.
    pub first_plant: usize,
    /// One past the last plant covered.
    pub end_plant: usize,
    /// Headline numbers.
    #[serde(flatten)]
    pub headline: Aggregated,
    /// Per metric column: statistics over the plants that did not diverge.
    pub metrics: Vec<MetricEntry>,
    /// The worst plants, worst first.
    pub worst: Vec<WorstEntry>,
    /// How `worst` is ranked.
    pub worst_ranked_by: String,
    /// Spearman rank correlation of every sampled parameter with every metric, grouped by
    /// metric and ranked by |ρ|.
    pub sensitivity: Vec<Sensitivity>,
}

/// Statistics of one metric column.
#[derive(Serialize, Deserialize)]
pub struct MetricEntry {
    /// Column name (`e_ult_1`).
    pub name: String,
    /// Unit.
    pub unit: String,
    /// The statistics.
    #[serde(flatten)]
    pub stats: MetricSummary,
}

/// One of the worst plants.
#[derive(Serialize, Deserialize, Clone)]
pub struct WorstEntry {
    /// Plant index (for `replay --plant`).
    pub plant: usize,
    /// It diverged.
    pub diverged: bool,
    /// When (s).
    pub t_diverged: Option<f64>,
    /// The ranking score (see `worst_ranked_by`; null for a diverged plant).
    pub score: Option<f64>,
    /// Sampled parameters, in column order.
    pub parameters: Vec<(String, f64)>,
    /// Metrics, in column order (null when diverged).
    pub metrics: Vec<(String, Option<f64>)>,
}

/// The unit of a sampled parameter column, from its key path.
pub fn param_unit(column: &str) -> &'static str {
    let path = column
        .trim_end_matches(|c: char| c.is_ascii_digit())
        .trim_end_matches('_');
    let last = path.rsplit('.').next().unwrap_or("");
    let section = path.split('.').next().unwrap_or("");
    match (section, last) {
        (_, "mass") => "kg",
        (_, "length") => "m",
        (_, "inertia") | (_, "j") => "kg m²",
        (_, "gravity") => "m/s²",
        (_, "friction") | (_, "b") => "N m s/rad",
        (_, "km") => "N m/rad",
        (_, "h") => "N m/A",
        (_, "r") => "Ω",
        (_, "ke") => "V s/rad",
        (_, "l") | (_, "g_hat0") => "H",
        ("simulation", "disturbance_scale") => "",
        ("simulation", _) | (_, "t_on") | (_, "t_off") | (_, "tau") => "s",
        (_, "k") | (_, "lambda") => "1/s",
        (_, "omega") => "rad/s",
        (_, "phase") => "rad",
        ("reference", "amplitude") => "rad",
        ("disturbance", _) => "N m or V",
        _ => "",
    }
}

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
}

/// What ranks the worst plants without a spec.
const UNSPECIFIED_RANKING: Metric = Metric::EUlt;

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

/// Column files of the numeric columns.
struct Columns {
    dir: PathBuf,
    writers: Vec<BufWriter<std::fs::File>>,
}

impl Columns {
    fn new(dir: PathBuf, n: usize) -> Result<Self, CampaignError> {
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let writers = (0..n)
            .map(|i| {
                let p = dir.join(format!("{i}.f64"));
                std::fs::File::create(&p)
                    .map(BufWriter::new)
                    .map_err(io(&p))
            })
            .collect::<Result<_, _>>()?;
        Ok(Self { dir, writers })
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
}

/// Streams `inputs` into the staged `plants.csv` and writes every aggregate.
pub fn aggregate(
    stage: &Staged,
    inputs: &[Input],
    plan: &CampaignPlan,
    range: Range<usize>,
    info: &RunInfo,
) -> Result<Aggregated, CampaignError> {
    let spec = plan.spec();
    let params = plan.columns();
    let np = params.len();
    let header = table::header(&params);
    let plants_path = stage.path("plants.csv");
    let mut out = BufWriter::new(std::fs::File::create(&plants_path).map_err(io(&plants_path))?);
    writeln!(out, "{header}").map_err(io(&plants_path))?;
    let mut cols = Columns::new(stage.path(".columns"), np + MetricColumn::COUNT)?;
    let mut expected = range.start;
    let mut diverged = 0usize;
    let mut passes = 0usize;
    let mut worst = Worst { rows: Vec::new() };
    for input in inputs {
        let f = std::fs::File::open(&input.path).map_err(io(&input.path))?;
        let mut lines = BufReader::new(f).lines();
        if input.has_header {
            let h = lines
                .next()
                .transpose()
                .map_err(io(&input.path))?
                .unwrap_or_default();
            if h.trim_end() != header {
                return Err(CampaignError::Mismatch(format!(
                    "{}: its columns differ from this campaign's ({h} vs {header})",
                    input.path.display()
                )));
            }
        }
        for (ln, line) in lines.enumerate() {
            let line = line.map_err(io(&input.path))?;
            if line.is_empty() {
                continue;
            }
            let row = table::parse_row(&line, np).map_err(|e| {
                CampaignError::Mismatch(format!("{} line {}: {e}", input.path.display(), ln + 1))
            })?;
            if row.plant < expected {
                return Err(CampaignError::Mismatch(format!(
                    "plant {} appears twice (again in {})",
                    row.plant,
                    input.path.display()
                )));
            }
            if row.plant > expected {
                return Err(CampaignError::Mismatch(format!(
                    "plants {expected}..{} are missing (next found: {} in {})",
                    row.plant,
                    row.plant,
                    input.path.display()
                )));
            }
            if row.plant >= range.end {
                return Err(CampaignError::Mismatch(format!(
                    "plant {} is outside the campaign's plants {}..{}",
                    row.plant, range.start, range.end
                )));
            }
            expected += 1;
            out.write_all(line.as_bytes())
                .and_then(|_| out.write_all(b"\n"))
                .map_err(io(&plants_path))?;
            cols.push(
                row.params
                    .iter()
                    .copied()
                    .chain(row.metrics.iter().copied()),
            )?;
            diverged += row.diverged as usize;
            if row.pass == Some(true) {
                passes += 1;
            }
            worst.offer(&row, score(&row, spec));
        }
    }
    if expected != range.end {
        return Err(CampaignError::Mismatch(format!(
            "plants {expected}..{} are missing",
            range.end
        )));
    }
    out.flush().map_err(io(&plants_path))?;
    drop(out);
    cols.finish()?;
    let n = range.len();

    // Per-metric statistics and histograms.
    let mcols: Vec<String> = crate::metric::column_names();
    let mut entries = Vec::new();
    let mut summary_rows = Vec::new();
    let mut hist_figs = Vec::new();
    for col in MetricColumn::all() {
        let c = col.index();
        let name = &mcols[c];
        let v = cols.load(np + c)?;
        let s = stats::summarize(&v);
        let h = Histogram::auto(&v);
        let base = format!("histograms/{name}");
        let csv_path = stage.path(&format!("{base}.csv"));
        h.write_csv_file(&csv_path).map_err(io(&csv_path))?;
        let png = stage.path(&format!("{base}.png"));
        let title = col.title();
        let limit = spec.limit_of(col);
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
        .map_err(|e| CampaignError::Io(png.clone(), std::io::Error::other(e.to_string())))?;
        hist_figs.push(
            Figure::from_png_file(&title, &histogram_caption(&s, n, col.unit()), &png)
                .map_err(io(&png))?,
        );
        summary_rows.push(SummaryRow {
            metric: col.metric.name().to_string(),
            joint: Some(col.joint as u8),
            unit: col.unit().to_string(),
            limit,
            stats: s.clone(),
        });
        entries.push(MetricEntry {
            name: name.clone(),
            unit: col.unit().to_string(),
            stats: s,
        });
    }

    // Sensitivity: Spearman ρ of every parameter with every metric, one pair in memory at a time.
    let mut sensitivity = Vec::new();
    let mut scatter_figs = Vec::new();
    let scatter_dir = stage.path(".scatter");
    std::fs::create_dir_all(&scatter_dir).map_err(io(&scatter_dir))?;
    for (col, name) in MetricColumn::all().zip(&mcols) {
        let c = col.index();
        let m = cols.load(np + c)?;
        let mut group: Vec<Sensitivity> = Vec::new();
        for (p, pname) in params.iter().enumerate() {
            let x = cols.load(p)?;
            if let Some(rho) = stats::spearman(&x, &m) {
                group.push(Sensitivity {
                    metric: name.clone(),
                    parameter: pname.clone(),
                    rho,
                });
            }
        }
        group.sort_by(|a, b| b.rho.abs().total_cmp(&a.rho.abs()));
        if let Some(top) = group.first() {
            let p = params.iter().position(|q| *q == top.parameter).unwrap_or(0);
            let x = cols.load(p)?;
            let stride = n.div_ceil(SCATTER_POINTS).max(1);
            let xs: Vec<f64> = x.iter().step_by(stride).copied().collect();
            let ms: Vec<f64> = m.iter().step_by(stride).copied().collect();
            let png = scatter_dir.join(format!("{name}.png"));
            histplot::write_scatter_png(
                &xs,
                &ms,
                &ScatterPlot {
                    metric: name,
                    metric_unit: col.unit(),
                    parameter: &top.parameter,
                    parameter_unit: param_unit(&top.parameter),
                    rho: Some(top.rho),
                    threshold: spec.limit_of(col),
                },
                &png,
            )
            .map_err(|e| CampaignError::Io(png.clone(), std::io::Error::other(e.to_string())))?;
            let caption = if stride > 1 {
                format!("every {stride}th plant shown ({} of {n})", xs.len())
            } else {
                String::new()
            };
            scatter_figs.push(
                Figure::from_png_file(&format!("{name} vs {}", top.parameter), &caption, &png)
                    .map_err(io(&png))?,
            );
        }
        sensitivity.extend(group);
    }

    let spec_result = (!spec.is_empty()).then(|| {
        let (lo, hi) = stats::wilson_interval(passes as u64, n as u64, 0.95);
        SpecResult {
            thresholds: spec
                .thresholds()
                .iter()
                .map(|t| SpecThreshold {
                    key: t.key(),
                    limit: t.limit,
                    unit: t.metric.unit().into(),
                })
                .collect(),
            passes,
            evaluated: n,
            pass_rate: passes as f64 / n as f64,
            interval95: [lo, hi],
        }
    });
    let headline = Aggregated {
        plants: n,
        diverged,
        spec: spec_result.clone(),
    };
    let worst_entries: Vec<WorstEntry> = worst
        .rows
        .iter()
        .map(|(r, s)| WorstEntry {
            plant: r.plant,
            diverged: r.diverged,
            t_diverged: r.t_diverged,
            score: (!r.diverged && s.is_finite()).then_some(*s),
            parameters: params
                .iter()
                .cloned()
                .zip(r.params.iter().copied())
                .collect(),
            metrics: mcols
                .iter()
                .cloned()
                .zip(r.metrics.iter().map(|v| v.is_finite().then_some(*v)))
                .collect(),
        })
        .collect();
    let summary = SummaryFile {
        scenario_sha256: info.scenario_hash.clone(),
        first_plant: range.start,
        end_plant: range.end,
        headline: headline.clone(),
        metrics: entries,
        worst: worst_entries,
        worst_ranked_by: ranked_by(spec),
        sensitivity: sensitivity.clone(),
    };
    let sp = stage.path("summary.json");
    std::fs::write(
        &sp,
        serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n",
    )
    .map_err(io(&sp))?;

    let report = ReportData {
        scenario: info.name.clone(),
        scenario_hash: info.scenario_hash.clone(),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        plants: n as u64,
        backend: info.backend.clone(),
        device: info.device.clone(),
        seed: info.seed,
        method: info.method.clone(),
        wall_time_s: info.wall_time_s,
        spec: spec
            .thresholds()
            .iter()
            .map(|t| SpecLimit {
                metric: t.key(),
                limit: t.limit,
                unit: t.metric.unit().into(),
            })
            .collect(),
        pass: spec_result
            .as_ref()
            .map(|s| PassRate::wilson95(s.passes as u64, s.evaluated as u64)),
        diverged: diverged as u64,
        summary: summary_rows,
        histograms: hist_figs,
        scatters: scatter_figs,
        sensitivity,
        worst: WorstPlants {
            ranked_by: ranked_by(spec),
            parameter_names: params.clone(),
            metric_names: mcols.clone(),
            rows: worst
                .rows
                .iter()
                .map(|(r, _)| WorstPlant {
                    plant: r.plant as u64,
                    diverged: r.diverged,
                    parameters: r.params.clone(),
                    metrics: r.metrics.to_vec(),
                })
                .collect(),
        },
        notes: report_notes(info, &range),
    };
    let rp = stage.path("report.html");
    html::write_report(&report, &rp).map_err(io(&rp))?;
    for d in [stage.path(".columns"), scatter_dir] {
        std::fs::remove_dir_all(&d).map_err(io(&d))?;
    }
    Ok(headline)
}

fn report_notes(info: &RunInfo, range: &Range<usize>) -> Vec<String> {
    let mut notes = Vec::new();
    if range.len() != info.plants_total {
        notes.push(format!(
            "This output covers plants {}..{} of a campaign of {} (one shard); `edfj-mc merge` combines shards.",
            range.start, range.end, info.plants_total
        ));
    }
    notes.push("Error statistics exclude diverged plants; a diverged plant fails the spec.".into());
    notes
}

fn histogram_caption(s: &MetricSummary, n: usize, unit: &str) -> String {
    match (s.p50, s.p95, s.max) {
        (Some(p50), Some(p95), Some(max)) => format!(
            "{} of {n} plants; median {}, p95 {}, max {} {unit}",
            s.count,
            histplot::fmt_value(p50),
            histplot::fmt_value(p95),
            histplot::fmt_value(max)
        ),
        _ => format!("no finite values among {n} plants"),
    }
}

/// Reads the headline numbers of a finished output.
pub fn read_summary(dir: &Path) -> Result<Aggregated, CampaignError> {
    let p = dir.join("summary.json");
    let bytes = std::fs::read(&p).map_err(io(&p))?;
    let s: SummaryFile = serde_json::from_slice(&bytes)
        .map_err(|e| CampaignError::Io(p.clone(), std::io::Error::other(e.to_string())))?;
    Ok(s.headline)
}
