//! [`ScenarioError`]: why a scenario cannot be used, naming the key path.

/// A scenario that cannot be used: the key path (`actual.mass`, `disturbance.0.t_on`, or the
/// file for a syntax error) and the reason.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct ScenarioError {
    /// Dotted key path.
    pub key: String,
    /// What is wrong with it.
    pub reason: String,
}

impl ScenarioError {
    /// Builds an error for `key`.
    pub fn new(key: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            key: key.into(),
            reason: reason.into(),
        }
    }
}
