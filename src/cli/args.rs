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
    /// Steps per plant.
    #[arg(long, default_value_t = 5000)]
    pub steps: usize,
    /// Plant counts to measure (comma separated; default depends on the backend).
    #[arg(long, value_delimiter = ',')]
    pub plants: Vec<usize>,
    /// GPU adapter (substring of its name).
    #[arg(long)]
    pub adapter: Option<String>,
    /// Print a JSON array of rows instead of a table.
    #[arg(long)]
    pub json: bool,
}
