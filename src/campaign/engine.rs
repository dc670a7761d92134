//! The campaign engine (`run`): sample → simulate a chunk on a backend → write the chunk →
//! aggregate.
//!
//! Plants are processed in chunks of fixed size aligned to the global plant index. Each
//! finished chunk is written atomically to `OUT/.partial/chunk-<first plant>.csv`, so a run
//! killed at any moment can be continued with `--resume` without recomputing finished chunks.
//! When every chunk is done, the chunks are concatenated into `plants.csv` and the
//! aggregates (`summary.json`, `histograms/`, `report.html`) are computed from that file;
//! everything is staged and moved into `OUT` at the end, never clobbering an earlier result
//! unless `--force` was given. Memory is bounded by the chunk size while simulating.
//!
//! [`run`] goes through four steps: [`RunPlan::new`] (the plant range, the chunk size and
//! the run's identity), [`prepare_output`] (what the output directory holds decides between
//! a fresh run, a resumed one, nothing to do, or a refusal), [`compute_chunks`] and
//! [`finish`] (aggregation, `scenario.toml`, `manifest.json`, commit).

use super::aggregate::{self, Input};
use super::error::{io, CampaignError};
use super::manifest::{self, Command, Coverage, Manifest, RunRecord};
use super::shard::Shard;
use super::{table, Campaign};
use crate::backend::{Backend, BackendError};
use crate::report::html::RunInfo;
use crate::report::output::{check_writable, write_atomic, Staged, RESULT_MARKERS};
use crate::report::summary::Headline;
use rayon::prelude::*;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// How to run a campaign.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Output directory.
    pub out: PathBuf,
    /// The shard to run.
    pub shard: Shard,
    /// Overwrite earlier results or an interrupted run.
    pub force: bool,
    /// Continue an interrupted run in `out`.
    pub resume: bool,
    /// Plants per chunk (default: the backend's preference).
    pub chunk: Option<usize>,
    /// Show a progress bar (only on a terminal).
    pub progress: bool,
}

/// What a finished run reports.
#[derive(Debug)]
pub struct RunReport {
    /// The output directory.
    pub out: PathBuf,
    /// Plants covered by this run (its shard).
    pub plants: Range<usize>,
    /// Chunks computed now.
    pub chunks_computed: usize,
    /// Chunks found finished from an interrupted run.
    pub chunks_resumed: usize,
    /// The headline numbers.
    pub aggregated: Headline,
    /// Wall time of the simulation and aggregation (s).
    pub wall_s: f64,
    /// The run was already complete (`--resume` on a finished output).
    pub already_complete: bool,
}

/// The interrupted run's identity, in `OUT/.partial/progress.json`.
#[derive(serde::Serialize, serde::Deserialize, PartialEq, Debug)]
struct Progress {
    scenario_sha256: String,
    first_plant: usize,
    end_plant: usize,
    chunk: usize,
    backend: String,
    precision: String,
}

const PARTIAL: &str = ".partial";
/// Default upper bound on the number of chunks of one run (and so of files in `.partial/`).
pub const MAX_CHUNKS: usize = 4096;

fn chunk_path(partial: &Path, start: usize) -> PathBuf {
    partial.join(format!("chunk-{start:012}.csv"))
}

/// Chunks of a plant range, aligned to multiples of `chunk` in the global plant index.
pub fn chunks(range: Range<usize>, chunk: usize) -> Vec<Range<usize>> {
    let mut out = Vec::new();
    let mut lo = range.start;
    while lo < range.end {
        let hi = ((lo / chunk + 1) * chunk).min(range.end);
        out.push(lo..hi);
        lo = hi;
    }
    out
}

fn count_lines(path: &Path) -> std::io::Result<usize> {
    Ok(std::fs::read(path)?.iter().filter(|&&b| b == b'\n').count())
}

/// What a run covers and where its chunks go.
pub struct RunPlan {
    /// The shard's plants.
    pub range: Range<usize>,
    /// Plants per chunk.
    pub chunk: usize,
    /// `OUT/.partial`.
    partial: PathBuf,
    /// The run's identity, for `--resume`.
    progress: Progress,
}

impl RunPlan {
    /// The range of `opts.shard`, and the chunk size: `opts.chunk`, else the backend's
    /// preference, but at most [`MAX_CHUNKS`] chunk files per run.
    pub fn new(c: &Campaign, backend: &dyn Backend, opts: &RunOptions) -> RunPlan {
        let range = opts.shard.range(c.plan.plants());
        let chunk = opts
            .chunk
            .unwrap_or_else(|| {
                backend
                    .preferred_chunk()
                    .max(range.len().div_ceil(MAX_CHUNKS))
            })
            .max(1);
        RunPlan {
            progress: Progress {
                scenario_sha256: c.hash.clone(),
                first_plant: range.start,
                end_plant: range.end,
                chunk,
                backend: backend.name().into(),
                precision: backend.precision().name().into(),
            },
            range,
            chunk,
            partial: opts.out.join(PARTIAL),
        }
    }
}

/// Runs (this shard of) a campaign on `backend`.
pub fn run(
    c: &Campaign,
    backend: &dyn Backend,
    opts: &RunOptions,
) -> Result<RunReport, CampaignError> {
    let start = Instant::now();
    let plan = RunPlan::new(c, backend, opts);
    if let Some(aggregated) = prepare_output(c, &plan, opts)? {
        return Ok(RunReport {
            out: opts.out.clone(),
            plants: plan.range,
            chunks_computed: 0,
            chunks_resumed: 0,
            aggregated,
            wall_s: 0.0,
            already_complete: true,
        });
    }
    // Every plant of the shard is sampled and validated before any simulation.
    plan.range
        .clone()
        .into_par_iter()
        .try_for_each(|k| c.plant(k).map(|_| ()))?;
    let (todo, resumed) = pending_chunks(&plan)?;
    compute_chunks(c, backend, &plan, &todo, opts.progress)?;
    let counts = ChunkCounts {
        computed: todo.len(),
        resumed,
    };
    finish(c, backend, &plan, opts, counts, start)
}

/// Decides what to do with the output directory before any work. `Ok(Some(headline))`: the
/// run is already complete (`--resume` on its finished output); `Ok(None)`: go on (a fresh
/// run, or the continuation of the interrupted run found in `OUT/.partial`).
pub fn prepare_output(
    c: &Campaign,
    plan: &RunPlan,
    opts: &RunOptions,
) -> Result<Option<Headline>, CampaignError> {
    let partial = &plan.partial;
    if opts.resume && !opts.force && RESULT_MARKERS.iter().any(|m| opts.out.join(m).exists()) {
        let same = Manifest::read(&opts.out).ok().is_some_and(|m| {
            m.scenario_sha256 == c.hash
                && m.coverage().is_some_and(|cov| {
                    cov.first_plant == plan.range.start && cov.end_plant == plan.range.end
                })
        });
        if same {
            return aggregate::read_summary(&opts.out).map(Some);
        }
        return Err(CampaignError::BadInput(format!(
            "{}: holds the results of a different campaign or shard; --resume continues only the same one (use --force to overwrite)",
            opts.out.display()
        )));
    }
    if !opts.resume || !partial.exists() {
        // A fresh run (also `--resume` with nothing to resume, e.g. a requeued cluster job
        // that never started): the directory must not hold results.
        check_writable(&opts.out, opts.force)?;
    }
    if !partial.exists() {
        return Ok(None);
    }
    if opts.force && !opts.resume {
        std::fs::remove_dir_all(partial).map_err(io(partial))?;
        return Ok(None);
    }
    if !opts.resume {
        return Err(CampaignError::BadInput(format!(
            "{}: holds an interrupted run; pass --resume to continue it or --force to start over",
            opts.out.display()
        )));
    }
    let found: Progress = std::fs::read(partial.join("progress.json"))
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .ok_or_else(|| {
            CampaignError::BadInput(format!(
                "{}: interrupted run without a readable progress.json; use --force to start over",
                partial.display()
            ))
        })?;
    if found != plan.progress {
        return Err(CampaignError::BadInput(format!(
            "{}: the interrupted run differs from this one (it has {found:?}, this run is {:?}); use --force to start over",
            opts.out.display(),
            plan.progress
        )));
    }
    Ok(None)
}

/// Records the run's identity in `OUT/.partial` and returns the chunks still to compute,
/// with the number already finished.
fn pending_chunks(plan: &RunPlan) -> Result<(Vec<Range<usize>>, usize), CampaignError> {
    let partial = &plan.partial;
    std::fs::create_dir_all(partial).map_err(io(partial))?;
    let pj = partial.join("progress.json");
    let text = serde_json::to_vec_pretty(&plan.progress)
        .map_err(super::error::encode_err("progress.json"))?;
    std::fs::write(&pj, text).map_err(io(&pj))?;
    let all = chunks(plan.range.clone(), plan.chunk);
    let mut todo = Vec::new();
    let mut resumed = 0;
    for r in &all {
        let p = chunk_path(partial, r.start);
        if p.exists() && count_lines(&p).map_err(io(&p))? == r.len() {
            resumed += 1;
        } else {
            todo.push(r.clone());
        }
    }
    if resumed > 0 {
        eprintln!("resuming: {resumed} of {} chunks already done", all.len());
    }
    Ok((todo, resumed))
}

/// Simulates the chunks `todo` and writes each one atomically into `OUT/.partial`.
pub fn compute_chunks(
    c: &Campaign,
    backend: &dyn Backend,
    plan: &RunPlan,
    todo: &[Range<usize>],
    progress: bool,
) -> Result<(), CampaignError> {
    let left: usize = todo.iter().map(|r| r.len()).sum();
    let bar = progress_bar(
        progress,
        plan.range.len() as u64,
        (plan.range.len() - left) as u64,
    );
    let spec = c.plan.spec();
    for r in todo {
        let (values, params): (Vec<_>, Vec<_>) = r
            .clone()
            .map(|k| c.plant(k))
            .collect::<Result<Vec<_>, _>>()?
            .into_iter()
            .unzip();
        let metrics = backend.run_chunk(&params)?;
        if metrics.len() != params.len() {
            return Err(BackendError::Gpu(format!(
                "backend returned {} results for {} plants",
                metrics.len(),
                params.len()
            ))
            .into());
        }
        let mut text = String::with_capacity(r.len() * 400);
        for (i, k) in r.clone().enumerate() {
            let pass = (!spec.is_empty()).then(|| spec.passes(&metrics[i]));
            text.push_str(&table::row(k, &values[i], &metrics[i], pass));
        }
        let p = chunk_path(&plan.partial, r.start);
        write_atomic(&p, text.as_bytes()).map_err(io(&p))?;
        if let Some(b) = &bar {
            b.inc(r.len() as u64);
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
        eprintln!("writing plants.csv, statistics, histograms and the report…");
    }
    Ok(())
}

/// Chunks computed and resumed by a run.
#[derive(Clone, Copy, Debug)]
pub struct ChunkCounts {
    /// Computed now.
    pub computed: usize,
    /// Found finished.
    pub resumed: usize,
}

/// Aggregates the chunks into a staged output with `scenario.toml` and `manifest.json`,
/// moves it into place and removes `OUT/.partial`.
pub fn finish(
    c: &Campaign,
    backend: &dyn Backend,
    plan: &RunPlan,
    opts: &RunOptions,
    counts: ChunkCounts,
    start: Instant,
) -> Result<RunReport, CampaignError> {
    let stage = Staged::new(&opts.out).map_err(io(&opts.out))?;
    let inputs: Vec<Input> = chunks(plan.range.clone(), plan.chunk)
        .iter()
        .map(|r| Input {
            path: chunk_path(&plan.partial, r.start),
            has_header: false,
        })
        .collect();
    let info = RunInfo {
        scenario: c.name.clone(),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        backend: backend.name().to_string(),
        device: backend.device(),
        seed: c.plan.seed(),
        method: c.plan.method().as_str().to_string(),
        wall_time_s: start.elapsed().as_secs_f64(),
    };
    let aggregated = aggregate::aggregate(&stage, &inputs, c, plan.range.clone(), info)?;
    let scn_path = stage.path("scenario.toml");
    std::fs::write(&scn_path, c.scenario_toml()?).map_err(io(&scn_path))?;
    let wall = start.elapsed().as_secs_f64();
    let manifest = Manifest::new(
        &c.hash,
        backend.name(),
        backend.precision().name(),
        &backend.device(),
        Command::Run(RunRecord {
            coverage: Coverage {
                scenario: c.path.display().to_string(),
                seed: c.plan.seed(),
                method: c.plan.method().as_str().to_string(),
                plants_total: c.plan.plants(),
                first_plant: plan.range.start,
                end_plant: plan.range.end,
                plants_covered: plan.range.len(),
                wall_time_s: wall,
            },
            shard: opts.shard,
            chunk: plan.chunk,
            chunks_computed: counts.computed,
            chunks_resumed: counts.resumed,
        }),
    );
    let mp = stage.path(manifest::FILE);
    manifest.write(&mp).map_err(io(&mp))?;
    stage.commit().map_err(io(&opts.out))?;
    std::fs::remove_dir_all(&plan.partial).map_err(io(&plan.partial))?;
    Ok(RunReport {
        out: opts.out.clone(),
        plants: plan.range.clone(),
        chunks_computed: counts.computed,
        chunks_resumed: counts.resumed,
        aggregated,
        wall_s: wall,
        already_complete: false,
    })
}

fn progress_bar(enabled: bool, total: u64, done: u64) -> Option<indicatif::ProgressBar> {
    use std::io::IsTerminal;
    if !enabled || !std::io::stderr().is_terminal() {
        return None;
    }
    let b = indicatif::ProgressBar::new(total);
    b.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40.cyan/blue} {pos}/{len} plants  {per_sec}  ETA {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    b.set_position(done);
    b.reset_eta();
    Some(b)
}
