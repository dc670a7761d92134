//! Time signals: the reference q_d(t) with its analytic derivatives and the disturbance
//! torques/voltages T_r, T_a, T_e (closed-loop.md §2, §6; campaign.md `[[disturbance]]`).

use super::params::{Disturbance, ReferenceParams};
use crate::real::Real;

/// Reference q_d,i = A_i cos(ω_i t + φ_i), in precision `T`.
#[derive(Clone, Copy, Debug)]
pub struct Reference<T> {
    /// Amplitude (rad).
    pub amplitude: [T; 3],
    /// Angular frequency (rad/s).
    pub omega: [T; 3],
    /// Phase (rad).
    pub phase: [T; 3],
}

/// q_d, q̇_d, q̈_d at one time.
#[derive(Clone, Copy, Debug)]
pub struct RefSample<T> {
    /// q_d (rad).
    pub q: [T; 3],
    /// q̇_d (rad/s).
    pub qd: [T; 3],
    /// q̈_d (rad/s²).
    pub qdd: [T; 3],
}

impl<T: Real> Reference<T> {
    /// Converts the `f64` parameters.
    pub fn new(p: &ReferenceParams) -> Self {
        Self {
            amplitude: p.amplitude.map(T::c),
            omega: p.omega.map(T::c),
            phase: p.phase.map(T::c),
        }
    }

    /// Visits every coefficient, field by field in declaration order.
    pub fn visit(&mut self, f: &mut dyn FnMut(&'static str, &mut [T])) {
        f("amplitude", &mut self.amplitude);
        f("omega", &mut self.omega);
        f("phase", &mut self.phase);
    }

    /// A reference whose coefficients are all zero.
    pub fn zeroed() -> Self {
        let z = [T::zero(); 3];
        Self {
            amplitude: z,
            omega: z,
            phase: z,
        }
    }

    /// Evaluates the reference and its analytic derivatives.
    #[inline(always)]
    pub fn at(&self, t: T) -> RefSample<T> {
        T::scope(
            "reference_at",
            0,
            #[inline(always)]
            || {
                let mut s = RefSample {
                    q: [T::zero(); 3],
                    qd: [T::zero(); 3],
                    qdd: [T::zero(); 3],
                };
                let trig = T::sin_cos3(crate::real::array(|i| self.omega[i] * t + self.phase[i]));
                for i in 0..3 {
                    let (sn, cs) = trig[i];
                    let a = self.amplitude[i];
                    let w = self.omega[i];
                    s.q[i] = a * cs;
                    s.qd[i] = -a * w * sn;
                    s.qdd[i] = -a * w * w * cs;
                }
                s
            },
        )
    }
}

/// One disturbance window in precision `T`, with the scenario's scale folded in.
#[derive(Clone, Copy, Debug)]
pub struct DisturbanceWindow<T> {
    t_on: T,
    t_off: T,
    bias: [T; 3],
    amplitude: [T; 3],
    omega: [T; 3],
    phase: [T; 3],
    /// Multipliers (0 or 1) for T_r, T_a, T_e.
    target: [T; 3],
}

/// T_r (N m), T_a (N m) and T_e (V) at one time.
#[derive(Clone, Copy, Debug)]
pub struct DistSample<T> {
    /// Link-side torque T_r.
    pub r: [T; 3],
    /// Motor-side torque T_a.
    pub a: [T; 3],
    /// Electrical disturbance T_e.
    pub e: [T; 3],
}

impl<T: Real> DisturbanceWindow<T> {
    /// Converts one window, multiplying its bias and amplitude by `scale`.
    pub fn new(d: &Disturbance, scale: f64) -> Self {
        let on = |b: bool| if b { T::one() } else { T::zero() };
        Self {
            t_on: T::c(d.t_on),
            t_off: T::c(d.t_off),
            bias: d.bias.map(|b| T::c(b * scale)),
            amplitude: d.amplitude.map(|a| T::c(a * scale)),
            omega: d.omega.map(T::c),
            phase: d.phase.map(T::c),
            target: [on(d.target.r), on(d.target.a), on(d.target.e)],
        }
    }

    /// Visits every coefficient, field by field in declaration order.
    pub fn visit(&mut self, f: &mut dyn FnMut(&'static str, &mut [T])) {
        f("t_on", std::slice::from_mut(&mut self.t_on));
        f("t_off", std::slice::from_mut(&mut self.t_off));
        f("bias", &mut self.bias);
        f("amplitude", &mut self.amplitude);
        f("omega", &mut self.omega);
        f("phase", &mut self.phase);
        f("target", &mut self.target);
    }

    /// A window that is never open (t_on = t_off = 0) and contributes nothing: the
    /// padding of a plant with fewer windows than others evaluated with it.
    pub fn closed() -> Self {
        let z = [T::zero(); 3];
        Self {
            t_on: T::zero(),
            t_off: T::zero(),
            bias: z,
            amplitude: z,
            omega: z,
            phase: z,
            target: z,
        }
    }
}

/// Sum of all windows at time `t` (open windows: t_on < t < t_off).
#[inline(always)]
pub fn disturbance_at<T: Real>(windows: &[DisturbanceWindow<T>], t: T) -> DistSample<T> {
    T::scope(
        "disturbance_at",
        0,
        #[inline(always)]
        || {
            let mut s = DistSample {
                r: [T::zero(); 3],
                a: [T::zero(); 3],
                e: [T::zero(); 3],
            };
            for w in windows {
                let on = t.gt(w.t_on) & t.lt(w.t_off);
                if T::any(on) {
                    for i in 0..3 {
                        let v = w.bias[i] + w.amplitude[i] * (w.omega[i] * t + w.phase[i]).sin();
                        s.r[i] = T::select(on, s.r[i] + w.target[0] * v, s.r[i]);
                        s.a[i] = T::select(on, s.a[i] + w.target[1] * v, s.a[i]);
                        s.e[i] = T::select(on, s.e[i] + w.target[2] * v, s.e[i]);
                    }
                }
            }
            s
        },
    )
}
