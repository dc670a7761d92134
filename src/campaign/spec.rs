//! `[spec]`: pass/fail thresholds on the metrics of one plant (campaign.md).
//!
//! `e_ult = 0.05` bounds the metric on every joint, `e_ult_2 = 0.03` on joint 2 only
//! (joints numbered 1 to 3); both may be given, and both then apply. Units are the
//! metrics' own: `e_max`, `e_ult`, `e_rms` in rad, `u_max` in V, `i_max` in A. A plant
//! passes when it did not diverge and every bounded value is ≤ its threshold (a NaN
//! value fails).

use crate::metric::{ColumnValues, Metric, MetricColumn, JOINTS};
use crate::scenario::load::as_number;
use crate::scenario::ScenarioError;
use crate::sim::metrics::RunMetrics;
use std::fmt;

/// One threshold: `metric` (on `joint`, 1-based, or on every joint) ≤ `limit`.
#[derive(Clone, Debug, PartialEq)]
pub struct Threshold {
    /// The bounded metric.
    pub metric: Metric,
    /// Joint 1..=[`JOINTS`], or `None` for every joint.
    pub joint: Option<usize>,
    /// Upper bound, in the metric's unit.
    pub limit: f64,
}

impl Threshold {
    /// The `[spec]` key: `e_ult` or `e_ult_2`.
    pub fn key(&self) -> String {
        match self.joint {
            None => self.metric.name().to_string(),
            Some(j) => format!("{}_{j}", self.metric.name()),
        }
    }

    /// It bounds metric column `c`.
    pub fn applies_to(&self, c: MetricColumn) -> bool {
        c.metric == self.metric && self.joint.is_none_or(|j| j == c.joint)
    }

    /// The metric columns it bounds, joint 1 first.
    pub fn columns(&self) -> impl Iterator<Item = MetricColumn> + '_ {
        self.metric.columns().filter(|c| self.applies_to(*c))
    }

    /// Whether `m` satisfies it (NaN fails).
    pub fn holds(&self, m: &RunMetrics) -> bool {
        self.columns().all(|c| c.value(m) <= self.limit)
    }
}

impl fmt::Display for Threshold {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ≤ {} {}", self.key(), self.limit, self.metric.unit())
    }
}

/// The thresholds of `[spec]`, in the order written.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Spec {
    thresholds: Vec<Threshold>,
}

impl Spec {
    /// Validates `[spec]` (absent = no thresholds: every plant that does not diverge passes).
    pub fn parse(table: Option<&toml::Table>) -> Result<Spec, ScenarioError> {
        let mut thresholds = Vec::new();
        for (k, v) in table.into_iter().flatten() {
            let key = format!("spec.{k}");
            let (metric, joint) = match Metric::split_suffixed(k) {
                Some((metric, j)) if !j.is_empty() => match j.parse::<usize>() {
                    Ok(j) if (1..=JOINTS).contains(&j) => (Some(metric), Some(j)),
                    _ => {
                        return Err(ScenarioError::new(
                            key,
                            format!("unknown joint `{j}` (joints are 1, 2 and 3)"),
                        ))
                    }
                },
                _ => (Metric::parse(k), None),
            };
            let metric = metric.ok_or_else(|| {
                ScenarioError::new(
                    &key,
                    format!(
                        "unknown metric (expected one of {}, optionally with a joint suffix such as {})",
                        Metric::ALL.map(Metric::name).join(", "),
                        MetricColumn {
                            metric: Metric::EUlt,
                            joint: 2
                        }
                    ),
                )
            })?;
            let limit = as_number(&key, v)?;
            if !(limit.is_finite() && limit > 0.0) {
                return Err(ScenarioError::new(
                    key,
                    format!(
                        "a threshold must be a positive number of {} (got {limit})",
                        metric.unit()
                    ),
                ));
            }
            thresholds.push(Threshold {
                metric,
                joint,
                limit,
            });
        }
        Ok(Spec { thresholds })
    }

    /// No thresholds given.
    pub fn is_empty(&self) -> bool {
        self.thresholds.is_empty()
    }

    /// The thresholds, in the order written (for the report).
    pub fn thresholds(&self) -> &[Threshold] {
        &self.thresholds
    }

    /// The thresholds `m` violates (empty for a plant within spec; a diverged plant fails
    /// whatever this says).
    pub fn violations<'a>(&'a self, m: &RunMetrics) -> Vec<&'a Threshold> {
        self.thresholds.iter().filter(|t| !t.holds(m)).collect()
    }

    /// The bound on metric column `c`: the smallest threshold that applies to it, if any.
    pub fn limit_of(&self, c: MetricColumn) -> Option<f64> {
        self.thresholds
            .iter()
            .filter(|t| t.applies_to(c))
            .map(|t| t.limit)
            .reduce(f64::min)
    }

    /// The plant did not diverge and every threshold holds.
    pub fn passes(&self, m: &RunMetrics) -> bool {
        !m.diverged && self.thresholds.iter().all(|t| t.holds(m))
    }

    /// [`passes`](Self::passes) for metric column values (a plants.csv row; NaN fails).
    pub fn passes_columns(&self, values: &ColumnValues, diverged: bool) -> bool {
        !diverged
            && self
                .thresholds
                .iter()
                .all(|t| t.columns().all(|c| values[c.index()] <= t.limit))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metrics(e_ult: [f64; 3]) -> RunMetrics {
        RunMetrics {
            e_max: [0.5; 3],
            e_ult,
            e_rms: [0.01; 3],
            u_max: [100.0; 3],
            i_max: [10.0; 3],
            g_hat_end: [0.0; 3],
            diverged: false,
            t_diverged: None,
            steps: 1,
        }
    }

    fn spec(text: &str) -> Result<Spec, ScenarioError> {
        let t: toml::Table = text.parse().unwrap();
        Spec::parse(Some(&t))
    }

    #[test]
    fn all_joint_and_single_joint_thresholds() {
        let s = spec("e_ult = 0.05\ne_ult_2 = 0.03\nu_max = 200.0").unwrap();
        assert_eq!(s.thresholds().len(), 3);
        assert_eq!(s.thresholds()[1].key(), "e_ult_2");
        assert!(s.passes(&metrics([0.04, 0.02, 0.05])));
        assert!(
            !s.passes(&metrics([0.04, 0.031, 0.01])),
            "joint 2 over 0.03"
        );
        assert!(
            !s.passes(&metrics([0.051, 0.02, 0.01])),
            "joint 1 over 0.05"
        );
        assert!(!s.passes(&metrics([f64::NAN, 0.02, 0.01])), "NaN fails");
        let mut d = metrics([0.0; 3]);
        d.diverged = true;
        assert!(!s.passes(&d), "a diverged plant fails");
        assert_eq!(s.violations(&metrics([0.04, 0.031, 0.01])).len(), 1);
        assert_eq!(s.thresholds()[2].to_string(), "u_max ≤ 200 V");
        let col = |name: &str| MetricColumn::parse(name).unwrap();
        assert_eq!(s.limit_of(col("e_ult_2")), Some(0.03), "the smaller bound");
        assert_eq!(s.limit_of(col("e_ult_1")), Some(0.05));
        assert_eq!(s.limit_of(col("e_max_1")), None);
    }

    #[test]
    fn bad_specs_name_the_key() {
        for (text, key) in [
            ("e_foo = 1.0", "spec.e_foo"),
            ("e_ult_4 = 1.0", "spec.e_ult_4"),
            ("e_ult_0 = 1.0", "spec.e_ult_0"),
            ("e_ult = 0.0", "spec.e_ult"),
            ("e_ult = -1.0", "spec.e_ult"),
            ("e_ult = \"small\"", "spec.e_ult"),
        ] {
            let e = spec(text).expect_err(text);
            assert_eq!(e.key, key, "{text}: {e}");
        }
        assert!(Spec::parse(None).unwrap().is_empty());
    }
}
