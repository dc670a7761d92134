//! Per-plant parameter packing and the layouts of the device buffers that are not the
//! closed-loop state (that one is [`crate::layout`]).
//!
//! A plant's f32 parameters are dt followed by [`ClosedLoop::<f32>::coeffs`] (the
//! coefficient vector the generated kernel reads, in [`ClosedLoop::visit`] order), so
//! every coefficient (d1..d6, gravity coefficients, inverses, disturbance windows, …) is
//! computed by the CPU code once and never re-derived here or in WGSL. Plants with fewer
//! disturbance windows than the chunk's kernel are padded with closed windows.
//!
//! Every buffer is structure-of-arrays with the chunk's plant count as stride: component
//! `j` of plant `p` is at `j * n_plants + p`. Every constant here is emitted into the WGSL
//! header by [`super::kernel::wgsl_header`] through [`PACK_CONSTANTS`].

use crate::backend::BackendError;
use crate::layout::{N_JOINTS, STATE_LEN};
use crate::model::params::RunParams;
use crate::model::signals::DisturbanceWindow;
use crate::sim::closed_loop::ClosedLoop;

/// Disturbance windows per plant the kernel supports.
pub const MAX_DIST: usize = 8;

/// f32 parameters: the step dt, rounded to f32 (as the CPU f32 path rounds it).
pub const P_DT: usize = 0;
/// The coefficients of [`ClosedLoop::coeffs`].
pub const P_COEFFS: usize = 1;

/// f32 parameters per plant for a kernel with `n_dist` disturbance windows.
pub fn param_len(n_dist: usize) -> usize {
    P_COEFFS + ClosedLoop::<f32>::n_coeffs(n_dist)
}

/// Integer parameters: round(T/dt).
pub const IP_N_STEPS: usize = 0;
/// round(t_settle/dt).
pub const IP_N_SETTLE: usize = 1;
/// u32 parameters per plant.
pub const IPARAM_LEN: usize = 2;

/// Metric accumulators (f32): max |e|.
pub const ACC_E_MAX: usize = 0;
/// max |e| over the window.
pub const ACC_E_ULT: usize = ACC_E_MAX + 3;
/// Σ e² over the window (Kahan sum).
pub const ACC_SUM: usize = ACC_E_ULT + 3;
/// Kahan compensation of [`ACC_SUM`].
pub const ACC_COMP: usize = ACC_SUM + 3;
/// max |u|.
pub const ACC_U_MAX: usize = ACC_COMP + 3;
/// max |i|.
pub const ACC_I_MAX: usize = ACC_U_MAX + 3;
/// Time of divergence.
pub const ACC_T_DIV: usize = ACC_I_MAX + 3;
/// Accumulator floats per plant.
pub const ACC_LEN: usize = ACC_T_DIV + 1;

/// Status (u32): next sample to evaluate.
pub const ST_N: usize = 0;
/// One of the `FLAG_*`.
pub const ST_FLAG: usize = 1;
/// RK4 steps taken.
pub const ST_STEPS: usize = 2;
/// Samples in the window.
pub const ST_COUNT: usize = 3;
/// Status words per plant.
pub const ST_LEN: usize = 4;

/// Not started: the kernel builds the initial state (the status buffer is cleared to 0).
pub const FLAG_FRESH: usize = 0;
/// Integrating.
pub const FLAG_RUNNING: usize = 1;
/// Reached T.
pub const FLAG_DONE: usize = 2;
/// Diverged (stopped there).
pub const FLAG_DIVERGED: usize = 3;
/// The driver cut the kernel's loops short (the canary loop ran short): results invalid.
pub const FLAG_CUT: usize = 4;

/// Trace row: t.
pub const TR_T: usize = 0;
/// The state (all of it: the host computes e and the weight norms in f64, as the CPU does).
pub const TR_X: usize = TR_T + 1;
/// u.
pub const TR_U: usize = TR_X + STATE_LEN;
/// Ξ̂r.
pub const TR_XI_R: usize = TR_U + N_JOINTS;
/// Ξ̂a.
pub const TR_XI_A: usize = TR_XI_R + N_JOINTS;
/// Ξ̂e.
pub const TR_XI_E: usize = TR_XI_A + N_JOINTS;
/// q_d.
pub const TR_QD: usize = TR_XI_E + N_JOINTS;
/// Floats per trace row.
pub const TRACE_ROW_LEN: usize = TR_QD + N_JOINTS;

/// Every constant of this module, as (name, value), for the WGSL header.
pub const PACK_CONSTANTS: &[(&str, usize)] = &[
    ("MAX_DIST", MAX_DIST),
    ("P_DT", P_DT),
    ("P_COEFFS", P_COEFFS),
    ("IP_N_STEPS", IP_N_STEPS),
    ("IP_N_SETTLE", IP_N_SETTLE),
    ("IPARAM_LEN", IPARAM_LEN),
    ("ACC_E_MAX", ACC_E_MAX),
    ("ACC_E_ULT", ACC_E_ULT),
    ("ACC_SUM", ACC_SUM),
    ("ACC_COMP", ACC_COMP),
    ("ACC_U_MAX", ACC_U_MAX),
    ("ACC_I_MAX", ACC_I_MAX),
    ("ACC_T_DIV", ACC_T_DIV),
    ("ACC_LEN", ACC_LEN),
    ("ST_N", ST_N),
    ("ST_FLAG", ST_FLAG),
    ("ST_STEPS", ST_STEPS),
    ("ST_COUNT", ST_COUNT),
    ("ST_LEN", ST_LEN),
    ("FLAG_FRESH", FLAG_FRESH),
    ("FLAG_RUNNING", FLAG_RUNNING),
    ("FLAG_DONE", FLAG_DONE),
    ("FLAG_DIVERGED", FLAG_DIVERGED),
    ("FLAG_CUT", FLAG_CUT),
    ("TR_T", TR_T),
    ("TR_X", TR_X),
    ("TR_U", TR_U),
    ("TR_XI_R", TR_XI_R),
    ("TR_XI_A", TR_XI_A),
    ("TR_XI_E", TR_XI_E),
    ("TR_QD", TR_QD),
    ("TRACE_ROW_LEN", TRACE_ROW_LEN),
];

/// The `Dispatch` uniform (its WGSL declaration is generated from [`DISPATCH_FIELDS`]).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct DispatchUniform {
    /// Plants in this chunk (the stride of every per-plant buffer).
    pub n_plants: u32,
    /// Samples (loop iterations) one dispatch advances each plant by.
    pub steps_per_dispatch: u32,
    /// Trace every k-th sample (0: no trace).
    pub trace_every: u32,
    /// Rows the trace buffer holds.
    pub trace_rows: u32,
    /// Trip count of the canary loop (see the drivers' main).
    pub canary: u32,
    /// Padding to 32 bytes.
    pub pad: [u32; 3],
}

/// The fields of [`DispatchUniform`], in order, all `u32`.
pub const DISPATCH_FIELDS: &[&str] = &[
    "n_plants",
    "steps_per_dispatch",
    "trace_every",
    "trace_rows",
    "canary",
    "pad0",
    "pad1",
    "pad2",
];

/// Largest step count whose indices f32 represents exactly (t_n = f32(n)·dt).
pub const MAX_STEPS: usize = 1 << 24;

/// One plant, flattened.
#[derive(Clone, Debug)]
pub struct PackedPlant {
    /// f32 parameters: dt, then the coefficients.
    pub f: Vec<f32>,
    /// u32 parameters, `IP_*` order.
    pub u: [u32; IPARAM_LEN],
}

/// Checks that the kernel supports plant `p`: at most [`MAX_DIST`] windows and fewer than
/// [`MAX_STEPS`] steps.
pub fn check_plant(p: &RunParams) -> Result<(), BackendError> {
    if p.disturbances.len() > MAX_DIST {
        return Err(BackendError::Unsupported(format!(
            "{} disturbance windows; the GPU kernel supports at most {MAX_DIST} per plant \
             (use --backend cpu)",
            p.disturbances.len()
        )));
    }
    let n_steps = p.simulation.n_steps();
    if n_steps >= MAX_STEPS {
        return Err(BackendError::Unsupported(format!(
            "{n_steps} steps; the f32 GPU kernel supports fewer than {MAX_STEPS} \
             (t = f32(n)·dt must be exact; use --backend cpu)"
        )));
    }
    Ok(())
}

/// Flattens one plant's parameters for a kernel with `n_dist` windows (≥ the plant's).
pub fn pack_plant(p: &RunParams, n_dist: usize) -> Result<PackedPlant, BackendError> {
    check_plant(p)?;
    let mut cl = ClosedLoop::<f32>::new(p);
    assert!(
        cl.disturbances.len() <= n_dist,
        "kernel with too few windows"
    );
    cl.disturbances.resize(n_dist, DisturbanceWindow::closed());
    let mut f = Vec::with_capacity(param_len(n_dist));
    f.push(p.simulation.dt as f32);
    f.extend(cl.coeffs());
    let mut u = [0u32; IPARAM_LEN];
    u[IP_N_STEPS] = p.simulation.n_steps() as u32;
    u[IP_N_SETTLE] = p.simulation.n_settle().min(u32::MAX as usize) as u32;
    Ok(PackedPlant { f, u })
}

/// A chunk of plants, structure-of-arrays with stride `n`.
#[derive(Clone, Debug)]
pub struct PackedChunk {
    /// Plants.
    pub n: usize,
    /// Disturbance windows of the chunk's kernel (the most of any plant).
    pub n_dist: usize,
    /// `param_len(n_dist) * n` floats.
    pub f: Vec<f32>,
    /// `IPARAM_LEN * n` words.
    pub u: Vec<u32>,
    /// Largest n_steps of the chunk.
    pub max_steps: usize,
}

/// The disturbance windows of a chunk's kernel: the most of any plant.
pub fn chunk_windows(plants: &[RunParams]) -> usize {
    plants
        .iter()
        .map(|p| p.disturbances.len())
        .max()
        .unwrap_or(0)
}

/// Packs a chunk of plants (they may differ in every parameter, dt and T included).
pub fn pack_chunk(plants: &[RunParams]) -> Result<PackedChunk, BackendError> {
    let n = plants.len();
    for p in plants {
        check_plant(p)?;
    }
    let n_dist = chunk_windows(plants);
    let len = param_len(n_dist);
    let mut f = vec![0.0f32; len * n];
    let mut u = vec![0u32; IPARAM_LEN * n];
    let mut max_steps = 0;
    for (i, p) in plants.iter().enumerate() {
        let pk = pack_plant(p, n_dist)?;
        for (j, v) in pk.f.iter().enumerate() {
            f[j * n + i] = *v;
        }
        for (j, v) in pk.u.iter().enumerate() {
            u[j * n + i] = *v;
        }
        max_steps = max_steps.max(pk.u[IP_N_STEPS] as usize);
    }
    Ok(PackedChunk {
        n,
        n_dist,
        f,
        u,
        max_steps,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_are_distinct_and_in_range() {
        assert_eq!(TRACE_ROW_LEN, 1 + STATE_LEN + 5 * N_JOINTS);
        assert_eq!(
            std::mem::size_of::<DispatchUniform>(),
            4 * DISPATCH_FIELDS.len()
        );
        let mut seen = std::collections::HashSet::new();
        for (name, _) in PACK_CONSTANTS {
            assert!(seen.insert(*name), "{name} listed twice");
        }
    }
}
