//! [`CliError`]: a command's failure, and the exit code it maps to (0 success, 1 run failed,
//! 2 bad input).

use crate::backend::BackendError;
use crate::bench::BenchError;
use crate::report::output::OutputError;
use crate::scenario::ScenarioError;
use std::path::PathBuf;

/// A command's failure.
///
/// [`CampaignError::is_bad_input`]: crate::campaign::CampaignError::is_bad_input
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
    Campaign(#[from] crate::campaign::CampaignError),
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

impl From<BenchError> for CliError {
    fn from(e: BenchError) -> Self {
        match e {
            BenchError::Backend(b) => CliError::Backend(b),
            BenchError::Diverged => CliError::Failed(e.to_string()),
        }
    }
}
