//! One module per command, plus what they share: backend selection and manifests.

pub mod bench;
pub mod merge;
pub mod replay;
pub mod run;
pub mod simulate;
pub mod validate;

use super::args::{BackendArgs, BackendKind};
use super::CliError;
use crate::backend::cpu::CpuBackend;
use crate::backend::{Backend, Precision};

/// Builds the backend a command asked for. `auto` takes a hardware GPU when there is one
/// and the CPU otherwise (a CPU Vulkan device such as lavapipe is never chosen by `auto`).
pub fn select_backend(a: &BackendArgs) -> Result<Box<dyn Backend>, CliError> {
    let precision: Option<Precision> = a
        .precision
        .as_deref()
        .map(str::parse)
        .transpose()
        .map_err(|e: String| CliError::BadInput(format!("--precision: {e}")))?;
    match a.backend {
        BackendKind::Cpu => cpu_backend(precision.unwrap_or(Precision::F64), a),
        BackendKind::Gpu => {
            if precision == Some(Precision::F64) {
                return Err(CliError::BadInput(
                    "--precision f64: the GPU backend integrates in f32; use --backend cpu for f64"
                        .into(),
                ));
            }
            gpu_backend(a.adapter.as_deref(), false)
                .map_err(CliError::from)?
                .ok_or_else(unreachable_none)
        }
        BackendKind::Auto => {
            if precision != Some(Precision::F64) {
                if let Ok(Some(b)) = gpu_backend(a.adapter.as_deref(), true) {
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
        if n > 1 && precision == Precision::F32 {
            return Err(CliError::BadInput(format!(
                "--cpu-lanes {n}: the lane path is f64 only (use --cpu-lanes 1 with --precision f32)"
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
    hardware_only: bool,
) -> Result<Option<Box<dyn Backend>>, crate::backend::BackendError> {
    let b = crate::backend::gpu::GpuBackend::new(adapter)?;
    if hardware_only && b.context().is_cpu() {
        return Ok(None);
    }
    Ok(Some(Box::new(b)))
}

pub use crate::campaign::engine::scenario_hash;
