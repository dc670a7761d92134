//! The dynamic-surface controller (closed-loop.md §3). It knows only nominal values.
//!
//! ```text
//! s1 = x2 − q̇d + Λ(x1 − qd)
//! v1 = Km⁻¹[Km x1 + C(x1,x2)x2 + G(x1) + F x2 + M(x1){−k1 s1 − Ξ̂r + q̈d − Λ(x2 − q̇d)}]
//! v̇1f = (v1 − v1f)/τ1
//! s2 = x3 − v1f ;   v2 = −k2 s2 + v̇1f ;   v̇2f = (v2 − v2f)/τ2
//! s3 = x4 − v2f ;   v3 = H⁻¹[Km(x3 − x1) + B x4 + J{−k3 s3 − Ξ̂a + v̇2f}] ;   v̇3f = (v3 − v3f)/τ3
//! s4 = x5 − v3f ;   u = −k4 s4 + R x5 + Ke x4 − Ξ̂e + ĝ v̇3f
//! ```
//!
//! with the σ-modified adaptation laws of each network and of ĝ.

use super::srwnn;
use crate::layout::*;
use crate::model::arm::{ArmCoeffs, ArmTrig};
use crate::model::params::{ControllerParams, NominalParams};
use crate::model::signals::RefSample;
use crate::real::Real;

/// Nominal model and gains in precision `T`.
#[derive(Clone, Copy, Debug)]
pub struct ControllerCoeffs<T> {
    /// Nominal arm (M, C, G, F).
    pub arm: ArmCoeffs<T>,
    /// Nominal K_m (N m/rad).
    pub km: [T; 3],
    /// 1/K_m.
    pub inv_km: [T; 3],
    /// Nominal J (kg m²).
    pub j: [T; 3],
    /// Nominal B (N m s/rad).
    pub b: [T; 3],
    /// 1/H (A/(N m)).
    pub inv_h: [T; 3],
    /// Nominal R (Ω).
    pub r: [T; 3],
    /// Nominal K_e (V s/rad).
    pub ke: [T; 3],
    /// k1..k4 (1/s).
    pub k: [T; 4],
    /// Λ (1/s).
    pub lambda: [T; 3],
    /// Adaptation gains λ1..λ4 per joint.
    pub gamma: [[T; 3]; 4],
    /// σ1..σ4.
    pub sigma: [T; 4],
    /// 1/τ1..1/τ3 (1/s).
    pub inv_tau: [T; 3],
}

/// What the controller computed at one evaluation (for traces and metrics).
#[derive(Clone, Copy, Debug, Default)]
pub struct ControlOut<T> {
    /// Control voltage u (V).
    pub u: [T; 3],
    /// Ξ̂r per joint.
    pub xi_r: [T; 3],
    /// Ξ̂a per joint.
    pub xi_a: [T; 3],
    /// Ξ̂e per joint.
    pub xi_e: [T; 3],
}

/// The virtual controls at t = 0, used to start the filters at their inputs.
#[derive(Clone, Copy, Debug)]
pub struct Virtuals<T> {
    /// v1 (rad).
    pub v1: [T; 3],
    /// v2 (rad/s).
    pub v2: [T; 3],
    /// v3 (A).
    pub v3: [T; 3],
}

/// The surfaces that drive the adaptation laws, per joint: s1 (of Ξ̂r), s3 (of Ξ̂a) and
/// s4 (of Ξ̂e). Each is a function of the state and the reference only.
#[derive(Clone, Copy, Debug)]
pub struct Surfaces<T> {
    /// s1 = x2 − q̇d + Λ(x1 − qd).
    pub s1: [T; 3],
    /// s3 = x4 − v2f.
    pub s3: [T; 3],
    /// s4 = x5 − v3f.
    pub s4: [T; 3],
}

impl<T: Copy> Surfaces<T> {
    /// The surface of network kind `kind` (0: Ξ̂r, 1: Ξ̂a, 2: Ξ̂e) of joint `joint`.
    pub fn of(&self, kind: usize, joint: usize) -> T {
        [self.s1, self.s3, self.s4][kind][joint]
    }
}

/// Where [`ControllerCoeffs::networks_into`] delivers each network's adaptation law: a
/// derivative array (`&mut [T; STATE_LEN]`, what [`ControllerCoeffs::networks`] uses), or
/// a callback that receives each weight's derivative as soon as it is computed
/// ([`PutWeights`], what the lane path's RK4 folds into its stages).
pub trait WeightSink<T: Real> {
    /// Runs the network of `N` inputs whose weights `w` start at state index `ow`: returns
    /// its output and delivers Ẇ = λ (Θ s − σ W) for each of its weights.
    #[allow(clippy::too_many_arguments)]
    fn network<const N: usize>(
        &mut self,
        ow: usize,
        w: &[T],
        mu: &[T],
        x: &[T; N],
        s: T,
        lambda: T,
        sigma: T,
    ) -> T;
}

impl<T: Real> WeightSink<T> for &mut [T; STATE_LEN] {
    #[inline(always)]
    fn network<const N: usize>(
        &mut self,
        ow: usize,
        w: &[T],
        mu: &[T],
        x: &[T; N],
        s: T,
        lambda: T,
        sigma: T,
    ) -> T {
        let dw = &mut self[ow..ow + w.len()];
        srwnn::output_adapt::<T, N>(w, mu, x, s, lambda, sigma, dw)
    }
}

/// A [`WeightSink`] that calls `put(j, ẋ_j)` with each weight's state index j.
pub struct PutWeights<F>(pub F);

impl<T: Real, F: FnMut(usize, T)> WeightSink<T> for PutWeights<F> {
    #[inline(always)]
    fn network<const N: usize>(
        &mut self,
        ow: usize,
        w: &[T],
        mu: &[T],
        x: &[T; N],
        s: T,
        lambda: T,
        sigma: T,
    ) -> T {
        let put = &mut self.0;
        srwnn::output_adapt_with::<T, N>(
            w,
            mu,
            x,
            s,
            lambda,
            sigma,
            #[inline(always)]
            |j, v| put(ow + j, v),
        )
    }
}

/// The outputs of the nine networks.
#[derive(Clone, Copy, Debug)]
pub struct NetOuts<T> {
    /// Ξ̂r per joint.
    pub xi_r: [T; 3],
    /// Ξ̂a per joint.
    pub xi_a: [T; 3],
    /// Ξ̂e per joint.
    pub xi_e: [T; 3],
}

/// Number of networks: Ξ̂r, Ξ̂a, Ξ̂e for each joint.
pub const N_NETS: usize = 3 * N_JOINTS;

/// Where network `net` lives (memory order: Ξ̂r of joints 1..3, then Ξ̂a, then Ξ̂e).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Network {
    /// 0: Ξ̂r, 1: Ξ̂a, 2: Ξ̂e.
    pub kind: usize,
    /// Joint (0..3).
    pub joint: usize,
    /// Inputs.
    pub n_in: usize,
    /// Offset of its weights in the state.
    pub w_off: usize,
    /// Offset of its memories in the memory vector.
    pub mem_off: usize,
}

/// Network `net` of [`N_NETS`].
pub const fn network(net: usize) -> Network {
    let kind = net / N_JOINTS;
    let joint = net % N_JOINTS;
    let (n_in, w0, nw, m0) = match kind {
        0 => (NR_IN, OFF_WR, NR_W, MEM_R),
        1 => (NA_IN, OFF_WA, NA_W, MEM_A),
        _ => (NE_IN, OFF_WE, NE_W, MEM_E),
    };
    Network {
        kind,
        joint,
        n_in,
        w_off: w0 + joint * nw,
        mem_off: m0 + joint * n_in,
    }
}

/// The state index of input `k` of a network of kind `kind`: x_r = [x1, x2, x3],
/// x_a = [x1, x3, x4, x5], x_e = [x4, x5].
pub const fn input_slot(kind: usize, k: usize) -> usize {
    match kind {
        0 => OFF_Q + k,
        1 => {
            if k < N_JOINTS {
                OFF_Q + k
            } else {
                OFF_QM + k - N_JOINTS
            }
        }
        _ => OFF_QMDOT + k,
    }
}

/// Inputs of Ξ̂r: x_r = [x1, x2, x3].
#[inline(always)]
pub fn inputs_r<T: Real>(x: &[T; STATE_LEN]) -> [T; NR_IN] {
    crate::real::array(
        #[inline(always)]
        |k| x[input_slot(0, k)],
    )
}

/// Inputs of Ξ̂a: x_a = [x1, x3, x4, x5] (x3, x4, x5 are contiguous in the state).
#[inline(always)]
pub fn inputs_a<T: Real>(x: &[T; STATE_LEN]) -> [T; NA_IN] {
    crate::real::array(
        #[inline(always)]
        |k| x[input_slot(1, k)],
    )
}

/// Inputs of Ξ̂e: x_e = [x4, x5].
#[inline(always)]
pub fn inputs_e<T: Real>(x: &[T; STATE_LEN]) -> [T; NE_IN] {
    crate::real::array(
        #[inline(always)]
        |k| x[input_slot(2, k)],
    )
}

impl<T: Real> ControllerCoeffs<T> {
    /// Converts the nominal parameters and gains.
    pub fn new(nom: &NominalParams, c: &ControllerParams) -> Self {
        Self {
            arm: ArmCoeffs::new(&nom.arm),
            km: nom.drive.km.map(T::c),
            inv_km: nom.drive.km.map(|v| T::c(1.0 / v)),
            j: nom.drive.j.map(T::c),
            b: nom.drive.b.map(T::c),
            inv_h: nom.drive.h.map(|v| T::c(1.0 / v)),
            r: nom.drive.r.map(T::c),
            ke: nom.drive.ke.map(T::c),
            k: c.k.map(T::c),
            lambda: c.lambda.map(T::c),
            gamma: c.gamma.map(|g| g.map(T::c)),
            sigma: c.sigma.map(T::c),
            inv_tau: c.tau.map(|v| T::c(1.0 / v)),
        }
    }

    /// Visits every coefficient, field by field in declaration order.
    pub fn visit(&mut self, f: &mut dyn FnMut(&'static str, &mut [T])) {
        self.arm.visit(f);
        f("km", &mut self.km);
        f("inv_km", &mut self.inv_km);
        f("j", &mut self.j);
        f("b", &mut self.b);
        f("inv_h", &mut self.inv_h);
        f("r", &mut self.r);
        f("ke", &mut self.ke);
        f("k", &mut self.k);
        f("lambda", &mut self.lambda);
        for g in self.gamma.iter_mut() {
            f("gamma", g);
        }
        f("sigma", &mut self.sigma);
        f("inv_tau", &mut self.inv_tau);
    }

    /// A controller whose coefficients are all zero (to be filled by
    /// [`ControllerCoeffs::visit`]).
    pub fn zeroed() -> Self {
        let z = [T::zero(); 3];
        Self {
            arm: ArmCoeffs::zeroed(),
            km: z,
            inv_km: z,
            j: z,
            b: z,
            inv_h: z,
            r: z,
            ke: z,
            k: [T::zero(); 4],
            lambda: z,
            gamma: [z; 4],
            sigma: [T::zero(); 4],
            inv_tau: z,
        }
    }

    /// v1 of the first surface, given Ξ̂r.
    #[inline(always)]
    fn v1(
        &self,
        tr: &ArmTrig<T>,
        x: &[T; STATE_LEN],
        rf: &RefSample<T>,
        s1: &[T; 3],
        xi_r: &[T; 3],
    ) -> [T; 3] {
        T::scope(
            "dsc_v1",
            0,
            #[inline(always)]
            || {
                let qd = [x[OFF_QDOT], x[OFF_QDOT + 1], x[OFF_QDOT + 2]];
                let m = self.arm.mass_matrix(tr);
                let c = self.arm.coriolis(tr, &qd);
                let g = self.arm.gravity(tr);
                let inner: [T; 3] = crate::real::array(
                    #[inline(always)]
                    |i| {
                        -self.k[0] * s1[i] - xi_r[i] + rf.qdd[i]
                            - self.lambda[i] * (qd[i] - rf.qd[i])
                    },
                );
                let mi = m.mul(&inner);
                crate::real::array(
                    #[inline(always)]
                    |i| {
                        self.inv_km[i]
                            * (self.km[i] * x[OFF_Q + i]
                                + c[i]
                                + g[i]
                                + self.arm.friction[i] * qd[i]
                                + mi[i])
                    },
                )
            },
        )
    }

    /// v3 of joint `i`, given s3, Ξ̂a and v̇2f.
    #[inline(always)]
    fn v3(&self, i: usize, x: &[T; STATE_LEN], s3: T, xi_a: T, v2f_dot: T) -> T {
        self.inv_h[i]
            * (self.km[i] * (x[OFF_QM + i] - x[OFF_Q + i])
                + self.b[i] * x[OFF_QMDOT + i]
                + self.j[i] * (-self.k[2] * s3 - xi_a + v2f_dot))
    }

    /// The surfaces s1, s3, s4 at state `x` and reference `rf`.
    #[inline(always)]
    pub fn surfaces(&self, x: &[T; STATE_LEN], rf: &RefSample<T>) -> Surfaces<T> {
        T::scope(
            "dsc_surfaces",
            0,
            #[inline(always)]
            || Surfaces {
                s1: crate::real::array(
                    #[inline(always)]
                    |i| x[OFF_QDOT + i] - rf.qd[i] + self.lambda[i] * (x[OFF_Q + i] - rf.q[i]),
                ),
                s3: crate::real::array(
                    #[inline(always)]
                    |i| x[OFF_QMDOT + i] - x[OFF_V2F + i],
                ),
                s4: crate::real::array(
                    #[inline(always)]
                    |i| x[OFF_I + i] - x[OFF_V3F + i],
                ),
            },
        )
    }

    /// The adaptation gain λ and the σ of network `net` (see [`network`]).
    pub fn net_gains(&self, net: usize) -> (T, T) {
        let nw = network(net);
        (self.gamma[nw.kind][nw.joint], self.sigma[nw.kind])
    }

    /// The nine networks: their outputs, and their adaptation laws written into `dx`.
    #[inline(always)]
    pub fn networks(
        &self,
        x: &[T; STATE_LEN],
        mu: &[T; MEM_LEN],
        sf: &Surfaces<T>,
        dx: &mut [T; STATE_LEN],
    ) -> NetOuts<T> {
        self.networks_into(x, mu, sf, dx)
    }

    /// The nine networks: their outputs, and their adaptation laws delivered to `out`
    /// (every index of `OFF_WR..OFF_GHAT` once).
    #[inline(always)]
    pub fn networks_into(
        &self,
        x: &[T; STATE_LEN],
        mu: &[T; MEM_LEN],
        sf: &Surfaces<T>,
        mut sink: impl WeightSink<T>,
    ) -> NetOuts<T> {
        let xr = inputs_r(x);
        let xa = inputs_a(x);
        let xe = inputs_e(x);
        let mut out = NetOuts {
            xi_r: [T::zero(); 3],
            xi_a: [T::zero(); 3],
            xi_e: [T::zero(); 3],
        };
        for i in 0..3 {
            let ow = OFF_WR + i * NR_W;
            out.xi_r[i] = sink.network::<NR_IN>(
                ow,
                &x[ow..ow + NR_W],
                &mu[MEM_R + i * NR_IN..MEM_R + (i + 1) * NR_IN],
                &xr,
                sf.s1[i],
                self.gamma[0][i],
                self.sigma[0],
            );
        }
        for i in 0..3 {
            let ow = OFF_WA + i * NA_W;
            out.xi_a[i] = sink.network::<NA_IN>(
                ow,
                &x[ow..ow + NA_W],
                &mu[MEM_A + i * NA_IN..MEM_A + (i + 1) * NA_IN],
                &xa,
                sf.s3[i],
                self.gamma[1][i],
                self.sigma[1],
            );
        }
        for i in 0..3 {
            let ow = OFF_WE + i * NE_W;
            out.xi_e[i] = sink.network::<NE_IN>(
                ow,
                &x[ow..ow + NE_W],
                &mu[MEM_E + i * NE_IN..MEM_E + (i + 1) * NE_IN],
                &xe,
                sf.s4[i],
                self.gamma[2][i],
                self.sigma[2],
            );
        }
        out
    }

    /// The controller given the surfaces and the network outputs: v1, the filters, v3,
    /// u and ĝ. Writes the derivatives of the filters and of ĝ into `dx`.
    #[inline(always)]
    pub fn finish(
        &self,
        tr: &ArmTrig<T>,
        x: &[T; STATE_LEN],
        rf: &RefSample<T>,
        sf: &Surfaces<T>,
        xi: &NetOuts<T>,
        dx: &mut [T; STATE_LEN],
    ) -> ControlOut<T> {
        T::scope(
            "dsc_finish",
            0,
            #[inline(always)]
            || {
                let mut out = ControlOut {
                    u: [T::zero(); 3],
                    xi_r: xi.xi_r,
                    xi_a: xi.xi_a,
                    xi_e: xi.xi_e,
                };
                let v1 = self.v1(tr, x, rf, &sf.s1, &xi.xi_r);
                let mut v1f_dot = [T::zero(); 3];
                let mut v2f_dot = [T::zero(); 3];
                for i in 0..3 {
                    v1f_dot[i] = (v1[i] - x[OFF_V1F + i]) * self.inv_tau[0];
                    let s2 = x[OFF_QM + i] - x[OFF_V1F + i];
                    let v2 = -self.k[1] * s2 + v1f_dot[i];
                    v2f_dot[i] = (v2 - x[OFF_V2F + i]) * self.inv_tau[1];
                    dx[OFF_V1F + i] = v1f_dot[i];
                    dx[OFF_V2F + i] = v2f_dot[i];
                }
                for i in 0..3 {
                    let v3 = self.v3(i, x, sf.s3[i], xi.xi_a[i], v2f_dot[i]);
                    let v3f_dot = (v3 - x[OFF_V3F + i]) * self.inv_tau[2];
                    dx[OFF_V3F + i] = v3f_dot;
                    let s4 = sf.s4[i];
                    let g_hat = x[OFF_GHAT + i];
                    out.u[i] =
                        -self.k[3] * s4 + self.r[i] * x[OFF_I + i] + self.ke[i] * x[OFF_QMDOT + i]
                            - xi.xi_e[i]
                            + g_hat * v3f_dot;
                    dx[OFF_GHAT + i] = self.gamma[3][i] * (-v3f_dot * s4 - self.sigma[3] * g_hat);
                }
                out
            },
        )
    }

    /// Evaluates the controller at state `x`, memories `mu`, reference `rf`. Writes the
    /// derivatives of the filters, of every network weight and of ĝ into `dx`, and returns
    /// the control and the network outputs.
    #[inline(always)]
    pub fn evaluate(
        &self,
        tr: &ArmTrig<T>,
        x: &[T; STATE_LEN],
        mu: &[T; MEM_LEN],
        rf: &RefSample<T>,
        dx: &mut [T; STATE_LEN],
    ) -> ControlOut<T> {
        let sf = self.surfaces(x, rf);
        let xi = self.networks(x, mu, &sf, dx);
        self.finish(tr, x, rf, &sf, &xi, dx)
    }

    /// Sets the filters of `x` to their inputs at t = 0, in order v1f, v2f, v3f
    /// (closed-loop.md §3), and returns the virtual controls. Always inlined, so that the
    /// lane path's initial states are computed with its instruction set (an outlined copy
    /// runs baseline x86-64 code, where each fused multiply-add of `exp` is a library call).
    #[inline(always)]
    pub fn init_filters(
        &self,
        tr: &ArmTrig<T>,
        x: &mut [T; STATE_LEN],
        mu: &[T; MEM_LEN],
        rf: &RefSample<T>,
    ) -> Virtuals<T> {
        let xr = inputs_r(x);
        let s1 = self.surfaces(x, rf).s1;
        let xi_r: [T; 3] = crate::real::array(
            #[inline(always)]
            |i| {
                let ow = OFF_WR + i * NR_W;
                srwnn::output::<T, NR_IN>(&x[ow..ow + NR_W], &mu[MEM_R + i * NR_IN..], &xr)
            },
        );
        let v1 = self.v1(tr, x, rf, &s1, &xi_r);
        x[OFF_V1F..OFF_V1F + 3].copy_from_slice(&v1);
        // With v1f = v1, v̇1f = 0 and v2 = −k2 s2.
        let v2: [T; 3] = crate::real::array(
            #[inline(always)]
            |i| -self.k[1] * (x[OFF_QM + i] - v1[i]),
        );
        x[OFF_V2F..OFF_V2F + 3].copy_from_slice(&v2);
        // With v2f = v2, v̇2f = 0.
        let xa = inputs_a(x);
        let v3: [T; 3] = crate::real::array(
            #[inline(always)]
            |i| {
                let ow = OFF_WA + i * NA_W;
                let xi_a =
                    srwnn::output::<T, NA_IN>(&x[ow..ow + NA_W], &mu[MEM_A + i * NA_IN..], &xa);
                let s3 = x[OFF_QMDOT + i] - x[OFF_V2F + i];
                self.v3(i, x, s3, xi_a, T::zero())
            },
        );
        x[OFF_V3F..OFF_V3F + 3].copy_from_slice(&v3);
        Virtuals { v1, v2, v3 }
    }
}
