//! Which sampled parameter drives which metric: Spearman rank correlation between every
//! parameter column and every metric column of a campaign.
//!
//! Spearman's ρ is the Pearson correlation of the ranks, with tied values given the average of
//! the ranks they span (so it is exact with ties, not the 1 − 6Σd²/… shortcut). Rows where
//! either value is non-finite (metrics of diverged plants are NaN) are dropped pairwise.
//! ρ is `None` when fewer than three rows remain or either column is constant over them.

use serde::{Deserialize, Serialize};

/// The rank correlation of one metric with one parameter.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Sensitivity {
    /// Metric column, e.g. `e_ult_1`.
    pub metric: String,
    /// Parameter column, e.g. `actual.mass_2`.
    pub parameter: String,
    /// Spearman ρ ∈ [−1, 1].
    pub rho: f64,
}

/// Spearman rank correlation of `x` and `y` (same length; see the module docs).
///
/// # Panics
/// If `x` and `y` differ in length.
pub fn spearman(x: &[f64], y: &[f64]) -> Option<f64> {
    assert_eq!(x.len(), y.len(), "spearman: columns differ in length");
    let (xs, ys): (Vec<f64>, Vec<f64>) = x
        .iter()
        .zip(y)
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .map(|(a, b)| (*a, *b))
        .unzip();
    if xs.len() < 3 {
        return None;
    }
    let rx = average_ranks(&xs);
    let ry = average_ranks(&ys);
    pearson(&rx, &ry)
}

/// Ranks 1..=n, ties sharing the mean of their ranks.
///
/// One unstable sort of (order key, position) pairs: ties in [`f64::total_cmp`] are broken
/// by position, which is the order a stable index sort gives, so the ranks are those of a
/// stable sort bit for bit (even for NaNs, whose equal bits do not compare equal).
pub fn average_ranks(v: &[f64]) -> Vec<f64> {
    let (order, sorted) = split_sorted(sort_keys(v, false));
    ranks_from_order(&order, &sorted)
}

/// The integer whose order is [`f64::total_cmp`]'s (an involution on the bits).
pub fn order_key(x: f64) -> i64 {
    let b = x.to_bits() as i64;
    b ^ (((b >> 63) as u64) >> 1) as i64
}

/// The value of an [`order_key`].
pub fn from_key(k: i64) -> f64 {
    f64::from_bits((k ^ (((k >> 63) as u64) >> 1) as i64) as u64)
}

/// The values `xs` sorted once, as (order key, position) pairs in ascending
/// [`f64::total_cmp`] order, equal values by position (the order of a stable sort); on
/// every thread of the rayon pool when `parallel` (the same result, in place: 16 bytes per
/// value), else by [`radix_sort`] (32 bytes per value while sorting, about three times
/// faster). `xs` may be dropped afterwards: [`split_sorted`] gives the values back.
///
/// # Panics
/// With 2³² values or more (positions are `u32`).
pub fn sort_keys(xs: &[f64], parallel: bool) -> Vec<(i64, u32)> {
    assert!(
        u32::try_from(xs.len()).is_ok(),
        "sort_keys: too many values"
    );
    let mut keyed: Vec<(i64, u32)> = xs
        .iter()
        .enumerate()
        .map(|(i, &x)| (order_key(x), i as u32))
        .collect();
    if parallel {
        use rayon::slice::ParallelSliceMut;
        keyed.par_sort_unstable();
        keyed
    } else {
        radix_sort(keyed)
    }
}

/// (order key, position) pairs, given in ascending position, sorted as `sort_unstable`
/// sorts them: a least-significant-digit radix sort of the keys, byte by byte, which is
/// stable, so equal keys keep their ascending positions. A byte that is the same for every
/// key (e.g. the sign and exponent bytes of a column of like values) costs no pass. One
/// more buffer of the same size while sorting.
pub fn radix_sort(keyed: Vec<(i64, u32)>) -> Vec<(i64, u32)> {
    let n = keyed.len();
    if n < 512 {
        let mut keyed = keyed;
        keyed.sort_unstable();
        return keyed;
    }
    debug_assert!(keyed.windows(2).all(|w| w[0].1 < w[1].1));
    // Signed order is the order of the bits with the sign bit flipped.
    let bits = |e: &(i64, u32)| (e.0 as u64) ^ (1 << 63);
    let mut counts = vec![[0usize; 256]; 8];
    for e in &keyed {
        let k = bits(e);
        for (d, c) in counts.iter_mut().enumerate() {
            c[(k >> (8 * d)) as usize & 0xff] += 1;
        }
    }
    let mut src = keyed;
    let mut dst = vec![(0i64, 0u32); n];
    for (d, c) in counts.iter().enumerate() {
        if c.contains(&n) {
            continue;
        }
        let mut next = [0usize; 256];
        let mut sum = 0;
        for (o, &k) in next.iter_mut().zip(c) {
            *o = sum;
            sum += k;
        }
        for e in &src {
            let b = (bits(e) >> (8 * d)) as usize & 0xff;
            dst[next[b]] = *e;
            next[b] += 1;
        }
        std::mem::swap(&mut src, &mut dst);
    }
    src
}

/// The positions in ascending order and the ascending values of [`sort_keys`]' result.
pub fn split_sorted(keyed: Vec<(i64, u32)>) -> (Vec<u32>, Vec<f64>) {
    let sorted = keyed.iter().map(|&(k, _)| from_key(k)).collect();
    let order = keyed.iter().map(|&(_, i)| i).collect();
    drop(keyed); // (not collected in place: that could keep its 16 bytes per value)
    (order, sorted)
}

/// The ranks of [`average_ranks`] from an ordering of the values: `order` lists the
/// indices of the values in ascending [`f64::total_cmp`] order (ties in any order) and
/// `sorted` the values in that order. The same numbers as [`average_ranks`], bit for bit,
/// for a caller that has sorted the column already.
pub fn ranks_from_order(order: &[u32], sorted: &[f64]) -> Vec<f64> {
    let mut ranks = vec![0.0; order.len()];
    let mut i = 0;
    while i < order.len() {
        let mut j = i + 1;
        while j < order.len() && sorted[j] == sorted[i] {
            j += 1;
        }
        let r = (i + 1 + j) as f64 / 2.0;
        for &k in &order[i..j] {
            ranks[k as usize] = r;
        }
        i = j;
    }
    ranks
}

/// The mean of `x` as [`spearman`] takes it (a sequential sum divided by the length).
pub fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len() as f64
}

/// Centred cross and square sums of two columns, accumulated row by row in order, as
/// [`spearman`] does: feed them in blocks with [`Moments::add`] and the result is the same.
#[derive(Clone, Copy, Debug, Default)]
pub struct Moments {
    /// Σ (x − x̄)(y − ȳ).
    pub sxy: f64,
    /// Σ (x − x̄)².
    pub sxx: f64,
    /// Σ (y − ȳ)².
    pub syy: f64,
}

impl Moments {
    /// Adds the rows `x`, `y` (the next block, in order) about the means `mx`, `my`.
    pub fn add(&mut self, x: &[f64], y: &[f64], mx: f64, my: f64) {
        for (a, b) in x.iter().zip(y) {
            let (dx, dy) = (a - mx, b - my);
            self.sxy += dx * dy;
            self.sxx += dx * dx;
            self.syy += dy * dy;
        }
    }

    /// [`Moments::add`] of `x` with each of `ys` (about the means `mys`) into `ms`, several
    /// sums advanced together: the same operations in the same order for each pair, so the
    /// same bits.
    ///
    /// # Panics
    /// If `ms`, `ys` and `mys` differ in length.
    pub fn add_many(ms: &mut [Moments], x: &[f64], ys: &[Vec<f64>], mx: f64, mys: &[f64]) {
        assert!(
            ms.len() == ys.len() && ys.len() == mys.len(),
            "add_many: lengths differ"
        );
        let mut k = 0;
        while k + 4 <= ms.len() {
            let (y, my) = (&ys[k..k + 4], &mys[k..k + 4]);
            let mut m: [Moments; 4] = [ms[k], ms[k + 1], ms[k + 2], ms[k + 3]];
            for (r, a) in x.iter().enumerate() {
                let dx = a - mx;
                for j in 0..4 {
                    let dy = y[j][r] - my[j];
                    m[j].sxy += dx * dy;
                    m[j].sxx += dx * dx;
                    m[j].syy += dy * dy;
                }
            }
            ms[k..k + 4].copy_from_slice(&m);
            k += 4;
        }
        for j in k..ms.len() {
            ms[j].add(x, &ys[j], mx, mys[j]);
        }
    }

    /// The correlation, `None` when a column is constant.
    pub fn rho(&self) -> Option<f64> {
        if self.sxx <= 0.0 || self.syy <= 0.0 {
            return None;
        }
        Some((self.sxy / (self.sxx * self.syy).sqrt()).clamp(-1.0, 1.0))
    }
}

fn pearson(x: &[f64], y: &[f64]) -> Option<f64> {
    let (mx, my) = (mean(x), mean(y));
    let mut m = Moments::default();
    m.add(x, y, mx, my);
    m.rho()
}

/// ρ of every (metric, parameter) pair, grouped by metric in the order given and, within a
/// metric, sorted by |ρ| descending (ties keep the parameters' order). Pairs whose ρ is
/// undefined are left out. Each ρ equals [`spearman`] of the pair, bit for bit; ranks are
/// computed once per column and per set of finite metric rows rather than once per pair.
///
/// # Panics
/// If the columns differ in length.
pub fn rank_parameters(params: &[(&str, &[f64])], metrics: &[(&str, &[f64])]) -> Vec<Sensitivity> {
    // Parameter ranks per row mask (the finite rows of a metric); usually every metric shares
    // one mask (the plants that did not diverge). `None`: the parameter is not finite on every
    // row of the mask, so the pair falls back to `spearman`.
    type Ranks = Vec<Option<Vec<f64>>>;
    let mut cache: Vec<(Vec<bool>, Ranks)> = Vec::new();
    let mut out = Vec::new();
    for (m, my) in metrics {
        for (_, px) in params {
            assert_eq!(
                px.len(),
                my.len(),
                "rank_parameters: columns differ in length"
            );
        }
        let mask: Vec<bool> = my.iter().map(|v| v.is_finite()).collect();
        let ym: Vec<f64> = my.iter().copied().filter(|v| v.is_finite()).collect();
        if ym.len() < 3 {
            continue;
        }
        let ry = average_ranks(&ym);
        let slot = match cache.iter().position(|(k, _)| *k == mask) {
            Some(i) => i,
            None => {
                let ranks = params
                    .iter()
                    .map(|(_, px)| {
                        let xm: Vec<f64> = px
                            .iter()
                            .zip(&mask)
                            .filter(|(_, &keep)| keep)
                            .map(|(v, _)| *v)
                            .collect();
                        xm.iter().all(|v| v.is_finite()).then(|| average_ranks(&xm))
                    })
                    .collect();
                cache.push((mask, ranks));
                cache.len() - 1
            }
        };
        let mut group: Vec<Sensitivity> = params
            .iter()
            .zip(&cache[slot].1)
            .filter_map(|((p, px), rx)| {
                let rho = match rx {
                    Some(rx) => pearson(rx, &ry),
                    None => spearman(px, my),
                };
                rho.map(|rho| Sensitivity {
                    metric: (*m).to_string(),
                    parameter: (*p).to_string(),
                    rho,
                })
            })
            .collect();
        group.sort_by(|a, b| b.rho.abs().total_cmp(&a.rho.abs()));
        out.extend(group);
    }
    out
}

/// The most influential parameter of each metric: the first entry per metric of a
/// [`rank_parameters`] result, in metric order.
pub fn most_influential(ranked: &[Sensitivity]) -> Vec<&Sensitivity> {
    let mut out: Vec<&Sensitivity> = Vec::new();
    for s in ranked {
        if !out.iter().any(|o| o.metric == s.metric) {
            out.push(s);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The radix sort gives `sort_unstable`'s order on columns of few distinct values
    /// (ties), of like values (constant high bytes), with ±0, NaNs of both signs, infinities
    /// and subnormals, at sizes about its threshold.
    #[test]
    fn radix_sort_is_sort_unstable() {
        let mut x = 0x2545_f491_4f6c_dd1d_u64;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for n in [0, 1, 511, 512, 513, 4096, 100_003] {
            for kind in 0..4 {
                let xs: Vec<f64> = (0..n)
                    .map(|_| {
                        let r = next();
                        match kind {
                            0 => f64::from_bits(r),
                            1 => (r % 7) as f64 - 3.0,
                            2 => 1e-3 * (1.0 + (r >> 11) as f64 / (1u64 << 53) as f64),
                            _ => [0.0, -0.0, f64::NAN, -f64::NAN, f64::INFINITY, 5e-324, -1.5]
                                [(r % 7) as usize],
                        }
                    })
                    .collect();
                let keyed: Vec<(i64, u32)> = xs
                    .iter()
                    .enumerate()
                    .map(|(i, &v)| (order_key(v), i as u32))
                    .collect();
                let mut want = keyed.clone();
                want.sort_unstable();
                assert!(radix_sort(keyed) == want, "n = {n}, kind {kind}");
            }
        }
    }

    /// The ranks by a stable index sort (the reference [`average_ranks`] must equal).
    fn stable_ranks(v: &[f64]) -> Vec<f64> {
        let mut idx: Vec<usize> = (0..v.len()).collect();
        idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
        let mut ranks = vec![0.0; v.len()];
        let mut i = 0;
        while i < idx.len() {
            let mut j = i + 1;
            while j < idx.len() && v[idx[j]] == v[idx[i]] {
                j += 1;
            }
            let r = (i + 1 + j) as f64 / 2.0;
            for &k in &idx[i..j] {
                ranks[k] = r;
            }
            i = j;
        }
        ranks
    }

    #[test]
    fn key_sort_ranks_are_the_stable_sorts_bit_for_bit() {
        let mut v: Vec<f64> = (0..5000u64)
            .map(|i| ((i * 7919) % 613) as f64 * 0.25 - 40.0)
            .collect();
        v.extend([
            0.0,
            -0.0,
            f64::NAN,
            -f64::NAN,
            f64::NAN,
            f64::INFINITY,
            -0.0,
        ]);
        v.extend([
            f64::NEG_INFINITY,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
            1e300,
        ]);
        let want = stable_ranks(&v);
        let got = average_ranks(&v);
        let bits = |r: &[f64]| r.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&got), bits(&want));
        let (po, ps) = split_sorted(sort_keys(&v, true));
        let (so, ss) = split_sorted(sort_keys(&v, false));
        assert_eq!(po, so, "parallel and serial key sorts differ");
        assert_eq!(bits(&ps), bits(&ss));
    }

    #[test]
    fn several_moments_at_once_are_those_one_by_one_bit_for_bit() {
        let x: Vec<f64> = (0..777).map(|i| ((i * 31) % 97) as f64 * 0.3).collect();
        let ys: Vec<Vec<f64>> = (1..8)
            .map(|c| (0..777).map(|i| ((i * c * 17) % 89) as f64 / 7.0).collect())
            .collect();
        let mys: Vec<f64> = ys.iter().map(|y| mean(y)).collect();
        let mx = mean(&x);
        let mut many = vec![Moments::default(); ys.len()];
        Moments::add_many(
            &mut many,
            &x[..400],
            &ys.iter().map(|y| y[..400].to_vec()).collect::<Vec<_>>(),
            mx,
            &mys,
        );
        Moments::add_many(
            &mut many,
            &x[400..],
            &ys.iter().map(|y| y[400..].to_vec()).collect::<Vec<_>>(),
            mx,
            &mys,
        );
        for (j, y) in ys.iter().enumerate() {
            let mut one = Moments::default();
            one.add(&x, y, mx, mys[j]);
            let bits = |m: &Moments| [m.sxy.to_bits(), m.sxx.to_bits(), m.syy.to_bits()];
            assert_eq!(
                bits(&many[j]),
                bits(&one),
                "metric {j}: {:?} vs {one:?}",
                many[j]
            );
        }
    }

    #[test]
    fn ranks_with_ties() {
        assert_eq!(
            average_ranks(&[10.0, 20.0, 20.0, 5.0, 20.0]),
            vec![2.0, 4.0, 4.0, 1.0, 4.0]
        );
    }

    #[test]
    fn hand_computed_with_ties() {
        // x = [1, 2, 2, 3], y = [1, 3, 2, 4]
        // rank x = [1, 2.5, 2.5, 4], rank y = [1, 3, 2, 4]; both means 2.5.
        // dx = [-1.5, 0, 0, 1.5], dy = [-1.5, 0.5, -0.5, 1.5]
        // Σdxdy = 2.25 + 2.25 = 4.5; Σdx² = 4.5; Σdy² = 2.25+0.25+0.25+2.25 = 5
        // ρ = 4.5 / √(4.5·5) = 0.9486832980505138
        let rho = spearman(&[1.0, 2.0, 2.0, 3.0], &[1.0, 3.0, 2.0, 4.0]).unwrap();
        assert!((rho - 0.948_683_298_050_513_8).abs() < 1e-12, "{rho}");
    }

    #[test]
    fn monotone_is_plus_minus_one() {
        let x: Vec<f64> = (0..50).map(|i| i as f64 * 0.3).collect();
        let up: Vec<f64> = x.iter().map(|v| v.exp()).collect();
        let down: Vec<f64> = x.iter().map(|v| -v * v * v).collect();
        assert_eq!(spearman(&x, &up), Some(1.0));
        assert_eq!(spearman(&x, &down), Some(-1.0));
    }

    #[test]
    fn degenerate_and_non_finite() {
        assert_eq!(spearman(&[1.0, 2.0], &[2.0, 1.0]), None);
        assert_eq!(spearman(&[1.0, 1.0, 1.0, 1.0], &[1.0, 2.0, 3.0, 4.0]), None);
        // NaN rows dropped: what remains is monotone.
        let r = spearman(
            &[1.0, 2.0, 3.0, 4.0, 5.0],
            &[1.0, f64::NAN, 3.0, f64::INFINITY, 9.0],
        );
        assert_eq!(r, Some(1.0));
        // Only two finite rows remain.
        assert_eq!(spearman(&[1.0, 2.0, 3.0], &[1.0, f64::NAN, 3.0]), None);
    }

    #[test]
    fn ranking_matches_pairwise_spearman_bit_for_bit() {
        let n = 300;
        let p1: Vec<f64> = (0..n).map(|i| ((i * 37) % 101) as f64 * 0.01).collect();
        let mut p2: Vec<f64> = (0..n).map(|i| ((i * 53) % 89) as f64).collect();
        p2[7] = f64::NAN; // a non-finite parameter takes the pairwise path
        let m1: Vec<f64> = (0..n)
            .map(|i| {
                if i % 50 == 3 {
                    f64::NAN
                } else {
                    p1[i] * p1[i] + ((i * 11) % 7) as f64 * 0.01
                }
            })
            .collect();
        let m2: Vec<f64> = (0..n)
            .map(|i| {
                if i % 50 == 3 {
                    f64::NAN
                } else {
                    -p2[i] + ((i * 13) % 5) as f64
                }
            })
            .collect();
        let m3: Vec<f64> = (0..n).map(|i| ((i * 17) % 23) as f64).collect();
        let params: [(&str, &[f64]); 2] = [("p1", &p1), ("p2", &p2)];
        let metrics: [(&str, &[f64]); 3] = [("m1", &m1), ("m2", &m2), ("m3", &m3)];
        let ranked = rank_parameters(&params, &metrics);
        assert_eq!(ranked.len(), 6);
        for s in &ranked {
            let x = params.iter().find(|(n, _)| *n == s.parameter).unwrap().1;
            let y = metrics.iter().find(|(n, _)| *n == s.metric).unwrap().1;
            assert_eq!(s.rho.to_bits(), spearman(x, y).unwrap().to_bits(), "{s:?}");
        }
    }

    #[test]
    fn ranking_orders_by_abs_rho() {
        let a: Vec<f64> = (0..20).map(|i| i as f64).collect();
        let b: Vec<f64> = (0..20).map(|i| ((i * 7) % 20) as f64).collect();
        let c: Vec<f64> = vec![1.0; 20];
        let m: Vec<f64> = (0..20)
            .map(|i| -(i as f64) + 0.1 * ((i * 7) % 20) as f64)
            .collect();
        let ranked = rank_parameters(&[("b", &b), ("a", &a), ("c", &c)], &[("m", &m)]);
        assert_eq!(ranked.len(), 2); // c is constant
        assert_eq!(ranked[0].parameter, "a");
        assert!(ranked[0].rho < -0.9);
        assert!(ranked[0].rho.abs() >= ranked[1].rho.abs());
        let top = most_influential(&ranked);
        assert_eq!(top.len(), 1);
        assert_eq!(top[0].parameter, "a");
    }
}
