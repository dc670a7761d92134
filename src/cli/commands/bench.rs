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
    /// plants × steps / wall time.
    pub plant_steps_per_s: f64,
    /// Device, in words.
    pub device: String,
    /// GPU: invocations per plant (the mapping).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lanes: Option<usize>,
    /// GPU: samples one dispatch advances a plant by.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub steps_per_dispatch: Option<usize>,
    /// GPU: seconds of the first dispatch (one plant, one step), which includes the
    /// pipeline creation and the driver's compilation unless the driver cached it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_dispatch_s: Option<f64>,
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
        plant_steps_per_s: (plants * p.simulation.n_steps()) as f64 / best,
        device: backend.device(),
        lanes: None,
        steps_per_dispatch: None,
        first_dispatch_s: None,
    })
}

/// The GPU rows: each mapping (`--gpu-lanes`, default 1 and 16) at each plant count.
fn gpu_rows(
    a: &BenchArgs,
    p: &RunParams,
    with_steps: &dyn Fn(usize) -> RunParams,
) -> Result<Vec<BenchRow>, CliError> {
    let lanes = match a.gpu_lanes {
        Some(l) => {
            crate::backend::gpu::check_lanes(l).map_err(|e| CliError::BadInput(e.to_string()))?;
            vec![l]
        }
        None => vec![1, 16],
    };
    let mut rows = Vec::new();
    for l in lanes {
        let gpu = match crate::backend::gpu::GpuBackend::with_lanes(a.adapter.as_deref(), Some(l)) {
            // `auto` measures hardware GPUs only (the CPU rows already measure this machine).
            Ok(g) if a.backend == BackendKind::Auto && g.context().is_cpu() => return Ok(rows),
            Ok(g) => g,
            Err(_) if a.backend == BackendKind::Auto => return Ok(rows),
            Err(e) => return Err(e.into()),
        };
        // A CPU Vulkan device runs the kernel some 10⁴ times slower than a GPU: keep its
        // default bench short.
        let p = match a.steps {
            Some(s) => with_steps(s),
            None if gpu.context().is_cpu() => with_steps(24),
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
                plant_steps_per_s: r.plant_steps_per_s,
                device: r.device,
                lanes: Some(r.lanes),
                steps_per_dispatch: Some(r.steps_per_dispatch),
                first_dispatch_s: Some(r.warmup_s),
            });
        }
    }
    Ok(rows)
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
        for precision in [Precision::F64, Precision::F32] {
            let single = CpuBackend::new(precision, 1)?;
            rows.push(measure(&single, &p, 1, 1, 3)?);
            let all = CpuBackend::new(precision, cores)?;
            let counts = if a.plants.is_empty() {
                vec![8 * cores]
            } else {
                a.plants.clone()
            };
            for n in counts {
                rows.push(measure(&all, &p, n, cores, 2)?);
            }
        }
    }
    if matches!(a.backend, BackendKind::Gpu | BackendKind::Auto) {
        rows.extend(gpu_rows(&a, &p, &with_steps)?);
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&rows).unwrap_or_default()
        );
    } else {
        println!(
            "{:<4} {:<4} {:>8} {:>7} {:>7} {:>18} {:>5} {:>6} {:>8}  device",
            "back",
            "prec",
            "plants",
            "steps",
            "threads",
            "plant-steps/s",
            "lanes",
            "spd",
            "first_s"
        );
        let opt = |v: Option<usize>| v.map_or("-".to_string(), |v| v.to_string());
        for r in &rows {
            println!(
                "{:<4} {:<4} {:>8} {:>7} {:>7} {:>18.0} {:>5} {:>6} {:>8}  {}",
                r.backend,
                r.precision,
                r.plants,
                r.steps,
                r.threads,
                r.plant_steps_per_s,
                opt(r.lanes),
                opt(r.steps_per_dispatch),
                r.first_dispatch_s
                    .map_or("-".to_string(), |v| format!("{v:.1}")),
                r.device
            );
        }
    }
    Ok(())
}
