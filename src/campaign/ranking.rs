//! The Spearman sensitivities of a campaign ([`crate::stats::rank_parameters`], bit for bit)
//! with memory bounded by one column at a time, for a million plants and more.
//!
//! Each metric column's ranks are computed while its statistics are (the column is sorted
//! once, [`MetricRanks`]) and written to a scratch file. Metric columns with the same finite
//! rows (usually all of them: the plants that did not diverge) form a group; for each group,
//! each parameter's ranks over those rows are computed once and written out too. Then the
//! rank files of a group are read together in blocks of rows, and the centred sums of every
//! (parameter, metric) pair are accumulated row by row in plant order, exactly the operations
//! of [`crate::stats::spearman`]. A parameter that is not finite on every row of a group
//! falls back to [`crate::stats::spearman`] on the two full columns.

use super::error::{io, CampaignError};
use super::rows::Columns;
use crate::metric::MetricColumn;
use crate::stats::sensitivity::{mean, ranks_from_order, spearman, Moments};
use crate::stats::Sensitivity;
use rayon::prelude::*;
use std::io::{BufReader, BufWriter, Read, Write};
use std::path::{Path, PathBuf};

/// Rows per block of the accumulation pass.
const BLOCK: usize = 1 << 14;
/// Memory the column sorts of the aggregation may use at once (bytes): each takes about
/// [`BYTES_PER_PLANT`] per plant in flight, so a million plants are sorted one column at a
/// time and a hundred thousand on every core.
pub const AGGREGATE_MEMORY: usize = 40 << 20;
/// Bytes per plant of one column being sorted: the column, its (key, position) pairs and
/// the radix sort's second buffer of them ([`crate::stats::sensitivity::radix_sort`]; 28
/// when the sort runs in place on every core, one column at a time).
pub const BYTES_PER_PLANT: usize = 40;

/// How many columns of `n` plants may be sorted at once.
pub fn columns_at_once(n: usize) -> usize {
    (AGGREGATE_MEMORY / (BYTES_PER_PLANT * n.max(1))).clamp(1, rayon::current_num_threads())
}

/// The finite rows of a column, one bit per row.
#[derive(Clone, Debug, PartialEq)]
pub struct Mask(Vec<u64>);

impl Mask {
    /// The finite rows of `v`.
    pub fn finite(v: &[f64]) -> Mask {
        let mut bits = vec![0u64; v.len().div_ceil(64)];
        for (i, x) in v.iter().enumerate() {
            if x.is_finite() {
                bits[i / 64] |= 1 << (i % 64);
            }
        }
        Mask(bits)
    }
    fn has(&self, i: usize) -> bool {
        self.0[i / 64] >> (i % 64) & 1 == 1
    }
}

/// A metric column's ranks, as its statistics leave them.
pub struct MetricRanks {
    /// The column.
    pub column: MetricColumn,
    /// Its finite rows.
    pub mask: Mask,
    /// Finite values (ranks exist for three or more).
    pub count: usize,
    /// Mean rank.
    pub mean: f64,
    /// The rank file (finite rows in plant order).
    pub file: Option<PathBuf>,
}

pub use crate::stats::sensitivity::{sort_keys, split_sorted};

/// Sorts the finite values `xs` once: their positions in ascending order and the ascending
/// values.
pub fn sort_once(xs: &[f64]) -> (Vec<u32>, Vec<f64>) {
    split_sorted(sort_keys(xs, false))
}

/// Writes `v` as little-endian f64 to `path`.
pub fn write_f64(path: &Path, v: &[f64]) -> Result<(), CampaignError> {
    let mut f = std::fs::File::create(path).map_err(io(path))?;
    if cfg!(target_endian = "little") {
        return f.write_all(bytemuck::cast_slice(v)).map_err(io(path));
    }
    let mut w = BufWriter::with_capacity(1 << 16, f);
    for x in v {
        w.write_all(&x.to_le_bytes()).map_err(io(path))?;
    }
    w.flush().map_err(io(path))
}

/// The ranks of `finite` (a column's finite values in plant order) given its sort, written
/// to `file`; the mean rank. `None` for fewer than three values (no ρ).
pub fn write_ranks(
    file: &Path,
    order: &[u32],
    sorted: &[f64],
) -> Result<Option<f64>, CampaignError> {
    if order.len() < 3 {
        return Ok(None);
    }
    let ranks = ranks_from_order(order, sorted);
    write_f64(file, &ranks)?;
    Ok(Some(mean(&ranks)))
}

/// One parameter's ranks over a group's rows: `None` when it is not finite on all of them.
fn param_ranks(
    cols: &Columns,
    p: usize,
    mask: &Mask,
    file: &Path,
) -> Result<Option<f64>, CampaignError> {
    let mut xm = cols.param(p)?;
    let mut i = 0;
    xm.retain(|_| {
        i += 1;
        mask.has(i - 1)
    });
    if !xm.iter().all(|v| v.is_finite()) {
        return Ok(None);
    }
    // One column at a time (a million plants): the sort on every core instead.
    let keyed = sort_keys(&xm, columns_at_once(xm.len()) == 1);
    drop(xm);
    let (order, sorted) = split_sorted(keyed);
    write_ranks(file, &order, &sorted)
}

/// A rank file read block by block.
struct Blocks {
    r: BufReader<std::fs::File>,
    path: PathBuf,
    buf: Vec<u8>,
}

impl Blocks {
    fn open(path: &Path) -> Result<Blocks, CampaignError> {
        let f = std::fs::File::open(path).map_err(io(path))?;
        Ok(Blocks {
            r: BufReader::with_capacity(1 << 16, f),
            path: path.to_path_buf(),
            buf: Vec::new(),
        })
    }
    fn next(&mut self, rows: usize, out: &mut Vec<f64>) -> Result<(), CampaignError> {
        self.buf.resize(rows * 8, 0);
        self.r.read_exact(&mut self.buf).map_err(io(&self.path))?;
        out.clear();
        out.extend(
            self.buf
                .chunks_exact(8)
                .map(|b| f64::from_le_bytes(b.try_into().expect("8 bytes"))),
        );
        Ok(())
    }
}

/// Centred sums of every (parameter, metric) pair of one group, accumulated in plant order.
fn accumulate(
    n: usize,
    params: &[(PathBuf, f64)],
    metrics: &[(PathBuf, f64)],
) -> Result<Vec<Vec<Moments>>, CampaignError> {
    let mut px: Vec<Blocks> = params
        .iter()
        .map(|(p, _)| Blocks::open(p))
        .collect::<Result<_, _>>()?;
    let mut my: Vec<Blocks> = metrics
        .iter()
        .map(|(p, _)| Blocks::open(p))
        .collect::<Result<_, _>>()?;
    let mut moments = vec![vec![Moments::default(); metrics.len()]; params.len()];
    let mys: Vec<f64> = metrics.iter().map(|(_, m)| *m).collect();
    let mut xs = vec![Vec::new(); params.len()];
    let mut ys = vec![Vec::new(); metrics.len()];
    let mut done = 0;
    while done < n {
        let rows = BLOCK.min(n - done);
        for (b, x) in px.iter_mut().zip(&mut xs) {
            b.next(rows, x)?;
        }
        for (b, y) in my.iter_mut().zip(&mut ys) {
            b.next(rows, y)?;
        }
        moments
            .par_iter_mut()
            .zip(xs.par_iter().zip(params.par_iter()))
            .for_each(|(row, (x, (_, mx)))| Moments::add_many(row, x, &ys, *mx, &mys));
        done += rows;
    }
    Ok(moments)
}

/// ρ of every (metric, parameter) pair, grouped by metric in column order and, within a
/// metric, sorted by |ρ| descending (ties keep the parameters' order): the result of
/// [`crate::stats::rank_parameters`] on the full columns.
pub fn rank_parameters(
    cols: &Columns,
    params: &[String],
    metrics: &[MetricRanks],
) -> Result<Vec<Sensitivity>, CampaignError> {
    let mut rho: Vec<Vec<Option<f64>>> = vec![vec![None; params.len()]; metrics.len()];
    let mut done = vec![false; metrics.len()];
    for g in 0..metrics.len() {
        if done[g] || metrics[g].file.is_none() {
            continue;
        }
        let members: Vec<usize> = (g..metrics.len())
            .filter(|&j| {
                !done[j] && metrics[j].file.is_some() && metrics[j].mask == metrics[g].mask
            })
            .collect();
        group(cols, params, metrics, &members, &mut rho)?;
        for j in members {
            done[j] = true;
        }
    }
    let mut out = Vec::new();
    for (m, rhos) in metrics.iter().zip(rho) {
        let mut g: Vec<Sensitivity> = params
            .iter()
            .zip(rhos)
            .filter_map(|(p, r)| {
                r.map(|rho| Sensitivity {
                    metric: m.column.name(),
                    parameter: p.clone(),
                    rho,
                })
            })
            .collect();
        g.sort_by(|a, b| b.rho.abs().total_cmp(&a.rho.abs()));
        out.extend(g);
    }
    Ok(out)
}

/// The ρ of the metrics `members` (one mask) with every parameter, into `rho`.
fn group(
    cols: &Columns,
    params: &[String],
    metrics: &[MetricRanks],
    members: &[usize],
    rho: &mut [Vec<Option<f64>>],
) -> Result<(), CampaignError> {
    let first = &metrics[members[0]];
    let file = |p: usize| cols.dir().join(format!("rank-{}-p{p}.f64", members[0]));
    let all: Vec<usize> = (0..params.len()).collect();
    let mut means = Vec::with_capacity(all.len());
    for g in all.chunks(columns_at_once(first.count)) {
        let done: Vec<Option<f64>> = g
            .par_iter()
            .map(|&p| param_ranks(cols, p, &first.mask, &file(p)))
            .collect::<Result<_, _>>()?;
        means.extend(done);
        crate::report::output::fsops::release_freed_memory();
    }
    let mut ranked = Vec::new();
    let mut fallback = Vec::new();
    for (p, m) in means.into_iter().enumerate() {
        match m {
            Some(mean) => ranked.push((p, file(p), mean)),
            None => fallback.push(p),
        }
    }
    let pfiles: Vec<(PathBuf, f64)> = ranked.iter().map(|(_, f, m)| (f.clone(), *m)).collect();
    let mfiles: Vec<(PathBuf, f64)> = members
        .iter()
        .map(|&j| (metrics[j].file.clone().expect("ranked"), metrics[j].mean))
        .collect();
    let moments = accumulate(first.count, &pfiles, &mfiles)?;
    for (i, (p, file, _)) in ranked.iter().enumerate() {
        for (k, &j) in members.iter().enumerate() {
            rho[j][*p] = moments[i][k].rho();
        }
        let _ = std::fs::remove_file(file);
    }
    for p in fallback {
        let px = cols.param(p)?;
        for &j in members {
            rho[j][p] = spearman(&px, &cols.metric(metrics[j].column)?);
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::sensitivity::average_ranks;

    #[test]
    fn one_sort_gives_the_order_statistics_and_the_ranks_of_average_ranks() {
        let xs = [
            3.0,
            -0.0,
            0.0,
            2.5,
            -1e300,
            2.5,
            f64::MIN_POSITIVE,
            3.0,
            7.0,
            -2.0,
        ];
        let (order, sorted) = sort_once(&xs);
        let mut want = xs.to_vec();
        want.sort_by(f64::total_cmp);
        assert_eq!(
            sorted.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            want.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        assert_eq!(ranks_from_order(&order, &sorted), average_ranks(&xs));
    }
}
