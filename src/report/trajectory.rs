//! `trajectory.csv` and `metrics.json` of `simulate` and `replay` (campaign.md, Outputs).

use crate::sim::metrics::RunMetrics;
use crate::sim::run::TraceRow;
use std::io::{self, Write};
use std::path::Path;

/// The default decimation of `trajectory.csv`: one row per millisecond of simulated time.
pub fn default_trace_every(dt: f64) -> usize {
    ((1e-3 / dt).round() as usize).max(1)
}

/// Column names of `trajectory.csv`, in order.
pub fn trajectory_header() -> Vec<String> {
    let mut h = vec!["t".to_string()];
    for name in [
        "q", "qd", "e", "qm", "i", "u", "xi_r", "xi_a", "xi_e", "g_hat", "wr_norm", "wa_norm",
        "we_norm",
    ] {
        for j in 1..=3 {
            h.push(format!("{name}{j}"));
        }
    }
    h
}

fn row_values(r: &TraceRow) -> Vec<f64> {
    let mut v = vec![r.t];
    for a in [
        &r.q, &r.qd, &r.e, &r.qm, &r.i, &r.u, &r.xi_r, &r.xi_a, &r.xi_e, &r.g_hat, &r.wr_norm,
        &r.wa_norm, &r.we_norm,
    ] {
        v.extend_from_slice(a);
    }
    v
}

/// Writes the trace as CSV (full `f64` precision, shortest round-trip form).
pub fn write_trajectory(path: &Path, rows: &[TraceRow]) -> io::Result<()> {
    let mut w = io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "{}", trajectory_header().join(","))?;
    for r in rows {
        let vals: Vec<String> = row_values(r).iter().map(|x| format!("{x:?}")).collect();
        writeln!(w, "{}", vals.join(","))?;
    }
    w.flush()
}

/// The content of `metrics.json`: the run's metrics plus how they were computed.
#[derive(serde::Serialize)]
pub struct MetricsFile<'a> {
    /// The metrics (e in rad, u in V, i in A, ĝ in H).
    #[serde(flatten)]
    pub metrics: &'a RunMetrics,
    /// Backend that integrated the run.
    pub backend: &'a str,
    /// Precision of the integration.
    pub precision: &'a str,
    /// Device, in words.
    pub device: &'a str,
}

/// Writes `metrics.json`.
pub fn write_metrics(path: &Path, m: &MetricsFile) -> io::Result<()> {
    let text = serde_json::to_string_pretty(m).map_err(io::Error::other)?;
    std::fs::write(path, text + "\n")
}
