//! `merge`: the outputs of the shards of one campaign combined into the output of the whole
//! campaign. Shards of different scenarios, seeds, sizes, backends or precisions, missing
//! plants, duplicates, and rows whose `pass` or blanks disagree with their metrics and the
//! spec are refused; the result's `plants.csv` and `summary.json` are byte-identical to
//! those of the unsharded run, because both are aggregated from the same rows by
//! [`super::aggregate`]. A shard that a running process is writing is refused too (each is
//! read under a shared lock), and the output is locked, staged and published like a run's.

use super::aggregate::{self, Input};
use super::engine::RunReport;
use super::error::{io, CampaignError};
use super::manifest::{self, Command, Coverage, Manifest, ManifestError, MergeRecord, MergedShard};
use super::{file_stem, Campaign};
use crate::report::html::RunInfo;
use crate::report::output::{read_lock, OutDir};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// One shard's output, as `merge` reads it.
struct ShardOutput {
    dir: PathBuf,
    manifest: Manifest,
    coverage: Coverage,
}

/// Combines the outputs of the shards `dirs` of one campaign into `out` (see the module
/// docs).
pub fn merge(dirs: &[PathBuf], out: &Path, force: bool) -> Result<RunReport, CampaignError> {
    let start = Instant::now();
    let _locks = dirs
        .iter()
        .map(|d| read_lock(d))
        .collect::<Result<Vec<_>, _>>()?;
    let shards = read_shards(dirs)?;
    let scn_path = shards[0].dir.join("scenario.toml");
    let c = Campaign::load(&scn_path, &[])?;
    if c.hash != shards[0].manifest.scenario_sha256 {
        return Err(CampaignError::Mismatch(format!(
            "{}: does not match the hash in its manifest",
            scn_path.display()
        )));
    }
    let inputs: Vec<&Path> = dirs.iter().map(PathBuf::as_path).collect();
    let mut outdir = OutDir::open(out, &inputs)?;
    outdir.prepare(force)?;
    let n = c.plan.plants();
    let stage = outdir.stage().map_err(io(outdir.work()))?;
    let inputs: Vec<Input> = shards
        .iter()
        .map(|s| Input::Rows(s.dir.join("plants.csv")))
        .collect();
    let shard_wall: f64 = shards.iter().map(|s| s.coverage.wall_time_s).sum();
    let info = RunInfo {
        scenario: file_stem(Path::new(&shards[0].coverage.scenario))
            .unwrap_or_else(|| c.name.clone()),
        tool_version: env!("CARGO_PKG_VERSION").into(),
        backend: joined(&shards, |m| &m.backend),
        device: joined(&shards, |m| &m.device),
        seed: c.plan.seed(),
        method: c.plan.method().as_str().into(),
        wall_time_s: shard_wall,
        notes: Vec::new(),
    };
    let aggregated = aggregate::aggregate(&stage, &inputs, &c, 0..n, info)?;
    let sp = stage.path("scenario.toml");
    std::fs::copy(&scn_path, &sp).map_err(io(&sp))?;
    let manifest = Manifest::new(
        &c.hash,
        &joined(&shards, |m| &m.backend),
        &joined(&shards, |m| &m.precision),
        &joined(&shards, |m| &m.device),
        Command::Merge(MergeRecord {
            coverage: Coverage {
                scenario: shards[0].coverage.scenario.clone(),
                seed: c.plan.seed(),
                method: c.plan.method().as_str().to_string(),
                plants_total: n,
                first_plant: 0,
                end_plant: n,
                plants_covered: n,
                wall_time_s: shard_wall,
            },
            shards: shards
                .iter()
                .map(|s| MergedShard {
                    dir: s.dir.display().to_string(),
                    first_plant: s.coverage.first_plant,
                    end_plant: s.coverage.end_plant,
                    wall_time_s: s.coverage.wall_time_s,
                })
                .collect(),
            merge_wall_time_s: start.elapsed().as_secs_f64(),
        }),
    );
    let mp = stage.path(manifest::FILE);
    manifest.write(&mp).map_err(io(&mp))?;
    outdir.publish(stage).map_err(io(out))?;
    Ok(RunReport {
        out: out.to_path_buf(),
        plants: 0..n,
        chunks_computed: 0,
        chunks_resumed: 0,
        aggregated,
        wall_s: start.elapsed().as_secs_f64(),
        already_complete: false,
        timing: Default::default(),
        aggregate_s: start.elapsed().as_secs_f64(),
    })
}

/// The shards' manifests, checked to be of one campaign, sorted by first plant.
fn read_shards(dirs: &[PathBuf]) -> Result<Vec<ShardOutput>, CampaignError> {
    if dirs.is_empty() {
        return Err(CampaignError::BadInput(
            "merge needs at least one shard directory".into(),
        ));
    }
    let mut shards = Vec::new();
    for d in dirs {
        let manifest = Manifest::read(d).map_err(|e| match e {
            ManifestError::Io(p, e) => {
                CampaignError::BadInput(format!("{}: not a campaign output ({e})", p.display()))
            }
            ManifestError::Parse(p, e) => {
                CampaignError::BadInput(format!("{}: unreadable ({e})", p.display()))
            }
        })?;
        let coverage = manifest.coverage().cloned().ok_or_else(|| {
            CampaignError::BadInput(format!("{}: not the output of `run`", d.display()))
        })?;
        shards.push(ShardOutput {
            dir: d.clone(),
            manifest,
            coverage,
        });
    }
    let first = &shards[0];
    for s in &shards[1..] {
        check_same_campaign(first, s)?;
    }
    shards.sort_by_key(|s| s.coverage.first_plant);
    Ok(shards)
}

/// Refuses shards `a` and `b` of different campaigns, or computed differently.
fn check_same_campaign(a: &ShardOutput, b: &ShardOutput) -> Result<(), CampaignError> {
    let differ = |what: &str, x: &dyn std::fmt::Display, y: &dyn std::fmt::Display| {
        CampaignError::Mismatch(format!(
            "{} and {} are shards of {what} ({x} vs {y}); merge only the shards of one run of one campaign",
            a.dir.display(),
            b.dir.display()
        ))
    };
    let (ma, mb) = (&a.manifest, &b.manifest);
    let (ca, cb) = (&a.coverage, &b.coverage);
    if ma.scenario_sha256 != mb.scenario_sha256 {
        return Err(differ(
            "different scenarios (scenario sha256)",
            &ma.scenario_sha256,
            &mb.scenario_sha256,
        ));
    }
    if ca.seed != cb.seed {
        return Err(differ("campaigns of different seeds", &ca.seed, &cb.seed));
    }
    if ca.plants_total != cb.plants_total {
        return Err(differ(
            "campaigns of different sizes (plants)",
            &ca.plants_total,
            &cb.plants_total,
        ));
    }
    if ma.backend != mb.backend {
        return Err(differ("different backends", &ma.backend, &mb.backend));
    }
    if ma.precision != mb.precision {
        return Err(differ("different precisions", &ma.precision, &mb.precision));
    }
    Ok(())
}

/// A manifest field of every shard, consecutive repeats dropped, `; ` separated.
fn joined(shards: &[ShardOutput], field: impl Fn(&Manifest) -> &String) -> String {
    let mut v: Vec<&str> = shards.iter().map(|s| field(&s.manifest).as_str()).collect();
    v.dedup();
    v.join("; ")
}
