//! How fast a whole campaign runs, by phase, for `edfj-mc bench`: the `host` row (every
//! part of a run except the integration: validation, sampling, parameters, chunk files,
//! aggregation, publishing; measured with a backend that returns made-up metrics at once)
//! and the `campaign` row (a real backend, with the pipeline's stages timed, to show that the
//! host's work overlaps the device's: wall ≈ max(device, host), not their sum).

use super::engine::{self, RunOptions};
use super::error::CampaignError;
use super::shard::Shard;
use super::Campaign;
use crate::backend::{Backend, BackendError, Precision};
use crate::model::params::RunParams;
use crate::scenario::{load_str, PAPER_MC_TOML};
use crate::sim::metrics::RunMetrics;
use crate::sim::run::RunOutput;
use serde::Serialize;
use std::path::Path;

/// One campaign measurement (a row of `edfj-mc bench --json`).
#[derive(Debug, Clone, Serialize)]
pub struct CampaignRow {
    /// `host` (no integration) or `campaign` (a real backend).
    pub kind: &'static str,
    /// The backend (`host` for the host row).
    pub backend: String,
    /// Its device.
    pub device: String,
    /// Plants of the campaign.
    pub plants: usize,
    /// Steps per plant.
    pub steps: usize,
    /// Plants per second over the whole run (wall).
    pub plants_per_s: f64,
    /// Host time per plant (µs): everything but the integration, busy time summed.
    pub host_us_per_plant: f64,
    /// Wall time of the run (s).
    pub wall_s: f64,
    /// Validation pre-pass (s).
    pub validate_s: f64,
    /// The pipeline's wall time (s).
    pub pipeline_s: f64,
    /// Busy time of the preparer (s).
    pub prepare_s: f64,
    /// Busy time of the backend (s): the device.
    pub integrate_s: f64,
    /// Busy time of the writer (s).
    pub write_s: f64,
    /// Aggregation and publishing (s).
    pub aggregate_s: f64,
}

/// A backend that integrates nothing: each plant's metrics are made up from its
/// parameters at once (finite, varying from plant to plant, never diverged).
struct HostOnly;

impl Backend for HostOnly {
    fn name(&self) -> &'static str {
        "cpu"
    }
    fn device(&self) -> String {
        "no integration (made-up metrics)".into()
    }
    fn precision(&self) -> Precision {
        Precision::F64
    }
    fn run_chunk(&self, plants: &[RunParams]) -> Result<Vec<RunMetrics>, BackendError> {
        Ok(plants
            .iter()
            .map(|p| {
                let a = &p.actual;
                let f = |j: usize| a.arm.mass[j] * a.l[j] * a.drive.r[j];
                let v = [f(0), f(1), f(2)];
                RunMetrics {
                    e_max: v.map(|x| 0.1 * x),
                    e_ult: v.map(|x| 0.01 * x),
                    e_rms: v.map(|x| 0.005 * x),
                    u_max: v.map(|x| 100.0 * x),
                    i_max: v.map(|x| 10.0 * x),
                    g_hat_end: [0.0; 3],
                    diverged: false,
                    t_diverged: None,
                    steps: p.simulation.n_steps(),
                }
            })
            .collect())
    }
    fn simulate_traced(&self, _: &RunParams, _: usize) -> Result<RunOutput, BackendError> {
        Err(BackendError::Unsupported(
            "the host bench traces nothing".into(),
        ))
    }
}

/// The default campaign with `plants` plants of `steps` steps.
fn campaign(plants: usize, steps: usize) -> Result<Campaign, CampaignError> {
    let dt = 2.0e-4;
    let t_end = steps as f64 * dt;
    let sets = [
        format!("sampling.plants={plants}"),
        format!("simulation.dt={dt}"),
        format!("simulation.t_end={t_end}"),
        format!("simulation.t_settle={}", t_end / 2.0),
    ];
    let s = load_str(PAPER_MC_TOML, "paper-mc.toml", &sets)?;
    Campaign::from_scenario(s, Path::new("paper-mc.toml"))
}

/// Runs `c` on `backend` into a scratch directory and times it.
fn measure(
    kind: &'static str,
    c: &Campaign,
    backend: &dyn Backend,
) -> Result<CampaignRow, CampaignError> {
    let out = std::env::temp_dir().join(format!("edfj-mc-bench-{}-{kind}", std::process::id()));
    let opts = RunOptions {
        out: out.clone(),
        shard: Shard { index: 0, count: 1 },
        force: false,
        resume: false,
        chunk: None,
        progress: false,
    };
    let r = engine::run(c, backend, &opts);
    let _ = std::fs::remove_dir_all(&out);
    let r = r?;
    let t = r.timing;
    let n = r.plants.len();
    let host = t.validate + t.prepare + t.write;
    Ok(CampaignRow {
        kind,
        backend: if kind == "host" {
            "host".into()
        } else {
            backend.name().into()
        },
        device: backend.device(),
        plants: n,
        steps: c.scenario.run.simulation.n_steps(),
        plants_per_s: n as f64 / r.wall_s,
        host_us_per_plant: 1e6 * (host.as_secs_f64() + r.aggregate_s) / n.max(1) as f64,
        wall_s: r.wall_s,
        validate_s: t.validate.as_secs_f64(),
        pipeline_s: t.wall.as_secs_f64(),
        prepare_s: t.prepare.as_secs_f64(),
        integrate_s: t.integrate.as_secs_f64(),
        write_s: t.write.as_secs_f64(),
        aggregate_s: r.aggregate_s,
    })
}

/// The `host` row: a campaign of `plants` plants (2 steps each) with no integration.
pub fn host_row(plants: usize) -> Result<CampaignRow, CampaignError> {
    measure("host", &campaign(plants, 2)?, &HostOnly)
}

/// The `campaign` row: `plants` plants of `steps` steps on `backend`.
pub fn campaign_row(
    backend: &dyn Backend,
    plants: usize,
    steps: usize,
) -> Result<CampaignRow, CampaignError> {
    measure("campaign", &campaign(plants, steps)?, backend)
}
