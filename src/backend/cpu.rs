//! The CPU backend: the closed loop of [`crate::sim`] with rayon spreading plants over
//! threads, either one plant at a time in f64 or f32 (the scalar reference path) or several
//! plants per SIMD vector ([`crate::sim::lanes`]: the default in f64, `--cpu-lanes 8` in f32).
//! In f64 the two agree within 1e-9 relative (the lanes' exp uses fused multiply-adds); traced runs of the lane path use the lanes' arithmetic
//! ([`simulate_lane_arithmetic`]) and reproduce its results exactly; and a plant's
//! result depends neither on the number of threads nor on the lane, pack or chunk it falls in.

use super::{Backend, BackendError, Precision};
use crate::model::params::RunParams;
use crate::sim::lanes::{run_worker, simulate_lane_arithmetic, Isa, LaneConfig};
use crate::sim::metrics::RunMetrics;
use crate::sim::run::{simulate, RunOutput};
use rayon::prelude::*;
use std::sync::atomic::AtomicUsize;

/// What the device string of the f32 lane path says (after the width): `replay` takes the
/// f32 lanes' arithmetic for a campaign whose device names it.
pub const F32_LANES_DEVICE: &str = "f32 lanes";

/// CPU backend over a rayon pool.
pub struct CpuBackend {
    precision: Precision,
    pool: rayon::ThreadPool,
    /// `None`: the scalar path.
    lanes: Option<LaneConfig>,
}

impl CpuBackend {
    /// A backend with `threads` worker threads (0: one per core) and the default path: SIMD
    /// lanes as wide as the processor allows in f64, the scalar path in f32.
    pub fn new(precision: Precision, threads: usize) -> Result<Self, BackendError> {
        Self::with_lanes(precision, threads, None)
    }

    /// A backend with `lanes` plants per vector: `Some(1)` is the scalar path, `Some(4)` or
    /// `Some(8)` the lane path (f32: `Some(8)` only), `None` the default of
    /// [`CpuBackend::new`].
    pub fn with_lanes(
        precision: Precision,
        threads: usize,
        lanes: Option<usize>,
    ) -> Result<Self, BackendError> {
        let lanes = match (precision, lanes) {
            (_, Some(1)) | (Precision::F32, None) => None,
            // Without AVX2 the lanes are portable code whose fused multiply-adds are
            // library calls, slower than the scalar path: take the scalar path then.
            (Precision::F64, None) => Some(LaneConfig::auto()).filter(|c| c.isa != Isa::Portable),
            (Precision::F64, Some(n)) => Some(
                LaneConfig::new(n)
                    .map_err(|e| BackendError::Unsupported(format!("--cpu-lanes {e}")))?,
            ),
            (Precision::F32, Some(n)) => Some(
                LaneConfig::f32(n)
                    .map_err(|e| BackendError::Unsupported(format!("--cpu-lanes {e}")))?,
            ),
        };
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .map_err(|e| BackendError::Unsupported(format!("cannot start threads: {e}")))?;
        Ok(Self {
            precision,
            pool,
            lanes,
        })
    }

    /// Worker threads.
    pub fn threads(&self) -> usize {
        self.pool.current_num_threads()
    }

    /// Plants per vector (1: the scalar path).
    pub fn lanes(&self) -> usize {
        self.lanes.map_or(1, |c| c.lanes)
    }

    fn one(&self, p: &RunParams, trace: Option<usize>) -> RunOutput {
        match self.precision {
            Precision::F64 => simulate::<f64>(p, trace),
            Precision::F32 => simulate::<f32>(p, trace),
        }
    }

    /// One traced plant, computed as the backend's campaigns compute it: with the lane
    /// path's arithmetic on the lane path ([`simulate_lane_arithmetic`], bit-identical to a
    /// lane), so that `replay` reproduces a lane-path campaign's metrics exactly.
    fn one_traced(&self, p: &RunParams, trace: Option<usize>) -> RunOutput {
        match (self.precision, self.lanes) {
            (precision, Some(_)) => simulate_lane_arithmetic(p, precision, trace),
            _ => self.one(p, trace),
        }
    }

    /// The lane path: one worker per thread, each taking plants from a shared counter.
    fn run_lanes(&self, cfg: LaneConfig, plants: &[RunParams]) -> Vec<RunMetrics> {
        let next = AtomicUsize::new(0);
        let workers = self.threads().min(plants.len().div_ceil(cfg.lanes)).max(1);
        let parts: Vec<Vec<(usize, RunMetrics)>> = self.pool.install(|| {
            (0..workers)
                .into_par_iter()
                .with_max_len(1)
                .map(|_| {
                    let mut done = Vec::new();
                    run_worker(cfg, plants, &next, false, &mut |k, o| {
                        done.push((k, o.metrics))
                    });
                    done
                })
                .collect()
        });
        let mut out: Vec<Option<RunMetrics>> = vec![None; plants.len()];
        for (k, m) in parts.into_iter().flatten() {
            out[k] = Some(m);
        }
        out.into_iter()
            .map(|m| m.expect("every plant is integrated once"))
            .collect()
    }
}

impl Backend for CpuBackend {
    fn name(&self) -> &'static str {
        "cpu"
    }
    fn device(&self) -> String {
        match self.lanes {
            None => format!("{} ({} threads)", cpu_model(), self.threads()),
            Some(c) => format!(
                "{} ({} threads, {} {}, {})",
                cpu_model(),
                self.threads(),
                c.lanes,
                match c.precision {
                    Precision::F64 => "f64 lanes",
                    Precision::F32 => F32_LANES_DEVICE,
                },
                c.isa.name()
            ),
        }
    }
    fn precision(&self) -> Precision {
        self.precision
    }
    fn preferred_chunk(&self) -> usize {
        match self.lanes {
            None => 32 * self.threads(),
            // Enough plants for every lane of every thread to take several in turn.
            Some(c) => 8 * c.lanes * self.threads(),
        }
    }
    fn run_chunk(&self, plants: &[RunParams]) -> Result<Vec<RunMetrics>, BackendError> {
        if let Some(cfg) = self.lanes {
            return Ok(self.run_lanes(cfg, plants));
        }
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
        // Traced runs (simulate, replay) integrate one plant alone, with the arithmetic of
        // the backend's path (the lanes' on the lane path).
        Ok(self.one_traced(plant, Some(trace_every.max(1))))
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
