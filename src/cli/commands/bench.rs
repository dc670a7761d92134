//! `edfj-mc bench`: plant-steps per second of the closed loop on each backend.

use crate::backend::cpu::CpuBackend;
use crate::backend::{Backend, Precision};
use crate::cli::args::{BackendKind, BenchArgs};
use crate::cli::CliError;
use crate::model::params::RunParams;
use crate::scenario::{load_file, load_str};
use serde::Serialize;
use std::time::Instant;

/// One measurement.
#[derive(Debug, Clone, Serialize)]
pub struct BenchRow {
    /// `cpu` or `gpu`.
    pub backend: String,
    /// `f32` or `f64`.
    pub precision: String,
    /// Plants integrated together.
    pub plants: usize,
    /// Steps per plant.
    pub steps: usize,
    /// CPU threads (or 0 for the GPU).
    pub threads: usize,
    /// Plants per SIMD vector on the CPU: 1 for the scalar path (0 for the GPU).
    pub lanes: usize,
    /// plants × steps / wall time.
    pub plant_steps_per_s: f64,
    /// Device, in words.
    pub device: String,
}

/// Times `backend` on `plants` copies of `p` (best of `repeats`).
pub fn measure(
    backend: &dyn Backend,
    p: &RunParams,
    plants: usize,
    threads: usize,
    repeats: usize,
) -> Result<BenchRow, CliError> {
    let chunk = vec![p.clone(); plants];
    let mut best = f64::INFINITY;
    for _ in 0..repeats.max(1) {
        let t = Instant::now();
        let m = backend.run_chunk(&chunk)?;
        best = best.min(t.elapsed().as_secs_f64());
        if m.iter().any(|m| m.diverged) {
            return Err(CliError::Failed(
                "bench plant diverged; choose stable gains".into(),
            ));
        }
    }
    Ok(BenchRow {
        backend: backend.name().into(),
        precision: backend.precision().name().into(),
        plants,
        steps: p.simulation.n_steps(),
        threads,
        lanes: 1,
        plant_steps_per_s: (plants * p.simulation.n_steps()) as f64 / best,
        device: backend.device(),
    })
}

/// [`measure`] on the CPU backend, with its threads and lanes in the row.
pub fn measure_cpu(
    backend: &CpuBackend,
    p: &RunParams,
    plants: usize,
    repeats: usize,
) -> Result<BenchRow, CliError> {
    let mut row = measure(backend, p, plants, backend.threads(), repeats)?;
    row.lanes = backend.lanes();
    Ok(row)
}

/// Runs the command.
pub fn run(a: BenchArgs) -> Result<(), CliError> {
    if a.steps == Some(0) {
        return Err(CliError::BadInput("--steps: must be at least 1".into()));
    }
    let scn = match &a.scenario {
        Some(path) => load_file(path, &[])?,
        None => load_str(crate::scenario::PAPER_TOML, "built-in paper scenario", &[])?,
    };
    // The horizon is the number of steps asked for.
    let with_steps = |steps: usize| {
        let mut p = scn.run.clone();
        p.simulation.t_end = steps as f64 * p.simulation.dt;
        p.simulation.t_settle = 0.0;
        p
    };
    let p = with_steps(a.steps.unwrap_or(5000));
    let mut rows = Vec::new();
    if matches!(a.backend, BackendKind::Cpu | BackendKind::Auto) {
        let cores = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1);
        let counts = |per_thread: usize, threads: usize| {
            if a.plants.is_empty() || threads == 1 {
                vec![per_thread * threads]
            } else {
                a.plants.clone()
            }
        };
        for precision in [Precision::F64, Precision::F32] {
            // The scalar reference path, then (f64) the lane path: one core, then all.
            let mut widths = vec![Some(1)];
            if precision == Precision::F64 && a.cpu_lanes != Some(1) {
                widths.push(a.cpu_lanes);
            }
            for lanes in widths {
                for threads in [1, cores] {
                    let b = super::cpu_with_lanes(precision, threads, lanes)?;
                    let per_thread = match b.lanes() {
                        1 if threads == 1 => 1,
                        1 => 8,
                        l => 2 * l,
                    };
                    for n in counts(per_thread, threads) {
                        rows.push(measure_cpu(&b, &p, n, if threads == 1 { 3 } else { 2 })?);
                    }
                }
            }
        }
    }
    if matches!(a.backend, BackendKind::Gpu | BackendKind::Auto) {
        let gpu = match crate::backend::gpu::GpuBackend::new(a.adapter.as_deref()) {
            // `auto` measures hardware GPUs only (the CPU rows already measure this machine),
            // unless --adapter names the device.
            Ok(g)
                if a.backend == BackendKind::Auto
                    && g.context().is_cpu()
                    && a.adapter.is_none() =>
            {
                None
            }
            Ok(g) => Some(g),
            Err(_) if a.backend == BackendKind::Auto => None,
            Err(e) => return Err(e.into()),
        };
        if let Some(gpu) = gpu {
            // A CPU Vulkan device runs the kernel some 10⁴ times slower than a GPU: keep its
            // default bench short.
            let cpu_device = gpu.context().is_cpu();
            let p = match a.steps {
                Some(s) => with_steps(s),
                None if cpu_device => with_steps(24),
                None => p.clone(),
            };
            let counts = if a.plants.is_empty() {
                vec![1_000, 10_000, 100_000]
            } else {
                a.plants.clone()
            };
            for n in counts {
                let r = crate::backend::gpu::bench(&gpu, &p, n)?;
                if r.diverged > 0 {
                    return Err(CliError::Failed(
                        "bench plant diverged; choose stable gains".into(),
                    ));
                }
                rows.push(BenchRow {
                    backend: "gpu".into(),
                    precision: "f32".into(),
                    plants: n,
                    steps: r.steps_per_plant,
                    threads: 0,
                    lanes: 0,
                    plant_steps_per_s: r.plant_steps_per_s,
                    device: r.device,
                });
            }
        }
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&rows).unwrap_or_default()
        );
    } else {
        println!(
            "{:<4} {:<4} {:>8} {:>7} {:>7} {:>5} {:>18}  device",
            "back", "prec", "plants", "steps", "threads", "lanes", "plant-steps/s"
        );
        for r in &rows {
            println!(
                "{:<4} {:<4} {:>8} {:>7} {:>7} {:>5} {:>18.0}  {}",
                r.backend,
                r.precision,
                r.plants,
                r.steps,
                r.threads,
                r.lanes,
                r.plant_steps_per_s,
                r.device
            );
        }
    }
    Ok(())
}
