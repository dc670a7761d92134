//! The search box: the unit cube [0, 1]^d of the `[uncertainty]` draws (one coordinate per
//! column of `plants.csv`; a `shared = true` entry is one coordinate) mapped to values by each
//! distribution's inverse CDF, so that coordinate x of a column is the value at probability
//! p(x) = p_lo + x·(p_hi − p_lo):
//!
//! - a bounded side (uniform, loguniform, a finite truncnormal bound) has p = 0 or 1: the
//!   box reaches the support's end exactly;
//! - an unbounded side (normal, lognormal, an infinite truncnormal bound) has p = Q or 1 − Q
//!   (the tail, default [`DEFAULT_TAIL`]): the box ends at that quantile.
//!
//! Values carry the units of their keys (kg, H, Ω, …).

use crate::campaign::{CampaignPlan, Distribution};
use crate::stats::normal::norm_quantile;

/// The default tail probability Q cut from each unbounded side.
pub const DEFAULT_TAIL: f64 = 1e-3;

/// One coordinate of the box.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    /// Its column name (`actual.mass_2`).
    pub column: String,
    /// The declared distribution.
    pub dist: Distribution,
    /// Probability at x = 0.
    pub p_lo: f64,
    /// Probability at x = 1.
    pub p_hi: f64,
    /// The tail cut above, 1 − p_hi (kept exactly).
    pub q_hi: f64,
}

impl Axis {
    /// The value at coordinate x ∈ [0, 1].
    pub fn value(&self, x: f64) -> f64 {
        let x = x.clamp(0.0, 1.0);
        let p = self.p_lo + x * (self.p_hi - self.p_lo);
        match &self.dist {
            Distribution::Uniform { low, high } => (low + x * (high - low)).clamp(*low, *high),
            Distribution::LogUniform { low, high } => {
                let (a, b) = (low.ln(), high.ln());
                (a + x * (b - a)).exp().clamp(*low, *high)
            }
            Distribution::Normal { mean, sd } => mean + sd * norm_quantile(p),
            Distribution::LogNormal { mu, sigma } => (mu + sigma * norm_quantile(p)).exp(),
            Distribution::TruncNormal(t) => t.quantile(p),
        }
    }

    /// The cut tail probability of the lower and upper side (0 for a bounded side).
    pub fn tails(&self) -> (f64, f64) {
        (self.p_lo, self.q_hi)
    }
}

/// The whole box.
#[derive(Clone, Debug, PartialEq)]
pub struct SearchBox {
    axes: Vec<Axis>,
    tail: f64,
}

impl SearchBox {
    /// The box of a campaign's `[uncertainty]`, cutting tail `tail` ∈ (0, 0.5) from each
    /// unbounded side.
    pub fn new(plan: &CampaignPlan, tail: f64) -> SearchBox {
        let columns = plan.columns();
        let dists = plan.params().iter().flat_map(|p| p.dists.iter().cloned());
        let axes = columns
            .into_iter()
            .zip(dists)
            .map(|(column, dist)| {
                let (lo_open, hi_open) = match &dist {
                    Distribution::Uniform { .. } | Distribution::LogUniform { .. } => {
                        (false, false)
                    }
                    Distribution::Normal { .. } | Distribution::LogNormal { .. } => (true, true),
                    Distribution::TruncNormal(t) => (t.low.is_infinite(), t.high.is_infinite()),
                };
                Axis {
                    column,
                    dist,
                    p_lo: if lo_open { tail } else { 0.0 },
                    p_hi: if hi_open { 1.0 - tail } else { 1.0 },
                    q_hi: if hi_open { tail } else { 0.0 },
                }
            })
            .collect();
        SearchBox { axes, tail }
    }

    /// Its coordinates, in column order.
    pub fn axes(&self) -> &[Axis] {
        &self.axes
    }

    /// Number of coordinates d.
    pub fn dims(&self) -> usize {
        self.axes.len()
    }

    /// The tail Q cut from unbounded sides.
    pub fn tail(&self) -> f64 {
        self.tail
    }

    /// The values (one per column, in the keys' units) at unit point `x`.
    pub fn values(&self, x: &[f64]) -> Vec<f64> {
        assert_eq!(x.len(), self.axes.len(), "one coordinate per axis");
        self.axes.iter().zip(x).map(|(a, &x)| a.value(x)).collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounded_sides_reach_the_support_and_open_sides_stop_at_the_tail() {
        let text = r#"
            "actual.mass" = { dist = "uniform", rel = 0.5 }
            "actual.km" = { dist = "normal", mean = 100.0, sd = 5.0, shared = true }
            "actual.r" = { dist = "lognormal", mu = 0.5, sigma = 0.2, shared = true }
            "actual.h" = { dist = "truncnormal", mean = 10.0, sd = 1.0, low = 9.0, shared = true }
            "actual.ke" = { dist = "loguniform", low = 9.0, high = 11.0, shared = true }
        "#;
        let mut scn = crate::scenario::load_str(crate::scenario::PAPER_TOML, "paper", &[]).unwrap();
        scn.uncertainty = Some(text.parse().unwrap());
        scn.sampling = Some("plants = 1".parse().unwrap());
        let plan = CampaignPlan::from_scenario(&scn).unwrap();
        let b = SearchBox::new(&plan, 1e-3);
        assert_eq!(b.dims(), 3 + 4, "three mass draws and four shared draws");
        let lo = b.values(&[0.0; 7]);
        let hi = b.values(&[1.0; 7]);
        let z = norm_quantile(1e-3);
        let expect_lo = [
            0.75,
            0.7,
            1.05,
            100.0 + 5.0 * z,
            (0.5 + 0.2 * z).exp(),
            9.0,
            9.0,
        ];
        let expect_hi = [
            2.25,
            2.1,
            3.15,
            100.0 - 5.0 * z,
            (0.5 - 0.2 * z).exp(),
            0.0,
            11.0,
        ];
        for i in 0..7 {
            assert!(
                (lo[i] - expect_lo[i]).abs() < 1e-9,
                "{}: low {} vs {}",
                b.axes()[i].column,
                lo[i],
                expect_lo[i]
            );
            if i != 5 {
                assert!(
                    (hi[i] - expect_hi[i]).abs() < 1e-9,
                    "{}: high {} vs {}",
                    b.axes()[i].column,
                    hi[i],
                    expect_hi[i]
                );
            }
        }
        // The truncnormal's open upper side stops at its own 1 − Q quantile.
        let Distribution::TruncNormal(t) = &b.axes()[5].dist else {
            panic!("truncnormal expected")
        };
        assert_eq!(hi[5], t.quantile(1.0 - 1e-3));
        assert_eq!(b.axes()[5].tails(), (0.0, 1e-3));
    }
}
