//! Statistics of a campaign: per-metric summaries and binomial intervals ([`summary`]),
//! automatically binned histograms ([`histogram`]), rank-correlation sensitivity of the
//! metrics to the sampled parameters ([`sensitivity`]) and the standard normal
//! distribution ([`normal`]).
//!
//! Everything here is sequential and order-deterministic: the same values in the same order
//! give the same bits, which the byte-identical `merge` check of sharded campaigns relies on.

pub mod histogram;
pub mod normal;
pub mod sensitivity;
pub mod summary;

pub use histogram::Histogram;
pub use sensitivity::{most_influential, rank_parameters, spearman, Sensitivity};
pub use summary::{quantile_sorted, summarize, summarize_sorted, wilson_interval, MetricSummary};
