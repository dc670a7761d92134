//! Partial rank correlation coefficients (PRCC): how strongly a metric moves with one
//! parameter once the (monotone, linear-in-ranks) effect of every other parameter is taken
//! out. Given data: any campaign's plants, no special design.
//!
//! Every column is replaced by its average ranks ([`super::sensitivity::average_ranks`]),
//! over the rows where the metric is finite (a diverged plant's metrics are NaN). With R the
//! correlation matrix of the ranks of the q non-constant parameters and of the metric, and
//! P = R⁻¹, PRCC_j = −P_jy / √(P_jj·P_yy), the correlation of the residuals of rank(x_j) and
//! rank(y) after a least-squares fit on the ranks of the other parameters. It is
//! dimensionless, in [−1, 1]; its sign is the direction of the effect.
//!
//! Under independence, atanh(PRCC)·√(n − q − 2) is about standard normal (Fisher), so
//! |PRCC| below [`significance95`] is indistinguishable from 0 at 95 %.
//!
//! A metric gives no PRCC when it is constant, when n ≤ q + 2, or when R is singular (a
//! parameter that is an exact monotone function of others). A constant parameter gets none.

use super::sensitivity::average_ranks;
use super::summary::Z_95;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The PRCC of one metric with one parameter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PartialRank {
    /// Metric column, e.g. `e_ult_1`.
    pub metric: String,
    /// Parameter column, e.g. `actual.mass_2`.
    pub parameter: String,
    /// PRCC ∈ [−1, 1].
    pub prcc: f64,
}

/// |PRCC| below which a coefficient over `n` rows controlling `q − 1` other parameters is
/// not significant at 95 %: tanh(1.96 / √(n − q − 2)).
pub fn significance95(n: usize, q: usize) -> f64 {
    let dof = n as f64 - q as f64 - 2.0;
    if dof <= 0.0 {
        1.0
    } else {
        (Z_95 / dof.sqrt()).tanh()
    }
}

/// Standardised ranks (mean 0, Σz² = n) of a column, `None` when it is constant.
fn z_ranks(v: &[f64]) -> Option<Vec<f64>> {
    let r = average_ranks(v);
    let n = r.len() as f64;
    let m = r.iter().sum::<f64>() / n;
    let ss = r.iter().map(|x| (x - m).powi(2)).sum::<f64>();
    (ss > 0.0).then(|| {
        let s = (ss / n).sqrt();
        r.iter().map(|x| (x - m) / s).collect()
    })
}

/// Inverse of a symmetric positive definite matrix by Gauss–Jordan with partial pivoting;
/// `None` when a pivot is below 1e-10 (singular for correlation matrices).
fn invert(mut a: Vec<Vec<f64>>) -> Option<Vec<Vec<f64>>> {
    let n = a.len();
    let mut inv: Vec<Vec<f64>> = (0..n)
        .map(|i| (0..n).map(|j| f64::from(u8::from(i == j))).collect())
        .collect();
    for col in 0..n {
        let piv = (col..n).max_by(|&x, &y| a[x][col].abs().total_cmp(&a[y][col].abs()))?;
        if a[piv][col].abs() < 1e-10 {
            return None;
        }
        a.swap(col, piv);
        inv.swap(col, piv);
        let p = a[col][col];
        for j in 0..n {
            a[col][j] /= p;
            inv[col][j] /= p;
        }
        for row in 0..n {
            if row != col && a[row][col] != 0.0 {
                let f = a[row][col];
                for j in 0..n {
                    a[row][j] -= f * a[col][j];
                    inv[row][j] -= f * inv[col][j];
                }
            }
        }
    }
    Some(inv)
}

/// The parameters' standardised ranks over one row mask, and their correlation matrix.
struct MaskRanks {
    mask: Vec<bool>,
    /// Index into the parameters and z-ranks, for the non-constant ones.
    z: Vec<(usize, Vec<f64>)>,
    corr: Vec<Vec<f64>>,
}

impl MaskRanks {
    fn new(params: &[(&str, &[f64])], mask: Vec<bool>) -> MaskRanks {
        let z: Vec<(usize, Vec<f64>)> = params
            .par_iter()
            .enumerate()
            .filter_map(|(p, (_, x))| {
                let xm: Vec<f64> = x
                    .iter()
                    .zip(&mask)
                    .filter(|(_, &k)| k)
                    .map(|(v, _)| *v)
                    .collect();
                z_ranks(&xm).map(|z| (p, z))
            })
            .collect();
        let n = mask.iter().filter(|&&k| k).count() as f64;
        // Symmetric (x·y and y·x are the same sums bit for bit): the upper triangle, a row
        // of dot products per task, then mirrored.
        let cols: Vec<&[f64]> = z.iter().map(|(_, v)| v.as_slice()).collect();
        let upper: Vec<Vec<f64>> = (0..cols.len())
            .into_par_iter()
            .map(|i| dots(cols[i], &cols[i..]))
            .collect();
        let q = cols.len();
        let mut corr = vec![vec![0.0; q]; q];
        for (i, row) in upper.iter().enumerate() {
            for (k, d) in row.iter().enumerate() {
                corr[i][i + k] = d / n;
                corr[i + k][i] = d / n;
            }
        }
        MaskRanks { mask, z, corr }
    }
}

/// `a`·`b` for every `b` of `bs`, each summed in order exactly as
/// `a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>()` (a sequential sum from −0), several
/// sums advanced together.
fn dots(a: &[f64], bs: &[&[f64]]) -> Vec<f64> {
    const AT_ONCE: usize = 4;
    let mut out = Vec::with_capacity(bs.len());
    for group in bs.chunks(AT_ONCE) {
        let mut acc = [-0.0f64; AT_ONCE];
        match group {
            [b0, b1, b2, b3] => {
                for (k, x) in a.iter().enumerate() {
                    acc[0] += x * b0[k];
                    acc[1] += x * b1[k];
                    acc[2] += x * b2[k];
                    acc[3] += x * b3[k];
                }
            }
            _ => {
                for (g, b) in group.iter().enumerate() {
                    acc[g] = a.iter().zip(b.iter()).map(|(x, y)| x * y).sum::<f64>();
                }
            }
        }
        out.extend_from_slice(&acc[..group.len()]);
    }
    out
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// PRCC of every (metric, parameter) pair, grouped by metric in the order given and, within
/// a metric, sorted by |PRCC| descending (ties keep the parameters' order); pairs without a
/// PRCC are left out (module docs).
///
/// # Panics
/// If the columns differ in length.
pub fn prcc(params: &[(&str, &[f64])], metrics: &[(&str, &[f64])]) -> Vec<PartialRank> {
    let mut p = Prcc::new(params);
    p.metrics(metrics)
}

/// A metric's finite rows, its standardised ranks over them and their count.
type MetricRanks = (Vec<bool>, Vec<f64>, usize);

/// [`prcc()`] of one set of parameter columns with metrics given a few at a time: the
/// parameters' ranks over a row mask are computed once and kept for the next metrics
/// (usually every metric has the same finite rows). Work within a call runs on the rayon
/// pool; the result is that of [`prcc()`] on all the metrics at once, bit for bit.
pub struct Prcc<'a> {
    params: &'a [(&'a str, &'a [f64])],
    cache: Vec<MaskRanks>,
}

impl<'a> Prcc<'a> {
    /// For these parameter columns (all of one length).
    pub fn new(params: &'a [(&'a str, &'a [f64])]) -> Prcc<'a> {
        Prcc {
            params,
            cache: Vec::new(),
        }
    }

    /// The PRCC of the metrics `metrics` (as [`prcc()`] gives them).
    ///
    /// # Panics
    /// If the columns differ in length.
    pub fn metrics(&mut self, metrics: &[(&str, &[f64])]) -> Vec<PartialRank> {
        let params = self.params;
        for (_, y) in metrics {
            assert!(
                params.iter().all(|(_, x)| x.len() == y.len()),
                "prcc: columns differ in length"
            );
        }
        // Each metric's finite rows and standardised ranks.
        let ranked: Vec<Option<MetricRanks>> = metrics
            .par_iter()
            .map(|(_, y)| {
                let mask: Vec<bool> = y.iter().map(|v| v.is_finite()).collect();
                let ym: Vec<f64> = y.iter().copied().filter(|v| v.is_finite()).collect();
                z_ranks(&ym).map(|zy| (mask, zy, ym.len()))
            })
            .collect();
        let mut slots = Vec::with_capacity(metrics.len());
        for r in &ranked {
            slots.push(r.as_ref().map(|(mask, _, _)| {
                match self.cache.iter().position(|c| c.mask == *mask) {
                    Some(i) => i,
                    None => {
                        self.cache.push(MaskRanks::new(params, mask.clone()));
                        self.cache.len() - 1
                    }
                }
            }));
        }
        let cache = &self.cache;
        let groups: Vec<Vec<PartialRank>> = metrics
            .par_iter()
            .zip(ranked.par_iter().zip(slots.par_iter()))
            .map(|((m, _), (r, slot))| match (r, slot) {
                (Some((_, zy, n)), Some(slot)) => one_metric(params, &cache[*slot], m, zy, *n),
                _ => Vec::new(),
            })
            .collect();
        groups.into_iter().flatten().collect()
    }
}

/// The PRCC of one metric (standardised ranks `zy` over `n` finite rows) given the
/// parameters' ranks over its rows.
fn one_metric(
    params: &[(&str, &[f64])],
    mr: &MaskRanks,
    m: &str,
    zy: &[f64],
    n: usize,
) -> Vec<PartialRank> {
    let q = mr.z.len();
    if q == 0 || n <= q + 2 {
        return Vec::new();
    }
    let mut r = mr.corr.clone();
    let cross: Vec<f64> = mr.z.iter().map(|(_, z)| dot(z, zy) / n as f64).collect();
    for (row, c) in r.iter_mut().zip(&cross) {
        row.push(*c);
    }
    r.push(cross.iter().copied().chain([1.0]).collect());
    let Some(p) = invert(r) else {
        return Vec::new();
    };
    let mut group: Vec<PartialRank> =
        mr.z.iter()
            .enumerate()
            .map(|(j, (pi, _))| PartialRank {
                metric: m.to_string(),
                parameter: params[*pi].0.to_string(),
                prcc: (-p[j][q] / (p[j][j] * p[q][q]).sqrt()).clamp(-1.0, 1.0),
            })
            .collect();
    group.sort_by(|a, b| b.prcc.abs().total_cmp(&a.prcc.abs()));
    group
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::hash::unit;

    #[test]
    fn several_dots_at_once_are_the_sequential_sums_bit_for_bit() {
        let a: Vec<f64> = (0..1001).map(|k| unit(9, k, 0) - 0.5).collect();
        let mut bs: Vec<Vec<f64>> = (1..8)
            .map(|c| (0..1001).map(|k| unit(9, k, c) * 3.0).collect())
            .collect();
        bs.push(vec![-0.0; 1001]);
        let refs: Vec<&[f64]> = bs.iter().map(Vec::as_slice).collect();
        let got = dots(&a, &refs);
        for (b, d) in bs.iter().zip(&got) {
            assert_eq!(d.to_bits(), dot(&a, b).to_bits(), "{d} vs {}", dot(&a, b));
        }
        let pos: Vec<f64> = vec![1.0; 1001];
        let zeros: Vec<&[f64]> = vec![&bs[7]; 4];
        for d in dots(&pos, &zeros) {
            assert_eq!(
                d.to_bits(),
                dot(&pos, &bs[7]).to_bits(),
                "a sum of −0 products"
            );
        }
    }

    #[test]
    fn metrics_a_few_at_a_time_give_the_result_of_all_at_once() {
        let n = 600;
        let col = |c: u64| (0..n).map(|k| unit(5, k, c)).collect::<Vec<f64>>();
        let (x0, x1, x2) = (col(0), col(1), col(2));
        let y1: Vec<f64> = (0..n as usize)
            .map(|k| x0[k] - 2.0 * x1[k] + 0.1 * x2[k])
            .collect();
        let mut y2 = y1.clone();
        y2[17] = f64::NAN;
        let y3: Vec<f64> = (0..n as usize).map(|k| x2[k] * x2[k] - x0[k]).collect();
        let params: [(&str, &[f64]); 3] = [("x0", &x0), ("x1", &x1), ("x2", &x2)];
        let metrics: [(&str, &[f64]); 3] = [("y1", &y1), ("y2", &y2), ("y3", &y3)];
        let all = prcc(&params, &metrics);
        let mut p = Prcc::new(&params);
        let mut one_by_one = Vec::new();
        for m in &metrics {
            one_by_one.extend(p.metrics(std::slice::from_ref(m)));
        }
        assert_eq!(all, one_by_one);
        assert_eq!(all.len(), 9, "{all:?}");
    }

    #[test]
    fn two_parameters_by_hand() {
        // y = x1 + 2·x2, no noise: both effects are strong once the other is taken out, and
        // x2 (twice the weight over a similar spread) ranks first.
        let x1 = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0];
        let x2 = [5.0, 1.0, 7.0, 3.0, 8.0, 2.0, 6.0, 4.0];
        let y: Vec<f64> = x1.iter().zip(&x2).map(|(a, b)| a + 2.0 * b).collect();
        let r = prcc(&[("x1", &x1), ("x2", &x2)], &[("y", &y)]);
        assert_eq!(r.len(), 2, "{r:?}");
        assert_eq!(r[0].parameter, "x2", "{r:?}");
        assert!(r.iter().all(|p| p.prcc > 0.8), "{r:?}");
    }

    #[test]
    fn linear_model_recovers_partial_correlations() {
        // y = 3·x0 − x1 + 0·x2 + small noise, uniforms: PRCC(x0) ≈ +1, PRCC(x1) strongly
        // negative, PRCC(x2) ≈ 0 (within the significance threshold).
        let n = 5000;
        let col = |c: u64| (0..n).map(|k| unit(3, k, c)).collect::<Vec<f64>>();
        let (x0, x1, x2, e) = (col(0), col(1), col(2), col(3));
        let y: Vec<f64> = (0..n as usize)
            .map(|k| 3.0 * x0[k] - x1[k] + 0.05 * e[k])
            .collect();
        let r = prcc(&[("x0", &x0), ("x1", &x1), ("x2", &x2)], &[("y", &y)]);
        let get = |p: &str| r.iter().find(|x| x.parameter == p).unwrap().prcc;
        assert!(get("x0") > 0.95, "x0: {}", get("x0"));
        assert!(get("x1") < -0.8, "x1: {}", get("x1"));
        let t = significance95(n as usize, 3);
        assert!(
            get("x2").abs() < 2.0 * t,
            "x2: {} vs threshold {t}",
            get("x2")
        );
        assert_eq!(r[0].parameter, "x0", "sorted by |PRCC|: {r:?}");
    }

    #[test]
    fn degenerate_inputs_give_nothing() {
        let x = [1.0, 2.0, 3.0, 4.0, 5.0];
        let c = [1.0; 5];
        assert!(
            prcc(&[("x", &x)], &[("c", &c)]).is_empty(),
            "constant metric"
        );
        // (y = x would make R singular: a metric that is a monotone function of x.)
        let y = [2.0, 1.0, 4.0, 3.0, 5.0];
        let r = prcc(&[("x", &x), ("c", &c)], &[("y", &y)]);
        assert_eq!(r.len(), 1, "a constant parameter has no PRCC: {r:?}");
        assert_eq!(r[0].parameter, "x", "{r:?}");
        assert!(
            prcc(&[("x", &x)], &[("y", &x)]).is_empty(),
            "singular: y = x"
        );
        // Two identical parameters: singular.
        assert!(prcc(&[("a", &x), ("b", &x)], &[("y", &y)]).is_empty());
        // NaN rows dropped.
        let yn = [1.0, f64::NAN, 3.0, 4.0, 5.0];
        let x2 = [3.0, 1.0, 2.0, 5.0, 4.0];
        let r = prcc(&[("x", &x), ("x2", &x2)], &[("y", &yn)]);
        assert!(
            r.len() <= 2 && r.iter().all(|p| p.prcc.is_finite()),
            "{r:?}"
        );
        assert!(significance95(10, 9) == 1.0);
    }
}
