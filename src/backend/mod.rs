//! Backends: a chunk of plants in, a chunk of metrics out. The campaign engine, `validate`
//! and `bench` only see the [`Backend`] trait.

pub mod cpu;
pub mod gpu;

use crate::model::params::RunParams;
use crate::sim::metrics::RunMetrics;
use crate::sim::run::RunOutput;

pub use crate::real::Precision;

/// Failures of a backend while running (not bad input).
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// No GPU adapter could be found.
    #[error("no GPU adapter found: {0}")]
    NoAdapter(String),
    /// The GPU device was lost.
    #[error("GPU device lost: {0}")]
    DeviceLost(String),
    /// The device ran out of memory.
    #[error("GPU out of memory: {0}")]
    OutOfMemory(String),
    /// Any other GPU failure.
    #[error("GPU error: {0}")]
    Gpu(String),
    /// The plants of a chunk cannot be run by this backend.
    #[error("unsupported input: {0}")]
    Unsupported(String),
}

/// Something that simulates plants.
pub trait Backend: Send + Sync {
    /// `"cpu"` or `"gpu"`.
    fn name(&self) -> &'static str;
    /// The device, in words (CPU model and threads, or GPU adapter and driver).
    fn device(&self) -> String;
    /// Precision of the integration.
    fn precision(&self) -> Precision;
    /// Plants per campaign chunk that keep this backend busy (a chunk is also the unit of
    /// `--resume`).
    fn preferred_chunk(&self) -> usize {
        256
    }
    /// Simulates each plant from t = 0 to its T; metrics in the same order as `plants`.
    fn run_chunk(&self, plants: &[RunParams]) -> Result<Vec<RunMetrics>, BackendError>;
    /// Simulates one plant with a trace of every `trace_every`-th sample.
    fn simulate_traced(
        &self,
        plant: &RunParams,
        trace_every: usize,
    ) -> Result<RunOutput, BackendError>;
}
