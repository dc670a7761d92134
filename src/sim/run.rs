//! One closed-loop run from t = 0 to T: RK4 steps, memory updates, samples, divergence
//! detection and an optional decimated trace.

use super::closed_loop::ClosedLoop;
use super::metrics::{MetricsAcc, RunMetrics, DIVERGENCE_BOUND};
use super::rk4::Rk4Scratch;
use crate::layout::*;
use crate::model::params::RunParams;
use crate::real::Scalar;
use serde::Serialize;

/// One row of `trajectory.csv` (units: rad, A, V, H).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TraceRow {
    /// Time (s).
    pub t: f64,
    /// Link angles q.
    pub q: [f64; 3],
    /// Reference q_d.
    pub qd: [f64; 3],
    /// Tracking error e = q − q_d.
    pub e: [f64; 3],
    /// Motor angles q_m.
    pub qm: [f64; 3],
    /// Currents i.
    pub i: [f64; 3],
    /// Control voltages u.
    pub u: [f64; 3],
    /// Ξ̂r outputs.
    pub xi_r: [f64; 3],
    /// Ξ̂a outputs.
    pub xi_a: [f64; 3],
    /// Ξ̂e outputs.
    pub xi_e: [f64; 3],
    /// ĝ.
    pub g_hat: [f64; 3],
    /// L2 norms of each joint's Ξ̂r weights.
    pub wr_norm: [f64; 3],
    /// L2 norms of each joint's Ξ̂a weights.
    pub wa_norm: [f64; 3],
    /// L2 norms of each joint's Ξ̂e weights.
    pub we_norm: [f64; 3],
}

/// What a run returns.
#[derive(Clone, Debug)]
pub struct RunOutput {
    /// The run's metrics.
    pub metrics: RunMetrics,
    /// Every `trace_every`-th sample (and the last), if asked for.
    pub trace: Vec<TraceRow>,
    /// The state at the end (or at divergence), widened to f64.
    pub final_state: Vec<f64>,
}

fn norm<T: Scalar>(w: &[T]) -> f64 {
    w.iter().map(|v| v.f64() * v.f64()).sum::<f64>().sqrt()
}

fn trace_row<T: Scalar>(
    t: f64,
    x: &[T; STATE_LEN],
    out: &super::closed_loop::RhsOut<T>,
) -> TraceRow {
    let g = |off: usize| -> [f64; 3] { std::array::from_fn(|i| x[off + i].f64()) };
    let f = |a: &[T; 3]| -> [f64; 3] { a.map(|v| v.f64()) };
    let q = g(OFF_Q);
    let qd = f(&out.reference.q);
    TraceRow {
        t,
        q,
        qd,
        e: std::array::from_fn(|i| q[i] - qd[i]),
        qm: g(OFF_QM),
        i: g(OFF_I),
        u: f(&out.ctrl.u),
        xi_r: f(&out.ctrl.xi_r),
        xi_a: f(&out.ctrl.xi_a),
        xi_e: f(&out.ctrl.xi_e),
        g_hat: g(OFF_GHAT),
        wr_norm: std::array::from_fn(|i| norm(&x[OFF_WR + i * NR_W..OFF_WR + (i + 1) * NR_W])),
        wa_norm: std::array::from_fn(|i| norm(&x[OFF_WA + i * NA_W..OFF_WA + (i + 1) * NA_W])),
        we_norm: std::array::from_fn(|i| norm(&x[OFF_WE + i * NE_W..OFF_WE + (i + 1) * NE_W])),
    }
}

/// True when the state is no longer a sane trajectory.
#[inline]
fn is_diverged<T: Scalar>(x: &[T; STATE_LEN], mu: &[T; MEM_LEN]) -> bool {
    let bound = T::c(DIVERGENCE_BOUND);
    x[..OFF_WR]
        .iter()
        .any(|v| !v.is_finite() || v.abs() > bound)
        || x[OFF_WR..].iter().any(|v| !v.is_finite())
        || mu.iter().any(|v| !v.is_finite())
}

/// Integrates one closed loop in precision `T`. `trace_every = Some(k)` records every
/// k-th sample and the last one.
pub fn simulate<T: Scalar>(p: &RunParams, trace_every: Option<usize>) -> RunOutput {
    let cl = ClosedLoop::<T>::new(p);
    simulate_loop(
        &cl,
        p.simulation.dt,
        p.simulation.n_steps(),
        p.simulation.n_settle(),
        trace_every,
    )
}

/// Integrates a prepared closed loop for `n_steps` steps of `dt`.
///
/// On x86-64 processors with AVX2 and FMA the same code is compiled a second time for those
/// instruction sets and chosen at run time (about 1.7× faster). Rust never contracts a·b + c
/// into a fused multiply-add on its own, so both versions give bit-identical results
/// (checked by `tests/closed_loop.rs`).
pub fn simulate_loop<T: Scalar>(
    cl: &ClosedLoop<T>,
    dt: f64,
    n_steps: usize,
    n_settle: usize,
    trace_every: Option<usize>,
) -> RunOutput {
    #[cfg(target_arch = "x86_64")]
    if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        // SAFETY: the CPU supports the instruction sets the function is compiled for.
        return unsafe { simulate_loop_avx2(cl, dt, n_steps, n_settle, trace_every) };
    }
    simulate_loop_portable(cl, dt, n_steps, n_settle, trace_every)
}

/// [`simulate_loop`] compiled for AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn simulate_loop_avx2<T: Scalar>(
    cl: &ClosedLoop<T>,
    dt: f64,
    n_steps: usize,
    n_settle: usize,
    trace_every: Option<usize>,
) -> RunOutput {
    simulate_loop_portable(cl, dt, n_steps, n_settle, trace_every)
}

/// [`simulate_loop`] for any processor (the baseline instruction set).
#[inline(always)]
pub fn simulate_loop_portable<T: Scalar>(
    cl: &ClosedLoop<T>,
    dt: f64,
    n_steps: usize,
    n_settle: usize,
    trace_every: Option<usize>,
) -> RunOutput {
    let (mut x, mut mu) = cl.initial_state();
    let h = T::c(dt);
    let mut k1 = [T::zero(); STATE_LEN];
    let mut scratch = Rk4Scratch::<T, STATE_LEN>::default();
    let mut acc = MetricsAcc::new(n_settle);
    let mut trace = Vec::new();

    let sample = |acc: &mut MetricsAcc,
                  n: usize,
                  x: &[T; STATE_LEN],
                  out: &super::closed_loop::RhsOut<T>| {
        let e = std::array::from_fn(|i| (x[OFF_Q + i] - out.reference.q[i]).f64());
        let i = std::array::from_fn(|j| x[OFF_I + j].f64());
        acc.sample(n, e, out.ctrl.u.map(|v| v.f64()), i);
    };

    let mut out = cl.rhs(T::zero(), &x, &mu, &mut k1);
    sample(&mut acc, 0, &x, &out);
    if trace_every.is_some() {
        trace.push(trace_row(0.0, &x, &out));
    }
    let mut t_diverged = None;
    let mut steps = 0;
    for n in 0..n_steps {
        let t = T::from_index(n) * h;
        {
            let mu_ref = &mu;
            // Always inlined (an attribute a closure takes in argument position only):
            // otherwise it stays an out-of-line call compiled for the baseline instruction
            // set even inside `simulate_loop_avx2`.
            let mut f = std::convert::identity(
                #[inline(always)]
                |ts: T, xs: &[T; STATE_LEN], dxs: &mut [T; STATE_LEN]| {
                    cl.rhs(ts, xs, mu_ref, dxs);
                },
            );
            scratch.step(&mut f, t, h, &mut x, &k1);
        }
        cl.update_memory(&x, &mut mu);
        steps = n + 1;
        let t1 = T::from_index(n + 1) * h;
        if is_diverged(&x, &mu) {
            t_diverged = Some(t1.f64());
            break;
        }
        out = cl.rhs(t1, &x, &mu, &mut k1);
        sample(&mut acc, n + 1, &x, &out);
        if let Some(every) = trace_every {
            if (n + 1) % every.max(1) == 0 || n + 1 == n_steps {
                trace.push(trace_row(t1.f64(), &x, &out));
            }
        }
    }
    let g_hat_end = std::array::from_fn(|i| x[OFF_GHAT + i].f64());
    RunOutput {
        metrics: acc.finish(g_hat_end, steps, t_diverged),
        trace,
        final_state: x.iter().map(|v| v.f64()).collect(),
    }
}
