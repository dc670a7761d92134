//! A finished chunk on disk: `chunk-<first plant>.csv` holds its rows of `plants.csv`
//! (written once, concatenated into `plants.csv` as they are), and `chunk-<first plant>.bin`
//! the same numbers in binary, one column after another, so that the aggregation reads
//! them without parsing text. The binary values are those the text was printed from; the
//! text is shortest round-trip, so parsing it would give the same bits (blank metric cells
//! of a diverged plant are NaN in both).
//!
//! `.bin` layout (little endian): `EDFJCK01`, rows (u64), columns (u64), 0 (u64); then each
//! column's `rows` f64 (the sampled parameters, then the metric columns); `rows` f64 of
//! `t_diverged` (NaN when none); `rows` flag bytes (bit 0 diverged, bit 1 `pass` given, bit 2
//! `pass`). A chunk counts as finished (for `--resume`) when its `.csv` has one line per
//! plant and its `.bin` has this exact size and header; the `.bin` is written first.

use crate::metric::{column_values, MetricColumn};
use crate::sim::metrics::RunMetrics;

const MAGIC: &[u8; 8] = b"EDFJCK01";
const HEADER: usize = 32;

/// Bytes of a `.bin` of `rows` plants and `cols` numeric columns.
pub fn size(rows: usize, cols: usize) -> usize {
    HEADER + 8 * rows * cols + 8 * rows + rows
}

/// Encodes one chunk: `params` row-major (`rows` × `n_params`), its metrics and passes.
pub fn encode(
    params: &[f64],
    n_params: usize,
    metrics: &[RunMetrics],
    passes: &[Option<bool>],
) -> Vec<u8> {
    let rows = metrics.len();
    let cols = n_params + MetricColumn::COUNT;
    let mut b = Vec::with_capacity(size(rows, cols));
    b.extend_from_slice(MAGIC);
    b.extend_from_slice(&(rows as u64).to_le_bytes());
    b.extend_from_slice(&(cols as u64).to_le_bytes());
    b.extend_from_slice(&0u64.to_le_bytes());
    for p in 0..n_params {
        for r in 0..rows {
            b.extend_from_slice(&params[r * n_params + p].to_le_bytes());
        }
    }
    let values: Vec<_> = metrics.iter().map(column_values).collect();
    for c in 0..MetricColumn::COUNT {
        for (m, v) in metrics.iter().zip(&values) {
            let x = if m.diverged { f64::NAN } else { v[c] };
            b.extend_from_slice(&x.to_le_bytes());
        }
    }
    for m in metrics {
        b.extend_from_slice(&m.t_diverged.unwrap_or(f64::NAN).to_le_bytes());
    }
    for (m, p) in metrics.iter().zip(passes) {
        let flags =
            (m.diverged as u8) | ((p.is_some() as u8) << 1) | (((*p == Some(true)) as u8) << 2);
        b.push(flags);
    }
    b
}

/// A decoded `.bin`, borrowing its bytes.
#[derive(Clone, Copy)]
pub struct Chunk<'a> {
    bytes: &'a [u8],
    /// Plants.
    pub rows: usize,
    /// Numeric columns.
    pub cols: usize,
}

impl<'a> Chunk<'a> {
    /// Checks the header and size for `rows` plants of `cols` columns.
    pub fn parse(bytes: &'a [u8], rows: usize, cols: usize) -> Option<Chunk<'a>> {
        (bytes.len() == size(rows, cols) && header_matches(bytes, rows, cols)).then_some(Chunk {
            bytes,
            rows,
            cols,
        })
    }

    /// Column `c`'s values as little-endian bytes.
    pub fn column_bytes(&self, c: usize) -> &'a [u8] {
        let at = HEADER + 8 * self.rows * c;
        &self.bytes[at..at + 8 * self.rows]
    }

    /// Column `c`, row `r`.
    pub fn value(&self, c: usize, r: usize) -> f64 {
        let at = HEADER + 8 * (self.rows * c + r);
        f64::from_le_bytes(self.bytes[at..at + 8].try_into().expect("8 bytes"))
    }

    /// Row `r`'s divergence time.
    pub fn t_diverged(&self, r: usize) -> Option<f64> {
        let at = HEADER + 8 * (self.rows * self.cols + r);
        let t = f64::from_le_bytes(self.bytes[at..at + 8].try_into().expect("8 bytes"));
        (!t.is_nan()).then_some(t)
    }

    fn flags(&self, r: usize) -> u8 {
        self.bytes[HEADER + 8 * (self.rows * self.cols + self.rows) + r]
    }

    /// Row `r` diverged.
    pub fn diverged(&self, r: usize) -> bool {
        flag_diverged(self.flags(r))
    }

    /// Row `r`'s `pass` (None without a spec).
    pub fn pass(&self, r: usize) -> Option<bool> {
        flag_pass(self.flags(r))
    }
}

/// Whether `head` (a chunk's bytes from the start, at least its header) has the magic and
/// names `rows` plants of `cols` columns.
fn header_matches(head: &[u8], rows: usize, cols: usize) -> bool {
    let word = |i: usize| {
        head.get(8 + 8 * i..16 + 8 * i)
            .map(|w| u64::from_le_bytes(w.try_into().expect("8 bytes")))
    };
    head.get(..8) == Some(&MAGIC[..])
        && word(0) == Some(rows as u64)
        && word(1) == Some(cols as u64)
}

fn flag_diverged(f: u8) -> bool {
    f & 1 != 0
}

fn flag_pass(f: u8) -> Option<bool> {
    (f & 2 != 0).then_some(f & 4 != 0)
}

/// A chunk's `.bin` read in pieces (one column's rows, the divergences and passes) rather
/// than whole, so that a reader gathering one column across chunks holds only that column.
pub struct ChunkFile {
    file: std::fs::File,
    rows: usize,
    cols: usize,
}

impl ChunkFile {
    /// Opens `path`; `None` unless it has the size and header of `rows` plants of `cols`
    /// columns (as [`Chunk::parse`] checks).
    pub fn open(path: &std::path::Path, rows: usize, cols: usize) -> std::io::Result<Option<Self>> {
        use std::os::unix::fs::FileExt;
        let file = std::fs::File::open(path)?;
        if file.metadata()?.len() != size(rows, cols) as u64 {
            return Ok(None);
        }
        let mut head = [0u8; HEADER];
        file.read_exact_at(&mut head, 0)?;
        Ok(header_matches(&head, rows, cols).then_some(ChunkFile { file, rows, cols }))
    }

    /// Appends column `c`'s values of rows `r` to `out`; only those of the rows `keep`
    /// accepts (by row index in `r`).
    pub fn column(
        &self,
        c: usize,
        r: std::ops::Range<usize>,
        keep: impl Fn(usize) -> bool,
        scratch: &mut Vec<u8>,
        out: &mut Vec<f64>,
    ) -> std::io::Result<()> {
        use std::os::unix::fs::FileExt;
        scratch.resize(8 * r.len(), 0);
        self.file
            .read_exact_at(scratch, (HEADER + 8 * (self.rows * c + r.start)) as u64)?;
        out.extend(
            scratch
                .chunks_exact(8)
                .enumerate()
                .filter(|(i, _)| keep(*i))
                .map(|(_, b)| f64::from_le_bytes(b.try_into().expect("8 bytes"))),
        );
        Ok(())
    }

    /// Appends rows `r`'s divergence flags, divergence times and passes.
    pub fn trailing(
        &self,
        r: std::ops::Range<usize>,
        diverged: &mut Vec<bool>,
        t_diverged: &mut Vec<Option<f64>>,
        pass: &mut Vec<Option<bool>>,
    ) -> std::io::Result<()> {
        use std::os::unix::fs::FileExt;
        let mut t = vec![0u8; 8 * r.len()];
        self.file.read_exact_at(
            &mut t,
            (HEADER + 8 * (self.rows * self.cols + r.start)) as u64,
        )?;
        let mut f = vec![0u8; r.len()];
        self.file.read_exact_at(
            &mut f,
            (HEADER + 8 * (self.rows * self.cols + self.rows) + r.start) as u64,
        )?;
        t_diverged.extend(t.chunks_exact(8).map(|b| {
            let t = f64::from_le_bytes(b.try_into().expect("8 bytes"));
            (!t.is_nan()).then_some(t)
        }));
        diverged.extend(f.iter().map(|&x| flag_diverged(x)));
        pass.extend(f.iter().map(|&x| flag_pass(x)));
        Ok(())
    }
}
