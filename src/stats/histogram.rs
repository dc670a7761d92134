//! Automatically binned histograms of one metric column, and their CSV form
//! (`histograms/<metric>.csv`: `edge_lo,edge_hi,count`).
//!
//! Binning, over the finite values only:
//!
//! - **Scale.** Log-spaced bins when every value is > 0 and max/min > 100 (the metric spans
//!   more than two decades, e.g. errors of nearly-unstable plants); linear otherwise.
//! - **Number of bins.** Freedman–Diaconis, ⌈range / (2·IQR·n^(−1/3))⌉ (computed on log10 of
//!   the values for log bins), floored by Sturges' ⌈log2 n⌉ + 1, then clamped to
//!   [[`MIN_BINS`], [`MAX_BINS`]].
//! - **Edges.** Equal width (in value or log10 value) from the minimum to the maximum, the first
//!   and last edges exactly min and max. Bin i is [edges[i], edges[i+1]); the last bin also
//!   includes its right edge, so every finite value lands in exactly one bin and the counts sum
//!   to the number of finite values.
//! - **Degenerate columns.** A constant column gives one bin [v − d, v + d] with
//!   d = 0.05·|v| (0.5 when v = 0); no finite values give no bins.

use std::io::{self, Write};
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::summary::quantile_sorted;

/// Fewest bins of a non-degenerate histogram.
pub const MIN_BINS: usize = 10;
/// Most bins of a histogram.
pub const MAX_BINS: usize = 80;

/// A histogram: `counts[i]` values in [`edges[i]`, `edges[i+1]`) (the last bin closed).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Histogram {
    /// Bin edges, ascending, `counts.len() + 1` of them (empty when there are no bins).
    pub edges: Vec<f64>,
    /// Values per bin.
    pub counts: Vec<u64>,
    /// The bins are equal in log10 of the value (plot with a log x axis).
    pub log_scale: bool,
}

impl Histogram {
    /// Bins the finite values of `values` automatically (see the module docs).
    pub fn auto(values: &[f64]) -> Histogram {
        let mut xs: Vec<f64> = values.iter().copied().filter(|v| v.is_finite()).collect();
        xs.sort_unstable_by(f64::total_cmp);
        Histogram::from_sorted(&xs)
    }

    /// [`Histogram::auto`] of finite values already sorted ascending (no copy, no sort).
    pub fn from_sorted(xs: &[f64]) -> Histogram {
        if xs.is_empty() {
            return Histogram {
                edges: Vec::new(),
                counts: Vec::new(),
                log_scale: false,
            };
        }
        let n = xs.len();
        let (min, max) = (xs[0], xs[n - 1]);
        if min == max {
            let d = if min == 0.0 { 0.5 } else { 0.05 * min.abs() };
            return Histogram {
                edges: vec![min - d, max + d],
                counts: vec![n as u64],
                log_scale: false,
            };
        }
        let log_scale = min > 0.0 && max / min > 100.0;
        // Values in the binning space (log10 for log bins; monotone so still sorted).
        let logs: Vec<f64>;
        let ts: &[f64] = if log_scale {
            logs = xs.iter().map(|x| x.log10()).collect();
            &logs
        } else {
            xs
        };
        let (t_lo, t_hi) = (ts[0], ts[n - 1]);
        let bins = bin_count(ts);
        let width = (t_hi - t_lo) / bins as f64;
        let mut edges = Vec::with_capacity(bins + 1);
        edges.push(min);
        for i in 1..bins {
            let t = t_lo + width * i as f64;
            edges.push(if log_scale { 10f64.powf(t) } else { t });
        }
        edges.push(max);
        let mut counts = vec![0u64; bins];
        for (&x, &t) in xs.iter().zip(ts) {
            counts[bin_index(&edges, x, t, t_lo, width)] += 1;
        }
        Histogram {
            edges,
            counts,
            log_scale,
        }
    }

    /// Number of values binned.
    pub fn total(&self) -> u64 {
        self.counts.iter().sum()
    }

    /// Writes `edge_lo,edge_hi,count` rows (with that header). Edges are written so that they
    /// parse back to the same f64.
    pub fn write_csv<W: Write>(&self, mut w: W) -> io::Result<()> {
        writeln!(w, "edge_lo,edge_hi,count")?;
        for (i, c) in self.counts.iter().enumerate() {
            writeln!(
                w,
                "{},{},{}",
                fmt_exact(self.edges[i]),
                fmt_exact(self.edges[i + 1]),
                c
            )?;
        }
        Ok(())
    }

    /// [`Histogram::write_csv`] to a file.
    pub fn write_csv_file(&self, path: &Path) -> io::Result<()> {
        let f = std::fs::File::create(path)?;
        let mut w = io::BufWriter::new(f);
        self.write_csv(&mut w)?;
        w.flush()
    }
}

/// Freedman–Diaconis with a Sturges floor, clamped to [MIN_BINS, MAX_BINS]; `ts` sorted.
fn bin_count(ts: &[f64]) -> usize {
    let n = ts.len();
    let range = ts[n - 1] - ts[0];
    let sturges = (n as f64).log2().ceil() as usize + 1;
    let iqr = quantile_sorted(ts, 0.75) - quantile_sorted(ts, 0.25);
    let fd = if iqr > 0.0 {
        let h = 2.0 * iqr / (n as f64).cbrt();
        let k = (range / h).ceil();
        if k.is_finite() {
            k.min(MAX_BINS as f64) as usize
        } else {
            MAX_BINS
        }
    } else {
        0
    };
    fd.max(sturges).clamp(MIN_BINS, MAX_BINS)
}

/// The bin of value `x` (binning-space value `t`), consistent with the stored edges.
fn bin_index(edges: &[f64], x: f64, t: f64, t_lo: f64, width: f64) -> usize {
    let bins = edges.len() - 1;
    let guess = ((t - t_lo) / width).floor();
    let mut i = if guess.is_finite() && guess > 0.0 {
        (guess as usize).min(bins - 1)
    } else {
        0
    };
    // Rounding in the guess (or in 10^t) may put x one bin off; the edges are the truth.
    while i > 0 && x < edges[i] {
        i -= 1;
    }
    while i + 1 < bins && x >= edges[i + 1] {
        i += 1;
    }
    i
}

/// Shortest round-trip text of `v`, in exponent form outside [1e-4, 1e15).
pub(crate) fn fmt_exact(v: f64) -> String {
    let a = v.abs();
    if v == 0.0 || (1e-4..1e15).contains(&a) {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    #[test]
    fn counts_sum_to_finite_n_linear() {
        let mut s = 1;
        let mut xs: Vec<f64> = (0..1000).map(|_| lcg(&mut s) * 3.0 - 1.0).collect();
        xs.push(f64::NAN);
        xs.push(f64::INFINITY);
        let h = Histogram::auto(&xs);
        assert!(!h.log_scale);
        assert_eq!(h.total(), 1000);
        assert_eq!(h.edges.len(), h.counts.len() + 1);
        assert!((MIN_BINS..=MAX_BINS).contains(&h.counts.len()));
        assert!(h.edges.windows(2).all(|w| w[0] < w[1]));
        let min = xs
            .iter()
            .copied()
            .filter(|v| v.is_finite())
            .fold(f64::MAX, f64::min);
        assert_eq!(h.edges[0], min);
    }

    #[test]
    fn log_binning_for_decades() {
        let mut s = 7;
        // Log-uniform over 1e-4 .. 1e1: five decades.
        let xs: Vec<f64> = (0..2000)
            .map(|_| 10f64.powf(-4.0 + 5.0 * lcg(&mut s)))
            .collect();
        let h = Histogram::auto(&xs);
        assert!(h.log_scale);
        assert_eq!(h.total(), 2000);
        // Log bins: constant ratio between consecutive edges.
        let r0 = h.edges[2] / h.edges[1];
        let r1 = h.edges[h.edges.len() - 2] / h.edges[h.edges.len() - 3];
        assert!((r0 / r1 - 1.0).abs() < 1e-9);
        // Log-uniform data fills log bins roughly evenly.
        let mean = 2000.0 / h.counts.len() as f64;
        assert!(h.counts.iter().all(|&c| (c as f64) < 3.0 * mean));

        // Positive but within two decades: linear.
        let ys: Vec<f64> = (1..=99).map(|i| i as f64).collect();
        assert!(!Histogram::auto(&ys).log_scale);
        // Spanning decades but with a zero: linear.
        let mut zs = xs.clone();
        zs.push(0.0);
        assert!(!Histogram::auto(&zs).log_scale);
    }

    #[test]
    fn every_value_including_max_and_edges_lands() {
        // Values exactly on the edges of a 10-bin 0..10 grid.
        let xs: Vec<f64> = (0..=10).map(|i| i as f64).collect();
        let h = Histogram::auto(&xs);
        assert_eq!(h.counts.len(), 10);
        assert_eq!(h.total(), 11);
        assert_eq!(*h.counts.last().unwrap(), 2); // 9 and the closed right edge 10
    }

    #[test]
    fn constant_and_empty() {
        let h = Histogram::auto(&[2.0; 17]);
        assert_eq!(h.counts, vec![17]);
        assert_eq!(h.edges, vec![1.9, 2.1]);
        let z = Histogram::auto(&[0.0, 0.0]);
        assert_eq!(z.edges, vec![-0.5, 0.5]);
        let e = Histogram::auto(&[f64::NAN]);
        assert!(e.counts.is_empty() && e.edges.is_empty());
        assert_eq!(e.total(), 0);
    }

    #[test]
    fn csv_round_trips() {
        let h = Histogram::auto(&[1e-6, 2e-5, 3e-3, 0.1, 0.2]);
        let mut buf = Vec::new();
        h.write_csv(&mut buf).unwrap();
        let text = String::from_utf8(buf).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some("edge_lo,edge_hi,count"));
        let mut total = 0;
        for (i, line) in lines.enumerate() {
            let f: Vec<&str> = line.split(',').collect();
            assert_eq!(f[0].parse::<f64>().unwrap(), h.edges[i]);
            assert_eq!(f[1].parse::<f64>().unwrap(), h.edges[i + 1]);
            total += f[2].parse::<u64>().unwrap();
        }
        assert_eq!(total, 5);
    }
}
