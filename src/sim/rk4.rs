//! Classical fixed-step RK4 over the closed-loop state.
//!
//! The first stage's derivative is passed in, because the integrator evaluates it at the
//! sample of the step's start anyway (that evaluation gives u for the metrics).

use crate::real::Real;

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
            self.xs[j] = x[j] + half * k1[j];
        }
        f(t + half, &self.xs, &mut self.k);
        for j in 0..N {
            self.acc[j] += T::c(2.0) * self.k[j];
            self.xs[j] = x[j] + half * self.k[j];
        }
        f(t + half, &self.xs, &mut self.k);
        for j in 0..N {
            self.acc[j] += T::c(2.0) * self.k[j];
            self.xs[j] = x[j] + h * self.k[j];
        }
        f(t + h, &self.xs, &mut self.k);
        for j in 0..N {
            x[j] += sixth * (self.acc[j] + self.k[j]);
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
