//! What the worst-case search looks for (`--objective`).
//!
//! - `margin` (the default): the plant's **spec margin**, the minimum over the `[spec]`
//!   thresholds and the columns each bounds of (limit − value)/limit (dimensionless; 0.2
//!   means every bounded value is at least 20 % below its limit). Negative means the plant
//!   fails; a diverged plant (or a NaN value) has margin −∞, the worst possible. The search
//!   minimises it.
//! - a metric column (`e_ult_3`) or a metric (`e_ult`: its largest joint): the value, in the
//!   metric's unit; a diverged plant counts as +∞ (its error is unbounded). The search
//!   maximises it.
//!
//! Internally every objective is turned into a *badness* that the search maximises: −margin
//! or the metric value.

use crate::campaign::Spec;
use crate::metric::{Metric, MetricColumn};
use crate::sim::metrics::RunMetrics;
use std::fmt;

/// The search objective.
#[derive(Clone, Debug, PartialEq)]
pub enum Objective {
    /// The spec margin (minimised).
    Margin(Spec),
    /// One metric column (maximised).
    Column(MetricColumn),
    /// A metric's largest joint (maximised).
    Metric(Metric),
}

impl Objective {
    /// Parses `--objective` against the scenario's spec; `Err` names the problem.
    pub fn parse(s: &str, spec: &Spec) -> Result<Objective, String> {
        if s == "margin" {
            if spec.is_empty() {
                return Err(
                    "--objective margin: the scenario has no [spec] thresholds to measure a margin against (add a [spec] table, or search a metric such as --objective e_ult_3)"
                        .into(),
                );
            }
            return Ok(Objective::Margin(spec.clone()));
        }
        if let Some(c) = MetricColumn::parse(s) {
            return Ok(Objective::Column(c));
        }
        if let Some(m) = Metric::parse(s) {
            return Ok(Objective::Metric(m));
        }
        Err(format!(
            "--objective {s}: unknown objective (expected margin, a metric ({}) or a metric column such as e_ult_3)",
            Metric::ALL.map(Metric::name).join(", ")
        ))
    }

    /// The objective's value for one plant: the margin, or the metric in its unit.
    pub fn value(&self, m: &RunMetrics) -> f64 {
        match self {
            Objective::Margin(spec) => spec_margin(spec, m),
            Objective::Column(c) if !m.diverged => nan_worst(c.value(m)),
            Objective::Metric(metric) if !m.diverged => metric
                .values(m)
                .into_iter()
                .map(nan_worst)
                .fold(f64::NEG_INFINITY, f64::max),
            Objective::Column(_) | Objective::Metric(_) => f64::INFINITY,
        }
    }

    /// The value turned into "higher is worse".
    pub fn badness(&self, value: f64) -> f64 {
        match self {
            Objective::Margin(_) => -value,
            Objective::Column(_) | Objective::Metric(_) => value,
        }
    }

    /// The worst possible badness (a diverged plant): nothing can beat it.
    pub fn is_worst_possible(&self, value: f64) -> bool {
        self.badness(value) == f64::INFINITY
    }

    /// `"minimise"` or `"maximise"`.
    pub fn direction(&self) -> &'static str {
        match self {
            Objective::Margin(_) => "minimise",
            Objective::Column(_) | Objective::Metric(_) => "maximise",
        }
    }

    /// The unit of its values (empty for the dimensionless margin).
    pub fn unit(&self) -> &'static str {
        match self {
            Objective::Margin(_) => "",
            Objective::Column(c) => c.unit(),
            Objective::Metric(m) => m.unit(),
        }
    }
}

impl fmt::Display for Objective {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Objective::Margin(_) => f.write_str("margin"),
            Objective::Column(c) => write!(f, "{c}"),
            Objective::Metric(m) => write!(f, "{m}"),
        }
    }
}

fn nan_worst(v: f64) -> f64 {
    if v.is_nan() {
        f64::INFINITY
    } else {
        v
    }
}

/// The spec margin of `m`: min over thresholds and their columns of (limit − value)/limit;
/// −∞ for a diverged plant or a NaN value; +∞ for an empty spec.
pub fn spec_margin(spec: &Spec, m: &RunMetrics) -> f64 {
    if m.diverged {
        return f64::NEG_INFINITY;
    }
    let mut margin = f64::INFINITY;
    for t in spec.thresholds() {
        for c in t.columns() {
            let v = c.value(m);
            let r = if v.is_nan() {
                f64::NEG_INFINITY
            } else {
                (t.limit - v) / t.limit
            };
            margin = margin.min(r);
        }
    }
    margin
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

    #[test]
    fn margin_agrees_with_pass_and_fail() {
        let t: toml::Table = "e_ult = 0.05\ne_ult_2 = 0.03\ni_max = 20.0"
            .parse()
            .unwrap();
        let spec = Spec::parse(Some(&t)).unwrap();
        let o = Objective::parse("margin", &spec).unwrap();
        for (e, expect) in [
            ([0.04, 0.015, 0.01], 0.2), // e_ult_1: (0.05 − 0.04)/0.05
            ([0.01, 0.027, 0.01], 0.1), // e_ult_2 against its own 0.03
            ([0.01, 0.01, 0.06], -0.2), // e_ult_3 over
            ([0.01, 0.01, f64::NAN], f64::NEG_INFINITY),
        ] {
            let m = metrics(e);
            let v = o.value(&m);
            assert!(
                (v - expect).abs() < 1e-12 || v == expect,
                "{e:?}: margin {v}, expected {expect}"
            );
            assert_eq!(v >= 0.0, spec.passes(&m), "{e:?}: margin {v} vs pass");
        }
        let mut d = metrics([0.0; 3]);
        d.diverged = true;
        assert_eq!(o.value(&d), f64::NEG_INFINITY);
        assert!(o.is_worst_possible(o.value(&d)));
        let col = Objective::parse("e_ult_3", &spec).unwrap();
        assert_eq!(col.value(&metrics([0.1, 0.2, 0.3])), 0.3);
        assert_eq!(col.value(&d), f64::INFINITY, "diverged is the worst");
        let m = Objective::parse("e_ult", &Spec::default()).unwrap();
        assert_eq!(m.value(&metrics([0.1, 0.4, 0.3])), 0.4);
        let e = Objective::parse("margin", &Spec::default()).unwrap_err();
        assert!(e.contains("no [spec]"), "{e}");
        let e = Objective::parse("e_ultra", &spec).unwrap_err();
        assert!(e.contains("unknown objective"), "{e}");
    }
}
