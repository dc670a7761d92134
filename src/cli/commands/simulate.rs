//! `edfj-mc simulate`: one plant with its full trajectory, metrics and the paper's figures.

use super::{scenario_hash, select_backend};
use crate::cli::args::SimulateArgs;
use crate::cli::{io_err, CliError};
use crate::metric::Metric;
use crate::report::output::{check_writable, Staged};
use crate::report::{figures, trajectory};
use crate::scenario::load_file;
use std::time::Instant;

/// Runs the command.
pub fn run(a: SimulateArgs) -> Result<(), CliError> {
    let scn = load_file(&a.scenario.scenario, &a.scenario.sets)?;
    if a.trace_every == Some(0) {
        return Err(CliError::BadInput(
            "--trace-every: must be at least 1".into(),
        ));
    }
    check_writable(&a.out, a.force)?;
    let backend = select_backend(&a.backend)?;
    let p = &scn.run;
    let every = a
        .trace_every
        .unwrap_or_else(|| trajectory::default_trace_every(p.simulation.dt));

    let start = Instant::now();
    let out = backend.simulate_traced(p, every)?;
    let wall = start.elapsed().as_secs_f64();

    let stage = Staged::new(&a.out).map_err(io_err(&a.out))?;
    let path = stage.path("trajectory.csv");
    trajectory::write_trajectory(&path, &out.trace).map_err(io_err(&path))?;
    let device = backend.device();
    let path = stage.path("metrics.json");
    trajectory::write_metrics(
        &path,
        &trajectory::MetricsFile {
            metrics: &out.metrics,
            backend: backend.name(),
            precision: backend.precision().name(),
            device: &device,
        },
    )
    .map_err(io_err(&path))?;
    let title = a
        .scenario
        .scenario
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let fig_dir = stage.path(".");
    figures::write_figures(&fig_dir, &out.trace, &title).map_err(io_err(&fig_dir))?;
    let path = stage.path("scenario.toml");
    std::fs::write(&path, toml::to_string(&scn.source).unwrap_or_default())
        .map_err(io_err(&path))?;
    let manifest = serde_json::json!({
        "tool": "edfj-mc",
        "version": env!("CARGO_PKG_VERSION"),
        "command": "simulate",
        "scenario": a.scenario.scenario.display().to_string(),
        "scenario_sha256": scenario_hash(&scn.source),
        "overrides": a.scenario.sets,
        "backend": backend.name(),
        "precision": backend.precision().name(),
        "device": device,
        "dt": p.simulation.dt,
        "steps": out.metrics.steps,
        "trace_every": every,
        "wall_time_s": wall,
    });
    let path = stage.path("manifest.json");
    std::fs::write(
        &path,
        serde_json::to_string_pretty(&manifest).unwrap_or_default() + "\n",
    )
    .map_err(io_err(&path))?;
    let dir = stage.commit().map_err(io_err(&a.out))?;

    let m = &out.metrics;
    println!(
        "simulated {} steps of {} in {wall:.2} s ({}, {})",
        m.steps,
        a.scenario.scenario.display(),
        backend.name(),
        backend.precision().name()
    );
    if let Some(t) = m.t_diverged {
        println!("DIVERGED at t = {t} s");
    }
    for metric in [Metric::EUlt, Metric::ERms, Metric::UMax, Metric::IMax] {
        let label = format!("{} ({})", metric.name(), metric.unit());
        let v = metric.values(m).map(|x| format!("{x:.6e}"));
        println!("  {label:<11} [{}]", v.join(", "));
    }
    println!("wrote {}", dir.display());
    Ok(())
}
