//! Per-plant parameter packing and the layouts of the device buffers that are not the
//! closed-loop state (that one is [`crate::layout`]).
//!
//! A plant's f32 parameters are the fields of [`ClosedLoop::<f32>::new`] flattened in the
//! order of the `P_*` constants below, so every coefficient (d1..d6, gravity coefficients,
//! inverses, …) is computed by the CPU code once and never re-derived here or in WGSL. The
//! only exception is the disturbance windows, whose fields are private to
//! [`crate::model::signals`]: they are converted here exactly as
//! `DisturbanceWindow::new` does (bias and amplitude times `disturbance_scale` in f64,
//! then rounded to f32).
//!
//! Every buffer is structure-of-arrays with the chunk's plant count as stride: component
//! `j` of plant `p` is at `j * n_plants + p`. Every constant here is emitted into the WGSL
//! header by [`super::kernel::wgsl_header`] through [`PACK_CONSTANTS`].

use crate::backend::BackendError;
use crate::model::params::RunParams;
use crate::sim::closed_loop::ClosedLoop;

/// Disturbance windows per plant the kernel supports.
pub const MAX_DIST: usize = 8;

/// Offsets inside an arm block: d1..d6.
pub const ARM_D: usize = 0;
/// Gravity coefficients (3).
pub const ARM_GC: usize = ARM_D + 6;
/// Viscous friction (3).
pub const ARM_F: usize = ARM_GC + 3;
/// Length of an arm block.
pub const ARM_LEN: usize = ARM_F + 3;

/// Controller: nominal arm block.
pub const P_C_ARM: usize = 0;
/// Controller: nominal K_m.
pub const P_C_KM: usize = P_C_ARM + ARM_LEN;
/// Controller: 1/K_m.
pub const P_C_INV_KM: usize = P_C_KM + 3;
/// Controller: nominal J.
pub const P_C_J: usize = P_C_INV_KM + 3;
/// Controller: nominal B.
pub const P_C_B: usize = P_C_J + 3;
/// Controller: 1/H.
pub const P_C_INV_H: usize = P_C_B + 3;
/// Controller: nominal R.
pub const P_C_R: usize = P_C_INV_H + 3;
/// Controller: nominal K_e.
pub const P_C_KE: usize = P_C_R + 3;
/// Controller: k1..k4.
pub const P_C_K: usize = P_C_KE + 3;
/// Controller: Λ.
pub const P_C_LAMBDA: usize = P_C_K + 4;
/// Controller: λ1..λ4 per joint, `gamma[g][i]` at `P_C_GAMMA + 3 g + i`.
pub const P_C_GAMMA: usize = P_C_LAMBDA + 3;
/// Controller: σ1..σ4.
pub const P_C_SIGMA: usize = P_C_GAMMA + 12;
/// Controller: 1/τ1..1/τ3.
pub const P_C_INV_TAU: usize = P_C_SIGMA + 4;
/// Plant: actual arm block.
pub const P_P_ARM: usize = P_C_INV_TAU + 3;
/// Plant: K̄m.
pub const P_P_KM: usize = P_P_ARM + ARM_LEN;
/// Plant: 1/J̄.
pub const P_P_INV_J: usize = P_P_KM + 3;
/// Plant: B̄.
pub const P_P_B: usize = P_P_INV_J + 3;
/// Plant: H̄.
pub const P_P_H: usize = P_P_B + 3;
/// Plant: R̄.
pub const P_P_R: usize = P_P_H + 3;
/// Plant: K̄e.
pub const P_P_KE: usize = P_P_R + 3;
/// Plant: 1/L̄.
pub const P_P_INV_L: usize = P_P_KE + 3;
/// Reference amplitudes.
pub const P_R_AMP: usize = P_P_INV_L + 3;
/// Reference angular frequencies.
pub const P_R_OMEGA: usize = P_R_AMP + 3;
/// Reference phases.
pub const P_R_PHASE: usize = P_R_OMEGA + 3;
/// ĝ(0).
pub const P_G_HAT0: usize = P_R_PHASE + 3;
/// The step dt, rounded to f32 (as the CPU f32 path rounds it).
pub const P_DT: usize = P_G_HAT0 + 3;
/// First disturbance window; window `w` starts at `P_DIST + w * DIST_LEN`.
pub const P_DIST: usize = P_DT + 1;
/// f32 parameters per plant.
pub const PARAM_LEN: usize = P_DIST + MAX_DIST * DIST_LEN;

/// Offsets inside a disturbance window: t_on.
pub const DIST_T_ON: usize = 0;
/// t_off.
pub const DIST_T_OFF: usize = 1;
/// Bias (3), scaled.
pub const DIST_BIAS: usize = 2;
/// Amplitude (3), scaled.
pub const DIST_AMP: usize = DIST_BIAS + 3;
/// Angular frequency (3).
pub const DIST_OMEGA: usize = DIST_AMP + 3;
/// Phase (3).
pub const DIST_PHASE: usize = DIST_OMEGA + 3;
/// Multipliers (0 or 1) for T_r, T_a, T_e.
pub const DIST_TARGET: usize = DIST_PHASE + 3;
/// Length of a window.
pub const DIST_LEN: usize = DIST_TARGET + 3;

/// Integer parameters: round(T/dt).
pub const IP_N_STEPS: usize = 0;
/// round(t_settle/dt).
pub const IP_N_SETTLE: usize = 1;
/// Number of disturbance windows.
pub const IP_N_DIST: usize = 2;
/// u32 parameters per plant.
pub const IPARAM_LEN: usize = 3;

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
/// q.
pub const TR_Q: usize = 1;
/// q_d.
pub const TR_QD: usize = TR_Q + 3;
/// e.
pub const TR_E: usize = TR_QD + 3;
/// q_m.
pub const TR_QM: usize = TR_E + 3;
/// i.
pub const TR_I: usize = TR_QM + 3;
/// u.
pub const TR_U: usize = TR_I + 3;
/// Ξ̂r.
pub const TR_XI_R: usize = TR_U + 3;
/// Ξ̂a.
pub const TR_XI_A: usize = TR_XI_R + 3;
/// Ξ̂e.
pub const TR_XI_E: usize = TR_XI_A + 3;
/// ĝ.
pub const TR_G_HAT: usize = TR_XI_E + 3;
/// |W_r| per joint.
pub const TR_WR_NORM: usize = TR_G_HAT + 3;
/// |W_a| per joint.
pub const TR_WA_NORM: usize = TR_WR_NORM + 3;
/// |W_e| per joint.
pub const TR_WE_NORM: usize = TR_WA_NORM + 3;
/// Floats per trace row.
pub const TRACE_ROW_LEN: usize = TR_WE_NORM + 3;

/// Every constant of this module, as (name, value), for the WGSL header.
pub const PACK_CONSTANTS: &[(&str, usize)] = &[
    ("MAX_DIST", MAX_DIST),
    ("ARM_D", ARM_D),
    ("ARM_GC", ARM_GC),
    ("ARM_F", ARM_F),
    ("ARM_LEN", ARM_LEN),
    ("P_C_ARM", P_C_ARM),
    ("P_C_KM", P_C_KM),
    ("P_C_INV_KM", P_C_INV_KM),
    ("P_C_J", P_C_J),
    ("P_C_B", P_C_B),
    ("P_C_INV_H", P_C_INV_H),
    ("P_C_R", P_C_R),
    ("P_C_KE", P_C_KE),
    ("P_C_K", P_C_K),
    ("P_C_LAMBDA", P_C_LAMBDA),
    ("P_C_GAMMA", P_C_GAMMA),
    ("P_C_SIGMA", P_C_SIGMA),
    ("P_C_INV_TAU", P_C_INV_TAU),
    ("P_P_ARM", P_P_ARM),
    ("P_P_KM", P_P_KM),
    ("P_P_INV_J", P_P_INV_J),
    ("P_P_B", P_P_B),
    ("P_P_H", P_P_H),
    ("P_P_R", P_P_R),
    ("P_P_KE", P_P_KE),
    ("P_P_INV_L", P_P_INV_L),
    ("P_R_AMP", P_R_AMP),
    ("P_R_OMEGA", P_R_OMEGA),
    ("P_R_PHASE", P_R_PHASE),
    ("P_G_HAT0", P_G_HAT0),
    ("P_DT", P_DT),
    ("P_DIST", P_DIST),
    ("PARAM_LEN", PARAM_LEN),
    ("DIST_T_ON", DIST_T_ON),
    ("DIST_T_OFF", DIST_T_OFF),
    ("DIST_BIAS", DIST_BIAS),
    ("DIST_AMP", DIST_AMP),
    ("DIST_OMEGA", DIST_OMEGA),
    ("DIST_PHASE", DIST_PHASE),
    ("DIST_TARGET", DIST_TARGET),
    ("DIST_LEN", DIST_LEN),
    ("IP_N_STEPS", IP_N_STEPS),
    ("IP_N_SETTLE", IP_N_SETTLE),
    ("IP_N_DIST", IP_N_DIST),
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
    ("TR_Q", TR_Q),
    ("TR_QD", TR_QD),
    ("TR_E", TR_E),
    ("TR_QM", TR_QM),
    ("TR_I", TR_I),
    ("TR_U", TR_U),
    ("TR_XI_R", TR_XI_R),
    ("TR_XI_A", TR_XI_A),
    ("TR_XI_E", TR_XI_E),
    ("TR_G_HAT", TR_G_HAT),
    ("TR_WR_NORM", TR_WR_NORM),
    ("TR_WA_NORM", TR_WA_NORM),
    ("TR_WE_NORM", TR_WE_NORM),
    ("TRACE_ROW_LEN", TRACE_ROW_LEN),
];

/// Largest step count whose indices f32 represents exactly (t_n = f32(n)·dt).
pub const MAX_STEPS: usize = 1 << 24;

/// One plant, flattened.
#[derive(Clone, Debug)]
pub struct PackedPlant {
    /// f32 parameters, `P_*` order.
    pub f: [f32; PARAM_LEN],
    /// u32 parameters, `IP_*` order.
    pub u: [u32; IPARAM_LEN],
}

fn put(dst: &mut [f32; PARAM_LEN], off: usize, src: &[f32]) {
    dst[off..off + src.len()].copy_from_slice(src);
}

/// Flattens one plant's parameters. Errors with [`BackendError::Unsupported`] beyond
/// [`MAX_DIST`] windows or [`MAX_STEPS`] steps.
pub fn pack_plant(p: &RunParams) -> Result<PackedPlant, BackendError> {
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
    let cl = ClosedLoop::<f32>::new(p);
    let mut f = [0.0f32; PARAM_LEN];
    for (base, arm) in [(P_C_ARM, &cl.ctrl.arm), (P_P_ARM, &cl.plant.arm)] {
        put(&mut f, base + ARM_D, &arm.d);
        put(&mut f, base + ARM_GC, &arm.gc);
        put(&mut f, base + ARM_F, &arm.friction);
    }
    let c = &cl.ctrl;
    put(&mut f, P_C_KM, &c.km);
    put(&mut f, P_C_INV_KM, &c.inv_km);
    put(&mut f, P_C_J, &c.j);
    put(&mut f, P_C_B, &c.b);
    put(&mut f, P_C_INV_H, &c.inv_h);
    put(&mut f, P_C_R, &c.r);
    put(&mut f, P_C_KE, &c.ke);
    put(&mut f, P_C_K, &c.k);
    put(&mut f, P_C_LAMBDA, &c.lambda);
    for (g, row) in c.gamma.iter().enumerate() {
        put(&mut f, P_C_GAMMA + 3 * g, row);
    }
    put(&mut f, P_C_SIGMA, &c.sigma);
    put(&mut f, P_C_INV_TAU, &c.inv_tau);
    let pl = &cl.plant;
    put(&mut f, P_P_KM, &pl.km);
    put(&mut f, P_P_INV_J, &pl.inv_j);
    put(&mut f, P_P_B, &pl.b);
    put(&mut f, P_P_H, &pl.h);
    put(&mut f, P_P_R, &pl.r);
    put(&mut f, P_P_KE, &pl.ke);
    put(&mut f, P_P_INV_L, &pl.inv_l);
    put(&mut f, P_R_AMP, &cl.reference.amplitude);
    put(&mut f, P_R_OMEGA, &cl.reference.omega);
    put(&mut f, P_R_PHASE, &cl.reference.phase);
    put(&mut f, P_G_HAT0, &cl.g_hat0);
    f[P_DT] = p.simulation.dt as f32;
    let scale = p.simulation.disturbance_scale;
    for (w, d) in p.disturbances.iter().enumerate() {
        // As DisturbanceWindow::new (its fields are private to model::signals).
        let base = P_DIST + w * DIST_LEN;
        let on = |b: bool| if b { 1.0f32 } else { 0.0 };
        f[base + DIST_T_ON] = d.t_on as f32;
        f[base + DIST_T_OFF] = d.t_off as f32;
        put(
            &mut f,
            base + DIST_BIAS,
            &d.bias.map(|b| (b * scale) as f32),
        );
        put(
            &mut f,
            base + DIST_AMP,
            &d.amplitude.map(|a| (a * scale) as f32),
        );
        put(&mut f, base + DIST_OMEGA, &d.omega.map(|v| v as f32));
        put(&mut f, base + DIST_PHASE, &d.phase.map(|v| v as f32));
        put(
            &mut f,
            base + DIST_TARGET,
            &[on(d.target.r), on(d.target.a), on(d.target.e)],
        );
    }
    let mut u = [0u32; IPARAM_LEN];
    u[IP_N_STEPS] = n_steps as u32;
    u[IP_N_SETTLE] = p.simulation.n_settle().min(u32::MAX as usize) as u32;
    u[IP_N_DIST] = p.disturbances.len() as u32;
    Ok(PackedPlant { f, u })
}

/// A chunk of plants, structure-of-arrays with stride `n`.
#[derive(Clone, Debug)]
pub struct PackedChunk {
    /// Plants.
    pub n: usize,
    /// `PARAM_LEN * n` floats.
    pub f: Vec<f32>,
    /// `IPARAM_LEN * n` words.
    pub u: Vec<u32>,
    /// Largest n_steps of the chunk.
    pub max_steps: usize,
}

/// Packs a chunk of plants (they may differ in every parameter, dt and T included).
pub fn pack_chunk(plants: &[RunParams]) -> Result<PackedChunk, BackendError> {
    let n = plants.len();
    let mut f = vec![0.0f32; PARAM_LEN * n];
    let mut u = vec![0u32; IPARAM_LEN * n];
    let mut max_steps = 0;
    for (i, p) in plants.iter().enumerate() {
        let pk = pack_plant(p)?;
        for (j, v) in pk.f.iter().enumerate() {
            f[j * n + i] = *v;
        }
        for (j, v) in pk.u.iter().enumerate() {
            u[j * n + i] = *v;
        }
        max_steps = max_steps.max(pk.u[IP_N_STEPS] as usize);
    }
    Ok(PackedChunk { n, f, u, max_steps })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constants_are_distinct_and_in_range() {
        assert_eq!(TRACE_ROW_LEN, 40);
        assert_eq!(P_DIST + MAX_DIST * DIST_LEN, PARAM_LEN);
        let mut seen = std::collections::HashSet::new();
        for (name, _) in PACK_CONSTANTS {
            assert!(seen.insert(*name), "{name} listed twice");
        }
    }
}
