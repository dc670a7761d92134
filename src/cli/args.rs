//! Raw command-line flags (clap). Validation of their values happens in the commands,
//! before any work starts.

use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;

/// Monte Carlo robustness campaigns for the DSC/SRWNN controller of electrically driven
/// flexible-joint robots, on the CPU and on GPUs (wgpu).
#[derive(Parser, Debug)]
#[command(name = "edfj-mc", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// One plant (the scenario's actual values) with its full trajectory and figures.
    Simulate(SimulateArgs),
    /// A Monte Carlo campaign over the scenario's [uncertainty].
    Run(RunArgs),
    /// Combine the outputs of the shards of one campaign.
    Merge(MergeArgs),
    /// Re-simulate one plant of a campaign with its full trajectory and figures.
    Replay(ReplayArgs),
    /// Run the same plants on the CPU and the GPU; non-zero exit on a mismatch.
    Validate(ValidateArgs),
    /// Plant-steps per second of each backend.
    Bench(BenchArgs),
}

/// Which backend integrates the plants.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum BackendKind {
    /// A hardware GPU when there is one, else the CPU.
    Auto,
    /// The CPU reference path (f64 or f32), on every core.
    Cpu,
    /// The WGSL kernels through wgpu/Vulkan (f32).
    Gpu,
}

/// Flags shared by the commands that load a scenario.
#[derive(clap::Args, Debug, Clone)]
pub struct ScenarioArgs {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
    /// Override a scenario key, e.g. `--set simulation.t_end=1 --set actual.l=0.05`.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

/// Flags that choose a backend.
#[derive(clap::Args, Debug, Clone)]
pub struct BackendArgs {
    /// Backend.
    #[arg(long, value_enum, default_value_t = BackendKind::Auto)]
    pub backend: BackendKind,
    /// Precision of the CPU backend (the GPU backend is f32).
    #[arg(long)]
    pub precision: Option<String>,
    /// GPU adapter to use (substring of its name, as listed in errors and manifests).
    #[arg(long)]
    pub adapter: Option<String>,
    /// CPU worker threads (default: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Plants per SIMD vector on the CPU in f64: 1 is the scalar reference path, 4 or 8 the
    /// lane path (bit-identical results); default: 8 with AVX-512, else 4.
    #[arg(long, value_name = "N")]
    pub cpu_lanes: Option<usize>,
}

/// `edfj-mc simulate`.
#[derive(clap::Args, Debug)]
pub struct SimulateArgs {
    /// Scenario and overrides.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Record every N-th sample in trajectory.csv (default: one row per millisecond).
    #[arg(long)]
    pub trace_every: Option<usize>,
    /// Overwrite an output directory that already holds results.
    #[arg(long)]
    pub force: bool,
    /// Backend selection.
    #[command(flatten)]
    pub backend: BackendArgs,
}

/// `edfj-mc bench`.
#[derive(clap::Args, Debug)]
pub struct BenchArgs {
    /// Backend to measure (auto: the CPU, plus the GPU when there is one).
    #[arg(long, value_enum, default_value_t = BackendKind::Cpu)]
    pub backend: BackendKind,
    /// Scenario to integrate (default: the built-in paper scenario).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Steps per plant (default 5000; 24 on a CPU Vulkan device such as lavapipe).
    #[arg(long)]
    pub steps: Option<usize>,
    /// Plant counts to measure (comma separated; default: 8 per core on the CPU; 10³, 10⁴,
    /// 10⁵ on the GPU backend).
    #[arg(long, value_delimiter = ',')]
    pub plants: Vec<usize>,
    /// GPU adapter (substring of its name); with `--backend auto` it also admits a CPU
    /// Vulkan device such as lavapipe, to compare it with the CPU backend in one run.
    #[arg(long)]
    pub adapter: Option<String>,
    /// Width of the f64 lane rows (1: scalar rows only); default: 8 with AVX-512, else 4.
    #[arg(long, value_name = "N")]
    pub cpu_lanes: Option<usize>,
    /// Print a JSON array of rows instead of a table.
    #[arg(long)]
    pub json: bool,
}

/// `edfj-mc run`.
#[derive(clap::Args, Debug)]
pub struct RunArgs {
    /// Scenario and overrides.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Number of plants (same as `--set sampling.plants=N`).
    #[arg(long)]
    pub plants: Option<usize>,
    /// Sampling seed (same as `--set sampling.seed=S`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run shard s of S (plants ⌊sN/S⌋..⌊(s+1)N/S⌋); default from SLURM_ARRAY_TASK_ID and
    /// SLURM_ARRAY_TASK_COUNT when both are set, else the whole campaign.
    #[arg(long, value_name = "s/S")]
    pub shard: Option<String>,
    /// Overwrite an output directory that holds results or an interrupted run.
    #[arg(long)]
    pub force: bool,
    /// Continue an interrupted run in --out, keeping its finished chunks.
    #[arg(long)]
    pub resume: bool,
    /// Plants per chunk (the unit of progress and of --resume; default: the backend's).
    #[arg(long)]
    pub chunk: Option<usize>,
    /// Backend selection.
    #[command(flatten)]
    pub backend: BackendArgs,
}

/// `edfj-mc merge`.
#[derive(clap::Args, Debug)]
pub struct MergeArgs {
    /// Output directories of the shards.
    #[arg(required = true)]
    pub shards: Vec<PathBuf>,
    /// Output directory of the merged campaign.
    #[arg(long)]
    pub out: PathBuf,
    /// Overwrite an output directory that already holds results.
    #[arg(long)]
    pub force: bool,
}

/// `edfj-mc replay`.
#[derive(clap::Args, Debug)]
pub struct ReplayArgs {
    /// Output directory of a campaign (or of one of its shards).
    pub campaign: PathBuf,
    /// Plant index k.
    #[arg(long)]
    pub plant: usize,
    /// Output directory for the plant's trajectory, metrics and figures.
    #[arg(long)]
    pub out: PathBuf,
    /// Record every N-th sample (default: one row per millisecond).
    #[arg(long)]
    pub trace_every: Option<usize>,
    /// Overwrite an output directory that already holds results.
    #[arg(long)]
    pub force: bool,
    /// Backend (default: the campaign's backend and precision).
    #[arg(long, value_enum)]
    pub backend: Option<BackendKind>,
    /// Precision of the CPU backend (default: the campaign's).
    #[arg(long)]
    pub precision: Option<String>,
    /// GPU adapter (substring of its name).
    #[arg(long)]
    pub adapter: Option<String>,
}

/// `edfj-mc validate`.
#[derive(clap::Args, Debug)]
pub struct ValidateArgs {
    /// Scenario and overrides.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Plants to compare: the first N of the campaign (default 64; a scenario without
    /// [uncertainty] has one plant).
    #[arg(long)]
    pub plants: Option<usize>,
    /// GPU adapter (substring of its name).
    #[arg(long)]
    pub adapter: Option<String>,
    /// Worst plants to print.
    #[arg(long, default_value_t = 5)]
    pub show: usize,
    /// Plants per SIMD vector of the CPU f64 reference: 1 is the scalar reference path, 4 or 8 the
    /// lane path (bit-identical results); default: 8 with AVX-512, else 4.
    #[arg(long, value_name = "N")]
    pub cpu_lanes: Option<usize>,
}
