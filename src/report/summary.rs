//! `summary.json`: what a campaign (or one shard) found — the headline numbers, the
//! statistics of every metric column, the worst plants and the sensitivities. The same types
//! fill the report page ([`super::html`]), and `run --resume` reads the headline back.
//!
//! Field order is the file's: `summary.json` is compared byte for byte between an unsharded
//! run and a merge of shards.

use crate::metric::MetricColumn;
use crate::stats::{wilson_interval, MetricSummary, PartialRank, Sensitivity};
use serde::{Deserialize, Serialize};

/// `summary.json`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// SHA-256 of the resolved scenario.
    pub scenario_sha256: String,
    /// First plant covered.
    pub first_plant: usize,
    /// One past the last plant covered.
    pub end_plant: usize,
    /// Headline numbers.
    #[serde(flatten)]
    pub headline: Headline,
    /// Per metric column: statistics over the plants that did not diverge.
    pub metrics: Vec<ColumnStats>,
    /// The worst plants, worst first.
    pub worst: Vec<WorstPlant>,
    /// How `worst` is ranked.
    pub worst_ranked_by: String,
    /// Spearman rank correlation of every sampled parameter with every metric column,
    /// grouped by metric column and ranked by |ρ| ([`crate::stats::rank_parameters`]).
    pub sensitivity: Vec<Sensitivity>,
    /// Plants the PRCC are computed over (the first ones of a larger output).
    #[serde(default)]
    pub prcc_plants: usize,
    /// Partial rank correlation of every sampled parameter with every metric column, grouped
    /// and ranked like `sensitivity` ([`crate::stats::prcc()`]).
    #[serde(default)]
    pub prcc: Vec<PartialRank>,
}

/// The headline numbers of a campaign.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Headline {
    /// Plants covered.
    pub plants: usize,
    /// Plants that diverged.
    pub diverged: usize,
    /// Pass rate against the spec, if there is one.
    pub spec: Option<PassRate>,
}

/// The pass rate against `[spec]`, with its Wilson score interval.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PassRate {
    /// The thresholds.
    pub thresholds: Vec<SpecThreshold>,
    /// Plants that passed (a diverged plant fails).
    pub passes: usize,
    /// Plants evaluated.
    pub evaluated: usize,
    /// passes / evaluated (NaN when nothing was evaluated).
    pub pass_rate: f64,
    /// Wilson score interval of the pass rate at [`PassRate::CONFIDENCE`].
    pub interval95: [f64; 2],
}

impl PassRate {
    /// Confidence level of [`PassRate::interval95`].
    pub const CONFIDENCE: f64 = 0.95;

    /// `passes` of `evaluated` against `thresholds`, with the interval.
    pub fn new(thresholds: Vec<SpecThreshold>, passes: usize, evaluated: usize) -> PassRate {
        let (lo, hi) = wilson_interval(passes as u64, evaluated as u64, Self::CONFIDENCE);
        PassRate {
            thresholds,
            passes,
            evaluated,
            pass_rate: passes as f64 / evaluated as f64,
            interval95: [lo, hi],
        }
    }
}

/// One `[spec]` threshold: `key ≤ limit unit`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SpecThreshold {
    /// `e_ult` (every joint) or `e_ult_2` (one joint).
    pub key: String,
    /// Upper bound.
    pub limit: f64,
    /// Unit of the metric.
    pub unit: String,
}

/// Statistics of one metric column.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ColumnStats {
    /// The column (written as its name, `e_ult_1`).
    pub name: MetricColumn,
    /// Its unit.
    pub unit: String,
    /// The spec's bound on the column, if any (shown in the report; not written to
    /// `summary.json`, whose `spec` has the thresholds).
    #[serde(skip)]
    pub limit: Option<f64>,
    /// The statistics ([`crate::stats::summarize`] of the column).
    #[serde(flatten)]
    pub stats: MetricSummary,
}

impl ColumnStats {
    /// Statistics `stats` of column `name` bounded by `limit`.
    pub fn new(name: MetricColumn, limit: Option<f64>, stats: MetricSummary) -> ColumnStats {
        ColumnStats {
            name,
            unit: name.unit().to_string(),
            limit,
            stats,
        }
    }
}

/// One of the worst plants.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct WorstPlant {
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
    /// Metric columns, in column order (null where not finite, e.g. when diverged).
    pub metrics: Vec<(MetricColumn, Option<f64>)>,
}
