//! The campaign engine (`run`): sample → simulate a chunk on a backend → write the chunk →
//! aggregate → publish.
//!
//! Plants are processed in chunks of fixed size aligned to the global plant index. The run
//! holds its output's lock ([`OutDir`]) from start to end. Each finished chunk is written
//! atomically to the work directory beside the output (`PARENT/.OUT.partial/chunk-<first
//! plant>.csv`, with the run's identity in `progress.json`), so a run killed at any moment
//! can be continued with `--resume` without recomputing finished chunks. When every chunk
//! is done, the chunks are concatenated into `plants.csv` and the aggregates
//! (`summary.json`, `histograms/`, `report.html`) are computed from that file in the work
//! directory's `stage/`, which is published as `OUT` in one step (docs/guarantees.md).
//! Memory is bounded by the chunk size while simulating.
//!
//! The chunk size is `--chunk`, or by default a function of the scenario and the plant
//! range only ([`default_chunk`]; never of the thread count or the device), so that any
//! machine can resume any run; the backend gets several chunks per call when it prefers
//! more plants than a chunk holds.
//!
//! [`run`] goes through five steps: [`RunPlan::new`] (the plant range, the chunk size and
//! the run's identity), [`prepare_output`] (under the lock, what the output and its work
//! directory hold decides between a fresh run, a resumed one, nothing to do, or a
//! refusal), [`validate_plants`], [`compute_chunks`] and [`finish`] (aggregation,
//! `scenario.toml`, `manifest.json`, publish).

use super::aggregate::{self, Input};
use super::error::{io, CampaignError};
use super::manifest::{self, Command, Coverage, Manifest, RunRecord};
use super::pipeline::{self, chunk_paths, Timing};
use super::shard::Shard;
use super::{chunkfile, Campaign};
use crate::backend::Backend;
use crate::metric::MetricColumn;
use crate::report::html::RunInfo;
use crate::report::output::fsops::write_atomic_at;
use crate::report::output::{fault, OutDir, OutState, PROGRESS};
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
    /// Where the time went: the pipeline's stages (they overlap), then the aggregation.
    pub timing: Timing,
    /// Aggregation and publishing (s).
    pub aggregate_s: f64,
}

/// The interrupted run's identity, in the work directory's `progress.json`.
#[derive(serde::Serialize, serde::Deserialize, Debug, Clone)]
pub struct Progress {
    scenario_sha256: String,
    first_plant: usize,
    end_plant: usize,
    chunk: usize,
    backend: String,
    precision: String,
    /// The run was started with `--force`: its result may replace an earlier one (not part
    /// of the identity).
    #[serde(default)]
    replace: bool,
}

impl Progress {
    /// `found` is an interrupted run of this same run.
    fn same_run(&self, found: &Progress) -> bool {
        self.differences(found).is_empty()
    }

    /// How `found` (an interrupted run) differs from this run, in words.
    fn differences(&self, found: &Progress) -> Vec<String> {
        let mut d = Vec::new();
        if found.scenario_sha256 != self.scenario_sha256 {
            d.push(format!(
                "it is of another scenario or other --set values (scenario sha256 {}… there, {}… here)",
                &found.scenario_sha256[..found.scenario_sha256.len().min(12)],
                &self.scenario_sha256[..self.scenario_sha256.len().min(12)]
            ));
        }
        if (found.first_plant, found.end_plant) != (self.first_plant, self.end_plant) {
            d.push(format!(
                "it covers plants {}..{}, this run {}..{} (another shard or plant count)",
                found.first_plant, found.end_plant, self.first_plant, self.end_plant
            ));
        }
        if found.chunk != self.chunk {
            d.push(format!(
                "its chunks hold {} plants, this run's {} (pass --chunk {} to continue it)",
                found.chunk, self.chunk, found.chunk
            ));
        }
        if found.backend != self.backend || found.precision != self.precision {
            d.push(format!(
                "it ran on the {} backend in {}, this run on {} in {} (pass --backend {} --precision {})",
                found.backend, found.precision, self.backend, self.precision, found.backend, found.precision
            ));
        }
        d
    }
}

/// Default upper bound on the number of chunks of one run (and so of files in the work
/// directory).
pub const MAX_CHUNKS: usize = 4096;
/// Plant-steps per default chunk (about 6 s of one core).
pub const CHUNK_PLANT_STEPS: usize = 1 << 21;
/// Largest default chunk (plants): the pipeline's few batches in flight then take about
/// 15 MB.
pub const MAX_CHUNK: usize = 4096;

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

/// The default chunk: a power of two near [`CHUNK_PLANT_STEPS`] / `steps` plants (at most
/// [`MAX_CHUNK`]), and at least `plants` / [`MAX_CHUNKS`]. It depends only on the
/// scenario's step count and the number of plants of the run: never on threads or devices.
pub fn default_chunk(steps: usize, plants: usize) -> usize {
    let by_work = (CHUNK_PLANT_STEPS / steps.max(1)).clamp(1, MAX_CHUNK);
    (1usize << by_work.ilog2()).max(plants.div_ceil(MAX_CHUNKS))
}

fn count_lines(path: &Path) -> std::io::Result<usize> {
    Ok(std::fs::read(path)?.iter().filter(|&&b| b == b'\n').count())
}

/// The chunk `r` of `plan` is finished in `work` (what `--resume` keeps).
pub fn chunk_finished(
    plan: &RunPlan,
    work: &Path,
    r: &Range<usize>,
) -> Result<bool, CampaignError> {
    chunk_done(work, r, plan.cols)
}

/// The rows of the finished chunk `r` of `work` (from its `.bin`, [`chunkfile`]; without
/// `design` tags); the hook of [`super::sequential`], which decides after each chunk
/// whether to stop.
pub fn chunk_rows(
    c: &Campaign,
    work: &Path,
    r: &Range<usize>,
) -> Result<Vec<super::table::Row>, CampaignError> {
    let bin = chunk_paths(work, r.start).1;
    let bytes = std::fs::read(&bin).map_err(io(&bin))?;
    let dims = c.plan.dims();
    let chunk =
        chunkfile::Chunk::parse(&bytes, r.len(), dims + MetricColumn::COUNT).ok_or_else(|| {
            CampaignError::Mismatch(format!(
                "{}: not the numbers of plants {}..{} (damaged or of another run)",
                bin.display(),
                r.start,
                r.end
            ))
        })?;
    Ok(r.clone()
        .enumerate()
        .map(|(i, plant)| super::table::Row {
            plant,
            params: (0..dims).map(|p| chunk.value(p, i)).collect(),
            metrics: std::array::from_fn(|m| chunk.value(dims + m, i)),
            diverged: chunk.diverged(i),
            t_diverged: chunk.t_diverged(i),
            pass: chunk.pass(i),
            design: None,
        })
        .collect())
}

/// The chunk `r` is finished in `work`: its `.csv` has one line per plant and its `.bin`
/// the size and header of `cols` columns ([`chunkfile`]).
fn chunk_done(work: &Path, r: &Range<usize>, cols: usize) -> Result<bool, CampaignError> {
    let (csv, bin) = chunk_paths(work, r.start);
    if !csv.exists() || count_lines(&csv).map_err(io(&csv))? != r.len() {
        return Ok(false);
    }
    Ok(std::fs::read(&bin)
        .ok()
        .is_some_and(|b| chunkfile::Chunk::parse(&b, r.len(), cols).is_some()))
}

/// What a run covers and how it is cut into chunks.
pub struct RunPlan {
    /// The shard's plants.
    pub range: Range<usize>,
    /// Plants per chunk (the unit of `--resume`).
    pub chunk: usize,
    /// Chunks per backend call.
    pub per_call: usize,
    /// Numeric columns of a chunk (sampled parameters and metric columns).
    cols: usize,
    /// The run's identity, for `--resume`.
    progress: Progress,
}

impl RunPlan {
    /// The range of `opts.shard`, and the chunk size: `opts.chunk` (one chunk per backend
    /// call), else [`default_chunk`] (as many chunks per call as the backend prefers).
    pub fn new(c: &Campaign, backend: &dyn Backend, opts: &RunOptions) -> RunPlan {
        let range = opts.shard.range(c.plan.plants());
        let chunk = opts
            .chunk
            .unwrap_or_else(|| default_chunk(c.scenario.run.simulation.n_steps(), range.len()))
            .max(1);
        let per_call = match opts.chunk {
            Some(_) => 1,
            None => backend.preferred_chunk().div_ceil(chunk).max(1),
        };
        RunPlan {
            progress: Progress {
                scenario_sha256: c.hash.clone(),
                first_plant: range.start,
                end_plant: range.end,
                chunk,
                backend: backend.name().into(),
                precision: backend.precision().name().into(),
                replace: opts.force,
            },
            range,
            chunk,
            per_call,
            cols: c.plan.dims() + MetricColumn::COUNT,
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
    let mut out = OutDir::open(&opts.out, &[&c.path])?;
    if let Some(aggregated) = prepare_output(c, &plan, opts, &mut out)? {
        return Ok(RunReport {
            out: opts.out.clone(),
            plants: plan.range,
            chunks_computed: 0,
            chunks_resumed: 0,
            aggregated,
            wall_s: 0.0,
            already_complete: true,
            timing: Timing::default(),
            aggregate_s: 0.0,
        });
    }
    let t0 = Instant::now();
    validate_plants(c, plan.range.clone(), opts.progress)?;
    let validated = t0.elapsed();
    let work = record_progress(&plan, &mut out)?;
    let (todo, resumed) = pending_chunks(&plan, &work)?;
    let mut timing = compute_chunks(c, backend, &plan, &work, &todo, opts.progress)?;
    timing.validate = validated;
    crate::report::output::fsops::release_freed_memory();
    let counts = ChunkCounts {
        computed: todo.len(),
        resumed,
        timing,
    };
    finish(c, backend, &plan, opts, &mut out, counts, start)
}

/// What the work directory holds.
enum Work {
    /// No work directory, or one without `progress.json` (an interrupted stage: no
    /// finished work).
    Nothing,
    /// An interrupted run.
    Run(Progress),
    /// A `progress.json` that cannot be read (why).
    Unreadable(String),
}

fn read_work(out: &OutDir) -> Work {
    let p = out.work().join(PROGRESS);
    match std::fs::read(&p) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Work::Nothing,
        Err(e) => Work::Unreadable(e.to_string()),
        Ok(b) => match serde_json::from_slice(&b) {
            Ok(p) => Work::Run(p),
            Err(e) => Work::Unreadable(e.to_string()),
        },
    }
}

/// The output holds the finished result of the run `plan` describes.
fn holds_this_result(c: &Campaign, plan: &RunPlan, out: &OutDir) -> bool {
    Manifest::read(&out.real()).ok().is_some_and(|m| {
        m.scenario_sha256 == c.hash
            && m.coverage().is_some_and(|cov| {
                cov.first_plant == plan.range.start && cov.end_plant == plan.range.end
            })
    })
}

/// Decides, under the output's lock and before any work, what to do with the output and
/// its work directory. `Ok(Some(headline))`: the run is already complete (`--resume` on
/// its finished output); `Ok(None)`: go on (a fresh run, or the continuation of the
/// interrupted run in the work directory).
pub fn prepare_output(
    c: &Campaign,
    plan: &RunPlan,
    opts: &RunOptions,
    out: &mut OutDir,
) -> Result<Option<Headline>, CampaignError> {
    let state = out.state()?;
    let mut work = read_work(out);
    let work_dir = out.work();
    let results = matches!(state, OutState::Results(_));
    let this = results && holds_this_result(c, plan, out);
    if this && matches!(&work, Work::Run(p) if plan.progress.same_run(p)) {
        // Left by a run killed after publishing its result.
        out.remove_work().map_err(io(&work_dir))?;
        work = Work::Nothing;
    }
    if opts.resume {
        if let Work::Run(found) = &work {
            return resume_checks(plan, opts, out, &state, this, found).map(|()| None);
        }
        if this {
            return aggregate::read_summary(&out.real()).map(Some);
        }
        if results {
            return Err(CampaignError::BadInput(format!(
                "{}: holds the results of a different campaign or shard; --resume continues only the same one (use --force to overwrite)",
                opts.out.display()
            )));
        }
    }
    out.check_replaceable(&state, opts.force)?;
    match work {
        Work::Nothing => out.clear_work(false)?,
        _ if opts.force => out.clear_work(true)?,
        Work::Unreadable(why) => {
            return Err(CampaignError::BadInput(format!(
                "{}: an interrupted run without a readable {PROGRESS} ({why}); use --force to start over",
                work_dir.display()
            )))
        }
        Work::Run(_) => {
            return Err(CampaignError::BadInput(format!(
                "{}: holds an interrupted run ({}); pass --resume to continue it or --force to start over",
                opts.out.display(),
                work_dir.display()
            )))
        }
    }
    Ok(None)
}

/// `--resume` of the interrupted run `found`: it must be this run, and its result may
/// replace what the output holds (an earlier result only when it was started with --force).
fn resume_checks(
    plan: &RunPlan,
    opts: &RunOptions,
    out: &OutDir,
    state: &OutState,
    this: bool,
    found: &Progress,
) -> Result<(), CampaignError> {
    let d = plan.progress.differences(found);
    if !d.is_empty() {
        return Err(CampaignError::BadInput(format!(
            "{}: the interrupted run in {} differs from this one: {}; use --force to start over",
            opts.out.display(),
            out.work().display(),
            d.join("; ")
        )));
    }
    if matches!(state, OutState::Results(_)) && !this && !found.replace {
        return Err(CampaignError::BadInput(format!(
            "{}: holds the results of a different campaign or shard, and the interrupted run in {} was not started with --force; use --force to start over",
            opts.out.display(),
            out.work().display()
        )));
    }
    out.check_replaceable(state, true)?;
    Ok(())
}

/// Plants validated per step of the pre-pass (the unit of its progress).
const VALIDATE_BLOCK: usize = 1 << 16;

/// Samples and validates every plant of `range` before any simulation (an invalid sampled
/// plant is bad input). A long pre-pass says how long it will take and shows progress.
pub fn validate_plants(
    c: &Campaign,
    range: Range<usize>,
    progress: bool,
) -> Result<(), CampaignError> {
    let t0 = Instant::now();
    let mut bar = None;
    let mut lo = range.start;
    while lo < range.end {
        let hi = (lo + VALIDATE_BLOCK).min(range.end);
        (lo..hi)
            .into_par_iter()
            .try_for_each(|k| c.plant(k).map(|_| ()))?;
        if lo == range.start && hi < range.end {
            let per_plant = t0.elapsed().as_secs_f64() / (hi - lo) as f64;
            let estimate = per_plant * range.len() as f64;
            if estimate > 10.0 {
                eprintln!(
                    "validating the {} sampled plants before simulating them takes about {}",
                    range.len(),
                    crate::report::number::duration_words(estimate)
                );
            }
            bar = progress_bar(progress && estimate > 2.0, range.len() as u64, 0);
        }
        if let Some(b) = &bar {
            b.set_position((hi - range.start) as u64);
        }
        lo = hi;
    }
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok(())
}

/// Creates the work directory and records the run's identity in it (atomically; a resumed
/// run keeps the file it found).
pub fn record_progress(plan: &RunPlan, out: &mut OutDir) -> Result<PathBuf, CampaignError> {
    let work = out.create_work().map_err(io(out.work()))?;
    let pj = work.join(PROGRESS);
    if pj.exists() {
        return Ok(work);
    }
    let text =
        serde_json::to_vec_pretty(&plan.progress).map_err(super::error::encode_err(PROGRESS))?;
    write_atomic_at(&pj, &text, "progress").map_err(io(&pj))?;
    fault::point("after-progress");
    Ok(work)
}

/// The chunks still to compute, with the number already finished.
fn pending_chunks(
    plan: &RunPlan,
    work: &Path,
) -> Result<(Vec<Range<usize>>, usize), CampaignError> {
    let all = chunks(plan.range.clone(), plan.chunk);
    let cols = plan.cols;
    let mut todo = Vec::new();
    let mut resumed = 0;
    for r in &all {
        if chunk_done(work, r, cols)? {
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

/// Simulates the chunks `todo` ([`RunPlan::per_call`] per backend call) through the
/// pipeline ([`pipeline`]), each chunk written atomically into the work directory.
pub fn compute_chunks(
    c: &Campaign,
    backend: &dyn Backend,
    plan: &RunPlan,
    work: &Path,
    todo: &[Range<usize>],
    progress: bool,
) -> Result<Timing, CampaignError> {
    let left: usize = todo.iter().map(|r| r.len()).sum();
    let bar = progress_bar(
        progress,
        plan.range.len() as u64,
        (plan.range.len() - left) as u64,
    );
    let calls: Vec<Vec<Range<usize>>> = todo.chunks(plan.per_call).map(<[_]>::to_vec).collect();
    let tick = |n: u64| {
        if let Some(b) = &bar {
            b.inc(n);
        }
    };
    let timing = pipeline::run(c, backend, work, &calls, &tick)?;
    if let Some(b) = bar {
        b.finish_and_clear();
        eprintln!("writing plants.csv, statistics, histograms and the report…");
    }
    Ok(timing)
}

/// Chunks computed and resumed by a run.
#[derive(Clone, Copy, Debug)]
pub struct ChunkCounts {
    /// Computed now.
    pub computed: usize,
    /// Found finished.
    pub resumed: usize,
    /// Where the chunks' time went.
    pub timing: Timing,
}

/// Aggregates the chunks into a staged output with `scenario.toml` and `manifest.json`
/// (written last), and publishes it.
pub fn finish(
    c: &Campaign,
    backend: &dyn Backend,
    plan: &RunPlan,
    opts: &RunOptions,
    out: &mut OutDir,
    counts: ChunkCounts,
    start: Instant,
) -> Result<RunReport, CampaignError> {
    finish_with(
        c,
        backend,
        plan,
        opts,
        out,
        counts,
        start,
        &Annex::default(),
    )
}

/// What a caller driving the engine adds to its output (e.g. [`super::sequential`]'s
/// stopping record): files written into the stage beside the aggregates, and notes shown
/// under the report's header.
#[derive(Clone, Debug, Default)]
pub struct Annex {
    /// (file name in the output, contents).
    pub files: Vec<(String, Vec<u8>)>,
    /// Lines for the report's notes.
    pub notes: Vec<String>,
}

/// [`finish`] with an [`Annex`].
#[allow(clippy::too_many_arguments)]
pub fn finish_with(
    c: &Campaign,
    backend: &dyn Backend,
    plan: &RunPlan,
    opts: &RunOptions,
    out: &mut OutDir,
    counts: ChunkCounts,
    start: Instant,
    annex: &Annex,
) -> Result<RunReport, CampaignError> {
    let work = out.work();
    let agg_start = Instant::now();
    let stage = out.stage().map_err(io(&work))?;
    let inputs: Vec<Input> = chunks(plan.range.clone(), plan.chunk)
        .iter()
        .map(|r| Input::Chunk {
            rows: chunk_paths(&work, r.start).0,
            numbers: chunk_paths(&work, r.start).1,
            plants: r.clone(),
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
        notes: annex.notes.clone(),
    };
    let aggregated = aggregate::aggregate(&stage, &inputs, c, plan.range.clone(), info)?;
    for (name, bytes) in &annex.files {
        let p = stage.path(name);
        std::fs::write(&p, bytes).map_err(io(&p))?;
    }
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
    out.publish(stage).map_err(io(&opts.out))?;
    Ok(RunReport {
        out: opts.out.clone(),
        plants: plan.range.clone(),
        chunks_computed: counts.computed,
        chunks_resumed: counts.resumed,
        aggregated,
        wall_s: start.elapsed().as_secs_f64(),
        already_complete: false,
        timing: counts.timing,
        aggregate_s: agg_start.elapsed().as_secs_f64(),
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
