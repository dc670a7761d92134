//! The CPU backend: the reference closed loop of [`crate::sim`], in f64 or f32, with rayon
//! spreading plants over threads (each plant is integrated by one thread, so results do not
//! depend on the number of threads).

use super::{Backend, BackendError, Precision};
use crate::model::params::RunParams;
use crate::sim::metrics::RunMetrics;
use crate::sim::run::{simulate, RunOutput};
use rayon::prelude::*;

/// CPU backend over a rayon pool.
pub struct CpuBackend {
    precision: Precision,
    pool: rayon::ThreadPool,
}

impl CpuBackend {
    /// A backend with `threads` worker threads (0: one per core).
    pub fn new(precision: Precision, threads: usize) -> Result<Self, BackendError> {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| BackendError::Unsupported(format!("cannot start threads: {e}")))?;
        Ok(Self { precision, pool })
    }

    /// Worker threads.
    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    fn one(&self, p: &RunParams, trace: Option<usize>) -> RunOutput {
        match self.precision {
            Precision::F64 => simulate::<f64>(p, trace),
            Precision::F32 => simulate::<f32>(p, trace),
        }
    }
}

impl Backend for CpuBackend {
    fn name(&self) -> &'static str {
        "cpu"
    }
    fn device(&self) -> String {
        format!("{} ({} threads)", cpu_model(), self.threads())
    }
    fn precision(&self) -> Precision {
        self.precision
    }
    fn preferred_chunk(&self) -> usize {
        32 * self.threads()
    }
    fn run_chunk(&self, plants: &[RunParams]) -> Result<Vec<RunMetrics>, BackendError> {
        Ok(self.pool.install(|| {
            plants
                .par_iter()
                .with_max_len(1)
                .map(|p| self.one(p, None).metrics)
                .collect()
        }))
    }
    fn simulate_traced(
        &self,
        plant: &RunParams,
        trace_every: usize,
    ) -> Result<RunOutput, BackendError> {
        Ok(self.one(plant, Some(trace_every.max(1))))
    }
}

/// The CPU's model name from /proc/cpuinfo, or the architecture.
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|m| m.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string())
}
