//! Variance-based sensitivity: first-order and total Sobol' indices from the outputs of a
//! Saltelli design, with bootstrap intervals.
//!
//! Given the outputs f(A)_j, f(B)_j and f(AB_i)_j of base rows j = 1..N (AB_i is A with
//! column i taken from B), and with every output first centred by c, the mean of f(A) and
//! f(B) together (which leaves the estimators unbiased and keeps a large mean — a current of
//! 170 ± 4 A — out of their variance):
//!
//! - V = (1/2N) Σ_j [(f(A)_j − c)² + (f(B)_j − c)²], the population variance of f(A) ∪ f(B);
//! - first order (Saltelli et al. 2010, Table 2 (b)):
//!   S_i = (1/N) Σ_j (f(B)_j − c)·(f(AB_i)_j − f(A)_j) / V;
//! - total order (Jansen 1999; Saltelli et al. 2010, Table 2 (f)):
//!   ST_i = (1/2N) Σ_j (f(A)_j − f(AB_i)_j)² / V.
//!
//! Indices are dimensionless fractions of V; S_i may come out slightly negative (estimator
//! noise around a zero index) and is reported as computed, never clipped.
//!
//! Intervals: `replicates` bootstrap resamples of the N base rows (each row j keeps its A, B
//! and AB_i outputs together), drawn with replacement by a counter-based hash of (seed,
//! replicate, draw) — deterministic and independent of the thread count. Every estimate,
//! c and V included, is recomputed per replicate; the interval is the type-7 percentile
//! interval (2.5 %, 97.5 % at 95 % confidence) of the replicates whose V > 0. With a
//! quasi-random (Sobol) base the bootstrap, which assumes independent rows, overstates the
//! spread: the intervals are conservative.
//!
//! An output with a non-finite value (a diverged plant's metric) or with V = 0 (constant)
//! has no indices ([`Undefined`]).

use super::summary::quantile_sorted;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The outputs of one quantity on a Saltelli design: N values per block.
#[derive(Clone, Copy, Debug)]
pub struct DesignOutputs<'a> {
    /// f(A), N values.
    pub a: &'a [f64],
    /// f(B), N values.
    pub b: &'a [f64],
    /// f(AB_i), d slices of N values.
    pub ab: &'a [Vec<f64>],
}

/// How the intervals are computed.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bootstrap {
    /// Resamples of the base rows.
    pub replicates: usize,
    /// Seed of the resampling.
    pub seed: u64,
    /// Two-sided confidence of the percentile intervals (e.g. 0.95).
    pub confidence: f64,
}

/// Replicates per interval unless asked otherwise.
pub const DEFAULT_REPLICATES: usize = 1000;

/// The indices of one parameter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Indices {
    /// First-order index S_i.
    pub s1: f64,
    /// Its bootstrap interval.
    pub s1_interval: [f64; 2],
    /// Total-order index ST_i.
    pub st: f64,
    /// Its bootstrap interval.
    pub st_interval: [f64; 2],
}

/// The indices of one output over every parameter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SobolIndices {
    /// Base rows N.
    pub base: usize,
    /// Mean of f(A) ∪ f(B).
    pub mean: f64,
    /// V, the population variance of f(A) ∪ f(B) (the output's unit squared).
    pub variance: f64,
    /// Per parameter, in design order.
    pub indices: Vec<Indices>,
    /// Σ S_i.
    pub sum_s1: f64,
    /// Its bootstrap interval.
    pub sum_s1_interval: [f64; 2],
    /// Replicates with V > 0 that the intervals come from.
    pub replicates_used: usize,
}

/// Why an output has no indices.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Undefined {
    /// Some outputs are not finite.
    #[error("{0} of its values are not finite")]
    NonFinite(usize),
    /// The output does not vary over the design.
    #[error("it is the same for every plant (no variance to apportion)")]
    Constant,
    /// Fewer than two base rows.
    #[error("the design has fewer than two base rows")]
    TooFew,
}

/// Point estimates over the base rows `rows` (indices into the N rows, repeats allowed):
/// (c, V, S_i…, ST_i…), or `None` when V = 0.
fn estimate(y: &DesignOutputs<'_>, rows: &mut dyn Iterator<Item = usize>) -> Option<Estimate> {
    let d = y.ab.len();
    let rows: Vec<usize> = rows.collect();
    let n = rows.len() as f64;
    // Constant outputs have V = 0 exactly, though c may be rounded off the value.
    let first = y.a[rows[0]];
    if rows.iter().all(|&j| y.a[j] == first && y.b[j] == first) {
        return None;
    }
    let c = rows.iter().map(|&j| y.a[j] + y.b[j]).sum::<f64>() / (2.0 * n);
    let var = rows
        .iter()
        .map(|&j| (y.a[j] - c).powi(2) + (y.b[j] - c).powi(2))
        .sum::<f64>()
        / (2.0 * n);
    if var.is_nan() || var <= 0.0 {
        return None;
    }
    let mut s1 = vec![0.0; d];
    let mut st = vec![0.0; d];
    for i in 0..d {
        let abi = &y.ab[i];
        let (mut v1, mut vt) = (0.0, 0.0);
        for &j in &rows {
            v1 += (y.b[j] - c) * (abi[j] - y.a[j]);
            vt += (y.a[j] - abi[j]).powi(2);
        }
        s1[i] = v1 / n / var;
        st[i] = vt / (2.0 * n) / var;
    }
    Some(Estimate { c, var, s1, st })
}

struct Estimate {
    c: f64,
    var: f64,
    s1: Vec<f64>,
    st: Vec<f64>,
}

/// Base row of draw `t` of bootstrap replicate `r`.
fn draw(seed: u64, r: usize, t: usize, n: usize) -> usize {
    const TAG_BOOTSTRAP: u64 = 0x5a17_e111;
    (crate::stats::hash::hash4(seed, TAG_BOOTSTRAP, r as u64, t as u64) % n as u64) as usize
}

/// First-order and total indices of one output, with bootstrap intervals (module docs).
///
/// # Panics
/// If the blocks differ in length.
pub fn sobol_indices(y: &DesignOutputs<'_>, boot: &Bootstrap) -> Result<SobolIndices, Undefined> {
    let n = y.a.len();
    assert!(
        y.b.len() == n && y.ab.iter().all(|v| v.len() == n),
        "sobol_indices: blocks differ in length"
    );
    let bad =
        y.a.iter()
            .chain(y.b)
            .chain(y.ab.iter().flatten())
            .filter(|v| !v.is_finite())
            .count();
    if bad > 0 {
        return Err(Undefined::NonFinite(bad));
    }
    if n < 2 {
        return Err(Undefined::TooFew);
    }
    let point = estimate(y, &mut (0..n)).ok_or(Undefined::Constant)?;
    let reps: Vec<Estimate> = (0..boot.replicates)
        .into_par_iter()
        .filter_map(|r| estimate(y, &mut (0..n).map(|t| draw(boot.seed, r, t, n))))
        .collect();
    let alpha = (1.0 - boot.confidence) / 2.0;
    let interval = |f: &dyn Fn(&Estimate) -> f64| -> [f64; 2] {
        let mut v: Vec<f64> = reps.iter().map(f).collect();
        v.sort_unstable_by(f64::total_cmp);
        [quantile_sorted(&v, alpha), quantile_sorted(&v, 1.0 - alpha)]
    };
    let indices = (0..y.ab.len())
        .map(|i| Indices {
            s1: point.s1[i],
            s1_interval: interval(&|e| e.s1[i]),
            st: point.st[i],
            st_interval: interval(&|e| e.st[i]),
        })
        .collect();
    Ok(SobolIndices {
        base: n,
        mean: point.c,
        variance: point.var,
        indices,
        sum_s1: point.s1.iter().sum(),
        sum_s1_interval: interval(&|e| e.s1.iter().sum()),
        replicates_used: reps.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn boot() -> Bootstrap {
        Bootstrap {
            replicates: 200,
            seed: 1,
            confidence: 0.95,
        }
    }

    /// f = x0 + 2·x1 with x independent uniforms: S = ST = (1/5, 4/5), from a tiny design
    /// computed by hand with pseudo-random rows.
    #[test]
    fn additive_function_by_hand() {
        let n = 4000;
        let u = |j: usize, c: u64| crate::stats::hash::unit(7, j as u64, c);
        let f = |x0: f64, x1: f64| x0 + 2.0 * x1;
        let a: Vec<f64> = (0..n).map(|j| f(u(j, 0), u(j, 1))).collect();
        let b: Vec<f64> = (0..n).map(|j| f(u(j, 2), u(j, 3))).collect();
        let ab = vec![
            (0..n).map(|j| f(u(j, 2), u(j, 1))).collect::<Vec<_>>(),
            (0..n).map(|j| f(u(j, 0), u(j, 3))).collect::<Vec<_>>(),
        ];
        let y = DesignOutputs {
            a: &a,
            b: &b,
            ab: &ab,
        };
        let s = sobol_indices(&y, &boot()).unwrap();
        for (i, want) in [0.2, 0.8].into_iter().enumerate() {
            let x = &s.indices[i];
            assert!((x.s1 - want).abs() < 0.05, "S_{i} = {} vs {want}", x.s1);
            assert!((x.st - want).abs() < 0.05, "ST_{i} = {} vs {want}", x.st);
            assert!(
                x.s1_interval[0] <= x.s1 && x.s1 <= x.s1_interval[1],
                "S_{i} {} outside its interval {:?}",
                x.s1,
                x.s1_interval
            );
        }
        assert_eq!(s.replicates_used, 200);
        // Deterministic: the same bits again.
        assert_eq!(sobol_indices(&y, &boot()).unwrap(), s);
    }

    #[test]
    fn undefined_outputs_say_why() {
        let c = vec![1.0; 8];
        let ab = vec![c.clone()];
        let y = DesignOutputs {
            a: &c,
            b: &c,
            ab: &ab,
        };
        assert_eq!(sobol_indices(&y, &boot()), Err(Undefined::Constant));
        // A constant that c cannot represent exactly: (y − c)² would be ~1e-23, not 0.
        let odd = vec![10747.567519523189; 336];
        let ab_odd = vec![odd.clone()];
        let y = DesignOutputs {
            a: &odd,
            b: &odd,
            ab: &ab_odd,
        };
        assert_eq!(sobol_indices(&y, &boot()), Err(Undefined::Constant));
        let mut a = c.clone();
        a[3] = f64::NAN;
        let y = DesignOutputs {
            a: &a,
            b: &c,
            ab: &ab,
        };
        assert_eq!(sobol_indices(&y, &boot()), Err(Undefined::NonFinite(1)));
        let one = vec![1.0];
        let ab1 = vec![one.clone()];
        let y = DesignOutputs {
            a: &one,
            b: &one,
            ab: &ab1,
        };
        assert_eq!(sobol_indices(&y, &boot()), Err(Undefined::TooFew));
    }
}
