//! The campaign engine: sample → simulate a chunk on a backend → write the chunk → aggregate.
//!
//! Plants are processed in chunks of fixed size aligned to the global plant index. Each
//! finished chunk is written atomically to `OUT/.partial/chunk-<first plant>.csv`, so a run
//! killed at any moment can be continued with `--resume` without recomputing finished chunks.
//! When every chunk is done, the chunks are concatenated into `plants.csv` and the
//! aggregates (`summary.json`, `histograms/`, `report.html`) are computed from that file;
//! everything is staged and moved into `OUT` at the end, never clobbering an earlier result
//! unless `--force` was given. Memory is bounded by the chunk size, whatever the number of
//! plants.

use super::aggregate::{self, Aggregated, RunInfo};
use super::shard::Shard;
use super::table;
use super::CampaignPlan;
use crate::backend::{Backend, BackendError};
use crate::report::output::{check_writable, OutputError, Staged, RESULT_MARKERS};
use crate::scenario::{load_file, Scenario, ScenarioError};
use rayon::prelude::*;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A campaign's failure.
#[derive(Debug, thiserror::Error)]
pub enum CampaignError {
    /// Invalid scenario or sampled plant (bad input).
    #[error("invalid scenario: {0}")]
    Scenario(#[from] ScenarioError),
    /// Unusable output directory (bad input).
    #[error(transparent)]
    Output(#[from] OutputError),
    /// Other bad input: flags, shard, an interrupted run that does not match.
    #[error("{0}")]
    BadInput(String),
    /// The backend failed.
    #[error(transparent)]
    Backend(#[from] BackendError),
    /// Reading or writing a file failed.
    #[error("{0}: {1}")]
    Io(PathBuf, std::io::Error),
    /// Inputs of `merge` that do not fit together (bad input).
    #[error("{0}")]
    Mismatch(String),
}

impl CampaignError {
    /// True for errors caused by the user's input (exit code 2).
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            CampaignError::Scenario(_)
                | CampaignError::Output(_)
                | CampaignError::BadInput(_)
                | CampaignError::Mismatch(_)
        )
    }
}

pub(crate) fn io<P: Into<PathBuf>>(p: P) -> impl FnOnce(std::io::Error) -> CampaignError {
    let p = p.into();
    move |e| CampaignError::Io(p, e)
}

/// A loaded, validated campaign.
pub struct Campaign {
    /// The scenario (after overrides).
    pub scenario: Scenario,
    /// Its sampling plan.
    pub plan: CampaignPlan,
    /// SHA-256 of the resolved scenario.
    pub hash: String,
    /// The scenario file's stem, for titles.
    pub name: String,
    /// The scenario path as given.
    pub path: PathBuf,
}

impl Campaign {
    /// Loads and validates a scenario file and its campaign tables.
    pub fn load(path: &Path, sets: &[String]) -> Result<Campaign, CampaignError> {
        let scenario = load_file(path, sets)?;
        Self::from_scenario(scenario, path)
    }

    /// Validates the campaign tables of a loaded scenario.
    pub fn from_scenario(scenario: Scenario, path: &Path) -> Result<Campaign, CampaignError> {
        let plan = CampaignPlan::from_scenario(&scenario)?;
        Ok(Campaign {
            hash: scenario_hash(&scenario.source),
            name: path
                .file_stem()
                .map(|s| s.to_string_lossy().to_string())
                .unwrap_or_else(|| "scenario".into()),
            path: path.to_path_buf(),
            scenario,
            plan,
        })
    }

    /// Plant k's sampled values and parameters.
    pub fn plant(
        &self,
        k: usize,
    ) -> Result<(Vec<f64>, crate::model::params::RunParams), CampaignError> {
        Ok(self.plan.plant(&self.scenario, k)?)
    }
}

/// SHA-256 of the resolved scenario (after overrides), hex encoded.
pub fn scenario_hash(source: &toml::Table) -> String {
    use sha2::{Digest, Sha256};
    let text = toml::to_string(source).unwrap_or_default();
    Sha256::digest(text.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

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
    pub plants: std::ops::Range<usize>,
    /// Chunks computed now.
    pub chunks_computed: usize,
    /// Chunks found finished from an interrupted run.
    pub chunks_resumed: usize,
    /// The aggregates.
    pub aggregated: Aggregated,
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
pub fn chunks(range: std::ops::Range<usize>, chunk: usize) -> Vec<std::ops::Range<usize>> {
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

/// Runs (this shard of) a campaign on `backend`.
pub fn run(
    c: &Campaign,
    backend: &dyn Backend,
    opts: &RunOptions,
) -> Result<RunReport, CampaignError> {
    let start = Instant::now();
    let n = c.plan.plants();
    let range = opts.shard.range(n);
    // Default: the backend's preference, but at most MAX_CHUNKS chunk files per run.
    let chunk = opts
        .chunk
        .unwrap_or_else(|| {
            backend
                .preferred_chunk()
                .max(range.len().div_ceil(MAX_CHUNKS))
        })
        .max(1);
    let partial = opts.out.join(PARTIAL);
    let progress = Progress {
        scenario_sha256: c.hash.clone(),
        first_plant: range.start,
        end_plant: range.end,
        chunk,
        backend: backend.name().into(),
        precision: backend.precision().name().into(),
    };

    // Decide what to do with the output directory before any work.
    if opts.resume && !opts.force && RESULT_MARKERS.iter().any(|m| opts.out.join(m).exists()) {
        let manifest: serde_json::Value = std::fs::read(opts.out.join("manifest.json"))
            .ok()
            .and_then(|b| serde_json::from_slice(&b).ok())
            .unwrap_or_default();
        if manifest["scenario_sha256"] == serde_json::Value::String(c.hash.clone())
            && manifest["first_plant"] == range.start
            && manifest["end_plant"] == range.end
        {
            let aggregated = aggregate::read_summary(&opts.out)?;
            return Ok(RunReport {
                out: opts.out.clone(),
                plants: range,
                chunks_computed: 0,
                chunks_resumed: 0,
                aggregated,
                wall_s: 0.0,
                already_complete: true,
            });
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
    if partial.exists() {
        if opts.force && !opts.resume {
            std::fs::remove_dir_all(&partial).map_err(io(&partial))?;
        } else if opts.resume {
            let found: Progress = std::fs::read(partial.join("progress.json"))
                .ok()
                .and_then(|b| serde_json::from_slice(&b).ok())
                .ok_or_else(|| {
                    CampaignError::BadInput(format!(
                        "{}: interrupted run without a readable progress.json; use --force to start over",
                        partial.display()
                    ))
                })?;
            if found != progress {
                return Err(CampaignError::BadInput(format!(
                    "{}: the interrupted run differs from this one (it has {found:?}, this run is {progress:?}); use --force to start over",
                    opts.out.display()
                )));
            }
        } else {
            return Err(CampaignError::BadInput(format!(
                "{}: holds an interrupted run; pass --resume to continue it or --force to start over",
                opts.out.display()
            )));
        }
    }

    // Every plant of the shard is sampled and validated before any simulation.
    range
        .clone()
        .into_par_iter()
        .try_for_each(|k| c.plant(k).map(|_| ()))?;

    std::fs::create_dir_all(&partial).map_err(io(&partial))?;
    let pj = partial.join("progress.json");
    std::fs::write(
        &pj,
        serde_json::to_vec_pretty(&progress).unwrap_or_default(),
    )
    .map_err(io(&pj))?;

    let all = chunks(range.clone(), chunk);
    let mut todo = Vec::new();
    let mut resumed = 0;
    for r in &all {
        let p = chunk_path(&partial, r.start);
        if p.exists() && count_lines(&p).map_err(io(&p))? == r.len() {
            resumed += 1;
        } else {
            todo.push(r.clone());
        }
    }
    if resumed > 0 {
        eprintln!("resuming: {resumed} of {} chunks already done", all.len());
    }
    let bar = progress_bar(
        opts.progress,
        range.len() as u64,
        (range.len() - todo.iter().map(|r| r.len()).sum::<usize>()) as u64,
    );
    let spec = c.plan.spec();
    for r in &todo {
        let mut values = Vec::with_capacity(r.len());
        let mut params = Vec::with_capacity(r.len());
        for k in r.clone() {
            let (v, p) = c.plant(k)?;
            values.push(v);
            params.push(p);
        }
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
        let p = chunk_path(&partial, r.start);
        let tmp = p.with_extension("csv.tmp");
        {
            let mut f = std::fs::File::create(&tmp).map_err(io(&tmp))?;
            f.write_all(text.as_bytes()).map_err(io(&tmp))?;
            f.sync_all().map_err(io(&tmp))?;
        }
        std::fs::rename(&tmp, &p).map_err(io(&p))?;
        if let Some(b) = &bar {
            b.inc(r.len() as u64);
        }
    }
    if let Some(b) = bar {
        b.finish_and_clear();
        eprintln!("writing plants.csv, statistics, histograms and the report…");
    }

    // Aggregate into a staged output, then move it into place.
    let stage = Staged::new(&opts.out).map_err(io(&opts.out))?;
    let inputs: Vec<aggregate::Input> = all
        .iter()
        .map(|r| aggregate::Input {
            path: chunk_path(&partial, r.start),
            has_header: false,
        })
        .collect();
    let info = RunInfo {
        name: c.name.clone(),
        scenario_hash: c.hash.clone(),
        seed: c.plan.seed(),
        method: c.plan.method().as_str().to_string(),
        backend: backend.name().to_string(),
        device: backend.device(),
        plants_total: n,
        wall_time_s: start.elapsed().as_secs_f64(),
    };
    let aggregated = aggregate::aggregate(&stage, &inputs, &c.plan, range.clone(), &info)?;
    let scn_path = stage.path("scenario.toml");
    std::fs::write(
        &scn_path,
        toml::to_string(&c.scenario.source).unwrap_or_default(),
    )
    .map_err(io(&scn_path))?;
    let wall = start.elapsed().as_secs_f64();
    let manifest = serde_json::json!({
        "tool": "edfj-mc",
        "version": env!("CARGO_PKG_VERSION"),
        "command": "run",
        "scenario": c.path.display().to_string(),
        "scenario_sha256": c.hash,
        "seed": c.plan.seed(),
        "method": c.plan.method().as_str(),
        "backend": backend.name(),
        "precision": backend.precision().name(),
        "device": backend.device(),
        "plants_total": n,
        "shard": opts.shard,
        "first_plant": range.start,
        "end_plant": range.end,
        "plants_covered": range.len(),
        "chunk": chunk,
        "chunks_computed": todo.len(),
        "chunks_resumed": resumed,
        "wall_time_s": wall,
    });
    let mpath = stage.path("manifest.json");
    std::fs::write(
        &mpath,
        serde_json::to_string_pretty(&manifest).unwrap_or_default() + "\n",
    )
    .map_err(io(&mpath))?;
    stage.commit().map_err(io(&opts.out))?;
    std::fs::remove_dir_all(&partial).map_err(io(&partial))?;
    Ok(RunReport {
        out: opts.out.clone(),
        plants: range,
        chunks_computed: todo.len(),
        chunks_resumed: resumed,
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

/// One shard's output, as `merge` reads it.
struct ShardOutput {
    dir: PathBuf,
    manifest: serde_json::Value,
    first: usize,
}

/// Combines the outputs of the shards of one campaign into `out`. Refuses shards of
/// different scenarios, missing or duplicate plants; the result's `plants.csv` and
/// `summary.json` are byte-identical to those of the unsharded run.
pub fn merge(dirs: &[PathBuf], out: &Path, force: bool) -> Result<RunReport, CampaignError> {
    let start = Instant::now();
    if dirs.is_empty() {
        return Err(CampaignError::BadInput(
            "merge needs at least one shard directory".into(),
        ));
    }
    let mut shards = Vec::new();
    for d in dirs {
        let mp = d.join("manifest.json");
        let manifest: serde_json::Value = std::fs::read(&mp)
            .map_err(|e| {
                CampaignError::BadInput(format!("{}: not a campaign output ({e})", mp.display()))
            })
            .and_then(|b| {
                serde_json::from_slice(&b).map_err(|e| {
                    CampaignError::BadInput(format!("{}: unreadable ({e})", mp.display()))
                })
            })?;
        if manifest["command"] != "run" && manifest["command"] != "merge" {
            return Err(CampaignError::BadInput(format!(
                "{}: not the output of `run`",
                d.display()
            )));
        }
        let first = manifest["first_plant"].as_u64().ok_or_else(|| {
            CampaignError::BadInput(format!("{}: manifest has no first_plant", mp.display()))
        })? as usize;
        shards.push(ShardOutput {
            dir: d.clone(),
            manifest,
            first,
        });
    }
    let hash0 = shards[0].manifest["scenario_sha256"].clone();
    let total0 = shards[0].manifest["plants_total"].clone();
    for s in &shards[1..] {
        if s.manifest["scenario_sha256"] != hash0 {
            return Err(CampaignError::Mismatch(format!(
                "{} and {} are shards of different scenarios (sha256 {} vs {})",
                shards[0].dir.display(),
                s.dir.display(),
                hash0,
                s.manifest["scenario_sha256"]
            )));
        }
        if s.manifest["plants_total"] != total0 {
            return Err(CampaignError::Mismatch(format!(
                "{} and {} are shards of campaigns of different sizes ({} vs {} plants)",
                shards[0].dir.display(),
                s.dir.display(),
                total0,
                s.manifest["plants_total"]
            )));
        }
    }
    shards.sort_by_key(|s| s.first);
    let scn_path = shards[0].dir.join("scenario.toml");
    let c = Campaign::load(&scn_path, &[])?;
    if serde_json::Value::String(c.hash.clone()) != hash0 {
        return Err(CampaignError::Mismatch(format!(
            "{}: does not match the hash in its manifest",
            scn_path.display()
        )));
    }
    check_writable(out, force)?;
    let n = c.plan.plants();
    let stage = Staged::new(out).map_err(io(out))?;
    let inputs: Vec<aggregate::Input> = shards
        .iter()
        .map(|s| aggregate::Input {
            path: s.dir.join("plants.csv"),
            has_header: true,
        })
        .collect();
    let join = |key: &str| -> String {
        let mut v: Vec<String> = shards
            .iter()
            .filter_map(|s| s.manifest[key].as_str().map(String::from))
            .collect();
        v.dedup();
        v.join("; ")
    };
    let shard_wall: f64 = shards
        .iter()
        .filter_map(|s| s.manifest["wall_time_s"].as_f64())
        .sum();
    let info = RunInfo {
        name: shards[0].manifest["scenario"]
            .as_str()
            .and_then(|p| {
                Path::new(p)
                    .file_stem()
                    .map(|s| s.to_string_lossy().to_string())
            })
            .unwrap_or_else(|| c.name.clone()),
        scenario_hash: c.hash.clone(),
        seed: c.plan.seed(),
        method: c.plan.method().as_str().into(),
        backend: join("backend"),
        device: join("device"),
        plants_total: n,
        wall_time_s: shard_wall,
    };
    let aggregated = aggregate::aggregate(&stage, &inputs, &c.plan, 0..n, &info)?;
    let sp = stage.path("scenario.toml");
    std::fs::copy(&scn_path, &sp).map_err(io(&sp))?;
    let manifest = serde_json::json!({
        "tool": "edfj-mc",
        "version": env!("CARGO_PKG_VERSION"),
        "command": "merge",
        "scenario": shards[0].manifest["scenario"],
        "scenario_sha256": c.hash,
        "seed": c.plan.seed(),
        "method": c.plan.method().as_str(),
        "backend": join("backend"),
        "precision": join("precision"),
        "device": join("device"),
        "plants_total": n,
        "first_plant": 0,
        "end_plant": n,
        "plants_covered": n,
        "shards": shards.iter().map(|s| serde_json::json!({
            "dir": s.dir.display().to_string(),
            "first_plant": s.manifest["first_plant"],
            "end_plant": s.manifest["end_plant"],
            "wall_time_s": s.manifest["wall_time_s"],
        })).collect::<Vec<_>>(),
        "wall_time_s": shard_wall,
        "merge_wall_time_s": start.elapsed().as_secs_f64(),
    });
    let mp = stage.path("manifest.json");
    std::fs::write(
        &mp,
        serde_json::to_string_pretty(&manifest).unwrap_or_default() + "\n",
    )
    .map_err(io(&mp))?;
    stage.commit().map_err(io(out))?;
    Ok(RunReport {
        out: out.to_path_buf(),
        plants: 0..n,
        chunks_computed: 0,
        chunks_resumed: 0,
        aggregated,
        wall_s: start.elapsed().as_secs_f64(),
        already_complete: false,
    })
}
