//! The metrics of one run (closed-loop.md §7) as the tool names them: the one definition of
//! each metric's name, unit and description, of the per-joint metric columns (`e_max_1` …
//! `i_max_3`) of `plants.csv` and `summary.json`, and of their order. Everything that names a
//! metric or counts columns — `[spec]`, `plants.csv`, the summary, the report, `validate`,
//! `replay` — goes through [`Metric`] and [`MetricColumn`].
//!
//! The values themselves are accumulated by [`crate::sim::metrics`] into [`RunMetrics`], whose
//! field names are also the keys of `metrics.json`.

use crate::sim::metrics::RunMetrics;
use std::fmt;

/// Joints of the arm: every metric has one value per joint, numbered 1 to `JOINTS`.
pub const JOINTS: usize = 3;

/// A metric of one run (one value per joint).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Metric {
    /// max |e_i| over [0, T] (rad).
    EMax,
    /// max |e_i| over [t_settle, T] (rad).
    EUlt,
    /// RMS of e_i over [t_settle, T] (rad).
    ERms,
    /// max |u_i| (V).
    UMax,
    /// max |i_i| (A).
    IMax,
}

impl Metric {
    /// Every metric, in column and report order.
    pub const ALL: [Metric; 5] = [
        Metric::EMax,
        Metric::EUlt,
        Metric::ERms,
        Metric::UMax,
        Metric::IMax,
    ];

    /// The name used in `[spec]`, `metrics.json`, `plants.csv` and the report.
    pub fn name(self) -> &'static str {
        match self {
            Metric::EMax => "e_max",
            Metric::EUlt => "e_ult",
            Metric::ERms => "e_rms",
            Metric::UMax => "u_max",
            Metric::IMax => "i_max",
        }
    }

    /// The unit of its values.
    pub fn unit(self) -> &'static str {
        match self {
            Metric::EMax | Metric::EUlt | Metric::ERms => "rad",
            Metric::UMax => "V",
            Metric::IMax => "A",
        }
    }

    /// What it measures, in words, without its name.
    pub fn description(self) -> &'static str {
        match self {
            Metric::EMax => "peak tracking error",
            Metric::EUlt => "ultimate tracking error",
            Metric::ERms => "RMS tracking error",
            Metric::UMax => "peak control voltage",
            Metric::IMax => "peak current",
        }
    }

    /// The quantity for an axis title: description and name (`peak current i_max`).
    pub fn quantity(self) -> String {
        format!("{} {}", self.description(), self.name())
    }

    /// Its per-joint values in `m`.
    pub fn values(self, m: &RunMetrics) -> [f64; JOINTS] {
        match self {
            Metric::EMax => m.e_max,
            Metric::EUlt => m.e_ult,
            Metric::ERms => m.e_rms,
            Metric::UMax => m.u_max,
            Metric::IMax => m.i_max,
        }
    }

    /// The metric named `name`.
    pub fn parse(name: &str) -> Option<Metric> {
        Metric::ALL.into_iter().find(|m| m.name() == name)
    }

    /// Its columns, joint 1 first.
    pub fn columns(self) -> impl Iterator<Item = MetricColumn> {
        (1..=JOINTS).map(move |joint| MetricColumn {
            metric: self,
            joint,
        })
    }

    /// Splits a key written `metric_suffix` (the column convention, e.g. `e_ult_2`) into the
    /// metric and the suffix; `None` when the part before the last `_` is not a metric.
    pub fn split_suffixed(key: &str) -> Option<(Metric, &str)> {
        let (base, suffix) = key.rsplit_once('_')?;
        Metric::parse(base).map(|m| (m, suffix))
    }
}

impl fmt::Display for Metric {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// One metric of one joint: a metric column of `plants.csv` (`e_ult_2`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct MetricColumn {
    /// The metric.
    pub metric: Metric,
    /// The joint, 1 to [`JOINTS`].
    pub joint: usize,
}

/// Every metric column value of one run, in column order.
pub type ColumnValues = [f64; MetricColumn::COUNT];

impl MetricColumn {
    /// Number of metric columns.
    pub const COUNT: usize = Metric::ALL.len() * JOINTS;

    /// Every column in order: metric by metric ([`Metric::ALL`]), joint 1 first.
    pub fn all() -> impl Iterator<Item = MetricColumn> {
        Metric::ALL.into_iter().flat_map(Metric::columns)
    }

    /// Its position in [`MetricColumn::all`] (and in [`column_values`]).
    pub fn index(self) -> usize {
        let m = Metric::ALL
            .iter()
            .position(|m| *m == self.metric)
            .expect("every metric is in Metric::ALL");
        m * JOINTS + (self.joint - 1)
    }

    /// The column name, `e_ult_2` (as [`fmt::Display`] writes it).
    pub fn name(self) -> String {
        self.to_string()
    }

    /// The column named `name`.
    pub fn parse(name: &str) -> Option<MetricColumn> {
        MetricColumn::all().find(|c| c.name() == name)
    }

    /// The unit of its values.
    pub fn unit(self) -> &'static str {
        self.metric.unit()
    }

    /// A title for its figure: `e_ult, joint 2`.
    pub fn title(self) -> String {
        format!("{}, joint {}", self.metric.name(), self.joint)
    }

    /// Its value in `m`.
    pub fn value(self, m: &RunMetrics) -> f64 {
        self.metric.values(m)[self.joint - 1]
    }
}

impl fmt::Display for MetricColumn {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}_{}", self.metric.name(), self.joint)
    }
}

impl serde::Serialize for MetricColumn {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> serde::Deserialize<'de> for MetricColumn {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let name = String::deserialize(d)?;
        MetricColumn::parse(&name)
            .ok_or_else(|| serde::de::Error::custom(format!("unknown metric column `{name}`")))
    }
}

/// The metric column names in order (`e_max_1`, …, `i_max_3`).
pub fn column_names() -> Vec<String> {
    MetricColumn::all().map(MetricColumn::name).collect()
}

/// Every metric column value of `m`, in column order.
pub fn column_values(m: &RunMetrics) -> ColumnValues {
    let mut v = [0.0; MetricColumn::COUNT];
    for c in MetricColumn::all() {
        v[c.index()] = c.value(m);
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn columns_are_named_indexed_and_parsed_consistently() {
        let all: Vec<MetricColumn> = MetricColumn::all().collect();
        assert_eq!(all.len(), MetricColumn::COUNT);
        for (i, c) in all.iter().enumerate() {
            assert_eq!(c.index(), i);
            assert_eq!(MetricColumn::parse(&c.name()), Some(*c));
            assert_eq!(c.to_string(), c.name());
            let json = serde_json::to_string(c).unwrap();
            assert_eq!(serde_json::from_str::<MetricColumn>(&json).unwrap(), *c);
        }
        assert_eq!(all[0].name(), "e_max_1");
        assert_eq!(all[MetricColumn::COUNT - 1].name(), "i_max_3");
        assert_eq!(MetricColumn::parse("e_ult_4"), None);
        assert_eq!(Metric::split_suffixed("e_ult_2"), Some((Metric::EUlt, "2")));
        assert_eq!(Metric::split_suffixed("e_ultra_2"), None);
        assert_eq!(Metric::IMax.quantity(), "peak current i_max");
    }
}
