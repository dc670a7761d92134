//! Stage 1 of the aggregation: the rows of a campaign read once, in plant order, into the
//! staged `plants.csv` and one binary file per numeric column, while divergences, passes and
//! the worst plants are counted. `plants.parquet` ([`super::parquetfile`], row group by row
//! group): a shard's rows are encoded on a thread of their own a few batches behind the
//! stream; a run's own chunks are left to a [`ParquetJob`], which reads their `.bin` files
//! again beside the aggregation's statistics, so that its compression is off the stream's
//! path.
//!
//! Two kinds of input: a run's own chunks ([`Input::Chunk`]: the rows are copied into
//! `plants.csv` as they are and the numbers come from the chunk's binary file, with no text
//! parsed), and a shard's `plants.csv` ([`Input::Rows`]: header checked, every row parsed and
//! checked: plant indices contiguous, no duplicate, none missing, `pass` as the metrics and
//! the spec give it, a diverged plant without metrics and with its time). Both give the same
//! numbers, because the text is shortest round-trip (see [`super::chunkfile`]).

use super::chunkfile::{Chunk, ChunkFile};
use super::error::{io, CampaignError};
use super::parquetfile::{self, PlantsParquet};
use super::spec::Spec;
use super::table::{self, Row};
use super::CampaignPlan;
use crate::metric::{Metric, MetricColumn};
use crate::report::output::{fault, Staged};
use crate::report::summary::{Headline, PassRate, SpecThreshold, WorstPlant};
use std::io::{BufRead, BufReader, BufWriter, Read, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};

/// Number of worst plants kept in the summary and the report.
pub const WORST_PLANTS: usize = 10;
/// What ranks the worst plants of a campaign without a spec.
const UNSPECIFIED_RANKING: Metric = Metric::EUlt;

/// One source of rows.
pub enum Input {
    /// A shard's `plants.csv` (its header is checked against the expected one).
    Rows(PathBuf),
    /// A chunk of this run: its rows and its numbers ([`super::chunkfile`]).
    Chunk {
        /// The `.csv` (rows without a header).
        rows: PathBuf,
        /// The `.bin`.
        numbers: PathBuf,
        /// Its plants.
        plants: Range<usize>,
    },
}

/// What streaming the rows found.
pub struct Streamed {
    /// The numeric columns, one file each.
    pub columns: Columns,
    /// Diverged plants.
    pub diverged: usize,
    /// Plants that pass the spec.
    pub passes: usize,
    /// The worst plants.
    pub worst: Worst,
    /// `plants.parquet` still to write, when every input is a chunk of this run: the
    /// aggregation runs it beside its statistics ([`ParquetJob::run`]).
    pub parquet: Option<ParquetJob>,
}

/// `plants.parquet` of a run's own chunks, written from their `.bin` files (read again, so
/// that it need not keep pace with the stream) on a thread of the caller's: row group by row
/// group, each numeric column gathered from the group's chunks in turn, so that one column
/// of a row group is held (0.5 MB) instead of the whole group (18 MB).
pub struct ParquetJob {
    writer: PlantsParquet,
    chunks: Vec<(PathBuf, Range<usize>)>,
}

impl ParquetJob {
    /// Writes every row group in order, then the footer.
    pub fn run(self, plan: &CampaignPlan) -> Result<(), CampaignError> {
        let mut w = self.writer;
        let n_params = plan.dims();
        let cols = n_params + MetricColumn::COUNT;
        let (Some(first), Some(last)) = (self.chunks.first(), self.chunks.last()) else {
            return w.finish();
        };
        let (mut lo, end) = (first.1.start, last.1.end);
        let mut next = 0;
        let mut scratch = Vec::new();
        while lo < end {
            let hi = w.group_end(lo).min(end);
            // The chunks holding plants lo..hi, with the rows of each that are in it.
            let mut parts = Vec::new();
            while next < self.chunks.len() && self.chunks[next].1.start < hi {
                let (path, plants) = &self.chunks[next];
                let f = ChunkFile::open(path, plants.len(), cols)
                    .map_err(io(path))?
                    .ok_or_else(|| {
                        CampaignError::Mismatch(format!(
                            "{}: changed while the aggregation read it",
                            path.display()
                        ))
                    })?;
                let rows = lo.max(plants.start) - plants.start..hi.min(plants.end) - plants.start;
                parts.push((f, rows, path));
                if plants.end > hi {
                    break; // it continues in the next row group
                }
                next += 1;
            }
            let (mut diverged, mut t, mut pass) = (Vec::new(), Vec::new(), Vec::new());
            for (f, rows, path) in &parts {
                f.trailing(rows.clone(), &mut diverged, &mut t, &mut pass)
                    .map_err(io(path))?;
            }
            let diverged_rows = diverged.clone();
            w.write_columns(
                lo..hi,
                |k| plan.design(k),
                diverged,
                t,
                pass,
                &mut |c, out| {
                    let mut at = 0;
                    for (f, rows, path) in &parts {
                        let d = &diverged_rows[at..at + rows.len()];
                        // A diverged plant's metrics are null, not values.
                        f.column(
                            c,
                            rows.clone(),
                            |i| c < n_params || !d[i],
                            &mut scratch,
                            out,
                        )
                        .map_err(io(path))?;
                        at += rows.len();
                    }
                    Ok(())
                },
            )?;
            lo = hi;
        }
        w.finish()
    }
}

impl Streamed {
    /// The headline numbers.
    pub fn headline(&self, spec: &Spec, n: usize) -> Headline {
        let pass = (!spec.is_empty()).then(|| {
            let thresholds = spec
                .thresholds()
                .iter()
                .map(|t| SpecThreshold {
                    key: t.key(),
                    limit: t.limit,
                    unit: t.metric.unit().into(),
                })
                .collect();
            PassRate::new(thresholds, self.passes, n)
        });
        Headline {
            plants: n,
            diverged: self.diverged,
            spec: pass,
        }
    }
}

/// Copies the rows of `inputs` into the staged `plants.csv` and the column files in `dir`,
/// checking that they are the plants of `range`, each once, in order.
pub fn stream(
    stage: &Staged,
    dir: PathBuf,
    inputs: &[Input],
    plan: &CampaignPlan,
    range: &Range<usize>,
) -> Result<Streamed, CampaignError> {
    let params = &plan.columns();
    let header = table::header_with_design(params, plan.saltelli_base().is_some());
    let plants_path = stage.path("plants.csv");
    fault::io("stage").map_err(io(&plants_path))?;
    let file = std::fs::File::create(&plants_path).map_err(io(&plants_path))?;
    let mut csv = BufWriter::with_capacity(1 << 18, file);
    writeln!(csv, "{header}").map_err(io(&plants_path))?;
    let parquet = PlantsParquet::create(
        &stage.path(parquetfile::FILE),
        params,
        plan.saltelli_base().is_some(),
    )?;
    let mut s = Streamed {
        columns: Columns::new(dir, params.len())?,
        diverged: 0,
        passes: 0,
        worst: Worst { rows: Vec::new() },
        parquet: None,
    };
    let chunks: Option<Vec<(PathBuf, Range<usize>)>> = inputs
        .iter()
        .map(|i| match i {
            Input::Chunk {
                numbers, plants, ..
            } => Some((numbers.clone(), plants.clone())),
            Input::Rows(_) => None,
        })
        .collect();
    if let Some(chunks) = chunks {
        // A run's chunks: plants.parquet later, from the chunks' files, beside the
        // statistics.
        let mut out = Sinks { csv, parquet: None };
        stream_inputs(&mut s, &mut out, inputs, &header, plan, range)?;
        out.csv.flush().map_err(io(&plants_path))?;
        s.columns.finish()?;
        s.parquet = Some(ParquetJob {
            writer: parquet,
            chunks,
        });
        return Ok(s);
    }
    // A shard's rows: plants.parquet is encoded and compressed on a thread of its own, a
    // few batches of rows behind.
    let (tx, rx) = std::sync::mpsc::sync_channel::<ParquetRows>(PARQUET_QUEUE);
    let (streamed, written) = std::thread::scope(|scope| {
        let writer = scope.spawn(move || write_parquet(parquet, rx, plan));
        let mut out = Sinks {
            csv,
            parquet: Some(tx),
        };
        let streamed = stream_inputs(&mut s, &mut out, inputs, &header, plan, range);
        drop(out.parquet.take());
        let streamed = streamed.and_then(|()| out.csv.flush().map_err(io(&plants_path)));
        (
            streamed,
            writer.join().expect("the Parquet writer does not panic"),
        )
    });
    // A failed Parquet writer stops the stream (its channel closes): report its error.
    written?;
    streamed?;
    s.columns.finish()?;
    Ok(s)
}

/// Batches of rows in flight to the Parquet writer.
const PARQUET_QUEUE: usize = 4;
/// Rows of a shard's `plants.csv` per batch to the Parquet writer.
const PARQUET_BATCH: usize = 4096;

/// Rows on their way to `plants.parquet`.
enum ParquetRows {
    /// A chunk's `.bin` and its plants.
    Chunk(Vec<u8>, Range<usize>),
    /// Parsed rows of a shard.
    Rows(Vec<Row>),
}

/// The Parquet writer's thread: the rows in order into `w`, then the footer.
fn write_parquet(
    mut w: PlantsParquet,
    rx: std::sync::mpsc::Receiver<ParquetRows>,
    plan: &CampaignPlan,
) -> Result<(), CampaignError> {
    let n_params = plan.dims();
    let cols = n_params + MetricColumn::COUNT;
    for batch in rx {
        match batch {
            ParquetRows::Chunk(bytes, plants) => {
                let chunk = Chunk::parse(&bytes, plants.len(), cols)
                    .expect("a chunk checked by the stream");
                push_chunk(&mut w, &chunk, plants, plan)?;
            }
            ParquetRows::Rows(rows) => {
                for row in rows {
                    w.push(
                        row.plant,
                        row.design.clone(),
                        |c| match c.checked_sub(n_params) {
                            None => row.params[c],
                            Some(m) => row.metrics[m],
                        },
                        row.diverged,
                        row.t_diverged,
                        row.pass,
                    )?;
                }
            }
        }
    }
    w.finish()
}

/// A chunk's rows into `plants.parquet`.
fn push_chunk(
    w: &mut PlantsParquet,
    chunk: &Chunk<'_>,
    plants: Range<usize>,
    plan: &CampaignPlan,
) -> Result<(), CampaignError> {
    for (r, plant) in plants.enumerate() {
        w.push(
            plant,
            plan.design(plant),
            |c| chunk.value(c, r),
            chunk.diverged(r),
            chunk.t_diverged(r),
            chunk.pass(r),
        )?;
    }
    Ok(())
}

/// The stream's loop over the inputs (see [`stream`]).
fn stream_inputs(
    s: &mut Streamed,
    out: &mut Sinks,
    inputs: &[Input],
    header: &str,
    plan: &CampaignPlan,
    range: &Range<usize>,
) -> Result<(), CampaignError> {
    let mut expected = range.start;
    for input in inputs {
        match input {
            Input::Rows(path) => stream_rows(s, out, path, header, plan, range, &mut expected)?,
            Input::Chunk {
                rows,
                numbers,
                plants,
            } => {
                if plants.start != expected {
                    return Err(CampaignError::Mismatch(format!(
                        "{}: holds plants {}..{}, expected {expected} next",
                        rows.display(),
                        plants.start,
                        plants.end
                    )));
                }
                stream_chunk(s, out, rows, numbers, plants, plan)?;
                expected = plants.end;
            }
        }
    }
    if expected != range.end {
        return Err(CampaignError::Mismatch(format!(
            "plants {expected}..{} are missing",
            range.end
        )));
    }
    Ok(())
}

/// Where the rows go: `plants.csv` (as text) and the thread writing `plants.parquet`
/// (none when it is written later, from the chunks' files: [`ParquetJob`]).
struct Sinks {
    csv: BufWriter<std::fs::File>,
    parquet: Option<std::sync::mpsc::SyncSender<ParquetRows>>,
}

impl Sinks {
    /// Hands rows to the Parquet writer, if it takes them from the stream; an error when
    /// it has stopped (its own error is the one [`stream`] reports).
    fn parquet(&self, rows: ParquetRows) -> Result<(), CampaignError> {
        match &self.parquet {
            Some(tx) => tx
                .send(rows)
                .map_err(|_| CampaignError::Mismatch("the plants.parquet writer stopped".into())),
            None => Ok(()),
        }
    }
}

/// One chunk of this run: rows copied, numbers appended column by column.
fn stream_chunk(
    s: &mut Streamed,
    out: &mut Sinks,
    rows: &Path,
    numbers: &Path,
    plants: &Range<usize>,
    plan: &CampaignPlan,
) -> Result<(), CampaignError> {
    let (n_params, spec) = (plan.dims(), plan.spec());
    // Concatenated by the kernel where it can (copy_file_range), not through memory.
    out.csv.flush().map_err(io(rows))?;
    let mut src = std::fs::File::open(rows).map_err(io(rows))?;
    std::io::copy(&mut src, out.csv.get_mut()).map_err(io(rows))?;
    let bytes = std::fs::read(numbers).map_err(io(numbers))?;
    let cols = n_params + MetricColumn::COUNT;
    let chunk = Chunk::parse(&bytes, plants.len(), cols).ok_or_else(|| {
        CampaignError::Mismatch(format!(
            "{}: not the numbers of plants {}..{} (damaged or of another run)",
            numbers.display(),
            plants.start,
            plants.end
        ))
    })?;
    for c in 0..cols {
        s.columns.append(c, chunk.column_bytes(c))?;
    }
    let chunk = &chunk;
    let metric = |r: usize| move |c: usize| chunk.value(n_params + c, r);
    for (r, plant) in plants.clone().enumerate() {
        let diverged = chunk.diverged(r);
        let pass = chunk.pass(r);
        s.diverged += diverged as usize;
        s.passes += (pass == Some(true)) as usize;
        let key = Key {
            diverged,
            t_diverged: chunk.t_diverged(r),
            score: score(metric(r), spec),
        };
        s.worst.offer(key, || Row {
            plant,
            params: (0..n_params).map(|p| chunk.value(p, r)).collect(),
            metrics: std::array::from_fn(metric(r)),
            diverged,
            t_diverged: key.t_diverged,
            pass,
            design: None,
        });
    }
    out.parquet(ParquetRows::Chunk(bytes, plants.clone()))
}

/// A shard's `plants.csv`: header and every row checked (a `saltelli` row's `design` and
/// `base` too).
fn stream_rows(
    s: &mut Streamed,
    out: &mut Sinks,
    path: &Path,
    header: &str,
    plan: &CampaignPlan,
    range: &Range<usize>,
    expected: &mut usize,
) -> Result<(), CampaignError> {
    let spec = plan.spec();
    let n_params = plan.dims();
    let design = plan.saltelli_base().is_some();
    let f = std::fs::File::open(path).map_err(io(path))?;
    let mut lines = BufReader::with_capacity(1 << 18, f).lines();
    check_header(&mut lines, path, header)?;
    let mut batch = Vec::with_capacity(PARQUET_BATCH);
    for (ln, line) in lines.enumerate() {
        let line = line.map_err(io(path))?;
        if line.is_empty() {
            continue;
        }
        let row = table::parse_row_with_design(&line, n_params, design).map_err(|e| {
            CampaignError::Mismatch(format!("{} line {}: {e}", path.display(), ln + 2))
        })?;
        check_plant(&row, *expected, range, path)?;
        check_row(&row, spec, path)?;
        check_design(&row, plan, path)?;
        *expected += 1;
        out.csv
            .write_all(line.as_bytes())
            .and_then(|_| out.csv.write_all(b"\n"))
            .map_err(io(path))?;
        s.columns.push(
            row.params
                .iter()
                .copied()
                .chain(row.metrics.iter().copied()),
        )?;
        s.diverged += row.diverged as usize;
        s.passes += (row.pass == Some(true)) as usize;
        let key = Key {
            diverged: row.diverged,
            t_diverged: row.t_diverged,
            score: score(|c| row.metrics[c], spec),
        };
        s.worst.offer(key, || row.clone());
        batch.push(row);
        if batch.len() == PARQUET_BATCH {
            out.parquet(ParquetRows::Rows(std::mem::take(&mut batch)))?;
        }
    }
    out.parquet(ParquetRows::Rows(batch))
}

fn check_header(
    lines: &mut std::io::Lines<BufReader<std::fs::File>>,
    path: &Path,
    header: &str,
) -> Result<(), CampaignError> {
    let h = lines
        .next()
        .transpose()
        .map_err(io(path))?
        .unwrap_or_default();
    if h.trim_end() == header {
        Ok(())
    } else {
        Err(CampaignError::Mismatch(format!(
            "{}: its columns differ from this campaign's ({h} vs {header})",
            path.display()
        )))
    }
}

/// The next row must be plant `expected`, inside `range`.
fn check_plant(
    row: &Row,
    expected: usize,
    range: &Range<usize>,
    path: &Path,
) -> Result<(), CampaignError> {
    if row.plant < expected {
        return Err(CampaignError::Mismatch(format!(
            "plant {} appears twice (again in {})",
            row.plant,
            path.display()
        )));
    }
    if row.plant > expected {
        return Err(CampaignError::Mismatch(format!(
            "plants {expected}..{} are missing (next found: {} in {})",
            row.plant,
            row.plant,
            path.display()
        )));
    }
    if row.plant >= range.end {
        return Err(CampaignError::Mismatch(format!(
            "plant {} is outside the campaign's plants {}..{}",
            row.plant, range.start, range.end
        )));
    }
    Ok(())
}

/// A row must be consistent: a diverged plant has a divergence time and no metrics, any
/// other plant has no divergence time, and `pass` is what its metrics and the spec give.
fn check_row(row: &Row, spec: &Spec, path: &Path) -> Result<(), CampaignError> {
    let bad = |why: String| {
        CampaignError::Mismatch(format!(
            "{}: plant {}: {why}; the file was not written by edfj-mc or was edited",
            path.display(),
            row.plant
        ))
    };
    if row.diverged && row.metrics.iter().any(|v| !v.is_nan()) {
        return Err(bad("marked diverged but it has metrics".into()));
    }
    if row.diverged != row.t_diverged.is_some() {
        return Err(bad(format!(
            "diverged = {} but t_diverged is {}",
            row.diverged,
            if row.t_diverged.is_some() {
                "set"
            } else {
                "blank"
            }
        )));
    }
    let expected = (!spec.is_empty()).then(|| spec.passes_columns(&row.metrics, row.diverged));
    if row.pass != expected {
        let word = |p: Option<bool>| p.map_or("blank".to_string(), |b| b.to_string());
        return Err(bad(format!(
            "pass is {}, but its metrics and the scenario's [spec] give {}",
            word(row.pass),
            word(expected)
        )));
    }
    Ok(())
}

/// A `saltelli` row's `design` and `base` must be its plant's (and other rows have none).
fn check_design(row: &Row, plan: &CampaignPlan, path: &Path) -> Result<(), CampaignError> {
    let want = plan.design(row.plant);
    if row.design == want {
        return Ok(());
    }
    Err(CampaignError::Mismatch(format!(
        "{}: plant {}: design {:?}, but the campaign's Saltelli design gives {:?}; the file was not written by edfj-mc or was edited",
        path.display(),
        row.plant,
        row.design,
        want
    )))
}

impl super::analysis::ColumnSource for Columns {
    fn param(&self, p: usize) -> Result<Vec<f64>, CampaignError> {
        Columns::param(self, p)
    }
    fn param_prefix(&self, p: usize, rows: usize) -> Result<Vec<f64>, CampaignError> {
        self.load_prefix(p, rows)
    }
    fn metric_prefix(&self, c: MetricColumn, rows: usize) -> Result<Vec<f64>, CampaignError> {
        self.load_prefix(self.params + c.index(), rows)
    }
    fn metric(&self, c: MetricColumn) -> Result<Vec<f64>, CampaignError> {
        Columns::metric(self, c)
    }
}

/// Column files of the numeric columns: the sampled parameters, then the metric columns.
pub struct Columns {
    dir: PathBuf,
    params: usize,
    writers: Vec<BufWriter<std::fs::File>>,
}

impl Columns {
    fn new(dir: PathBuf, params: usize) -> Result<Self, CampaignError> {
        std::fs::create_dir_all(&dir).map_err(io(&dir))?;
        let writers = (0..params + MetricColumn::COUNT)
            .map(|i| {
                let p = dir.join(format!("{i}.f64"));
                std::fs::File::create(&p)
                    .map(|f| BufWriter::with_capacity(1 << 14, f))
                    .map_err(io(&p))
            })
            .collect::<Result<_, _>>()?;
        Ok(Self {
            dir,
            params,
            writers,
        })
    }
    fn push(&mut self, values: impl Iterator<Item = f64>) -> Result<(), CampaignError> {
        for (w, v) in self.writers.iter_mut().zip(values) {
            w.write_all(&v.to_le_bytes()).map_err(io(&self.dir))?;
        }
        Ok(())
    }
    fn append(&mut self, c: usize, bytes: &[u8]) -> Result<(), CampaignError> {
        self.writers[c].write_all(bytes).map_err(io(&self.dir))
    }
    fn finish(&mut self) -> Result<(), CampaignError> {
        for w in &mut self.writers {
            w.flush().map_err(io(&self.dir))?;
        }
        self.writers.clear();
        Ok(())
    }
    fn load(&self, i: usize) -> Result<Vec<f64>, CampaignError> {
        self.load_prefix(i, usize::MAX)
    }
    /// The first `rows` values of column `i` (all when it has fewer), read straight into
    /// memory of their own size.
    fn load_prefix(&self, i: usize, rows: usize) -> Result<Vec<f64>, CampaignError> {
        let p = self.dir.join(format!("{i}.f64"));
        let mut f = std::fs::File::open(&p).map_err(io(&p))?;
        let len = (f.metadata().map_err(io(&p))?.len() / 8) as usize;
        let mut v = vec![0.0f64; len.min(rows)];
        f.read_exact(bytemuck::cast_slice_mut(&mut v))
            .map_err(io(&p))?;
        // The file is little endian (a no-op on little-endian machines).
        for x in &mut v {
            *x = f64::from_bits(u64::from_le(x.to_bits()));
        }
        Ok(v)
    }
    /// Every `stride`th value of column `i` from the first (`load(i)` stepped by
    /// `stride`), read through a small buffer rather than the whole column.
    fn load_strided(&self, i: usize, stride: usize) -> Result<Vec<f64>, CampaignError> {
        let p = self.dir.join(format!("{i}.f64"));
        let f = std::fs::File::open(&p).map_err(io(&p))?;
        let len = f.metadata().map_err(io(&p))?.len() as usize / 8;
        let stride = stride.max(1);
        let mut out = Vec::with_capacity(len.div_ceil(stride));
        let mut r = BufReader::with_capacity(1 << 16, f);
        let mut block = vec![0u8; 8 * stride.min(1 << 13)];
        let mut at = 0;
        while at < len {
            // The values at..at + take, of which the first is kept.
            let take = stride.min(len - at);
            let mut left = take;
            let mut first = true;
            while left > 0 {
                let now = left.min(block.len() / 8);
                r.read_exact(&mut block[..8 * now]).map_err(io(&p))?;
                if first {
                    out.push(f64::from_le_bytes(block[..8].try_into().expect("8 bytes")));
                    first = false;
                }
                left -= now;
            }
            at += take;
        }
        Ok(out)
    }
    /// Sampled parameter `p` (in the order of the campaign's columns).
    pub fn param(&self, p: usize) -> Result<Vec<f64>, CampaignError> {
        self.load(p)
    }
    /// Every `stride`th value of sampled parameter `p`, from the first.
    pub fn param_strided(&self, p: usize, stride: usize) -> Result<Vec<f64>, CampaignError> {
        self.load_strided(p, stride)
    }
    /// Every `stride`th value of metric column `c`, from the first.
    pub fn metric_strided(
        &self,
        c: MetricColumn,
        stride: usize,
    ) -> Result<Vec<f64>, CampaignError> {
        self.load_strided(self.params + c.index(), stride)
    }
    /// Metric column `c`.
    pub fn metric(&self, c: MetricColumn) -> Result<Vec<f64>, CampaignError> {
        self.load(self.params + c.index())
    }
    /// The directory of the column files (also the place for scratch files).
    pub fn dir(&self) -> &Path {
        &self.dir
    }
}

/// What orders the worst plants: diverged first (earliest first), then the score.
#[derive(Clone, Copy, Debug)]
struct Key {
    diverged: bool,
    t_diverged: Option<f64>,
    score: f64,
}

/// The worst plants seen so far, worst first, with their order keys.
pub struct Worst {
    rows: Vec<(Row, Key)>,
}

impl Worst {
    /// `a` is worse than `b`: diverged plants by earliest divergence, then by score.
    fn worse(a: &Key, b: &Key) -> bool {
        match (a.diverged, b.diverged) {
            (true, false) => true,
            (false, true) => false,
            (true, true) => a.t_diverged.unwrap_or(0.0) < b.t_diverged.unwrap_or(0.0),
            (false, false) => a.score > b.score,
        }
    }
    /// Offers a plant; its row is built only when it enters the list.
    fn offer(&mut self, key: Key, row: impl FnOnce() -> Row) {
        let pos = self
            .rows
            .iter()
            .position(|(_, k)| Self::worse(&key, k))
            .unwrap_or(self.rows.len());
        if pos < WORST_PLANTS {
            self.rows.insert(pos, (row(), key));
            self.rows.truncate(WORST_PLANTS);
        }
    }
    /// The summary's entries, parameters named by `params`.
    pub fn entries(&self, params: &[String]) -> Vec<WorstPlant> {
        self.rows
            .iter()
            .map(|(r, k)| WorstPlant {
                plant: r.plant,
                diverged: r.diverged,
                t_diverged: r.t_diverged,
                score: (!r.diverged && k.score.is_finite()).then_some(k.score),
                parameters: params
                    .iter()
                    .cloned()
                    .zip(r.params.iter().copied())
                    .collect(),
                metrics: MetricColumn::all()
                    .zip(r.metrics.iter().map(|v| v.is_finite().then_some(*v)))
                    .collect(),
            })
            .collect()
    }
}

/// The worst-plant score of metric column values `m` (by column index): the largest
/// metric/limit ratio over the spec's thresholds, or without a spec the largest
/// [`UNSPECIFIED_RANKING`] over the joints.
fn score(m: impl Fn(usize) -> f64, spec: &Spec) -> f64 {
    if spec.is_empty() {
        return UNSPECIFIED_RANKING
            .columns()
            .map(|c| m(c.index()))
            .fold(f64::NEG_INFINITY, f64::max);
    }
    let mut s = f64::NEG_INFINITY;
    for t in spec.thresholds() {
        for c in t.columns() {
            s = s.max(m(c.index()) / t.limit);
        }
    }
    s
}

/// How the worst plants are ranked, in words.
pub fn ranked_by(spec: &Spec) -> String {
    if spec.is_empty() {
        format!(
            "diverged first (earliest first), then the largest {} over the joints",
            UNSPECIFIED_RANKING.name()
        )
    } else {
        "diverged first (earliest first), then the largest metric/limit ratio over the [spec] thresholds".into()
    }
}
