//! Empirical exceedance curves: the probability that a metric exceeds a value, with the
//! Dvoretzky–Kiefer–Wolfowitz (DKW) confidence band, and at a spec limit with its Wilson
//! interval.
//!
//! Over the n finite values x₍₁₎ ≤ … ≤ x₍ₙ₎, the empirical exceedance (survival) function is
//! S(x) = #{i : xᵢ > x}/n = 1 − Fₙ(x). The DKW inequality with Massart's constant,
//! P(sup |Fₙ − F| > ε) ≤ 2·exp(−2nε²), gives the simultaneous band S(x) ± ε with
//! ε = √(ln(2/α)/(2n)) for confidence 1 − α (ε = 0.0424 for n = 1024 at 95 %), clipped to
//! [0, 1]. The band holds for the whole curve at once; below ε the lower bound is 0, which
//! is what the data can say about the tail.

use super::summary::wilson_interval;

/// ε of the DKW band for `n` values at `confidence` (e.g. 0.95): √(ln(2/α)/(2n)).
pub fn dkw_epsilon(n: usize, confidence: f64) -> f64 {
    let alpha = 1.0 - confidence;
    ((2.0 / alpha).ln() / (2.0 * n as f64)).sqrt()
}

/// One point of a curve: just below value `x` (an order statistic), the exceedance
/// probability is `p` = P(X ≥ x) (the step at x drops it to the next point's `p`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ExceedancePoint {
    /// The value (an order statistic).
    pub x: f64,
    /// #{xᵢ ≥ x}/n.
    pub p: f64,
}

/// The exceedance curve of the finite values of `values`, at most about `max_points`
/// points: every distinct order statistic when there are fewer, else the largest `tail`
/// = max_points/4 of them (the tail, where a spec limit usually is) and evenly spaced ones
/// below. Ties give one point (the largest p of the tie). Empty without finite values.
pub fn exceedance_curve(values: &[f64], max_points: usize) -> Vec<ExceedancePoint> {
    let mut xs: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
    xs.sort_unstable_by(f64::total_cmp);
    curve_from_sorted(&xs, max_points)
}

/// [`exceedance_curve`] of finite values already sorted ascending (the aggregation's one
/// sort per column).
pub fn curve_from_sorted(xs: &[f64], max_points: usize) -> Vec<ExceedancePoint> {
    let n = xs.len();
    let tail = (max_points / 4).max(1);
    let step = if n <= max_points {
        1
    } else {
        (n - tail).div_ceil(max_points - tail).max(1)
    };
    let mut out: Vec<ExceedancePoint> = Vec::new();
    for i in 0..n {
        let keep = i % step == 0 || i + tail >= n;
        if !keep || (i > 0 && xs[i] == xs[i - 1]) {
            continue;
        }
        out.push(ExceedancePoint {
            x: xs[i],
            p: (n - i) as f64 / n as f64,
        });
    }
    out
}

/// At a limit: how many of the finite values exceed it, of how many, and the 95 % Wilson
/// interval of that fraction.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Exceeding {
    /// Values > limit.
    pub over: usize,
    /// Finite values.
    pub n: usize,
    /// Wilson 95 % interval of over/n.
    pub interval: (f64, f64),
}

/// [`Exceeding`] for `limit` over finite values sorted ascending.
pub fn exceeding_sorted(xs: &[f64], limit: f64) -> Exceeding {
    let n = xs.len();
    let over = n - xs.partition_point(|&v| v <= limit);
    Exceeding {
        over,
        n,
        interval: wilson_interval(over as u64, n as u64, 0.95),
    }
}

/// [`Exceeding`] for `limit` over the finite values of `values`.
pub fn exceeding(values: &[f64], limit: f64) -> Exceeding {
    let finite = values.iter().filter(|v| v.is_finite());
    let n = finite.clone().count();
    let over = finite.filter(|&&v| v > limit).count();
    Exceeding {
        over,
        n,
        interval: wilson_interval(over as u64, n as u64, 0.95),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn curve_and_band_by_hand() {
        let c = exceedance_curve(&[3.0, 1.0, f64::NAN, 2.0, 2.0], 100);
        let want = [(1.0, 1.0), (2.0, 0.75), (3.0, 0.25)];
        assert_eq!(c.len(), want.len(), "{c:?}");
        for (p, (x, q)) in c.iter().zip(want) {
            assert_eq!((p.x, p.p), (x, q), "{c:?}");
        }
        // ln(40)/2048 = 0.0018012…; √ = 0.042441…
        assert!((dkw_epsilon(1024, 0.95) - 0.042_441).abs() < 1e-5);
        let e = exceeding(&[1.0, 2.0, 3.0, f64::NAN], 2.0);
        assert_eq!((e.over, e.n), (1, 3));
        assert_eq!(exceeding_sorted(&[1.0, 2.0, 2.0, 3.0], 2.0).over, 1);
        assert_eq!(exceeding_sorted(&[1.0, 2.0, 2.0, 3.0], 1.5).over, 3);
        assert_eq!(exceeding_sorted(&[], 1.5).over, 0);
        assert!(
            e.interval.0 < 1.0 / 3.0 && 1.0 / 3.0 < e.interval.1,
            "{e:?}"
        );
    }

    #[test]
    fn long_curves_are_thinned_but_keep_the_tail() {
        let v: Vec<f64> = (0..100_000).map(|i| i as f64).collect();
        let c = exceedance_curve(&v, 2000);
        assert!(c.len() <= 2100, "{} points", c.len());
        assert_eq!(c.first().map(|p| p.p), Some(1.0));
        assert_eq!(c.last().map(|p| (p.x, p.p)), Some((99_999.0, 1e-5)));
        assert!(c.windows(2).all(|w| w[0].x < w[1].x && w[0].p > w[1].p));
    }
}
