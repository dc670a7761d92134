//! Summary statistics of one metric column, and the Wilson score interval of a pass rate.
//!
//! Definitions (fixed, because `summary.json` is compared byte for byte across merges):
//!
//! - Only finite values enter; NaN and ±∞ (e.g. metrics of diverged plants) are skipped and
//!   `count` is the number of finite values.
//! - `mean` is a compensated (Neumaier) sum divided by `count`.
//! - `std` is the sample standard deviation (divisor `count − 1`) by the corrected two-pass
//!   algorithm: Σ(x − m)² − (Σ(x − m))²/n. It is `None` when `count < 2`.
//! - Quantiles use linear interpolation between order statistics, Hyndman–Fan type 7, which is
//!   numpy's default (`method="linear"`): with the sorted values x₀ ≤ … ≤ x_{n−1} and
//!   h = (n − 1)·p, Q(p) = x_⌊h⌋ + (h − ⌊h⌋)·(x_⌊h⌋+1 − x_⌊h⌋).
//! - Every statistic is `None` when `count == 0`, so the JSON carries `null`, never NaN.
//!
//! Sorting is done once with [`f64::total_cmp`] ([`summarize_sorted`] takes the sorted values
//! from the caller, who sorts each column once); all reductions are sequential.

use super::normal::norm_quantile;
use serde::{Deserialize, Serialize};

/// z for a two-sided 95 % interval: Φ⁻¹(0.975).
pub const Z_95: f64 = 1.959963984540054;

/// Summary of one metric column (units are those of the metric).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MetricSummary {
    /// Number of finite values summarised.
    pub count: usize,
    /// Arithmetic mean.
    pub mean: Option<f64>,
    /// Sample standard deviation (n − 1); `None` for fewer than two values.
    pub std: Option<f64>,
    /// Smallest value.
    pub min: Option<f64>,
    /// Median (type-7 quantile 0.5).
    pub p50: Option<f64>,
    /// Type-7 quantile 0.90.
    pub p90: Option<f64>,
    /// Type-7 quantile 0.95.
    pub p95: Option<f64>,
    /// Type-7 quantile 0.99.
    pub p99: Option<f64>,
    /// Largest value.
    pub max: Option<f64>,
}

/// Summarises the finite values of `values` (see the module docs for the definitions).
pub fn summarize(values: &[f64]) -> MetricSummary {
    let xs: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    let mut sorted = xs.clone();
    sorted.sort_unstable_by(f64::total_cmp);
    summarize_sorted(&xs, &sorted)
}

/// [`summarize`] of the finite values `xs` (in their original order, for the mean and the
/// standard deviation) given them `sorted` ascending (for the order statistics): the same
/// numbers without sorting again.
pub fn summarize_sorted(xs: &[f64], sorted: &[f64]) -> MetricSummary {
    debug_assert_eq!(xs.len(), sorted.len());
    let (mean, std) = mean_std(xs);
    with_order_statistics(mean, std, sorted)
}

/// The mean and the standard deviation of [`summarize`], of the finite values `xs` in their
/// original order (`None` for too few values).
pub fn mean_std(xs: &[f64]) -> (Option<f64>, Option<f64>) {
    let n = xs.len();
    if n == 0 {
        return (None, None);
    }
    // Mean and variance in the original order (deterministic given the input order).
    let mean = neumaier_sum(xs.iter().copied()) / n as f64;
    let std = if n >= 2 {
        let mut ss = 0.0;
        let mut s = 0.0;
        for &x in xs {
            let d = x - mean;
            ss += d * d;
            s += d;
        }
        let var = ((ss - s * s / n as f64) / (n - 1) as f64).max(0.0);
        Some(var.sqrt())
    } else {
        None
    };
    (Some(mean), std)
}

/// The summary of [`summarize`] from [`mean_std`]'s result and the values sorted ascending.
pub fn with_order_statistics(mean: Option<f64>, std: Option<f64>, sorted: &[f64]) -> MetricSummary {
    let n = sorted.len();
    if n == 0 {
        return MetricSummary {
            count: 0,
            mean: None,
            std: None,
            min: None,
            p50: None,
            p90: None,
            p95: None,
            p99: None,
            max: None,
        };
    }
    MetricSummary {
        count: n,
        mean,
        std,
        min: Some(sorted[0]),
        p50: Some(quantile_sorted(sorted, 0.50)),
        p90: Some(quantile_sorted(sorted, 0.90)),
        p95: Some(quantile_sorted(sorted, 0.95)),
        p99: Some(quantile_sorted(sorted, 0.99)),
        max: Some(sorted[n - 1]),
    }
}

/// Type-7 (numpy default) quantile `p` ∈ [0, 1] of values already sorted ascending, all finite.
/// Returns NaN for an empty slice.
pub fn quantile_sorted(sorted: &[f64], p: f64) -> f64 {
    let n = sorted.len();
    if n == 0 {
        return f64::NAN;
    }
    let p = p.clamp(0.0, 1.0);
    let h = (n - 1) as f64 * p;
    let lo = h.floor() as usize;
    if lo + 1 >= n {
        return sorted[n - 1];
    }
    let frac = h - lo as f64;
    let (a, b) = (sorted[lo], sorted[lo + 1]);
    if frac == 0.0 {
        a
    } else {
        a + frac * (b - a)
    }
}

/// Compensated summation (Neumaier's variant of Kahan), sequential.
fn neumaier_sum(it: impl Iterator<Item = f64>) -> f64 {
    let mut sum = 0.0_f64;
    let mut c = 0.0_f64;
    for x in it {
        let t = sum + x;
        if sum.abs() >= x.abs() {
            c += (sum - t) + x;
        } else {
            c += (x - t) + sum;
        }
        sum = t;
    }
    sum + c
}

/// Wilson score interval `(lo, hi)` of a binomial proportion: `passes` successes out of `n`
/// trials, two-sided at `confidence` (e.g. 0.95). With p̂ = passes/n and z = Φ⁻¹((1+c)/2):
/// (p̂ + z²/2n ± z·√(p̂(1−p̂)/n + z²/4n²)) / (1 + z²/n). For `n == 0` it is `(0, 1)`.
///
/// z is exactly [`Z_95`] for `confidence == 0.95`, else [`norm_quantile`] (AS 241).
pub fn wilson_interval(passes: u64, n: u64, confidence: f64) -> (f64, f64) {
    assert!(passes <= n, "wilson_interval: passes {passes} > n {n}");
    assert!(
        confidence > 0.0 && confidence < 1.0,
        "wilson_interval: confidence {confidence} not in (0, 1)"
    );
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = if confidence == 0.95 {
        Z_95
    } else {
        norm_quantile(0.5 + confidence / 2.0)
    };
    let nf = n as f64;
    let p = passes as f64 / nf;
    let z2 = z * z;
    let denom = 1.0 + z2 / nf;
    let center = (p + z2 / (2.0 * nf)) / denom;
    let half = z * (p * (1.0 - p) / nf + z2 / (4.0 * nf * nf)).sqrt() / denom;
    let lo = if passes == 0 {
        0.0
    } else {
        (center - half).max(0.0)
    };
    let hi = if passes == n {
        1.0
    } else {
        (center + half).min(1.0)
    };
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    #[test]
    fn summary_hand_computed() {
        // Sorted: 1 2 3 4 10; mean 4; deviations -3 -2 -1 0 6 → ss = 9+4+1+0+36 = 50;
        // var = 50/4 = 12.5.
        let s = summarize(&[3.0, 1.0, 4.0, 10.0, 2.0]);
        assert_eq!(s.count, 5);
        assert_eq!(s.mean, Some(4.0));
        assert!(close(s.std.unwrap(), 12.5_f64.sqrt(), 1e-15));
        assert_eq!(s.min, Some(1.0));
        assert_eq!(s.max, Some(10.0));
        // h = 4p: p50 → h=2 → 3; p90 → h=3.6 → 4 + 0.6·6 = 7.6; p95 → h=3.8 → 8.8;
        // p99 → h=3.96 → 4 + 0.96·6 = 9.76  (numpy.percentile gives the same).
        assert_eq!(s.p50, Some(3.0));
        assert!(close(s.p90.unwrap(), 7.6, 1e-12));
        assert!(close(s.p95.unwrap(), 8.8, 1e-12));
        assert!(close(s.p99.unwrap(), 9.76, 1e-12));
    }

    #[test]
    fn quantiles_numpy_type7() {
        // numpy.quantile([1,2,3,4], [0.25, 0.5, 0.9]) = [1.75, 2.5, 3.7]
        let xs = [1.0, 2.0, 3.0, 4.0];
        assert!(close(quantile_sorted(&xs, 0.25), 1.75, 1e-15));
        assert!(close(quantile_sorted(&xs, 0.5), 2.5, 1e-15));
        assert!(close(quantile_sorted(&xs, 0.9), 3.7, 1e-12));
        assert_eq!(quantile_sorted(&xs, 0.0), 1.0);
        assert_eq!(quantile_sorted(&xs, 1.0), 4.0);
        // Even-length median with ties: [0, 0, 1, 5, 5, 9] → h = 2.5 → 1 + 0.5·4 = 3.
        assert_eq!(quantile_sorted(&[0.0, 0.0, 1.0, 5.0, 5.0, 9.0], 0.5), 3.0);
    }

    #[test]
    fn non_finite_skipped_and_empty_is_null() {
        let s = summarize(&[f64::NAN, 2.0, f64::INFINITY, 4.0, f64::NEG_INFINITY]);
        assert_eq!(s.count, 2);
        assert_eq!(s.mean, Some(3.0));
        assert!(close(s.std.unwrap(), 2.0_f64.sqrt(), 1e-15));
        assert_eq!(s.p50, Some(3.0));

        let e = summarize(&[f64::NAN]);
        assert_eq!(e.count, 0);
        assert!(e.mean.is_none() && e.p99.is_none() && e.max.is_none());
        let json = serde_json::to_string(&e).unwrap();
        assert!(json.contains("\"mean\":null"), "{json}");

        let one = summarize(&[7.5]);
        assert_eq!(one.count, 1);
        assert_eq!(one.std, None);
        assert_eq!(one.p95, Some(7.5));
    }

    #[test]
    fn numerically_careful_mean_and_std() {
        // Large offset, small spread: naive Σx² − n·m² would lose every digit.
        let xs: Vec<f64> = (0..1000).map(|i| 1.0e9 + (i % 10) as f64).collect();
        let s = summarize(&xs);
        assert!(close(s.mean.unwrap(), 1.0e9 + 4.5, 1e-6));
        // Population var of 0..9 repeated is 8.25; sample var = 8.25·1000/999.
        assert!(close(
            s.std.unwrap(),
            (8.25 * 1000.0 / 999.0_f64).sqrt(),
            1e-9
        ));
    }

    #[test]
    fn deterministic_bits() {
        let xs: Vec<f64> = (0..5000)
            .map(|i| ((i * 7919) % 1013) as f64 * 0.137)
            .collect();
        let a = serde_json::to_string(&summarize(&xs)).unwrap();
        let b = serde_json::to_string(&summarize(&xs)).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn wilson_known_values() {
        let (lo, hi) = wilson_interval(8, 10, 0.95);
        assert!(close(lo, 0.4902, 5e-5), "{lo}");
        assert!(close(hi, 0.9433, 5e-5), "{hi}");
        // 0/10 → (0, 0.2775); 10/10 → (0.7225, 1).
        let (lo, hi) = wilson_interval(0, 10, 0.95);
        assert_eq!(lo, 0.0);
        assert!(close(hi, 0.2775, 5e-5), "{hi}");
        let (lo, hi) = wilson_interval(10, 10, 0.95);
        assert!(close(lo, 0.7225, 5e-5), "{lo}");
        assert_eq!(hi, 1.0);
        // 50/100 → (0.4038, 0.5962).
        let (lo, hi) = wilson_interval(50, 100, 0.95);
        assert!(close(lo, 0.4038, 5e-5) && close(hi, 0.5962, 5e-5));
        assert_eq!(wilson_interval(0, 0, 0.95), (0.0, 1.0));
        // 99 %: z = 2.5758; 8/10 → (0.4008, 0.9599).
        let (lo, hi) = wilson_interval(8, 10, 0.99);
        assert!(
            close(lo, 0.4008, 5e-5) && close(hi, 0.9599, 5e-5),
            "{lo} {hi}"
        );
    }

    #[test]
    fn normal_quantile_matches_constant() {
        assert!(close(norm_quantile(0.975), Z_95, 1e-8));
        assert!(close(norm_quantile(0.995), 2.5758293035489, 1e-8));
        assert!(close(norm_quantile(0.5), 0.0, 1e-15));
    }
}
