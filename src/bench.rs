//! Throughput of the closed loop on a backend, in plant-steps per second: the one
//! measurement behind `edfj-mc bench`, `cargo bench` and the GPU throughput test.
//!
//! [`measure`] integrates copies of one plant: first one plant for one step (the warm-up:
//! kernel compilation, caches, thread start-up; timed separately), then all the copies in
//! chunks of the backend's preferred size, so host memory stays bounded for any plant count.
//! The wall time covers everything a campaign chunk costs (packing, upload, readback); the
//! best of the repeats is kept.

use crate::backend::{Backend, BackendError};
use crate::model::params::RunParams;
use serde::Serialize;
use std::time::Instant;

/// Steps per plant when none are asked for.
pub const DEFAULT_STEPS: usize = 5000;
/// Plant-steps a GPU row integrates on a CPU Vulkan device (such as lavapipe, which runs
/// the kernel some 10⁴ times slower than a GPU) when no steps are asked for: enough that
/// the fixed costs of a chunk (packing, upload, the dispatch's start, readback; about 5 ms
/// for 10³ plants on lavapipe) weigh little, as over a campaign's horizon. See
/// [`cpu_vulkan_steps`].
pub const CPU_VULKAN_PLANT_STEPS: usize = 1 << 20;
/// Bounds of [`cpu_vulkan_steps`].
/// The lower bound keeps a row's fixed costs small at 10⁵ plants: packing, uploading and
/// reading back 10⁵ plants takes about 0.7 s on lavapipe, a third of a 24-step row
/// (1.22·10⁶ plant-steps/s at 24 steps, 1.70·10⁶ at 200, idle, 2026-12-15).
pub const CPU_VULKAN_STEPS: std::ops::RangeInclusive<usize> = 200..=1024;

/// Default steps per plant of a GPU row of `plants` plants on a CPU Vulkan device:
/// [`CPU_VULKAN_PLANT_STEPS`] / `plants` within [`CPU_VULKAN_STEPS`] (10³ plants: 1024
/// steps, 10⁴ and 10⁵: 200).
pub fn cpu_vulkan_steps(plants: usize) -> usize {
    (CPU_VULKAN_PLANT_STEPS / plants.max(1))
        .clamp(*CPU_VULKAN_STEPS.start(), *CPU_VULKAN_STEPS.end())
}
/// Plant counts measured on the GPU when none are asked for.
pub const GPU_PLANTS: [usize; 3] = [1_000, 10_000, 100_000];

/// One measurement: a row of `edfj-mc bench` (and of its `--json` array).
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    /// `cpu` or `gpu`.
    pub backend: String,
    /// `f32` or `f64`.
    pub precision: String,
    /// Plants integrated.
    pub plants: usize,
    /// Steps per plant.
    pub steps: usize,
    /// CPU threads (or 0 for the GPU).
    pub threads: usize,
    /// plants × steps / wall time.
    pub plant_steps_per_s: f64,
    /// Device, in words.
    pub device: String,
    /// GPU: invocations per plant (the mapping, `--gpu-lanes`); CPU: plants per SIMD vector
    /// (`--cpu-lanes`, 1 for the scalar path).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lanes: Option<usize>,
    /// GPU: samples one dispatch advances a plant by.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub steps_per_dispatch: Option<usize>,
    /// GPU: seconds of the first dispatch (one plant, one step), which includes the
    /// pipeline creation and the driver's compilation unless the driver cached it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_dispatch_s: Option<f64>,
    /// Wall time of the best repeat (s); not in the JSON rows.
    #[serde(skip)]
    pub wall_s: f64,
    /// Wall time of the warm-up (s); not in the JSON rows.
    #[serde(skip)]
    pub warmup_s: f64,
}

/// A measurement that could not be made.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The backend failed.
    #[error(transparent)]
    Backend(#[from] BackendError),
    /// A plant diverged, so its steps would not all be integrated.
    #[error("bench plant diverged; choose stable gains")]
    Diverged,
}

/// `p` with a horizon of `steps` steps and no settling window.
pub fn with_steps(p: &RunParams, steps: usize) -> RunParams {
    let mut p = p.clone();
    p.simulation.t_end = steps as f64 * p.simulation.dt;
    p.simulation.t_settle = 0.0;
    p
}

/// Times `backend` on `plants` copies of `p` (see the module docs), best of `repeats`;
/// `threads` is reported as is (0 for a GPU).
pub fn measure(
    backend: &dyn Backend,
    p: &RunParams,
    plants: usize,
    threads: usize,
    repeats: usize,
) -> Result<BenchRow, BenchError> {
    let mut warm = p.clone();
    warm.simulation.t_end = warm.simulation.dt;
    let t0 = Instant::now();
    backend.run_chunk(std::slice::from_ref(&warm))?;
    let warmup_s = t0.elapsed().as_secs_f64();

    let cap = backend.preferred_chunk().min(plants).max(1);
    let chunk = vec![p.clone(); cap];
    let mut best = f64::INFINITY;
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        let mut left = plants;
        while left > 0 {
            let k = left.min(cap);
            if backend.run_chunk(&chunk[..k])?.iter().any(|m| m.diverged) {
                return Err(BenchError::Diverged);
            }
            left -= k;
        }
        best = best.min(t.elapsed().as_secs_f64());
    }
    let steps = p.simulation.n_steps();
    Ok(BenchRow {
        backend: backend.name().into(),
        precision: backend.precision().name().into(),
        plants,
        steps,
        threads,
        plant_steps_per_s: (plants * steps) as f64 / best,
        device: backend.device(),
        lanes: None,
        steps_per_dispatch: None,
        first_dispatch_s: None,
        wall_s: best,
        warmup_s,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_vulkan_rows_integrate_about_the_plant_step_budget() {
        for (plants, want) in [(1_000, 1024), (10_000, 200), (100_000, 200), (1, 1024)] {
            assert_eq!(cpu_vulkan_steps(plants), want, "steps for {plants} plants");
        }
        // Inside the bounds, a row integrates the budget to within one step per plant.
        for plants in [1_100, 2_000, 5_000] {
            let ps = plants * cpu_vulkan_steps(plants);
            assert!(
                ps <= CPU_VULKAN_PLANT_STEPS && ps + plants > CPU_VULKAN_PLANT_STEPS,
                "{plants} plants: {ps} plant-steps vs budget {CPU_VULKAN_PLANT_STEPS}"
            );
        }
    }
}
