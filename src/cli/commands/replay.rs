//! `edfj-mc replay`: re-simulate one plant of a campaign (or one evaluation of a `worst`
//! output, told apart by `manifest.json`'s command), with its trajectory, metrics and
//! figures, and check its metrics against the stored ones.

use super::select_backend;
use crate::backend::{Backend, Precision};
use crate::campaign::manifest::{self, Command, Manifest, ReplayRecord};
use crate::campaign::table::{self, Row};
use crate::campaign::Campaign;
use crate::cli::args::{BackendArgs, BackendKind, PrecisionArg, ReplayArgs};
use crate::cli::error::{io_err, CliError};
use crate::metric::column_values;
use crate::model::params::RunParams;
use crate::report::output::OutDir;
use crate::report::trajectory;
use crate::sim::metrics::RunMetrics;
use std::io::BufRead;
use std::path::Path;

/// Runs the command.
pub fn run(a: ReplayArgs) -> Result<(), CliError> {
    let stored_manifest = Manifest::read(&a.campaign).map_err(|_| {
        CliError::BadInput(format!(
            "{}: not a campaign output (no readable manifest.json)",
            a.campaign.display()
        ))
    })?;
    if let Command::Margin(_) = stored_manifest.command {
        return Err(CliError::BadInput(format!(
            "{}: a margin output; the worst plant at k_fail is in {}",
            a.campaign.display(),
            a.campaign.join("k_fail").display()
        )));
    }
    let campaign = Campaign::load(&a.campaign.join("scenario.toml"), &[])?;
    if a.trace_every == Some(0) {
        return Err(CliError::BadInput(
            "--trace-every: must be at least 1".into(),
        ));
    }
    let (values, params, stored) = plant_to_replay(&a, &stored_manifest, &campaign)?;
    let mut outdir = OutDir::open(&a.out, &[&a.campaign])?;
    outdir.prepare(a.force)?;
    let backend = replay_backend(&a, &stored_manifest)?;
    let every = a
        .trace_every
        .unwrap_or_else(|| trajectory::default_trace_every(params.simulation.dt));
    let out = backend.simulate_traced(&params, every)?;

    let stage = outdir.stage().map_err(io_err(outdir.work()))?;
    let device = backend.device();
    let title = format!("{}, plant {}", campaign.name, a.plant);
    super::write_traced_run(&stage, &out, backend.as_ref(), &device, &title)?;
    let worst = max_relative_difference(&out.metrics, &stored);
    let same = out.metrics.diverged == stored.diverged && (out.metrics.diverged || worst == 0.0);
    let manifest = Manifest::new(
        &campaign.hash,
        backend.name(),
        backend.precision().name(),
        &device,
        Command::Replay(ReplayRecord {
            campaign: a.campaign.display().to_string(),
            plant: a.plant,
            parameters: campaign
                .plan
                .columns()
                .into_iter()
                .zip(values.iter().copied())
                .collect(),
            metrics_equal_stored: same,
            max_relative_difference: worst,
        }),
    );
    let p = stage.path(manifest::FILE);
    manifest.write(&p).map_err(io_err(&p))?;
    let dir = outdir.publish(stage).map_err(io_err(&a.out))?;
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

/// Plant K's values, run parameters and stored row. A campaign's plant K is sampled again
/// from (scenario, seed, K) and must equal its `plants.csv` row; a `worst` output's plant K
/// is evaluation K of `evaluations.csv`, whose values are written into the scenario.
fn plant_to_replay(
    a: &ReplayArgs,
    manifest: &Manifest,
    campaign: &Campaign,
) -> Result<(Vec<f64>, RunParams, Row), CliError> {
    let columns = campaign.plan.columns().len();
    if let Command::Worst(_) = manifest.command {
        let stored = stored_row(&a.campaign, "evaluations.csv", a.plant, columns, false)?;
        let params = campaign
            .plan
            .apply(&campaign.scenario.source, &stored.params)?;
        return Ok((stored.params.clone(), params, stored));
    }
    let n = campaign.plan.plants();
    if a.plant >= n {
        return Err(CliError::BadInput(format!(
            "--plant {}: the campaign has plants 0..{n}",
            a.plant
        )));
    }
    // A Saltelli design's rows carry its `design` and `base` columns.
    let design = campaign.plan.saltelli_base().is_some();
    let stored = stored_row(&a.campaign, "plants.csv", a.plant, columns, design)?;
    let (values, params) = campaign.plant(a.plant)?;
    if values != stored.params {
        return Err(CliError::Failed(format!(
            "plant {}: the scenario samples {values:?} but plants.csv holds {:?}",
            a.plant, stored.params
        )));
    }
    Ok((values, params, stored))
}

/// Plant `plant`'s row of `campaign/file` (an error if this output does not cover it).
fn stored_row(
    campaign: &Path,
    file: &str,
    plant: usize,
    n_params: usize,
    design: bool,
) -> Result<Row, CliError> {
    let plants_path = campaign.join(file);
    let f = std::fs::File::open(&plants_path).map_err(io_err(&plants_path))?;
    let key = plant.to_string();
    for line in std::io::BufReader::new(f).lines().skip(1) {
        let line = line.map_err(io_err(&plants_path))?;
        if line.split(',').next() == Some(key.as_str()) {
            return table::parse_row_with_design(&line, n_params, design)
                .map_err(|e| CliError::BadInput(format!("{}: {e}", plants_path.display())));
        }
    }
    Err(CliError::BadInput(format!(
        "{}: plant {plant} is not in this output{}",
        plants_path.display(),
        if file == "plants.csv" {
            " (another shard?)"
        } else {
            ""
        }
    )))
}

/// The backend asked for, else the campaign's backend and precision (one thread).
fn replay_backend(a: &ReplayArgs, stored: &Manifest) -> Result<Box<dyn Backend>, CliError> {
    let backend_kind = match a.backend {
        Some(b) => b,
        None if stored.backend == "gpu" => BackendKind::Gpu,
        None => BackendKind::Cpu,
    };
    let precision = match (a.precision, backend_kind) {
        (Some(p), _) => Some(p),
        (None, BackendKind::Cpu) => Some(
            stored
                .precision
                .parse::<Precision>()
                .map_err(|e| CliError::BadInput(format!("the campaign's precision: {e}")))?
                .into(),
        ),
        (None, _) => None,
    };
    // Traced runs take the scalar path whatever the width, in the arithmetic of the path the
    // campaign ran on: the f64 default is the lanes'; an f32 campaign of the lane path (its
    // device names the f32 lanes) replays in theirs.
    let f32_lanes = backend_kind == BackendKind::Cpu
        && precision == Some(PrecisionArg::F32)
        && stored
            .device
            .contains(crate::backend::cpu::F32_LANES_DEVICE);
    select_backend(&BackendArgs {
        backend: backend_kind,
        precision,
        adapter: a.adapter.clone(),
        threads: 1,
        cpu_lanes: f32_lanes.then_some(8),
        gpu_lanes: None,
    })
}

/// The largest relative difference of the metric columns from the stored row (0 for a
/// diverged run).
fn max_relative_difference(now: &RunMetrics, stored: &Row) -> f64 {
    if now.diverged {
        return 0.0;
    }
    column_values(now)
        .iter()
        .zip(&stored.metrics)
        .map(|(now, was)| ((now - was) / was).abs())
        .fold(0.0f64, f64::max)
}
