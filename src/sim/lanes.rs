//! The lane run loop: several plants integrated in lock step, one per SIMD lane of a
//! [`Lanes`] vector, with the very closed loop of [`super::closed_loop`] instantiated for
//! that vector.
//!
//! It mirrors [`super::run::simulate_loop`] lane by lane: each lane has its own step `dt` (s),
//! number of steps, settling sample and metrics accumulator, samples at t = n·dt after each
//! step, and the same divergence test after each memory update. Every vector operation is
//! the element-wise IEEE operation (exp with fused multiply-adds, [`crate::real::kernels`];
//! `Real::madd` fused and the adaptation laws regrouped, `Real::CONTRACTS`), so each plant's
//! metrics, `t_diverged`, step count and final state are bit-identical to the scalar loop in
//! [`crate::real::scalar::LaneF64`], whichever lane, pack, width, thread or chunk it runs in, and within 1e-9 relative of the `f64` reference path (`tests/lanes.rs`).
//! The f32 lanes ([`LaneConfig::f32`]) are bit-identical to
//! [`crate::real::scalar::LaneF32`] in the same way, and agree with the scalar `f32` path
//! (the standard library's exp, sin and cos) as two f32 computations do (`tests/lanes_f32.rs`).
//!
//! Lanes are refilled: a worker takes plant indices from a shared counter, and a lane whose
//! plant has finished (or diverged) takes the next one, so plants of different lengths and
//! early divergences do not leave lanes idle. A lane without a plant is parked on a benign
//! state (the initial state of the last plant it held) so that its values never take the
//! slow paths of the kernels.

use super::closed_loop::{ClosedLoop, HeldMemory};
use super::metrics::{MetricsAcc, DIVERGENCE_BOUND};
use super::rk4::Rk4Folded;
use super::run::RunOutput;
use crate::layout::*;
use crate::model::params::RunParams;
use crate::model::signals::DisturbanceWindow;
pub use crate::real::lanes::Isa;
use crate::real::lanes::{portable, Lanes};
use crate::real::scalar::{LaneF32, LaneF64};
pub use crate::real::Precision;
use crate::real::Scalar;
use std::sync::atomic::{AtomicUsize, Ordering};

/// How many plants share a vector, their precision, and the instructions that compute it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct LaneConfig {
    /// Plants per vector: 4 or 8 in f64, 8 in f32.
    pub lanes: usize,
    /// Instruction set.
    pub isa: Isa,
    /// f64 (the lanes that agree with the reference within 1e-9) or f32.
    pub precision: Precision,
}

impl LaneConfig {
    /// The best width for this processor: 8 lanes with AVX-512 (one `zmm`) or AVX2 (two
    /// `ymm`, faster than 4 lanes in one since the networks keep less in memory:
    /// docs/performance.md, "Tenth pass"), else 4 (the portable code).
    pub fn auto() -> Self {
        if Isa::Avx2.available() {
            Self::new(8).expect("8 lanes are supported")
        } else {
            Self::new(4).expect("4 lanes are supported")
        }
    }

    /// `lanes` (4 or 8) plants per vector with the best instruction set for that width:
    /// AVX-512 for 8 where there is one, AVX2, otherwise the portable code.
    pub fn new(lanes: usize) -> Result<Self, String> {
        let isa = match lanes {
            8 if Isa::Avx512.available() => Isa::Avx512,
            4 | 8 if Isa::Avx2.available() => Isa::Avx2,
            4 | 8 => Isa::Portable,
            _ => return Err(format!("{lanes} lanes: expected 1 (scalar), 4 or 8")),
        };
        Ok(Self {
            lanes,
            isa,
            precision: Precision::F64,
        })
    }

    /// `lanes` f32 plants per vector (8: one AVX2 register, or the portable code without
    /// AVX2).
    pub fn f32(lanes: usize) -> Result<Self, String> {
        Self::with_isa_in(lanes, Isa::Avx2, Precision::F32)
            .or_else(|| Self::with_isa_in(lanes, Isa::Portable, Precision::F32))
            .ok_or_else(|| format!("{lanes} lanes in f32: expected 1 (scalar) or 8"))
    }

    /// `lanes` plants per vector computed with `isa`, if this processor has it and there is
    /// such a vector type (8 lanes: AVX-512 or portable; 4 lanes: AVX2 or portable).
    pub fn with_isa(lanes: usize, isa: Isa) -> Option<Self> {
        let exists = matches!(
            (lanes, isa),
            (8, Isa::Avx512) | (4 | 8, Isa::Avx2) | (4 | 8, Isa::Portable)
        );
        (exists && isa.available()).then_some(Self {
            lanes,
            isa,
            precision: Precision::F64,
        })
    }

    /// [`LaneConfig::with_isa`] in `precision` (f32: 8 lanes, AVX2 or portable).
    pub fn with_isa_in(lanes: usize, isa: Isa, precision: Precision) -> Option<Self> {
        match precision {
            Precision::F64 => Self::with_isa(lanes, isa),
            Precision::F32 => {
                (lanes == 8 && matches!(isa, Isa::Avx2 | Isa::Portable) && isa.available())
                    .then_some(Self {
                        lanes,
                        isa,
                        precision,
                    })
            }
        }
    }
}

/// The vectors of one pack of plants.
struct Pack<L> {
    cl: ClosedLoop<L>,
    /// dt per lane (s).
    h: L,
    /// Step index n per lane (integer-valued).
    n: L,
    mu: [L; MEM_LEN],
    /// The state x (`rk.x()`) and the RK4 step under way: its first stage is the sample's
    /// right-hand side.
    rk: Rk4Folded<L, STATE_LEN>,
    /// The initial state of every lane's plant (valid after [`Dispatch::initial`]).
    x0: [L; STATE_LEN],
    mu0: [L; MEM_LEN],
}

/// What one sample needs: e = q − q_d, u and i, per joint.
struct Sampled<L> {
    e: [L; 3],
    u: [L; 3],
    i: [L; 3],
}

/// The right-hand side at t = n·dt (the sample, and the first RK4 stage of the next step).
#[inline(always)]
fn top<L: Lanes>(pk: &mut Pack<L>) -> Sampled<L> {
    let t = pk.n * pk.h;
    let f = HeldMemory {
        cl: &pk.cl,
        mu: &pk.mu,
    };
    let out = pk.rk.first(&f, t, pk.h);
    let x = pk.rk.x();
    Sampled {
        e: std::array::from_fn(|i| x[OFF_Q + i] - out.reference.q[i]),
        u: out.ctrl.u,
        i: std::array::from_fn(|j| x[OFF_I + j]),
    }
}

/// One RK4 step from t = n·dt (stages 2 to 4: [`top`] evaluated the first), the memory
/// update, n ← n + 1, and the divergence test. A macro rather than a function so that any
/// closure in it is defined inside each `#[target_feature]` function and compiled for its
/// instruction set (a closure inherits the target features of the function it is written
/// in, not of the one it is inlined into; the RK4 stages' closures are `#[inline(always)]`).
macro_rules! advance {
    ($pk:expr) => {{
        let pk = $pk;
        let t = pk.n * pk.h;
        let f = HeldMemory {
            cl: &pk.cl,
            mu: &pk.mu,
        };
        pk.rk.rest(&f, t, pk.h);
        let x = pk.rk.x();
        pk.cl.update_memory(x, &mut pk.mu);
        pk.n += L::one();
        L::insane(&x[..OFF_WR], &[&x[OFF_WR..], &pk.mu[..]], DIVERGENCE_BOUND)
    }};
}

/// [`advance!`] for the baseline instruction set.
fn advance<L: Lanes>(pk: &mut Pack<L>) -> L::Mask {
    advance!(pk)
}

/// The initial state of every lane's plant from the coefficients in the pack, into `x0` and
/// `mu0` (lane by lane the computation of the lane type's twin, [`LaneF64`] or [`LaneF32`]:
/// what `simulate::<LaneF64>` starts from).
#[inline(always)]
fn initial<L: Lanes>(pk: &mut Pack<L>) {
    (pk.x0, pk.mu0) = pk.cl.initial_state();
}

macro_rules! isa_variant {
    ($top:ident, $advance:ident, $initial:ident, $features:literal) => {
        /// [`initial`] compiled for the named instruction set.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        unsafe fn $initial<L: Lanes>(pk: &mut Pack<L>) {
            initial(pk)
        }
        /// [`top`] compiled for the named instruction set.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        unsafe fn $top<L: Lanes>(pk: &mut Pack<L>) -> Sampled<L> {
            top(pk)
        }
        /// [`advance!`] compiled for the named instruction set.
        #[cfg(target_arch = "x86_64")]
        #[target_feature(enable = $features)]
        unsafe fn $advance<L: Lanes>(pk: &mut Pack<L>) -> L::Mask {
            advance!(pk)
        }
    };
}

isa_variant!(top_avx2, advance_avx2, initial_avx2, "avx2,fma");
isa_variant!(
    top_avx512,
    advance_avx512,
    initial_avx512,
    "avx2,fma,avx512f,avx512dq,avx512vl,avx512bw"
);

/// The loop's two halves compiled for the instruction set of a lane type.
trait Dispatch: Lanes {
    fn top(pk: &mut Pack<Self>) -> Sampled<Self>;
    fn advance(pk: &mut Pack<Self>) -> Self::Mask;
    fn initial(pk: &mut Pack<Self>);
}

macro_rules! portable_dispatch {
    ($t:ty) => {
        impl Dispatch for $t {
            fn top(pk: &mut Pack<Self>) -> Sampled<Self> {
                top(pk)
            }
            fn advance(pk: &mut Pack<Self>) -> Self::Mask {
                advance(pk)
            }
            fn initial(pk: &mut Pack<Self>) {
                initial(pk)
            }
        }
    };
}

portable_dispatch!(portable::F64x4);
portable_dispatch!(portable::F64x8);
portable_dispatch!(portable::F32x8);

// SAFETY (both impls): values of these types exist only in a `Worker` built by `run_worker`,
// which picks them only after `Isa::available` has confirmed the instruction set.
#[cfg(target_arch = "x86_64")]
impl Dispatch for crate::real::lanes::avx2::F64x4 {
    fn top(pk: &mut Pack<Self>) -> Sampled<Self> {
        unsafe { top_avx2(pk) }
    }
    fn advance(pk: &mut Pack<Self>) -> Self::Mask {
        unsafe { advance_avx2(pk) }
    }
    fn initial(pk: &mut Pack<Self>) {
        unsafe { initial_avx2(pk) }
    }
}

macro_rules! isa_dispatch {
    ($t:ty, $top:ident, $advance:ident, $initial:ident) => {
        #[cfg(target_arch = "x86_64")]
        impl Dispatch for $t {
            fn top(pk: &mut Pack<Self>) -> Sampled<Self> {
                unsafe { $top(pk) }
            }
            fn advance(pk: &mut Pack<Self>) -> Self::Mask {
                unsafe { $advance(pk) }
            }
            fn initial(pk: &mut Pack<Self>) {
                unsafe { $initial(pk) }
            }
        }
    };
}
isa_dispatch!(
    crate::real::lanes::avx512::F64x8,
    top_avx512,
    advance_avx512,
    initial_avx512
);
isa_dispatch!(
    crate::real::lanes::avx2::F64x8,
    top_avx2,
    advance_avx2,
    initial_avx2
);
isa_dispatch!(
    crate::real::lanes::avx2::F32x8,
    top_avx2,
    advance_avx2,
    initial_avx2
);

/// The bookkeeping of one lane (all in f64, exactly as the scalar loop keeps it).
struct Slot {
    /// The plant being integrated, if any.
    plant: Option<usize>,
    /// The plant whose coefficients the lane holds.
    last: Option<usize>,
    n: usize,
    n_steps: usize,
    dt: f64,
    acc: MetricsAcc,
}

/// The closed loop of `p` for one lane (in the arithmetic of the lane type's twin `S`), with
/// closed windows up to `n_dist`.
fn scalar_loop<S: Scalar>(p: &RunParams, n_dist: usize) -> ClosedLoop<S> {
    let mut cl = ClosedLoop::<S>::new(p);
    cl.disturbances.resize(n_dist, DisturbanceWindow::closed());
    cl
}

impl<L: Lanes> Pack<L> {
    fn new(n_dist: usize) -> Box<Self> {
        Box::new(Self {
            cl: ClosedLoop::zeroed(n_dist),
            h: L::zero(),
            n: L::zero(),
            mu: [L::zero(); MEM_LEN],
            rk: Rk4Folded::default(),
            x0: [L::zero(); STATE_LEN],
            mu0: [L::zero(); MEM_LEN],
        })
    }

    /// Puts `cl`'s coefficients into lane j (`buf`: room for them, reused from plant to
    /// plant). The lane starts with [`Pack::restart`].
    fn load(&mut self, j: usize, cl: &mut ClosedLoop<L::Twin>, buf: &mut Vec<f64>) {
        buf.clear();
        cl.visit(&mut |_, v| buf.extend(v.iter().map(|c| c.f64())));
        let mut it = buf.iter();
        self.cl.visit(&mut |_, v| {
            for x in v.iter_mut() {
                x.set_lane(j, *it.next().expect("same coefficient count"));
            }
        });
    }

    /// Puts the initial state of lane j's plant (from `x0`, `mu0`), dt and n = 0 into
    /// lane j.
    fn restart(&mut self, j: usize, dt: f64) {
        for (v, x) in self.rk.x_mut().iter_mut().zip(&self.x0) {
            v.set_lane(j, x.lane(j));
        }
        for (v, m) in self.mu.iter_mut().zip(&self.mu0) {
            v.set_lane(j, m.lane(j));
        }
        self.h.set_lane(j, dt);
        self.n.set_lane(j, 0.0);
    }

    /// Copies everything of lane `from` into lane `to`.
    fn copy_lane(&mut self, from: usize, to: usize) {
        self.cl.visit(&mut |_, v| {
            for x in v.iter_mut() {
                x.set_lane(to, x.lane(from));
            }
        });
        for v in self.rk.x_mut().iter_mut().chain(self.mu.iter_mut()) {
            v.set_lane(to, v.lane(from));
        }
        self.h.set_lane(to, self.h.lane(from));
        self.n.set_lane(to, self.n.lane(from));
    }

    /// The run output of the plant in lane j, which has made `steps` steps (its final state
    /// only if `state`, else empty).
    fn output(
        &self,
        j: usize,
        acc: &MetricsAcc,
        steps: usize,
        t_div: Option<f64>,
        state: bool,
    ) -> RunOutput {
        let x = self.rk.x();
        let g_hat_end = std::array::from_fn(|i| x[OFF_GHAT + i].lane(j));
        RunOutput {
            metrics: acc.finish(g_hat_end, steps, t_div),
            trace: Vec::new(),
            final_state: if state {
                x.iter().map(|v| v.lane(j)).collect()
            } else {
                Vec::new()
            },
        }
    }
}

/// A worker's lanes and the plants they draw from.
struct Worker<'a, L> {
    plants: &'a [RunParams],
    next: &'a AtomicUsize,
    n_dist: usize,
    /// Whether outputs carry the final state.
    state: bool,
    /// The shared counter has passed the last plant.
    exhausted: bool,
    pk: Box<Pack<L>>,
    slots: Vec<Slot>,
    /// Lanes whose sample at the current step is still to be taken.
    pending: Vec<bool>,
    /// Room for one plant's coefficients.
    buf: Vec<f64>,
}

impl<L: Dispatch> Worker<'_, L> {
    /// Gives every lane without a plant the next one, while there are any; true if some
    /// lane got one (it is then pending).
    fn refill(&mut self) -> bool {
        let mut fresh = [false; 8]; // L::N is 4 or 8
        let mut any = false;
        for j in 0..L::N {
            if self.slots[j].plant.is_some() || self.exhausted {
                continue;
            }
            let k = self.next.fetch_add(1, Ordering::Relaxed);
            let Some(p) = self.plants.get(k) else {
                self.exhausted = true;
                continue;
            };
            self.pk.load(
                j,
                &mut scalar_loop::<L::Twin>(p, self.n_dist),
                &mut self.buf,
            );
            self.slots[j] = Slot {
                plant: Some(k),
                last: Some(k),
                n: 0,
                n_steps: p.simulation.n_steps(),
                dt: p.simulation.dt,
                acc: MetricsAcc::new(p.simulation.n_settle()),
            };
            self.pending[j] = true;
            fresh[j] = true;
            any = true;
        }
        if any {
            // The initial states of the new plants, for the whole pack at once.
            L::initial(&mut self.pk);
            for j in 0..L::N {
                if fresh[j] {
                    self.pk.restart(j, self.slots[j].dt);
                }
            }
        }
        any
    }

    /// Puts lane j, which has no plant, on a benign state.
    fn park(&mut self, j: usize) {
        if let Some(k) = self.slots[j].last {
            L::initial(&mut self.pk);
            self.pk.restart(j, self.plants[k].simulation.dt);
        } else if let Some(from) = self.slots.iter().position(|s| s.last.is_some()) {
            self.pk.copy_lane(from, j);
            self.slots[j].last = self.slots[from].last;
        }
    }

    /// Takes the pending samples of `s`; a plant that has made its last step goes to `done`.
    /// True if one did (its lane is free).
    fn sample(&mut self, s: &Sampled<L>, done: &mut dyn FnMut(usize, RunOutput)) -> bool {
        let mut freed = false;
        for j in 0..L::N {
            if !std::mem::take(&mut self.pending[j]) {
                continue;
            }
            let slot = &mut self.slots[j];
            let Some(k) = slot.plant else {
                continue;
            };
            let lane = |v: &[L; 3]| std::array::from_fn(|i| v[i].lane(j));
            slot.acc.sample(slot.n, lane(&s.e), lane(&s.u), lane(&s.i));
            if slot.n == slot.n_steps {
                done(k, self.pk.output(j, &slot.acc, slot.n, None, self.state));
                slot.plant = None;
                freed = true;
            }
        }
        freed
    }

    /// One step of every lane; finished plants go to `done`. A lane freed by a plant's last
    /// sample takes the next plant before the step (the sample at t = 0 is then evaluated
    /// for the whole pack again: a quarter of a step rather than a step idle).
    fn step(&mut self, done: &mut dyn FnMut(usize, RunOutput)) {
        for j in 0..L::N {
            self.pending[j] = self.slots[j].plant.is_some();
        }
        loop {
            let s = L::top(&mut self.pk);
            if !self.sample(&s, done) || !self.refill() {
                break;
            }
        }
        if self.slots.iter().all(|s| s.plant.is_none()) {
            return;
        }
        let bad = L::advance(&mut self.pk);
        for j in 0..L::N {
            let diverged = L::mask_lane(bad, j);
            let slot = &mut self.slots[j];
            match slot.plant {
                Some(k) => {
                    slot.n += 1;
                    if diverged {
                        // t = n·dt in the lanes' precision, as the scalar loop computes it.
                        let t = (<L::Twin as Scalar>::from_index(slot.n)
                            * <L::Twin as crate::real::Real>::c(slot.dt))
                        .f64();
                        done(k, self.pk.output(j, &slot.acc, slot.n, Some(t), self.state));
                        slot.plant = None;
                        self.park(j);
                    }
                }
                None if diverged => self.park(j),
                None => {}
            }
        }
    }
}

/// Integrates plants `plants[k]` for k taken from `next` (shared between workers) until
/// none is left, `L::N` at a time; `done(k, output)` receives each result (with an empty
/// trace, and an empty final state unless `state`). Results do not depend on which worker
/// or lane integrates a plant.
fn run_worker_on<L: Dispatch>(
    plants: &[RunParams],
    next: &AtomicUsize,
    state: bool,
    done: &mut dyn FnMut(usize, RunOutput),
) {
    let n_dist = plants
        .iter()
        .map(|p| p.disturbances.len())
        .max()
        .unwrap_or(0);
    let mut w = Worker::<L> {
        plants,
        next,
        n_dist,
        state,
        exhausted: false,
        pk: Pack::new(n_dist),
        slots: (0..L::N)
            .map(|_| Slot {
                plant: None,
                last: None,
                n: 0,
                n_steps: 0,
                dt: 0.0,
                acc: MetricsAcc::new(0),
            })
            .collect(),
        pending: vec![false; L::N],
        buf: Vec::with_capacity(ClosedLoop::<f64>::n_coeffs(n_dist)),
    };
    loop {
        w.refill();
        if w.slots.iter().all(|s| s.plant.is_none()) {
            return;
        }
        for j in 0..L::N {
            if w.slots[j].last.is_none() {
                w.park(j);
            }
        }
        w.step(done);
    }
}

/// [`run_worker_on`] with the vector type of `cfg`.
pub fn run_worker(
    cfg: LaneConfig,
    plants: &[RunParams],
    next: &AtomicUsize,
    state: bool,
    done: &mut dyn FnMut(usize, RunOutput),
) {
    // A configuration built by hand (its fields are public) may name an instruction set
    // this processor lacks: run the portable code then, never the intrinsics.
    let isa = if cfg.isa.available() {
        cfg.isa
    } else {
        Isa::Portable
    };
    match (cfg.precision, cfg.lanes, isa) {
        #[cfg(target_arch = "x86_64")]
        (Precision::F32, _, Isa::Avx2) => {
            run_worker_on::<crate::real::lanes::avx2::F32x8>(plants, next, state, done)
        }
        (Precision::F32, _, _) => run_worker_on::<portable::F32x8>(plants, next, state, done),
        #[cfg(target_arch = "x86_64")]
        (_, 8, Isa::Avx512) => {
            run_worker_on::<crate::real::lanes::avx512::F64x8>(plants, next, state, done)
        }
        #[cfg(target_arch = "x86_64")]
        (_, 4, Isa::Avx2) => {
            run_worker_on::<crate::real::lanes::avx2::F64x4>(plants, next, state, done)
        }
        #[cfg(target_arch = "x86_64")]
        (_, 8, Isa::Avx2) => {
            run_worker_on::<crate::real::lanes::avx2::F64x8>(plants, next, state, done)
        }
        (_, 8, _) => run_worker_on::<portable::F64x8>(plants, next, state, done),
        _ => run_worker_on::<portable::F64x4>(plants, next, state, done),
    }
}

/// One plant alone, with the lane path's arithmetic in `precision` ([`LaneF64`] or
/// [`LaneF32`]): bit-identical to its result on the lane path, and traced if asked.
pub fn simulate_lane_arithmetic(
    p: &RunParams,
    precision: Precision,
    trace_every: Option<usize>,
) -> RunOutput {
    match precision {
        Precision::F64 => super::run::simulate::<LaneF64>(p, trace_every),
        Precision::F32 => super::run::simulate::<LaneF32>(p, trace_every),
    }
}

/// Integrates `plants` on this thread, `cfg.lanes` at a time; outputs in input order.
pub fn simulate_lanes(plants: &[RunParams], cfg: LaneConfig) -> Vec<RunOutput> {
    let next = AtomicUsize::new(0);
    let mut out: Vec<Option<RunOutput>> = vec![None; plants.len()];
    run_worker(cfg, plants, &next, true, &mut |k, o| out[k] = Some(o));
    out.into_iter()
        .map(|o| o.expect("every plant is integrated"))
        .collect()
}

#[cfg(all(test, target_arch = "x86_64"))]
mod phase_probe;
