//! `edfj-mc validate`: the same plants on the GPU and on the CPU (f32 and f64), plant by
//! plant, against the documented tolerances; exit 1 on any mismatch.

use crate::backend::cpu::CpuBackend;
use crate::backend::gpu::GpuBackend;
use crate::backend::{Backend, Precision};
use crate::campaign::table::{metric_columns, metric_values};
use crate::campaign::CampaignPlan;
use crate::cli::args::ValidateArgs;
use crate::cli::CliError;
use crate::model::params::RunParams;
use crate::scenario::load_file;
use crate::sim::metrics::RunMetrics;

/// GPU f32 against CPU f32: the same arithmetic up to the order of operations and the
/// transcendental functions (relative, per metric and joint).
pub const TOL_VS_CPU_F32: f64 = 3e-4;
/// GPU f32 against the CPU f64 reference.
pub const TOL_VS_CPU_F64: f64 = 1e-3;

/// Relative difference, with a floor for values that are zero in both.
pub fn rel_diff(a: f64, b: f64) -> f64 {
    if a == b {
        0.0
    } else {
        (a - b).abs() / b.abs().max(1e-300)
    }
}

/// The worst relative difference between two runs over the 15 metric values, with its
/// column; `None` if divergence differs. Both diverged compare equal.
pub fn compare(gpu: &RunMetrics, cpu: &RunMetrics) -> Option<(f64, usize)> {
    if gpu.diverged != cpu.diverged {
        return None;
    }
    if gpu.diverged {
        return Some((0.0, 0));
    }
    let (g, c) = (metric_values(gpu), metric_values(cpu));
    Some(
        (0..15)
            .map(|k| (rel_diff(g[k], c[k]), k))
            .fold((0.0, 0), |a, b| if b.0 > a.0 { b } else { a }),
    )
}

/// Runs the command.
pub fn run(a: ValidateArgs) -> Result<(), CliError> {
    let scn = load_file(&a.scenario.scenario, &a.scenario.sets)?;
    let plants: Vec<RunParams> = if scn.uncertainty.is_some() {
        let mut sets = a.scenario.sets.clone();
        if let Some(n) = a.plants {
            sets.push(format!("sampling.plants={n}"));
        } else if scn
            .sampling
            .as_ref()
            .and_then(|s| s.get("plants"))
            .is_none()
        {
            sets.push("sampling.plants=64".into());
        }
        let scn = load_file(&a.scenario.scenario, &sets)?;
        let plan = CampaignPlan::from_scenario(&scn)?;
        let n = a.plants.unwrap_or(plan.plants().min(64)).min(plan.plants());
        (0..n)
            .map(|k| plan.plant(&scn, k).map(|(_, p)| p))
            .collect::<Result<_, _>>()?
    } else {
        vec![scn.run.clone()]
    };
    if plants.is_empty() {
        return Err(CliError::BadInput("--plants: must be at least 1".into()));
    }
    let gpu = GpuBackend::new(a.adapter.as_deref())?;
    eprintln!("validating {} plants on {}", plants.len(), gpu.device());
    let g = gpu.run_chunk(&plants)?;
    let c32 = CpuBackend::with_lanes(Precision::F32, 0, Some(1))?.run_chunk(&plants)?;
    let c64 = super::cpu_with_lanes(Precision::F64, 0, a.cpu_lanes)?.run_chunk(&plants)?;
    let names = metric_columns();
    let mut failures = 0;
    let mut rows = Vec::new();
    for k in 0..plants.len() {
        let v32 = compare(&g[k], &c32[k]);
        let v64 = compare(&g[k], &c64[k]);
        let bad = match (v32, v64) {
            (Some((d32, _)), Some((d64, _))) => d32 > TOL_VS_CPU_F32 || d64 > TOL_VS_CPU_F64,
            _ => true,
        };
        failures += bad as usize;
        let score = match (v32, v64) {
            (Some((d32, _)), Some((d64, _))) => (d32 / TOL_VS_CPU_F32).max(d64 / TOL_VS_CPU_F64),
            _ => f64::INFINITY,
        };
        rows.push((score, k, v32, v64));
    }
    rows.sort_by(|x, y| y.0.total_cmp(&x.0));
    println!(
        "{:>6}  {:>10} {:>10}  {:<9}  {:>16} {:>16} {:>16}",
        "plant", "vs f32", "vs f64", "metric", "gpu", "cpu f32", "cpu f64"
    );
    for &(_, k, v32, v64) in rows.iter().take(a.show.max(1)) {
        match (v32, v64) {
            (Some((d32, c)), Some((d64, _))) => {
                let (gv, v3, v6) = (metric_values(&g[k]), metric_values(&c32[k]), metric_values(&c64[k]));
                println!(
                    "{k:>6}  {d32:>10.2e} {d64:>10.2e}  {:<9}  {:>16.9e} {:>16.9e} {:>16.9e}",
                    names[c], gv[c], v3[c], v6[c]
                );
            }
            _ => println!(
                "{k:>6}  divergence differs: gpu {} (t={:?}), cpu f32 {} (t={:?}), cpu f64 {} (t={:?})",
                g[k].diverged, g[k].t_diverged, c32[k].diverged, c32[k].t_diverged, c64[k].diverged, c64[k].t_diverged
            ),
        }
    }
    let worst32 = rows
        .iter()
        .filter_map(|r| r.2.map(|v| v.0))
        .fold(0.0, f64::max);
    let worst64 = rows
        .iter()
        .filter_map(|r| r.3.map(|v| v.0))
        .fold(0.0, f64::max);
    println!(
        "worst relative difference: {worst32:.2e} vs CPU f32 (tolerance {TOL_VS_CPU_F32:.0e}), {worst64:.2e} vs CPU f64 (tolerance {TOL_VS_CPU_F64:.0e})"
    );
    if failures > 0 {
        return Err(CliError::Failed(format!(
            "{failures} of {} plants differ beyond tolerance",
            plants.len()
        )));
    }
    println!("all {} plants agree", plants.len());
    Ok(())
}
