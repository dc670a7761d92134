//! `edfj-mc validate`: the same plants on the GPU and on the CPU (f32 and f64), plant by
//! plant, judged by [`crate::validate`] against its documented tolerances; exit 1 on any
//! mismatch.

use crate::backend::cpu::CpuBackend;
use crate::backend::gpu::GpuBackend;
use crate::backend::{Backend, Precision};
use crate::campaign::CampaignPlan;
use crate::cli::args::ValidateArgs;
use crate::cli::error::CliError;
use crate::metric::{column_names, column_values};
use crate::model::params::RunParams;
use crate::scenario::load_file;
use crate::sim::metrics::RunMetrics;
use crate::validate::{check_plants, PlantCheck, TOL_VS_CPU_F32, TOL_VS_CPU_F64};

/// Plants compared when the scenario has [uncertainty] and neither it nor `--plants` says
/// how many.
const DEFAULT_PLANTS: usize = 64;

/// Runs the command.
pub fn run(a: ValidateArgs) -> Result<(), CliError> {
    let plants = plants(&a)?;
    if let Some(l) = a.gpu_lanes {
        crate::backend::gpu::check_lanes(l).map_err(|e| CliError::BadInput(e.to_string()))?;
    }
    let gpu = GpuBackend::with_lanes(a.adapter.as_deref(), a.gpu_lanes)?;
    eprintln!(
        "validating {} plants on {} ({} invocation(s) per plant)",
        plants.len(),
        gpu.device(),
        gpu.config().lanes
    );
    let g = gpu.run_chunk(&plants)?;
    let c32 = CpuBackend::with_lanes(Precision::F32, 0, Some(1))?.run_chunk(&plants)?;
    let c64 = super::cpu_with_lanes(Precision::F64, 0, a.cpu_lanes)?.run_chunk(&plants)?;
    let mut checks = check_plants(&g, &c32, &c64);
    let failures = checks.iter().filter(|c| !c.passes()).count();
    checks.sort_by(|x, y| y.score().total_cmp(&x.score()));
    print_worst(&checks, a.show.max(1), [&g, &c32, &c64]);
    let worst = |f: fn(&PlantCheck) -> Option<f64>| checks.iter().filter_map(f).fold(0.0, f64::max);
    let worst32 = worst(|c| c.vs_f32.worst().map(|w| w.0));
    let worst64 = worst(|c| c.vs_f64.worst().map(|w| w.0));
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

/// The plants to compare: the first N of the campaign, or the scenario's one plant.
fn plants(a: &ValidateArgs) -> Result<Vec<RunParams>, CliError> {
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
            sets.push(format!("sampling.plants={DEFAULT_PLANTS}"));
        }
        let scn = load_file(&a.scenario.scenario, &sets)?;
        let plan = CampaignPlan::from_scenario(&scn)?;
        let n = a
            .plants
            .unwrap_or(plan.plants().min(DEFAULT_PLANTS))
            .min(plan.plants());
        (0..n)
            .map(|k| plan.plant(&scn, k).map(|(_, p)| p))
            .collect::<Result<_, _>>()?
    } else {
        vec![scn.run.clone()]
    };
    if plants.is_empty() {
        return Err(CliError::BadInput("--plants: must be at least 1".into()));
    }
    Ok(plants)
}

/// Prints the `show` worst plants of `checks` (sorted worst first) with the values of their
/// worst column on the GPU, CPU f32 and CPU f64.
fn print_worst(checks: &[PlantCheck], show: usize, [g, c32, c64]: [&[RunMetrics]; 3]) {
    let names = column_names();
    println!(
        "{:>6}  {:>10} {:>10}  {:<9}  {:>16} {:>16} {:>16}",
        "plant", "vs f32", "vs f64", "metric", "gpu", "cpu f32", "cpu f64"
    );
    for check in checks.iter().take(show) {
        let k = check.plant;
        match (check.vs_f32.worst(), check.vs_f64.worst()) {
            (Some((d32, c)), Some((d64, _))) => {
                let v = |m: &RunMetrics| column_values(m)[c];
                println!(
                    "{k:>6}  {d32:>10.2e} {d64:>10.2e}  {:<9}  {:>16.9e} {:>16.9e} {:>16.9e}",
                    names[c],
                    v(&g[k]),
                    v(&c32[k]),
                    v(&c64[k])
                );
            }
            _ => println!(
                "{k:>6}  divergence differs: gpu {} (t={:?}), cpu f32 {} (t={:?}), cpu f64 {} (t={:?})",
                g[k].diverged, g[k].t_diverged, c32[k].diverged, c32[k].t_diverged, c64[k].diverged, c64[k].t_diverged
            ),
        }
    }
}
