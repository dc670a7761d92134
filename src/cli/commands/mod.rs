//! One module per command, plus what they share: backend selection and the outputs of a
//! traced run (`simulate`, `replay`).

pub mod bench;
pub mod margin;
pub mod merge;
pub mod replay;
pub mod run;
pub mod sensitivity;
pub mod simulate;
pub mod validate;
pub mod worst;

use super::args::{BackendArgs, BackendKind};
use crate::backend::cpu::CpuBackend;
use crate::backend::{Backend, Precision};
use crate::cli::error::{io_err, CliError};
use crate::report::output::Staged;
use crate::report::{figures, trajectory};
use crate::sim::run::RunOutput;

/// At most this many CPU threads per core (`--threads`).
pub const THREADS_PER_CORE: usize = 4;

/// Refuses a `--threads` above [`THREADS_PER_CORE`] × the cores this process may use.
pub fn check_threads(threads: usize) -> Result<(), CliError> {
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    if threads > THREADS_PER_CORE * cores {
        return Err(CliError::BadInput(format!(
            "--threads {threads}: at most {} on this machine ({THREADS_PER_CORE} per core, {cores} cores); 0 means one per core",
            THREADS_PER_CORE * cores
        )));
    }
    Ok(())
}

/// Builds the backend a command asked for. `auto` takes a hardware GPU when there is one
/// and the CPU otherwise (a CPU Vulkan device such as lavapipe is never chosen by `auto`).
/// `--threads` is bounded ([`check_threads`]); an `--adapter` that names no adapter is bad
/// input.
pub fn select_backend(a: &BackendArgs) -> Result<Box<dyn Backend>, CliError> {
    check_threads(a.threads)?;
    if let Some(l) = a.gpu_lanes {
        crate::backend::gpu::check_lanes(l).map_err(|e| CliError::BadInput(e.to_string()))?;
    }
    select_backend_unchecked(a).map_err(|e| match e {
        CliError::Backend(crate::backend::BackendError::NoAdapter(msg))
            if a.adapter.is_some() && msg.starts_with("no adapter name contains") =>
        {
            CliError::BadInput(format!("--adapter: {msg}"))
        }
        e => e,
    })
}

fn select_backend_unchecked(a: &BackendArgs) -> Result<Box<dyn Backend>, CliError> {
    let precision: Option<Precision> = a.precision.map(Precision::from);
    match a.backend {
        BackendKind::Cpu => cpu_backend(precision.unwrap_or(Precision::F64), a),
        BackendKind::Gpu => {
            if precision == Some(Precision::F64) {
                return Err(CliError::BadInput(
                    "--precision f64: the GPU backend integrates in f32; use --backend cpu for f64"
                        .into(),
                ));
            }
            gpu_backend(a.adapter.as_deref(), a.gpu_lanes, false)
                .map_err(CliError::from)?
                .ok_or_else(unreachable_none)
        }
        BackendKind::Auto => {
            if precision != Some(Precision::F64) {
                if let Ok(Some(b)) = gpu_backend(a.adapter.as_deref(), a.gpu_lanes, true) {
                    return Ok(b);
                }
            }
            cpu_backend(precision.unwrap_or(Precision::F64), a)
        }
    }
}

/// The CPU backend with the flags' threads and lanes (a width it cannot run is bad input).
fn cpu_backend(precision: Precision, a: &BackendArgs) -> Result<Box<dyn Backend>, CliError> {
    Ok(Box::new(cpu_with_lanes(precision, a.threads, a.cpu_lanes)?))
}

/// [`CpuBackend::with_lanes`], with an unsupported `--cpu-lanes` reported as bad input.
pub fn cpu_with_lanes(
    precision: Precision,
    threads: usize,
    lanes: Option<usize>,
) -> Result<CpuBackend, CliError> {
    if let Some(n) = lanes {
        if !matches!(n, 1 | 4 | 8) {
            return Err(CliError::BadInput(format!(
                "--cpu-lanes {n}: expected 1 (scalar), 4 or 8"
            )));
        }
        if n == 4 && precision == Precision::F32 {
            return Err(CliError::BadInput(format!(
                "--cpu-lanes {n}: f32 lanes come 8 to a vector (use --cpu-lanes 8 or 1 with --precision f32)"
            )));
        }
    }
    Ok(CpuBackend::with_lanes(precision, threads, lanes)?)
}

fn unreachable_none() -> CliError {
    CliError::Failed("GPU backend selection returned nothing".into())
}

/// The GPU backend on the chosen adapter. With `hardware_only` (for `--backend auto`), a CPU
/// Vulkan implementation such as lavapipe gives `Ok(None)`: the CPU backend is faster there.
pub fn gpu_backend(
    adapter: Option<&str>,
    lanes: Option<usize>,
    hardware_only: bool,
) -> Result<Option<Box<dyn Backend>>, crate::backend::BackendError> {
    let b = crate::backend::gpu::GpuBackend::with_lanes(adapter, lanes)?;
    if hardware_only && b.context().is_cpu() {
        return Ok(None);
    }
    Ok(Some(Box::new(b)))
}

/// Writes `trajectory.csv`, `metrics.json` and the paper's figures (titled `title`) of a
/// traced run into `stage`.
pub fn write_traced_run(
    stage: &Staged,
    out: &RunOutput,
    backend: &dyn Backend,
    device: &str,
    title: &str,
) -> Result<(), CliError> {
    let path = stage.path("trajectory.csv");
    trajectory::write_trajectory(&path, &out.trace).map_err(io_err(&path))?;
    let path = stage.path("metrics.json");
    trajectory::write_metrics(
        &path,
        &trajectory::MetricsFile {
            metrics: &out.metrics,
            backend: backend.name(),
            precision: backend.precision().name(),
            device,
        },
    )
    .map_err(io_err(&path))?;
    let dir = stage.path(".");
    figures::write_figures(&dir, &out.trace, title).map_err(io_err(&dir))?;
    Ok(())
}
