//! The closed-loop right-hand side: reference, disturbances, controller and actual plant
//! as one ODE over the 360-float state, with the SRWNN memories held as parameters.

use crate::control::dsc::{
    inputs_a, inputs_e, inputs_r, ControlOut, ControllerCoeffs, NetOuts, PutWeights, Surfaces,
};
use crate::control::srwnn;
use crate::layout::*;
use crate::model::arm::ArmTrig;
use crate::model::params::RunParams;
use crate::model::plant::PlantCoeffs;
use crate::model::signals::{disturbance_at, DistSample, DisturbanceWindow, RefSample, Reference};
use crate::real::Real;
use crate::sim::rk4::FoldedRhs;

/// The state indices of the network weights: what [`ClosedLoop::rhs_with`] hands to its
/// `put` rather than writing into `dx`. Every other index is a plant, filter or ĝ state.
pub const WEIGHTS: std::ops::Range<usize> = OFF_WR..OFF_GHAT;

/// One closed loop (controller + plant + signals) in precision `T`.
#[derive(Clone, Debug)]
pub struct ClosedLoop<T> {
    /// The controller (nominal model and gains).
    pub ctrl: ControllerCoeffs<T>,
    /// The actual plant.
    pub plant: PlantCoeffs<T>,
    /// The reference trajectory.
    pub reference: Reference<T>,
    /// Disturbance windows, scaled by `simulation.disturbance_scale`.
    pub disturbances: Vec<DisturbanceWindow<T>>,
    /// Initial ĝ (H).
    pub g_hat0: [T; 3],
}

/// A right-hand-side evaluation's by-products.
#[derive(Clone, Copy, Debug)]
pub struct RhsOut<T> {
    /// Controller outputs.
    pub ctrl: ControlOut<T>,
    /// The reference at that time.
    pub reference: RefSample<T>,
}

/// The signals at one time ([`ClosedLoop::signals`]).
#[derive(Clone, Copy, Debug)]
pub struct Signals<T> {
    /// The reference at t.
    pub reference: RefSample<T>,
    /// The disturbances at t.
    pub dist: DistSample<T>,
}

/// What [`ClosedLoop::rhs_pre`] computes.
#[derive(Clone, Copy, Debug)]
pub struct RhsPre<T> {
    /// The reference at t.
    pub reference: RefSample<T>,
    /// The disturbances at t.
    pub dist: DistSample<T>,
    /// Trigonometric functions of q.
    pub trig: ArmTrig<T>,
    /// The surfaces s1, s3, s4.
    pub surfaces: Surfaces<T>,
}

impl<T: Real> ClosedLoop<T> {
    /// Converts a run's `f64` parameters to precision `T`.
    pub fn new(p: &RunParams) -> Self {
        Self {
            ctrl: ControllerCoeffs::new(&p.nominal, &p.controller),
            plant: PlantCoeffs::new(&p.actual),
            reference: Reference::new(&p.reference),
            disturbances: p
                .disturbances
                .iter()
                .map(|d| DisturbanceWindow::new(d, p.simulation.disturbance_scale))
                .collect(),
            g_hat0: p.controller.g_hat0.map(T::c),
        }
    }

    /// Visits every coefficient in a fixed order: controller, plant, reference, each
    /// disturbance window, ĝ(0). The name is the field's (`"km"`, `"inv_l"`, …).
    pub fn visit(&mut self, f: &mut dyn FnMut(&'static str, &mut [T])) {
        self.ctrl.visit(f);
        self.plant.visit(f);
        self.reference.visit(f);
        for w in self.disturbances.iter_mut() {
            w.visit(f);
        }
        f("g_hat0", &mut self.g_hat0);
    }

    /// A closed loop with `n_dist` disturbance windows and every coefficient zero.
    pub fn zeroed(n_dist: usize) -> Self {
        Self {
            ctrl: ControllerCoeffs::zeroed(),
            plant: PlantCoeffs::zeroed(),
            reference: Reference::zeroed(),
            disturbances: vec![DisturbanceWindow::closed(); n_dist],
            g_hat0: [T::zero(); 3],
        }
    }

    /// Number of coefficients of a closed loop with `n_dist` disturbance windows.
    pub fn n_coeffs(n_dist: usize) -> usize {
        let mut n = 0;
        Self::zeroed(n_dist).visit(&mut |_, v| n += v.len());
        n
    }

    /// Every coefficient, flattened in [`ClosedLoop::visit`] order: what the GPU kernel
    /// reads per plant, and what the lane backend transposes across plants.
    pub fn coeffs(&self) -> Vec<T> {
        let mut out = Vec::with_capacity(Self::n_coeffs(self.disturbances.len()));
        self.clone().visit(&mut |_, v| out.extend_from_slice(v));
        out
    }

    /// The inverse of [`ClosedLoop::coeffs`]. Panics unless `c` has
    /// [`ClosedLoop::n_coeffs`]`(n_dist)` entries.
    pub fn from_coeffs(n_dist: usize, c: &[T]) -> Self {
        assert_eq!(c.len(), Self::n_coeffs(n_dist), "coefficient count");
        let mut cl = Self::zeroed(n_dist);
        let mut it = c.iter();
        cl.visit(&mut |_, v| {
            for x in v.iter_mut() {
                *x = *it.next().expect("counted above");
            }
        });
        cl
    }

    /// The state at t = 0: plant at rest at zero, initial weights, ĝ(0), μ = 0, and the
    /// filters started at their inputs. Always inlined: see
    /// [`ControllerCoeffs::init_filters`].
    #[inline(always)]
    pub fn initial_state(&self) -> ([T; STATE_LEN], [T; MEM_LEN]) {
        let mut x = [T::zero(); STATE_LEN];
        let mu = [T::zero(); MEM_LEN];
        for i in 0..N_JOINTS {
            srwnn::init_weights(NR_IN, &mut x[OFF_WR + i * NR_W..OFF_WR + (i + 1) * NR_W]);
            srwnn::init_weights(NA_IN, &mut x[OFF_WA + i * NA_W..OFF_WA + (i + 1) * NA_W]);
            srwnn::init_weights(NE_IN, &mut x[OFF_WE + i * NE_W..OFF_WE + (i + 1) * NE_W]);
            x[OFF_GHAT + i] = self.g_hat0[i];
        }
        let q = [x[OFF_Q], x[OFF_Q + 1], x[OFF_Q + 2]];
        let tr = ArmTrig::new(&q);
        let rf = self.reference.at(T::zero());
        self.ctrl.init_filters(&tr, &mut x, &mu, &rf);
        (x, mu)
    }

    /// dx = f(t, x; μ).
    #[inline(always)]
    pub fn rhs(
        &self,
        t: T,
        x: &[T; STATE_LEN],
        mu: &[T; MEM_LEN],
        dx: &mut [T; STATE_LEN],
    ) -> RhsOut<T> {
        let pre = self.rhs_pre(t, x);
        let xi = self.ctrl.networks(x, mu, &pre.surfaces, dx);
        self.rhs_post(&pre, x, &xi, dx)
    }

    /// [`ClosedLoop::rhs`], handing the derivative of every network weight (the indices
    /// [`WEIGHTS`]) to `put(j, ẋ_j)` as soon as it is computed, and writing the others into
    /// `dx` (whose entries in [`WEIGHTS`] it leaves untouched). The same arithmetic as
    /// [`ClosedLoop::rhs`], value for value.
    #[inline(always)]
    pub fn rhs_with(
        &self,
        signals: &Signals<T>,
        x: &[T; STATE_LEN],
        mu: &[T; MEM_LEN],
        dx: &mut [T; STATE_LEN],
        put: impl FnMut(usize, T),
    ) -> RhsOut<T> {
        let pre = self.rhs_pre_with(signals, x);
        let xi = self
            .ctrl
            .networks_into(x, mu, &pre.surfaces, PutWeights(put));
        self.rhs_post(&pre, x, &xi, dx)
    }

    /// The part of [`ClosedLoop::rhs`] before the networks: the signals at `t`, the
    /// trigonometric functions of q and the surfaces (none depends on a network weight).
    #[inline(always)]
    pub fn rhs_pre(&self, t: T, x: &[T; STATE_LEN]) -> RhsPre<T> {
        self.rhs_pre_with(&self.signals(t), x)
    }

    /// The signals at `t`: the reference and the disturbances, what the right-hand side
    /// computes of t alone.
    #[inline(always)]
    pub fn signals(&self, t: T) -> Signals<T> {
        Signals {
            reference: self.reference.at(t),
            dist: disturbance_at(&self.disturbances, t),
        }
    }

    /// [`ClosedLoop::rhs_pre`] given the signals at t ([`ClosedLoop::signals`]).
    #[inline(always)]
    pub fn rhs_pre_with(&self, signals: &Signals<T>, x: &[T; STATE_LEN]) -> RhsPre<T> {
        T::scope(
            "rhs_pre",
            0,
            #[inline(always)]
            || {
                let reference = signals.reference;
                let dist = signals.dist;
                let q = [x[OFF_Q], x[OFF_Q + 1], x[OFF_Q + 2]];
                let trig = ArmTrig::new(&q);
                let surfaces = self.ctrl.surfaces(x, &reference);
                RhsPre {
                    reference,
                    dist,
                    trig,
                    surfaces,
                }
            },
        )
    }

    /// The part of [`ClosedLoop::rhs`] after the networks: the rest of the controller and
    /// the plant, given the network outputs `xi`.
    #[inline(always)]
    pub fn rhs_post(
        &self,
        pre: &RhsPre<T>,
        x: &[T; STATE_LEN],
        xi: &NetOuts<T>,
        dx: &mut [T; STATE_LEN],
    ) -> RhsOut<T> {
        let ctrl = self
            .ctrl
            .finish(&pre.trig, x, &pre.reference, &pre.surfaces, xi, dx);
        self.plant.derivatives(&pre.trig, x, &ctrl.u, &pre.dist, dx);
        RhsOut {
            ctrl,
            reference: pre.reference,
        }
    }

    /// The memory update after a step: μ ← φ(z) at the new state with the old μ inside.
    #[inline(always)]
    pub fn update_memory(&self, x: &[T; STATE_LEN], mu: &mut [T; MEM_LEN]) {
        let xr = inputs_r(x);
        let xa = inputs_a(x);
        let xe = inputs_e(x);
        for i in 0..N_JOINTS {
            let ow = OFF_WR + i * NR_W;
            srwnn::update_memory::<T, NR_IN>(
                &x[ow..ow + NR_W],
                &mut mu[MEM_R + i * NR_IN..MEM_R + (i + 1) * NR_IN],
                &xr,
            );
            let ow = OFF_WA + i * NA_W;
            srwnn::update_memory::<T, NA_IN>(
                &x[ow..ow + NA_W],
                &mut mu[MEM_A + i * NA_IN..MEM_A + (i + 1) * NA_IN],
                &xa,
            );
            let ow = OFF_WE + i * NE_W;
            srwnn::update_memory::<T, NE_IN>(
                &x[ow..ow + NE_W],
                &mut mu[MEM_E + i * NE_IN..MEM_E + (i + 1) * NE_IN],
                &xe,
            );
        }
    }
}

/// A closed loop with its memories μ held over a step: the right-hand side
/// [`crate::sim::rk4::Rk4Folded`] integrates, the network weights ([`WEIGHTS`]) folded.
pub struct HeldMemory<'a, T> {
    /// The closed loop.
    pub cl: &'a ClosedLoop<T>,
    /// Its memories.
    pub mu: &'a [T; MEM_LEN],
}

impl<T: Real> FoldedRhs<T, STATE_LEN> for HeldMemory<'_, T> {
    type Out = RhsOut<T>;
    type At = Signals<T>;

    #[inline(always)]
    fn folded(&self) -> std::ops::Range<usize> {
        WEIGHTS
    }

    #[inline(always)]
    fn at(&self, t: T) -> Signals<T> {
        self.cl.signals(t)
    }

    #[inline(always)]
    fn eval(
        &self,
        signals: &Signals<T>,
        x: &[T; STATE_LEN],
        dx: &mut [T; STATE_LEN],
        put: impl FnMut(usize, T),
    ) -> RhsOut<T> {
        self.cl.rhs_with(signals, x, self.mu, dx, put)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scenario::{load_str, PAPER_TOML};

    /// `rhs_with` is `rhs` value for value, hands every index of `WEIGHTS` to `put` once
    /// and leaves those entries of `dx` alone.
    #[test]
    fn rhs_with_folds_exactly_the_weights() {
        let p = load_str(PAPER_TOML, "paper", &[]).unwrap().run;
        let cl = ClosedLoop::<f64>::new(&p);
        let (mut x, mut mu) = cl.initial_state();
        // Away from the initial weights, so that no derivative is trivially zero.
        for (j, v) in x.iter_mut().enumerate() {
            *v += 0.01 * ((j as f64) * 0.37).sin();
        }
        for (j, m) in mu.iter_mut().enumerate() {
            *m = 0.1 * ((j as f64) * 0.53).cos();
        }
        let mut want = [0.0; STATE_LEN];
        let out = cl.rhs(0.013, &x, &mu, &mut want);
        const UNTOUCHED: f64 = 12345.0;
        let mut dx = [UNTOUCHED; STATE_LEN];
        let mut put_count = [0usize; STATE_LEN];
        let mut got = [f64::NAN; STATE_LEN];
        let out2 = cl.rhs_with(&cl.signals(0.013), &x, &mu, &mut dx, |j, v| {
            put_count[j] += 1;
            got[j] = v;
        });
        for j in 0..STATE_LEN {
            if WEIGHTS.contains(&j) {
                assert_eq!(
                    put_count[j], 1,
                    "weight {j} handed to put {} times",
                    put_count[j]
                );
                assert_eq!(dx[j], UNTOUCHED, "rhs_with wrote weight {j} into dx");
                assert_eq!(
                    got[j].to_bits(),
                    want[j].to_bits(),
                    "weight {j}: {} vs rhs {}",
                    got[j],
                    want[j]
                );
            } else {
                assert_eq!(put_count[j], 0, "state {j} is not a weight but went to put");
                assert_eq!(
                    dx[j].to_bits(),
                    want[j].to_bits(),
                    "state {j}: {} vs rhs {}",
                    dx[j],
                    want[j]
                );
            }
        }
        assert_eq!(format!("{out:?}"), format!("{out2:?}"));
    }

    #[test]
    fn coefficients_round_trip() {
        let p = load_str(PAPER_TOML, "paper", &[]).unwrap().run;
        let cl = ClosedLoop::<f64>::new(&p);
        let c = cl.coeffs();
        assert_eq!(c.len(), ClosedLoop::<f64>::n_coeffs(p.disturbances.len()));
        let back = ClosedLoop::<f64>::from_coeffs(p.disturbances.len(), &c);
        assert_eq!(
            back.coeffs(),
            c,
            "from_coeffs(coeffs()) changed a coefficient"
        );
        assert_eq!(format!("{back:?}"), format!("{cl:?}"));
    }
}
