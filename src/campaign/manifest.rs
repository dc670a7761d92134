//! `manifest.json`: how an output directory was produced (campaign.md, Outputs: tool version,
//! scenario hash, seed, backend and device, plants covered, wall time). One type, written by
//! `run`, `merge`, `simulate` and `replay`, and read back by `run --resume`, `merge` (the
//! shards' manifests) and `replay` (the campaign's backend and precision).
//!
//! The keys are written in alphabetical order at every level, whatever the order of the
//! fields below (the file is built as a `serde_json` map, which sorts its keys).

use super::shard::Shard;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The name of the file in an output directory.
pub const FILE: &str = "manifest.json";

/// `manifest.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    /// `edfj-mc`.
    pub tool: String,
    /// The tool's version.
    pub version: String,
    /// SHA-256 of the resolved scenario (after overrides).
    pub scenario_sha256: String,
    /// `cpu` or `gpu` (after a merge: the shards' backends, `; ` separated).
    pub backend: String,
    /// `f32` or `f64` (after a merge: the shards', `; ` separated).
    pub precision: String,
    /// The device, in words (after a merge: the shards', `; ` separated).
    pub device: String,
    /// The command and what only it records.
    #[serde(flatten)]
    pub command: Command,
}

/// The command that produced the output, with what only it records.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "command", rename_all = "lowercase")]
pub enum Command {
    /// `edfj-mc run`: one shard (or all) of a campaign.
    Run(RunRecord),
    /// `edfj-mc merge`: the shards of a campaign combined.
    Merge(MergeRecord),
    /// `edfj-mc simulate`: one plant with its trajectory.
    Simulate(SimulateRecord),
    /// `edfj-mc replay`: one plant of a campaign again, with its trajectory.
    Replay(ReplayRecord),
    /// `edfj-mc worst`: a worst-case search (its plants are in `evaluations.csv`).
    Worst(SearchRecord),
    /// `edfj-mc margin`: the uncertainty scale k by bisection of worst-case searches.
    Margin(SearchRecord),
}

/// Which plants of which campaign an output covers (`run` and `merge`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Coverage {
    /// The scenario file, as given.
    pub scenario: String,
    /// Sampling seed.
    pub seed: u64,
    /// Sampling method.
    pub method: String,
    /// Plants of the whole campaign.
    pub plants_total: usize,
    /// First plant covered.
    pub first_plant: usize,
    /// One past the last plant covered.
    pub end_plant: usize,
    /// Plants covered.
    pub plants_covered: usize,
    /// Wall time (s; after a merge, the sum over the shards).
    pub wall_time_s: f64,
}

/// What `run` records.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunRecord {
    /// The plants covered.
    #[serde(flatten)]
    pub coverage: Coverage,
    /// The shard run.
    pub shard: Shard,
    /// Plants per chunk.
    pub chunk: usize,
    /// Chunks computed by this run.
    pub chunks_computed: usize,
    /// Chunks found finished from an interrupted run.
    pub chunks_resumed: usize,
}

/// What `merge` records.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MergeRecord {
    /// The plants covered (all of them).
    #[serde(flatten)]
    pub coverage: Coverage,
    /// The merged shards, in plant order.
    pub shards: Vec<MergedShard>,
    /// Wall time of the merge itself (s).
    pub merge_wall_time_s: f64,
}

/// One shard of a merge.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MergedShard {
    /// Its output directory.
    pub dir: String,
    /// Its first plant.
    pub first_plant: usize,
    /// One past its last plant.
    pub end_plant: usize,
    /// Its wall time (s).
    pub wall_time_s: f64,
}

/// What `simulate` records.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SimulateRecord {
    /// The scenario file, as given.
    pub scenario: String,
    /// The `--set` overrides, as given.
    pub overrides: Vec<String>,
    /// Time step (s).
    pub dt: f64,
    /// Steps integrated.
    pub steps: usize,
    /// Every how many samples a trajectory row was written.
    pub trace_every: usize,
    /// Wall time of the simulation (s).
    pub wall_time_s: f64,
}

/// What `replay` records.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplayRecord {
    /// The campaign's output directory.
    pub campaign: String,
    /// The plant replayed.
    pub plant: usize,
    /// Its sampled parameters, in column order.
    pub parameters: Vec<(String, f64)>,
    /// The metrics equal those stored in the campaign's `plants.csv`.
    pub metrics_equal_stored: bool,
    /// The largest relative difference from the stored metrics.
    pub max_relative_difference: f64,
}

/// What `worst` and `margin` record.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SearchRecord {
    /// The scenario file, as given.
    pub scenario: String,
    /// The search seed.
    pub seed: u64,
    /// The objective (`margin` or a metric column).
    pub objective: String,
    /// The budget (plants; for `margin`, of each search).
    pub budget: usize,
    /// Plants simulated.
    pub evaluations: usize,
    /// Wall time (s).
    pub wall_time_s: f64,
}

/// A manifest that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    /// The file cannot be read.
    #[error("{0}: {1}")]
    Io(PathBuf, std::io::Error),
    /// The file is not a manifest.
    #[error("{0}: {1}")]
    Parse(PathBuf, serde_json::Error),
}

impl Manifest {
    /// A manifest of this tool and version.
    pub fn new(
        scenario_sha256: &str,
        backend: &str,
        precision: &str,
        device: &str,
        command: Command,
    ) -> Manifest {
        Manifest {
            tool: env!("CARGO_PKG_NAME").to_string(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            scenario_sha256: scenario_sha256.to_string(),
            backend: backend.to_string(),
            precision: precision.to_string(),
            device: device.to_string(),
            command,
        }
    }

    /// The campaign plants covered (`run` and `merge` outputs).
    pub fn coverage(&self) -> Option<&Coverage> {
        match &self.command {
            Command::Run(r) => Some(&r.coverage),
            Command::Merge(m) => Some(&m.coverage),
            Command::Simulate(_) | Command::Replay(_) | Command::Worst(_) | Command::Margin(_) => {
                None
            }
        }
    }

    /// The text of the file (keys sorted, two-space indent, final newline).
    pub fn to_json(&self) -> serde_json::Result<String> {
        let map = serde_json::to_value(self)?;
        Ok(serde_json::to_string_pretty(&map)? + "\n")
    }

    /// Writes the manifest to `path` (an output's `manifest.json`, or its staged copy).
    pub fn write(&self, path: &Path) -> std::io::Result<()> {
        let text = self.to_json().map_err(std::io::Error::other)?;
        std::fs::write(path, text)
    }

    /// Reads `dir/manifest.json`.
    pub fn read(dir: &Path) -> Result<Manifest, ManifestError> {
        let p = dir.join(FILE);
        let bytes = std::fs::read(&p).map_err(|e| ManifestError::Io(p.clone(), e))?;
        serde_json::from_slice(&bytes).map_err(|e| ManifestError::Parse(p, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_sorted_and_the_file_round_trips() {
        let m = Manifest::new(
            "abc",
            "cpu",
            "f64",
            "a CPU",
            Command::Run(RunRecord {
                coverage: Coverage {
                    scenario: "s.toml".into(),
                    seed: 3,
                    method: "sobol".into(),
                    plants_total: 10,
                    first_plant: 5,
                    end_plant: 10,
                    plants_covered: 5,
                    wall_time_s: 0.25,
                },
                shard: Shard { index: 1, count: 2 },
                chunk: 4,
                chunks_computed: 2,
                chunks_resumed: 0,
            }),
        );
        let text = m.to_json().unwrap();
        let keys: Vec<&str> = text
            .lines()
            .filter(|l| l.starts_with("  \""))
            .map(|l| l.trim().split('"').nth(1).unwrap())
            .collect();
        let mut sorted = keys.clone();
        sorted.sort();
        assert_eq!(keys, sorted, "{text}");
        assert!(keys.contains(&"command") && keys.contains(&"first_plant"));
        assert!(text.contains("\"command\": \"run\""));
        let back: Manifest = serde_json::from_str(&text).unwrap();
        assert_eq!(back, m);
        assert_eq!(back.coverage().unwrap().first_plant, 5);
    }
}
