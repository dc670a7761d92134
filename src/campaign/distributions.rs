//! The distributions of `[uncertainty]` entries (campaign.md, Distributions), each a map
//! from a unit coordinate u ∈ (0, 1) to a value by its inverse CDF, so that stratified and
//! quasi-random points keep their structure in parameter space.
//!
//! Values carry the unit of the key they randomise (kg for `actual.mass`, H for `actual.l`,
//! …); `lognormal`'s `mu` and `sigma` are the mean and standard deviation of ln(value).
//!
//! The standard normal functions are [`crate::stats::normal`]'s (Φ⁻¹ is Wichura's AS 241,
//! the one inverse normal CDF of the tool). The truncated normal is the inverse CDF
//! restricted to [Φ(α), Φ(β)], computed in log space on the lower side of the standard
//! normal (an interval in the upper tail is reflected first), with one Newton step on ln Φ
//! in the far tail, so that truncation points dozens of standard deviations out stay exact
//! instead of collapsing to 0/0.

use crate::stats::normal::mills;
pub use crate::stats::normal::{
    log_norm_cdf, norm_cdf, norm_pdf, norm_quantile, norm_quantile_log,
};
use std::fmt;

/// One resolved distribution (the `rel` form of `uniform` is resolved against its base
/// value before it gets here, so every draw of every joint has its own instance).
#[derive(Clone, Debug, PartialEq)]
pub enum Distribution {
    /// U(low, high).
    Uniform {
        /// Lower bound.
        low: f64,
        /// Upper bound.
        high: f64,
    },
    /// N(mean, sd²).
    Normal {
        /// Mean.
        mean: f64,
        /// Standard deviation (> 0).
        sd: f64,
    },
    /// N(mean, sd²) restricted to [low, high] (either bound may be infinite).
    TruncNormal(TruncNormal),
    /// exp(N(mu, sigma²)).
    LogNormal {
        /// Mean of ln(value).
        mu: f64,
        /// Standard deviation of ln(value) (> 0).
        sigma: f64,
    },
    /// exp(U(ln low, ln high)), 0 < low < high.
    LogUniform {
        /// Lower bound (> 0).
        low: f64,
        /// Upper bound.
        high: f64,
    },
}

impl Distribution {
    /// The value at unit coordinate `u` ∈ (0, 1) (the inverse CDF).
    pub fn quantile(&self, u: f64) -> f64 {
        debug_assert!(u > 0.0 && u < 1.0, "unit coordinate {u} outside (0, 1)");
        match self {
            Distribution::Uniform { low, high } => low + u * (high - low),
            Distribution::Normal { mean, sd } => mean + sd * norm_quantile(u),
            Distribution::TruncNormal(t) => t.quantile(u),
            Distribution::LogNormal { mu, sigma } => (mu + sigma * norm_quantile(u)).exp(),
            Distribution::LogUniform { low, high } => {
                let (a, b) = (low.ln(), high.ln());
                (a + u * (b - a)).exp().clamp(*low, *high)
            }
        }
    }

    /// The mean, in closed form (used by tests and reports).
    pub fn mean(&self) -> f64 {
        match self {
            Distribution::Uniform { low, high } => 0.5 * (low + high),
            Distribution::Normal { mean, .. } => *mean,
            Distribution::TruncNormal(t) => t.moments().0,
            Distribution::LogNormal { mu, sigma } => (mu + 0.5 * sigma * sigma).exp(),
            Distribution::LogUniform { low, high } => (high - low) / (high.ln() - low.ln()),
        }
    }

    /// The variance, in closed form.
    pub fn variance(&self) -> f64 {
        match self {
            Distribution::Uniform { low, high } => (high - low).powi(2) / 12.0,
            Distribution::Normal { sd, .. } => sd * sd,
            Distribution::TruncNormal(t) => t.moments().1,
            Distribution::LogNormal { mu, sigma } => {
                let s2 = sigma * sigma;
                s2.exp_m1() * (2.0 * mu + s2).exp()
            }
            Distribution::LogUniform { low, high } => {
                let l = high.ln() - low.ln();
                let m = (high - low) / l;
                (high * high - low * low) / (2.0 * l) - m * m
            }
        }
    }

    /// The name used in scenario files.
    pub fn name(&self) -> &'static str {
        match self {
            Distribution::Uniform { .. } => "uniform",
            Distribution::Normal { .. } => "normal",
            Distribution::TruncNormal(_) => "truncnormal",
            Distribution::LogNormal { .. } => "lognormal",
            Distribution::LogUniform { .. } => "loguniform",
        }
    }
}

impl fmt::Display for Distribution {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Distribution::Uniform { low, high } => write!(f, "uniform({low}, {high})"),
            Distribution::Normal { mean, sd } => write!(f, "normal(mean {mean}, sd {sd})"),
            Distribution::TruncNormal(t) => write!(
                f,
                "truncnormal(mean {}, sd {}, [{}, {}])",
                t.mean, t.sd, t.low, t.high
            ),
            Distribution::LogNormal { mu, sigma } => {
                write!(f, "lognormal(mu {mu}, sigma {sigma})")
            }
            Distribution::LogUniform { low, high } => write!(f, "loguniform({low}, {high})"),
        }
    }
}

/// A normal distribution truncated to [low, high], with the constants of its inverse CDF.
#[derive(Clone, Debug, PartialEq)]
pub struct TruncNormal {
    /// Mean of the untruncated normal.
    pub mean: f64,
    /// Standard deviation of the untruncated normal (> 0).
    pub sd: f64,
    /// Lower truncation point (may be −∞).
    pub low: f64,
    /// Upper truncation point (may be +∞).
    pub high: f64,
    /// Sampling works on −Z (the interval lies in the upper half).
    reflect: bool,
    /// Standardised bounds after reflection, a < b, a < 0.
    a: f64,
    b: f64,
    /// ln Φ(a), ln Φ(b).
    log_pa: f64,
    log_pb: f64,
}

impl TruncNormal {
    /// Builds the distribution; `Err` with a reason when the interval is empty or carries
    /// no probability in double precision.
    pub fn new(mean: f64, sd: f64, low: f64, high: f64) -> Result<Self, String> {
        if sd.is_nan() || sd <= 0.0 || sd.is_infinite() {
            return Err(format!("sd must be positive (got {sd})"));
        }
        if low.is_nan() || high.is_nan() || low >= high {
            return Err(format!(
                "low must be below high (low = {low}, high = {high})"
            ));
        }
        let alpha = (low - mean) / sd;
        let beta = (high - mean) / sd;
        let reflect = alpha > -beta;
        let (a, b) = if reflect {
            (-beta, -alpha)
        } else {
            (alpha, beta)
        };
        let log_pa = log_norm_cdf(a);
        let log_pb = log_norm_cdf(b);
        // The mass Φ(b) − Φ(a) relative to Φ(b).
        let frac = -(log_pa - log_pb).exp_m1();
        if frac.is_nan() || frac <= 0.0 || !log_pb.is_finite() {
            return Err(format!(
                "the interval [{low}, {high}] carries no probability of N({mean}, {sd}²) in double precision"
            ));
        }
        Ok(Self {
            mean,
            sd,
            low,
            high,
            reflect,
            a,
            b,
            log_pa,
            log_pb,
        })
    }

    /// Inverse CDF at `u` ∈ (0, 1).
    pub fn quantile(&self, u: f64) -> f64 {
        // p = Φ(a) + w (Φ(b) − Φ(a)) with w = u, or w = 1 − u when reflected (so that the
        // value still increases with u): ln p = ln Φ(b) + ln(1 − (1 − w)(1 − Φ(a)/Φ(b))).
        let ratio = (self.log_pa - self.log_pb).exp();
        let lp = if self.reflect {
            self.log_pb + (-u * (1.0 - ratio)).ln_1p()
        } else {
            self.log_pb + (u + (1.0 - u) * ratio).ln()
        };
        let mut z = norm_quantile_log(lp);
        if z < -5.0 {
            // One Newton step on ln Φ(z) = lp (d/dz ln Φ = φ/Φ = 1/R(−z)).
            z -= (log_norm_cdf(z) - lp) * mills(-z);
        }
        // Rounding may leave z an ulp outside its own support.
        let z = z.clamp(self.a, self.b);
        let z = if self.reflect { -z } else { z };
        (self.mean + self.sd * z).clamp(self.low, self.high)
    }

    /// Mean and variance in closed form.
    pub fn moments(&self) -> (f64, f64) {
        let alpha = (self.low - self.mean) / self.sd;
        let beta = (self.high - self.mean) / self.sd;
        let (pa, pb) = (norm_pdf(alpha), norm_pdf(beta));
        let z = if self.reflect {
            norm_cdf(-alpha) - norm_cdf(-beta)
        } else {
            norm_cdf(beta) - norm_cdf(alpha)
        };
        let ta = if alpha.is_finite() { alpha * pa } else { 0.0 };
        let tb = if beta.is_finite() { beta * pb } else { 0.0 };
        let d = (pa - pb) / z;
        let mean = self.mean + self.sd * d;
        let var = self.sd * self.sd * (1.0 + (ta - tb) / z - d * d);
        (mean, var)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn far_tail_truncation_stays_inside_and_ordered() {
        // [40 sd, 41 sd] above the mean: Φ(40) = 1 in double precision.
        let t = TruncNormal::new(0.0, 1.0, 40.0, 41.0).unwrap();
        let mut last = 0.0;
        for i in 1..1000 {
            let u = i as f64 / 1000.0;
            let x = t.quantile(u);
            assert!((40.0..=41.0).contains(&x), "u = {u}: {x} outside [40, 41]");
            assert!(x >= last, "quantile not monotone at u = {u}: {x} < {last}");
            last = x;
        }
        // The median of the exponential-like tail: about 40 + ln 2 / 40.
        let med = t.quantile(0.5);
        assert!(
            (med - (40.0 + std::f64::consts::LN_2 / 40.0)).abs() < 1e-3,
            "median {med}"
        );
        // Ln-space CDF at the median recovers u = 1/2.
        let above = (log_norm_cdf(-med) - log_norm_cdf(-40.0)).exp();
        assert!((above - 0.5).abs() < 1e-3, "mass above the median {above}");
        // The same interval below the mean mirrors it.
        let m = TruncNormal::new(0.0, 1.0, -41.0, -40.0).unwrap();
        for u in [1e-9, 0.3, 0.5, 0.9] {
            let (x, y) = (t.quantile(u), m.quantile(1.0 - u));
            assert!((x + y).abs() < 1e-9, "u = {u}: {x} vs −{y}");
        }
    }

    #[test]
    fn truncnormal_rejects_empty_intervals() {
        assert!(TruncNormal::new(0.0, 1.0, 1.0, 1.0).is_err());
        assert!(TruncNormal::new(0.0, 0.0, 0.0, 1.0).is_err());
    }
}
