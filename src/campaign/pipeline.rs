//! The chunks of a run as a bounded pipeline of three threads, so that the host's work
//! overlaps the backend's: while the backend integrates batch k (the calling thread), a
//! preparer samples and builds the parameters of batch k+1 (on the rayon pool), and a writer
//! formats and writes the chunk files of batch k−1 ([`super::chunkfile`]). Batches are
//! handed over through rendezvous channels, so at most one batch waits at each stage and
//! memory stays bounded by a few batches. The same pipeline serves every backend.
//!
//! The first error (an invalid plant, the backend, a full disk) stops every stage; chunk
//! files already written stay, for `--resume`.

use super::chunkfile;
use super::error::{io, CampaignError};
use super::{table, Campaign};
use crate::backend::{Backend, BackendError};
use crate::model::params::RunParams;
use crate::report::output::fault;
use crate::report::output::fsops::write_renamed_at;
use crate::sim::metrics::RunMetrics;
use rayon::prelude::*;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::mpsc::sync_channel;
use std::time::{Duration, Instant};

/// Where the pipeline spent its time (each stage's busy time; they overlap).
#[derive(Clone, Copy, Debug, Default)]
pub struct Timing {
    /// The validation pre-pass (every plant sampled and checked, before the pipeline).
    pub validate: Duration,
    /// Sampling and building parameters.
    pub prepare: Duration,
    /// The backend's calls.
    pub integrate: Duration,
    /// Formatting and writing chunk files.
    pub write: Duration,
    /// The whole pipeline.
    pub wall: Duration,
}

/// The `.csv` and `.bin` files of the chunk starting at plant `start`.
pub fn chunk_paths(work: &Path, start: usize) -> (PathBuf, PathBuf) {
    (
        work.join(format!("chunk-{start:012}.csv")),
        work.join(format!("chunk-{start:012}.bin")),
    )
}

/// One backend call's plants.
struct Batch {
    chunks: Vec<Range<usize>>,
    /// Sampled values, row-major.
    values: Vec<f64>,
    params: Vec<RunParams>,
}

/// A batch integrated.
struct Done {
    chunks: Vec<Range<usize>>,
    values: Vec<f64>,
    metrics: Vec<RunMetrics>,
}

/// Samples and builds the parameters of `chunks` (in parallel, straight into the batch).
fn prepare(c: &Campaign, chunks: &[Range<usize>]) -> Result<Batch, CampaignError> {
    // The chunks of one call need not be contiguous (some may be finished already).
    let plants: Vec<usize> = chunks.iter().flat_map(|r| r.clone()).collect();
    let dims = c.plan.dims();
    let mut values = vec![0.0; plants.len() * dims];
    let params = if dims == 0 {
        plants
            .par_iter()
            .map(|&k| Ok(c.plant(k)?.1))
            .collect::<Result<Vec<RunParams>, CampaignError>>()?
    } else {
        values
            .par_chunks_mut(dims)
            .zip(plants.par_iter())
            .map(|(slot, &k)| {
                let (v, p) = c.plant(k)?;
                slot.copy_from_slice(&v);
                Ok(p)
            })
            .collect::<Result<Vec<RunParams>, CampaignError>>()?
    };
    Ok(Batch {
        chunks: chunks.to_vec(),
        values,
        params,
    })
}

/// Writes the chunks of `d` (text then binary of each, both atomic); `written` counts the
/// chunks written by this run (the fault hook's numbering).
fn write(c: &Campaign, work: &Path, d: &Done, written: &mut usize) -> Result<(), CampaignError> {
    let spec = c.plan.spec();
    let dims = c.plan.dims();
    let mut i = 0;
    for r in &d.chunks {
        let n = r.len();
        let metrics = &d.metrics[i..i + n];
        let values = &d.values[i * dims..(i + n) * dims];
        let passes: Vec<Option<bool>> = metrics
            .iter()
            .map(|m| (!spec.is_empty()).then(|| spec.passes(m)))
            .collect();
        let mut text = String::with_capacity(n * (16 * (dims + 18)));
        for (j, k) in r.clone().enumerate() {
            table::write_row_with_design(
                &mut text,
                k,
                c.plan.design(k).as_ref(),
                &values[j * dims..(j + 1) * dims],
                &metrics[j],
                passes[j],
            );
        }
        let bin = chunkfile::encode(values, dims, metrics, &passes);
        let (csv_path, bin_path) = chunk_paths(work, r.start);
        *written += 1;
        let name = format!("chunk-{written}");
        // Not flushed to disk one by one: `--resume` checks each chunk's files.
        write_renamed_at(&bin_path, &bin, &name).map_err(io(&bin_path))?;
        write_renamed_at(&csv_path, text.as_bytes(), &name).map_err(io(&csv_path))?;
        fault::point(&format!("after-{name}"));
        i += n;
    }
    Ok(())
}

/// Runs `calls` (each a list of chunks for one backend call) through the pipeline, writing
/// each chunk into `work`; `progress` is told the plants written.
pub fn run(
    c: &Campaign,
    backend: &dyn Backend,
    work: &Path,
    calls: &[Vec<Range<usize>>],
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Timing, CampaignError> {
    let start = Instant::now();
    let (prep_tx, prep_rx) = sync_channel::<Result<Batch, CampaignError>>(0);
    let (done_tx, done_rx) = sync_channel::<Done>(0);
    let (timing, written) = std::thread::scope(|scope| {
        let preparer = scope.spawn(move || {
            let mut busy = Duration::ZERO;
            for call in calls {
                let t = Instant::now();
                let b = prepare(c, call);
                busy += t.elapsed();
                let failed = b.is_err();
                if prep_tx.send(b).is_err() || failed {
                    break;
                }
            }
            busy
        });
        let writer = scope.spawn(move || -> Result<Duration, CampaignError> {
            let mut busy = Duration::ZERO;
            let mut written = 0;
            for d in done_rx {
                let t = Instant::now();
                write(c, work, &d, &mut written)?;
                busy += t.elapsed();
                progress(d.metrics.len() as u64);
            }
            Ok(busy)
        });
        let integrated = integrate(backend, prep_rx, done_tx);
        let written = writer.join().expect("the writer thread does not panic");
        let prepare = preparer.join().expect("the preparer thread does not panic");
        let integrate_time = integrated.as_ref().map_or(Duration::ZERO, |t| *t);
        (
            integrated.map(|_| Timing {
                prepare,
                integrate: integrate_time,
                ..Timing::default()
            }),
            written,
        )
    });
    // A failed write stops the integration early (its channel closes): report the write.
    let write_time = written?;
    let mut timing = timing?;
    timing.write = write_time;
    timing.wall = start.elapsed();
    Ok(timing)
}

/// The calling thread's stage: each prepared batch through the backend, then on to the
/// writer. Stops at the first error (its own or the preparer's) or when the writer stops.
fn integrate(
    backend: &dyn Backend,
    prep_rx: std::sync::mpsc::Receiver<Result<Batch, CampaignError>>,
    done_tx: std::sync::mpsc::SyncSender<Done>,
) -> Result<Duration, CampaignError> {
    let mut busy = Duration::ZERO;
    for b in prep_rx {
        let b = b?;
        let t = Instant::now();
        let metrics = backend.run_chunk(&b.params)?;
        busy += t.elapsed();
        if metrics.len() != b.params.len() {
            return Err(BackendError::Gpu(format!(
                "backend returned {} results for {} plants",
                metrics.len(),
                b.params.len()
            ))
            .into());
        }
        drop(b.params);
        let done = Done {
            chunks: b.chunks,
            values: b.values,
            metrics,
        };
        if done_tx.send(done).is_err() {
            break; // the writer failed: its error is the one reported
        }
    }
    Ok(busy)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::backend::Precision;
    use crate::campaign::chunkfile::Chunk;
    use crate::metric::MetricColumn;
    use crate::sim::run::RunOutput;

    /// Metrics made up from the plant (its first mass), and the batch sizes it was given.
    struct Fake(std::sync::Mutex<Vec<usize>>);

    impl Backend for Fake {
        fn name(&self) -> &'static str {
            "cpu"
        }
        fn device(&self) -> String {
            "fake".into()
        }
        fn precision(&self) -> Precision {
            Precision::F64
        }
        fn run_chunk(&self, plants: &[RunParams]) -> Result<Vec<RunMetrics>, BackendError> {
            self.0.lock().unwrap().push(plants.len());
            Ok(plants
                .iter()
                .map(|p| {
                    let m = p.actual.arm.mass[0];
                    RunMetrics {
                        e_max: [m; 3],
                        e_ult: [m / 10.0; 3],
                        e_rms: [m / 100.0; 3],
                        u_max: [m * 100.0; 3],
                        i_max: [m * 10.0; 3],
                        g_hat_end: [0.0; 3],
                        diverged: m > 2.0,
                        t_diverged: (m > 2.0).then_some(0.001),
                        steps: 1,
                    }
                })
                .collect())
        }
        fn simulate_traced(&self, _: &RunParams, _: usize) -> Result<RunOutput, BackendError> {
            unreachable!()
        }
    }

    /// Calls of several chunks, not contiguous (as after a resume): each chunk's files hold
    /// exactly its plants, the rows as `table::row` writes them and the same numbers.
    #[test]
    fn batches_of_separate_chunks_write_each_chunk_whole() {
        let s = crate::scenario::load_str(
            crate::scenario::PAPER_MC_TOML,
            "paper-mc",
            &["sampling.plants=24".into()],
        )
        .unwrap();
        let c = Campaign::from_scenario(s, Path::new("paper-mc.toml")).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let calls = vec![vec![0..4, 8..12], vec![16..20]];
        let fake = Fake(Default::default());
        run(&c, &fake, dir.path(), &calls, &|_| {}).unwrap();
        assert_eq!(
            *fake.0.lock().unwrap(),
            [8, 4],
            "one backend call per batch"
        );
        let dims = c.plan.dims();
        for r in [0..4, 8..12, 16..20] {
            let (csv, bin) = chunk_paths(dir.path(), r.start);
            let text = std::fs::read_to_string(csv).unwrap();
            let bytes = std::fs::read(bin).unwrap();
            let chunk = Chunk::parse(&bytes, r.len(), dims + MetricColumn::COUNT).unwrap();
            let mut want = String::new();
            for (i, k) in r.clone().enumerate() {
                let (values, p) = c.plant(k).unwrap();
                let m = fake.run_chunk(std::slice::from_ref(&p)).unwrap().remove(0);
                let pass = Some(c.plan.spec().passes(&m));
                want.push_str(&table::row(k, &values, &m, pass));
                for (d, v) in values.iter().enumerate() {
                    assert_eq!(chunk.value(d, i).to_bits(), v.to_bits());
                }
                assert_eq!((chunk.diverged(i), chunk.pass(i)), (m.diverged, pass));
                assert_eq!(chunk.t_diverged(i), m.t_diverged);
                let e = chunk.value(dims, i);
                assert!(if m.diverged {
                    e.is_nan()
                } else {
                    e == m.e_max[0]
                });
            }
            assert_eq!(text, want, "chunk {r:?}");
        }
        assert!(
            !chunk_paths(dir.path(), 4).0.exists(),
            "chunk 4..8 was not asked for"
        );
    }
}
