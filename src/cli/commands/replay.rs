//! `edfj-mc replay`: re-simulate one plant of a campaign, with its trajectory, metrics and
//! figures, and check its metrics against the stored ones.

use super::select_backend;
use crate::campaign::engine::Campaign;
use crate::campaign::table;
use crate::cli::args::{BackendArgs, BackendKind, ReplayArgs};
use crate::cli::{io_err, CliError};
use crate::report::output::{check_writable, Staged};
use crate::report::{figures, trajectory};
use std::io::BufRead;

/// Runs the command.
pub fn run(a: ReplayArgs) -> Result<(), CliError> {
    let manifest_path = a.campaign.join("manifest.json");
    let manifest: serde_json::Value = std::fs::read(&manifest_path)
        .ok()
        .and_then(|b| serde_json::from_slice(&b).ok())
        .ok_or_else(|| {
            CliError::BadInput(format!(
                "{}: not a campaign output (no readable manifest.json)",
                a.campaign.display()
            ))
        })?;
    let campaign = Campaign::load(&a.campaign.join("scenario.toml"), &[])?;
    let n = campaign.plan.plants();
    if a.plant >= n {
        return Err(CliError::BadInput(format!(
            "--plant {}: the campaign has plants 0..{n}",
            a.plant
        )));
    }
    if a.trace_every == Some(0) {
        return Err(CliError::BadInput(
            "--trace-every: must be at least 1".into(),
        ));
    }
    // The stored row, if this output covers the plant.
    let plants_path = a.campaign.join("plants.csv");
    let f = std::fs::File::open(&plants_path).map_err(io_err(&plants_path))?;
    let np = campaign.plan.columns().len();
    let mut stored = None;
    for line in std::io::BufReader::new(f).lines().skip(1) {
        let line = line.map_err(io_err(&plants_path))?;
        if line.split(',').next() == Some(&a.plant.to_string()) {
            stored = Some(
                table::parse_row(&line, np)
                    .map_err(|e| CliError::BadInput(format!("{}: {e}", plants_path.display())))?,
            );
            break;
        }
    }
    let stored = stored.ok_or_else(|| {
        CliError::BadInput(format!(
            "{}: plant {} is not in this output (another shard?)",
            plants_path.display(),
            a.plant
        ))
    })?;
    check_writable(&a.out, a.force)?;
    let (values, params) = campaign.plant(a.plant)?;
    if values != stored.params {
        return Err(CliError::Failed(format!(
            "plant {}: the scenario samples {values:?} but plants.csv holds {:?}",
            a.plant, stored.params
        )));
    }
    let backend_kind = match a.backend {
        Some(b) => b,
        None => match manifest["backend"].as_str() {
            Some("gpu") => BackendKind::Gpu,
            _ => BackendKind::Cpu,
        },
    };
    let precision = a.precision.clone().or_else(|| {
        manifest["precision"]
            .as_str()
            .map(String::from)
            .filter(|_| backend_kind == BackendKind::Cpu)
    });
    let backend = select_backend(&BackendArgs {
        backend: backend_kind,
        precision,
        adapter: a.adapter.clone(),
        threads: 1,
        // Traced runs take the scalar path whatever the width.
        cpu_lanes: None,
    })?;
    let every = a
        .trace_every
        .unwrap_or_else(|| trajectory::default_trace_every(params.simulation.dt));
    let out = backend.simulate_traced(&params, every)?;

    let stage = Staged::new(&a.out).map_err(io_err(&a.out))?;
    let p = stage.path("trajectory.csv");
    trajectory::write_trajectory(&p, &out.trace).map_err(io_err(&p))?;
    let device = backend.device();
    let p = stage.path("metrics.json");
    trajectory::write_metrics(
        &p,
        &trajectory::MetricsFile {
            metrics: &out.metrics,
            backend: backend.name(),
            precision: backend.precision().name(),
            device: &device,
        },
    )
    .map_err(io_err(&p))?;
    let dir = stage.path(".");
    figures::write_figures(
        &dir,
        &out.trace,
        &format!("{}, plant {}", campaign.name, a.plant),
    )
    .map_err(io_err(&dir))?;

    let now = table::metric_values(&out.metrics);
    let worst = if out.metrics.diverged {
        0.0
    } else {
        (0..15)
            .map(|c| ((now[c] - stored.metrics[c]) / stored.metrics[c]).abs())
            .fold(0.0f64, f64::max)
    };
    let same = out.metrics.diverged == stored.diverged && (out.metrics.diverged || worst == 0.0);
    let manifest_out = serde_json::json!({
        "tool": "edfj-mc",
        "version": env!("CARGO_PKG_VERSION"),
        "command": "replay",
        "campaign": a.campaign.display().to_string(),
        "plant": a.plant,
        "parameters": campaign.plan.columns().into_iter().zip(values.iter().copied()).collect::<Vec<_>>(),
        "scenario_sha256": campaign.hash,
        "backend": backend.name(),
        "precision": backend.precision().name(),
        "device": device,
        "metrics_equal_stored": same,
        "max_relative_difference": worst,
    });
    let p = stage.path("manifest.json");
    std::fs::write(
        &p,
        serde_json::to_string_pretty(&manifest_out).unwrap_or_default() + "\n",
    )
    .map_err(io_err(&p))?;
    let dir = stage.commit().map_err(io_err(&a.out))?;
    println!(
        "replayed plant {} of {} on {} {}",
        a.plant,
        campaign.name,
        backend.name(),
        backend.precision().name()
    );
    for (name, v) in campaign.plan.columns().iter().zip(&values) {
        println!("  {name} = {v}");
    }
    if same {
        println!("metrics equal the stored ones");
    } else if out.metrics.diverged != stored.diverged {
        println!(
            "WARNING: divergence differs from the stored run (stored {}, now {})",
            stored.diverged, out.metrics.diverged
        );
    } else {
        println!("metrics differ from the stored ones by at most {worst:.3e} (relative)");
    }
    println!("wrote {}", dir.display());
    Ok(())
}
