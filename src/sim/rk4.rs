//! Classical fixed-step RK4 over the closed-loop state.
//!
//! The first stage's derivative is passed in, because the integrator evaluates it at the
//! sample of the step's start anyway (that evaluation gives u for the metrics).
//!
//! The per-component combinations ([`stage_input`], [`accumulate`], [`combine`]) are
//! functions of their own, so that the GPU kernels, which run the stages in a loop, are
//! generated from the same arithmetic.

use crate::real::Real;

/// A stage's input x + c·k (c = h/2 or h).
#[inline(always)]
pub fn stage_input<T: Real>(x: T, c: T, k: T) -> T {
    x + c * k
}

/// The weighted sum of the stages: acc + 2k (stages 2 and 3).
#[inline(always)]
pub fn accumulate<T: Real>(acc: T, k: T) -> T {
    acc + T::c(2.0) * k
}

/// The step's result x + h/6 (acc + k4), with `acc` = k1 + 2k2 + 2k3.
#[inline(always)]
pub fn combine<T: Real>(x: T, sixth: T, acc: T, k4: T) -> T {
    x + sixth * (acc + k4)
}

/// Work arrays of one RK4 step over `N` states.
pub struct Rk4Scratch<T, const N: usize> {
    k: [T; N],
    acc: [T; N],
    xs: [T; N],
}

impl<T: Real, const N: usize> Default for Rk4Scratch<T, N> {
    fn default() -> Self {
        Self {
            k: [T::zero(); N],
            acc: [T::zero(); N],
            xs: [T::zero(); N],
        }
    }
}

impl<T: Real, const N: usize> Rk4Scratch<T, N> {
    /// Advances `x` from `t` to `t + h`. `k1` is f(t, x); `f(t, x, dx)` writes a derivative.
    #[inline(always)]
    pub fn step<F: FnMut(T, &[T; N], &mut [T; N])>(
        &mut self,
        f: &mut F,
        t: T,
        h: T,
        x: &mut [T; N],
        k1: &[T; N],
    ) {
        let half = T::c(0.5) * h;
        let sixth = h / T::c(6.0);
        for j in 0..N {
            self.acc[j] = k1[j];
            self.xs[j] = stage_input(x[j], half, k1[j]);
        }
        f(t + half, &self.xs, &mut self.k);
        for j in 0..N {
            self.acc[j] = accumulate(self.acc[j], self.k[j]);
            self.xs[j] = stage_input(x[j], half, self.k[j]);
        }
        f(t + half, &self.xs, &mut self.k);
        for j in 0..N {
            self.acc[j] = accumulate(self.acc[j], self.k[j]);
            self.xs[j] = stage_input(x[j], h, self.k[j]);
        }
        f(t + h, &self.xs, &mut self.k);
        for j in 0..N {
            x[j] = combine(x[j], sixth, self.acc[j], self.k[j]);
        }
    }
}

/// The work arrays of [`Rk4Scratch::step`] without `acc`: [`Rk4InPlace::step`] accumulates in
/// the caller's `k1`, which it consumes. The arithmetic is that of [`Rk4Scratch::step`],
/// operation for operation (acc = k1 is a copy there), so both give bit-identical states;
/// one array less to stream through the cache matters when each state entry is a vector of
/// plants (`crate::sim::lanes`).
pub struct Rk4InPlace<T, const N: usize> {
    k: [T; N],
    xs: [T; N],
}

impl<T: Real, const N: usize> Default for Rk4InPlace<T, N> {
    fn default() -> Self {
        Self {
            k: [T::zero(); N],
            xs: [T::zero(); N],
        }
    }
}

impl<T: Real, const N: usize> Rk4InPlace<T, N> {
    /// Advances `x` from `t` to `t + h`. `k1` is f(t, x) on entry and garbage on return.
    #[inline(always)]
    pub fn step<F: FnMut(T, &[T; N], &mut [T; N])>(
        &mut self,
        f: &mut F,
        t: T,
        h: T,
        x: &mut [T; N],
        k1: &mut [T; N],
    ) {
        let half = T::c(0.5) * h;
        let sixth = h / T::c(6.0);
        let acc = k1;
        for j in 0..N {
            self.xs[j] = x[j] + half * acc[j];
        }
        f(t + half, &self.xs, &mut self.k);
        for j in 0..N {
            acc[j] += T::c(2.0) * self.k[j];
            self.xs[j] = x[j] + half * self.k[j];
        }
        f(t + half, &self.xs, &mut self.k);
        for j in 0..N {
            acc[j] += T::c(2.0) * self.k[j];
            self.xs[j] = x[j] + h * self.k[j];
        }
        f(t + h, &self.xs, &mut self.k);
        for j in 0..N {
            x[j] += sixth * (acc[j] + self.k[j]);
        }
    }
}
