//! Raw command-line flags (clap). Clap checks the choices (`--backend`, `--precision`);
//! validation of the other values happens in the commands, before any work starts.

use crate::backend::Precision;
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
    /// Sobol' indices: a campaign on the Saltelli design of a base of N points (`run` with
    /// [sampling] method = "saltelli", base = N); writes sobol.json beside the run's outputs.
    Sensitivity(SensitivityArgs),
    /// Combine the outputs of the shards of one campaign.
    Merge(MergeArgs),
    /// Re-simulate one plant of a campaign (or of a worst-case search) with its trajectory.
    Replay(ReplayArgs),
    /// Search the [uncertainty] box for the plant that breaks the spec worst.
    Worst(WorstArgs),
    /// The largest scale k of the declared uncertainty with no failing plant found.
    Margin(MarginArgs),
    /// Run the same plants on the CPU and the GPU; non-zero exit on a mismatch.
    Validate(ValidateArgs),
    /// Plant-steps per second of each backend.
    Bench(BenchArgs),
    /// Print the generated WGSL kernel of one variant (for reading it).
    #[command(hide = true)]
    GpuKernel(GpuKernelArgs),
}

/// `edfj-mc gpu-kernel` (hidden).
#[derive(clap::Args, Debug)]
pub struct GpuKernelArgs {
    /// Invocations per plant (1: one per plant; 2..64: a plant over a workgroup).
    #[arg(long, default_value_t = 1)]
    pub gpu_lanes: usize,
    /// Disturbance windows the kernel is compiled for.
    #[arg(long, default_value_t = 2)]
    pub windows: usize,
    /// The traced variant (writes the trace of plant 0).
    #[arg(long)]
    pub traced: bool,
    /// The CPU-device variant (network weights and memories flushed below 2^-60).
    #[arg(long)]
    pub flush: bool,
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

/// The precision of the CPU backend's integration.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PrecisionArg {
    /// IEEE single precision (as on the GPU).
    F32,
    /// IEEE double precision (the reference).
    F64,
}

impl From<PrecisionArg> for Precision {
    fn from(p: PrecisionArg) -> Precision {
        match p {
            PrecisionArg::F32 => Precision::F32,
            PrecisionArg::F64 => Precision::F64,
        }
    }
}

impl From<Precision> for PrecisionArg {
    fn from(p: Precision) -> PrecisionArg {
        match p {
            Precision::F32 => PrecisionArg::F32,
            Precision::F64 => PrecisionArg::F64,
        }
    }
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
    #[arg(long, value_enum)]
    pub precision: Option<PrecisionArg>,
    /// GPU adapter to use (substring of its name, as listed in errors and manifests).
    #[arg(long)]
    pub adapter: Option<String>,
    /// CPU worker threads (default: one per core).
    #[arg(long, default_value_t = 0)]
    pub threads: usize,
    /// Plants per SIMD vector on the CPU in f64: 1 is the scalar reference path, 4 or 8 the
    /// lane path (within 1e-9 relative of the scalar path); default: 8 with AVX2 or AVX-512
    /// (without AVX2 the scalar path).
    #[arg(long, value_name = "N")]
    pub cpu_lanes: Option<usize>,
    /// GPU invocations per plant: 1 (a plant in one invocation's registers) or 2, 4, 8,
    /// 16, 32, 64 (a plant spread over a workgroup). Default: 1 on CPU Vulkan devices, 16
    /// on GPUs.
    #[arg(long, value_name = "N")]
    pub gpu_lanes: Option<usize>,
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
    /// Steps per plant (default 5000; on a CPU Vulkan device such as lavapipe, about 10⁶
    /// plant-steps per row, at least 200 steps: 1024 steps for 10³ plants, 200 for 10⁴ and 10⁵).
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
    /// Width of the f64 lane rows (1: scalar rows only); default: 8 with AVX2 or AVX-512
    /// (without AVX2 the scalar path).
    #[arg(long, value_name = "N")]
    pub cpu_lanes: Option<usize>,
    /// GPU invocations per plant to measure (default: 1 and 16).
    #[arg(long, value_name = "N")]
    pub gpu_lanes: Option<usize>,
    /// Print a JSON array of rows instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Plants of the `host` row (a whole campaign of 2-step plants without integration;
    /// CPU and auto; default 10⁵) and of the `campaign` row (a whole campaign on the GPU,
    /// showing the host's work overlapping the device's; default 10⁵, 10⁴ on a CPU Vulkan
    /// device); 0 leaves them out.
    #[arg(long)]
    pub campaign_plants: Option<usize>,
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
    /// Run shard s of S (plants ⌊sN/S⌋..⌊(s+1)N/S⌋). Without it: from Slurm's
    /// SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT when both are set, else from a Kubernetes
    /// indexed Job's JOB_COMPLETION_INDEX with the count in EDFJ_SHARD_COUNT (one without the
    /// other is an error), else the whole campaign. --shard wins over Slurm, Slurm over
    /// Kubernetes.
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
    /// Add chunks of plants until the 95 % Wilson half-width of the pass rate is at most H
    /// (or --plants, the cap, is reached); the output is that of `run --plants <count>`.
    /// Needs a [spec] and random or sobol sampling.
    #[arg(long, value_name = "H", conflicts_with = "demonstrate")]
    pub target_halfwidth: Option<f64>,
    /// Zero-failure demonstration of a failure probability ≤ P (pass probability ≥ 1 − P)
    /// at 95 % confidence: n = ⌈ln 0.05 / ln(1 − P)⌉ plants (299 for P = 0.01), stopping
    /// at the first failure (exit 1, naming it).
    /// Needs a [spec] and random or sobol sampling; sets the plant count itself.
    #[arg(long, value_name = "P", conflicts_with = "plants")]
    pub demonstrate: Option<f64>,
    /// Backend selection.
    #[command(flatten)]
    pub backend: BackendArgs,
}

/// `edfj-mc sensitivity`.
#[derive(clap::Args, Debug)]
pub struct SensitivityArgs {
    /// Scenario and overrides.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Base size N of the design (N·(d + 2) plants for d sampled scalars); a power of two
    /// keeps the Sobol base balanced.
    #[arg(long, value_name = "N")]
    pub base: usize,
    /// Sampling seed (same as `--set sampling.seed=S`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Run shard s of S of the design (merge the shards for sobol.json).
    #[arg(long, value_name = "s/S")]
    pub shard: Option<String>,
    /// Overwrite an output directory that holds results or an interrupted run.
    #[arg(long)]
    pub force: bool,
    /// Continue an interrupted run in --out.
    #[arg(long)]
    pub resume: bool,
    /// Plants per chunk.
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
    #[arg(long, value_enum)]
    pub precision: Option<PrecisionArg>,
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
    /// GPU invocations per plant (default: the device's; see `simulate --help`).
    #[arg(long, value_name = "N")]
    pub gpu_lanes: Option<usize>,
    /// Worst plants to print.
    #[arg(long, default_value_t = 5)]
    pub show: usize,
    /// Plants per SIMD vector of the CPU f64 reference: 1 is the scalar reference path, 4 or 8 the
    /// lane path (within 1e-9 relative of the scalar path); default: 8 with AVX2 or AVX-512
    /// (without AVX2 the scalar path).
    #[arg(long, value_name = "N")]
    pub cpu_lanes: Option<usize>,
}

/// Flags shared by `worst` and `margin`.
#[derive(clap::Args, Debug, Clone)]
pub struct SearchArgs {
    /// Seed of the search (default: the scenario's [sampling] seed, else 0).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Tail probability Q cut from each unbounded side (normal, lognormal) of the box.
    #[arg(long, default_value_t = 1e-3)]
    pub tail: f64,
    /// First CMA-ES population (default: max(4 + ⌊3 ln d⌋, ⌊budget/32⌋)).
    #[arg(long)]
    pub population: Option<usize>,
    /// Overwrite an output directory that already holds results.
    #[arg(long)]
    pub force: bool,
}

/// `edfj-mc worst`.
#[derive(clap::Args, Debug)]
pub struct WorstArgs {
    /// Scenario and overrides.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Plants to simulate at most.
    #[arg(long, default_value_t = 1024)]
    pub budget: usize,
    /// `margin` (the spec margin, minimised), a metric column such as `e_ult_3` or a metric
    /// such as `e_ult` (its largest joint), maximised.
    #[arg(long, default_value = "margin")]
    pub objective: String,
    /// Search flags.
    #[command(flatten)]
    pub search: SearchArgs,
    /// Backend selection.
    #[command(flatten)]
    pub backend: BackendArgs,
}

/// `edfj-mc margin`.
#[derive(clap::Args, Debug)]
pub struct MarginArgs {
    /// Scenario and overrides.
    #[command(flatten)]
    pub scenario: ScenarioArgs,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Plants to simulate at most in each level's search.
    #[arg(long, default_value_t = 512)]
    pub budget: usize,
    /// Stop when k_fail/k_pass ≤ 1 + TOL.
    #[arg(long, default_value_t = 0.05)]
    pub tol: f64,
    /// Search flags.
    #[command(flatten)]
    pub search: SearchArgs,
    /// Backend selection.
    #[command(flatten)]
    pub backend: BackendArgs,
}
