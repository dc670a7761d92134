//! The command-line interface: flags ([`args`]), one module per command ([`commands`]), and
//! the error type that maps failures to exit codes (0 success, 1 run failed, 2 bad input).

pub mod args;
pub mod commands;

use crate::backend::BackendError;
use crate::report::output::OutputError;
use crate::scenario::ScenarioError;
use std::path::PathBuf;

/// A command's failure.
///
/// [`CampaignError::is_bad_input`]: crate::campaign::engine::CampaignError::is_bad_input
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Invalid scenario (names the key and the reason).
    #[error("invalid scenario: {0}")]
    Scenario(#[from] ScenarioError),
    /// Output directory that cannot be used.
    #[error(transparent)]
    Output(#[from] OutputError),
    /// Other bad input (flags, paths).
    #[error("{0}")]
    BadInput(String),
    /// The backend failed while running.
    #[error(transparent)]
    Backend(#[from] BackendError),
    /// A file could not be written or read.
    #[error("{0}: {1}")]
    Io(PathBuf, std::io::Error),
    /// A campaign failed (bad input or a failed run, see [`CampaignError::is_bad_input`]).
    #[error(transparent)]
    Campaign(#[from] crate::campaign::engine::CampaignError),
    /// The run finished but its check failed (e.g. `validate` found a mismatch).
    #[error("{0}")]
    Failed(String),
}

impl CliError {
    /// Exit code: 2 for bad input, 1 for a failed run.
    pub fn exit_code(&self) -> i32 {
        match self {
            CliError::Scenario(_) | CliError::Output(_) | CliError::BadInput(_) => 2,
            CliError::Campaign(e) if e.is_bad_input() => 2,
            CliError::Backend(_)
            | CliError::Io(..)
            | CliError::Failed(_)
            | CliError::Campaign(_) => 1,
        }
    }
}

/// Wraps an I/O error with its path.
pub fn io_err(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> CliError {
    let p = path.into();
    move |e| CliError::Io(p, e)
}

/// Runs a parsed command line.
pub fn run(cli: args::Cli) -> Result<(), CliError> {
    match cli.command {
        args::Command::Simulate(a) => commands::simulate::run(a),
        args::Command::Run(a) => commands::run::run(a),
        args::Command::Merge(a) => commands::merge::run(a),
        args::Command::Replay(a) => commands::replay::run(a),
        args::Command::Validate(a) => commands::validate::run(a),
        args::Command::Bench(a) => commands::bench::run(a),
        args::Command::GpuKernel(a) => {
            crate::backend::gpu::check_lanes(a.gpu_lanes)
                .map_err(|e| CliError::BadInput(e.to_string()))?;
            if a.windows > crate::backend::gpu::pack::MAX_DIST {
                return Err(CliError::BadInput(format!(
                    "--windows: at most {}",
                    crate::backend::gpu::pack::MAX_DIST
                )));
            }
            print!(
                "{}",
                crate::backend::gpu::kernel::shader_source(crate::backend::gpu::codegen::Variant {
                    lanes: a.gpu_lanes,
                    n_dist: a.windows,
                    traced: a.traced,
                    flush: a.flush,
                })
            );
            Ok(())
        }
    }
}
