//! `edfj-mc simulate`: one plant with its full trajectory, metrics and the paper's figures.

use super::select_backend;
use crate::campaign::manifest::{self, Command, Manifest, SimulateRecord};
use crate::campaign::{file_stem, scenario_hash, scenario_text};
use crate::cli::args::SimulateArgs;
use crate::cli::error::{io_err, CliError};
use crate::metric::Metric;
use crate::report::output::OutDir;
use crate::report::trajectory;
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
    let mut outdir = OutDir::open(&a.out, &[&a.scenario.scenario])?;
    outdir.prepare(a.force)?;
    let backend = select_backend(&a.backend)?;
    let p = &scn.run;
    let every = a
        .trace_every
        .unwrap_or_else(|| trajectory::default_trace_every(p.simulation.dt));

    let start = Instant::now();
    let out = backend.simulate_traced(p, every)?;
    let wall = start.elapsed().as_secs_f64();

    let stage = outdir.stage().map_err(io_err(outdir.work()))?;
    let device = backend.device();
    let title = file_stem(&a.scenario.scenario).unwrap_or_default();
    super::write_traced_run(&stage, &out, backend.as_ref(), &device, &title)?;
    let path = stage.path("scenario.toml");
    std::fs::write(&path, scenario_text(&scn.source)?).map_err(io_err(&path))?;
    let manifest = Manifest::new(
        &scenario_hash(&scn.source)?,
        backend.name(),
        backend.precision().name(),
        &device,
        Command::Simulate(SimulateRecord {
            scenario: a.scenario.scenario.display().to_string(),
            overrides: a.scenario.sets.clone(),
            dt: p.simulation.dt,
            steps: out.metrics.steps,
            trace_every: every,
            wall_time_s: wall,
        }),
    );
    let path = stage.path(manifest::FILE);
    manifest.write(&path).map_err(io_err(&path))?;
    let dir = outdir.publish(stage).map_err(io_err(&a.out))?;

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
