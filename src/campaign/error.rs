//! How a campaign fails, and the I/O helper every part of it shares. A leaf of
//! [`crate::campaign`]: the engine, `merge` and the aggregation all report through
//! [`CampaignError`] without depending on one another.

use crate::backend::BackendError;
use crate::report::output::OutputError;
use crate::scenario::ScenarioError;
use std::path::PathBuf;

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
    /// Something could not be encoded as TOML or JSON (never expected for validated data).
    #[error("cannot encode {what}: {reason}")]
    Encode {
        /// What was being encoded.
        what: String,
        /// The encoder's message.
        reason: String,
    },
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

/// Maps an I/O error on `p` into a [`CampaignError::Io`].
pub fn io<P: Into<PathBuf>>(p: P) -> impl FnOnce(std::io::Error) -> CampaignError {
    let p = p.into();
    move |e| CampaignError::Io(p, e)
}

/// Maps an encoder's error while encoding `what` into a [`CampaignError::Encode`].
pub fn encode_err<E: std::fmt::Display>(what: &str) -> impl FnOnce(E) -> CampaignError + '_ {
    move |e| CampaignError::Encode {
        what: what.to_string(),
        reason: e.to_string(),
    }
}

/// Maps any error on file `p` (a plot, a parse) into a [`CampaignError::Io`].
pub fn file_err<P: Into<PathBuf>, E: std::fmt::Display>(p: P) -> impl FnOnce(E) -> CampaignError {
    let p = p.into();
    move |e| CampaignError::Io(p, std::io::Error::other(e.to_string()))
}
