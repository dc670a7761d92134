//! `edfj-mc bench`: plant-steps per second of the closed loop on each backend, measured by
//! [`crate::bench::measure`], and whole campaigns timed by phase
//! ([`crate::campaign::throughput`]: the `host` row, and the `campaign` row on the GPU).

use crate::backend::{gpu, Precision};
use crate::bench::{self, BenchRow};
use crate::campaign::throughput::{self, CampaignRow};
use crate::cli::args::{BackendKind, BenchArgs};
use crate::cli::error::CliError;
use crate::model::params::RunParams;
use crate::scenario::{load_file, load_str};
use crate::sim::lanes::{Isa, LaneConfig};

/// Runs the command.
pub fn run(a: BenchArgs) -> Result<(), CliError> {
    if a.steps == Some(0) {
        return Err(CliError::BadInput("--steps: must be at least 1".into()));
    }
    let scn = match &a.scenario {
        Some(path) => load_file(path, &[])?,
        None => load_str(crate::scenario::PAPER_TOML, "built-in paper scenario", &[])?,
    };
    let p = bench::with_steps(&scn.run, a.steps.unwrap_or(bench::DEFAULT_STEPS));
    let mut rows = Vec::new();
    let mut campaigns = Vec::new();
    if matches!(a.backend, BackendKind::Cpu | BackendKind::Auto) {
        match a.campaign_plants.unwrap_or(100_000) {
            0 => {}
            n => campaigns.push(throughput::host_row(n)?),
        }
        let cores = std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1);
        rows.extend(cpu_rows(&a, &p, cores)?);
    }
    if matches!(a.backend, BackendKind::Gpu | BackendKind::Auto) {
        rows.extend(gpu_rows(&a, &scn.run, &p, &mut campaigns)?);
    }
    print_rows(&rows, &campaigns, a.json)
}

/// The CPU rows: in f64 the scalar reference path (`lanes` 1), then the lane path
/// (`--cpu-lanes`, default the widest the processor runs; skipped with `--cpu-lanes 1`), and
/// in f32 the scalar path, then the 8 f32 lanes (with AVX2; skipped with `--cpu-lanes 1`);
/// each on one core, then on all `cores`. One core integrates one
/// plant on the scalar path and two packs on the lane path; all cores integrate
/// `--plants` (default 8 plants per core on the scalar path, two packs per core on the lane
/// path).
fn cpu_rows(a: &BenchArgs, p: &RunParams, cores: usize) -> Result<Vec<BenchRow>, CliError> {
    let mut rows = Vec::new();
    for precision in [Precision::F64, Precision::F32] {
        let mut widths = vec![Some(1)];
        if a.cpu_lanes != Some(1) {
            match precision {
                Precision::F64 => widths.push(a.cpu_lanes),
                // The f32 lanes come 8 to a vector; measured where they are vector code.
                Precision::F32 => {
                    if LaneConfig::f32(8).is_ok_and(|c| c.isa != Isa::Portable) {
                        widths.push(Some(8));
                    }
                }
            }
        }
        for lanes in widths {
            for threads in [1, cores] {
                let b = super::cpu_with_lanes(precision, threads, lanes)?;
                let per_thread = match b.lanes() {
                    1 if threads == 1 => 1,
                    1 => 8,
                    l => 2 * l,
                };
                let counts = if a.plants.is_empty() || threads == 1 {
                    vec![per_thread * threads]
                } else {
                    a.plants.clone()
                };
                for n in counts {
                    let mut row =
                        bench::measure(&b, p, n, threads, if threads == 1 { 3 } else { 2 })?;
                    row.lanes = Some(b.lanes());
                    rows.push(row);
                }
            }
        }
    }
    Ok(rows)
}

/// The GPU rows: each mapping (`--gpu-lanes`; by default 1 and 16) at each plant count.
/// `auto` measures hardware GPUs only (the CPU rows already measure this machine) unless
/// `--adapter` names a CPU Vulkan device. The first
/// mapping also times a whole campaign by phase (`--campaign-plants`, 0 for none) into
/// `campaigns`.
fn gpu_rows(
    a: &BenchArgs,
    base: &RunParams,
    p: &RunParams,
    campaigns: &mut Vec<CampaignRow>,
) -> Result<Vec<BenchRow>, CliError> {
    let mappings = match a.gpu_lanes {
        Some(l) => {
            gpu::check_lanes(l).map_err(|e| CliError::BadInput(e.to_string()))?;
            vec![l]
        }
        None => vec![1, 16],
    };
    let mut rows = Vec::new();
    for (i, lanes) in mappings.into_iter().enumerate() {
        let gpu = match gpu::GpuBackend::with_lanes(a.adapter.as_deref(), Some(lanes)) {
            Ok(g)
                if a.backend == BackendKind::Auto
                    && g.context().is_cpu()
                    && a.adapter.is_none() =>
            {
                return Ok(rows)
            }
            Ok(g) => g,
            Err(_) if a.backend == BackendKind::Auto => return Ok(rows),
            Err(e) => return Err(e.into()),
        };
        // A CPU Vulkan device: about bench::CPU_VULKAN_PLANT_STEPS per row by default.
        let cpu_default = a.steps.is_none() && gpu.context().is_cpu();
        let p_for = |plants: usize| {
            if cpu_default {
                bench::with_steps(base, bench::cpu_vulkan_steps(plants))
            } else {
                p.clone()
            }
        };
        let counts = if a.plants.is_empty() {
            bench::GPU_PLANTS.to_vec()
        } else {
            a.plants.clone()
        };
        for n in counts {
            let p = p_for(n);
            let mut r = bench::measure(&gpu, &p, n, 0, 1)?;
            let cap = gpu.chunk_capacity(gpu.config()).min(n.max(1));
            r.lanes = Some(gpu.config().lanes);
            r.steps_per_dispatch = Some(
                gpu.config()
                    .steps_per_dispatch(cap, p.simulation.n_steps() + 1),
            );
            r.first_dispatch_s = Some(r.warmup_s);
            rows.push(r);
        }
        if i == 0 {
            let default = if gpu.context().is_cpu() {
                10_000
            } else {
                100_000
            };
            match a.campaign_plants.unwrap_or(default) {
                0 => {}
                n => campaigns.push(throughput::campaign_row(
                    &gpu,
                    n,
                    p_for(n).simulation.n_steps(),
                )?),
            }
        }
    }
    Ok(rows)
}

fn print_rows(rows: &[BenchRow], campaigns: &[CampaignRow], json: bool) -> Result<(), CliError> {
    if json {
        let mut all: Vec<serde_json::Value> = Vec::new();
        for r in rows {
            all.push(serde_json::to_value(r).map_err(|e| CliError::Failed(e.to_string()))?);
        }
        for r in campaigns {
            all.push(serde_json::to_value(r).map_err(|e| CliError::Failed(e.to_string()))?);
        }
        let text = serde_json::to_string_pretty(&all)
            .map_err(|e| CliError::Failed(format!("bench rows as JSON: {e}")))?;
        println!("{text}");
        return Ok(());
    }
    println!(
        "{:<4} {:<4} {:>8} {:>7} {:>7} {:>18} {:>5} {:>6} {:>8}  device",
        "back", "prec", "plants", "steps", "threads", "plant-steps/s", "lanes", "spd", "first_s"
    );
    let opt = |v: Option<usize>| v.map_or("-".to_string(), |v| v.to_string());
    for r in rows {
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
    for r in campaigns {
        println!(
            "{} ({}): {} plants x {} steps: {:.0} plants/s, wall {:.2} s = validation {:.2} + pipeline {:.2} (busy: prepare {:.2}, integrate {:.2}, write {:.2}) + aggregation {:.2}; host {:.1} µs/plant",
            r.kind,
            r.backend,
            r.plants,
            r.steps,
            r.plants_per_s,
            r.wall_s,
            r.validate_s,
            r.pipeline_s,
            r.prepare_s,
            r.integrate_s,
            r.write_s,
            r.aggregate_s,
            r.host_us_per_plant
        );
    }
    Ok(())
}
