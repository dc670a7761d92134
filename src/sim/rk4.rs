//! Classical fixed-step RK4 over the closed-loop state.
//!
//! The first stage's derivative is passed in, because the integrator evaluates it at the
//! sample of the step's start anyway (that evaluation gives u for the metrics).
//!
//! The per-component combinations ([`stage_input`], [`accumulate`], [`combine`]) are
//! functions of their own, so that the GPU kernels, which run the stages in a loop, are
//! generated from the same arithmetic. Each product-and-sum in them is [`Real::madd`]: as
//! written in the reference types (`x + c·k` and `c·k + x` are the same IEEE value), one
//! fused multiply-add in the lane arithmetic.

use crate::real::Real;

/// A stage's input x + c·k (c = h/2 or h).
#[inline(always)]
pub fn stage_input<T: Real>(x: T, c: T, k: T) -> T {
    c.madd(k, x)
}

/// The weighted sum of the stages: acc + 2k (stages 2 and 3).
#[inline(always)]
pub fn accumulate<T: Real>(acc: T, k: T) -> T {
    T::c(2.0).madd(k, acc)
}

/// [`accumulate`]'s acc + 2k as acc + (k + k), for the lane path's folds ([`Rk4Folded`]):
/// k + k is 2k exactly (for |k| below half the largest finite number), so the sum rounds
/// once either way, to the same bits as the fused 2·k + acc of the lane arithmetic and the
/// two roundings of the reference types (`tests` compare [`Rk4Folded`] with [`Rk4InPlace`]
/// bit for bit). Two additions instead of a fused multiply-add: the lane loop's multiply
/// pipes are its busiest, and no register holds the constant 2. ([`accumulate`] stays as
/// it is for the GPU kernels generated from it.)
#[inline(always)]
pub fn accumulate_by_additions<T: Real>(acc: T, k: T) -> T {
    acc + (k + k)
}

/// The step's result x + h/6 (acc + k4), with `acc` = k1 + 2k2 + 2k3.
#[inline(always)]
pub fn combine<T: Real>(x: T, sixth: T, acc: T, k4: T) -> T {
    finish(x, sixth, acc + k4)
}

/// x + h/6 · sum, with `sum` = k1 + 2k2 + 2k3 + k4 ([`combine`] with the sum formed).
#[inline(always)]
pub fn finish<T: Real>(x: T, sixth: T, sum: T) -> T {
    sixth.madd(sum, x)
}

/// The sum's update at one stage, with the stage's weights: a·acc + b·k, where
/// (a, b) = [`STAGE_SUM_WEIGHTS`]`[stage]`. Multiplying by 0, 1 or 2 is exact, so (for a
/// finite `acc`, up to the sign of a zero) this is exactly `k1` at the first stage,
/// [`accumulate`] at the second and third and `acc + k4` at the last: after four stages
/// [`finish`] gives [`combine`]'s result bit for bit. It lets a kernel that runs the
/// stages in a loop update every stage with the same arithmetic rather than branch on
/// the stage (a CPU Vulkan driver executes every branch of such a loop under a mask).
#[inline(always)]
pub fn stage_sum<T: Real>(acc: T, a: T, b: T, k: T) -> T {
    b.madd(k, a * acc)
}

/// The weights (a, b) of [`stage_sum`] at stages 1..4.
pub const STAGE_SUM_WEIGHTS: [(f64, f64); 4] = [(0.0, 1.0), (1.0, 2.0), (1.0, 2.0), (1.0, 1.0)];

/// Work arrays of one RK4 step over `N` states: [`Rk4InPlace`]'s and the stage sum `acc`,
/// so that the caller's `k1` is left intact.
pub struct Rk4Scratch<T, const N: usize> {
    acc: [T; N],
    stages: Rk4InPlace<T, N>,
}

impl<T: Real, const N: usize> Default for Rk4Scratch<T, N> {
    fn default() -> Self {
        Self {
            acc: [T::zero(); N],
            stages: Rk4InPlace::default(),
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
        self.acc = *k1;
        self.stages.step(f, t, h, x, &mut self.acc);
    }
}

/// The work arrays of one RK4 step that accumulates the stages in the caller's `k1`, which it
/// consumes ([`Rk4Scratch`] is this with a copy of `k1`). The lane path uses [`Rk4Folded`],
/// the same arithmetic without a derivative array for the folded entries; the tests compare
/// the two bit for bit.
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
            self.xs[j] = stage_input(x[j], half, acc[j]);
        }
        f(t + half, &self.xs, &mut self.k);
        for j in 0..N {
            acc[j] = accumulate(acc[j], self.k[j]);
            self.xs[j] = stage_input(x[j], half, self.k[j]);
        }
        f(t + half, &self.xs, &mut self.k);
        for j in 0..N {
            acc[j] = accumulate(acc[j], self.k[j]);
            self.xs[j] = stage_input(x[j], h, self.k[j]);
        }
        f(t + h, &self.xs, &mut self.k);
        for j in 0..N {
            x[j] = combine(x[j], sixth, acc[j], self.k[j]);
        }
    }
}

/// A right-hand side that hands the derivatives of some indices ([`FoldedRhs::folded`]) to a
/// callback as soon as it computes each, and writes the others into `dx`, for
/// [`Rk4Folded`].
pub trait FoldedRhs<T, const N: usize> {
    /// What an evaluation returns besides the derivative.
    type Out;
    /// What f computes of t alone ([`FoldedRhs::at`]).
    type At;
    /// The indices handed to `put` (each once per evaluation); `dx` holds the others.
    fn folded(&self) -> std::ops::Range<usize>;
    /// The part of f(t, x) that depends on t alone: computed once for the two stages at
    /// t + h/2 ([`Rk4Folded::rest`]).
    fn at(&self, t: T) -> Self::At;
    /// Evaluates f(t, x) given `at` = [`FoldedRhs::at`]`(t)`: `put(j, ẋ_j)` for j in
    /// [`FoldedRhs::folded`], `dx[j] = ẋ_j` for the rest.
    fn eval(
        &self,
        at: &Self::At,
        x: &[T; N],
        dx: &mut [T; N],
        put: impl FnMut(usize, T),
    ) -> Self::Out;
}

/// RK4 over a right-hand side that folds most of its derivative into the stage arithmetic
/// as it computes it ([`FoldedRhs`]): each derivative value becomes the stage sum's and the
/// next stage input's entry at once, instead of being stored in a derivative array and
/// read back by a separate pass. With a vector of plants in each entry the state is
/// several times the L1 cache, and those passes were a third of the lane path's time; here
/// their loads and stores interleave with the right-hand side's arithmetic.
///
/// The arithmetic is [`Rk4InPlace`]'s, operation for operation: the same results bit for
/// bit (`tests`).
///
/// The integrator holds the state itself ([`Rk4Folded::x`]), in one of three buffers that
/// take turns as the state and the two stage inputs: the last stage writes x(t + h) into
/// the buffer it would have written the next stage input to, so that no separate pass over
/// the state forms x + h/6 · (k1 + 2k2 + 2k3 + k4) after it.
pub struct Rk4Folded<T, const N: usize> {
    /// The stage sum k1 + 2k2 + 2k3 so far.
    acc: [T; N],
    /// `bufs[cur]` is the state; the other two the stage inputs, alternately written and
    /// read.
    bufs: [[T; N]; 3],
    /// Which of `bufs` is the state.
    cur: usize,
    /// The derivative's entries outside [`FoldedRhs::folded`].
    k: [T; N],
}

impl<T: Real, const N: usize> Default for Rk4Folded<T, N> {
    fn default() -> Self {
        Self {
            acc: [T::zero(); N],
            bufs: [[T::zero(); N]; 3],
            cur: 0,
            k: [T::zero(); N],
        }
    }
}

/// The indices of 0..N outside `r`.
#[inline(always)]
fn outside<const N: usize>(r: &std::ops::Range<usize>) -> impl Iterator<Item = usize> {
    (0..r.start).chain(r.end..N)
}

/// Buffer `w` of `b` to write, and the two others in index order to read.
#[inline(always)]
fn write_and_read<A>(b: &mut [A; 3], w: usize) -> (&mut A, [&A; 2]) {
    let [p, q, r] = b;
    match w {
        0 => (p, [q, r]),
        1 => (q, [p, r]),
        _ => (r, [p, q]),
    }
}

impl<T: Real, const N: usize> Rk4Folded<T, N> {
    /// The state.
    #[inline(always)]
    pub fn x(&self) -> &[T; N] {
        &self.bufs[self.cur]
    }

    /// The state, to set.
    #[inline(always)]
    pub fn x_mut(&mut self) -> &mut [T; N] {
        &mut self.bufs[self.cur]
    }

    /// The first stage of a step of `h` from (t, x): k1 = f(t, x), folded into the stage sum
    /// and the second stage's input. Returns the evaluation's by-product (the sample at t).
    /// [`Rk4Folded::rest`] completes the step; calling this again before it starts over.
    #[inline(always)]
    pub fn first<F: FoldedRhs<T, N>>(&mut self, f: &F, t: T, h: T) -> F::Out {
        let half = T::c(0.5) * h;
        let cur = self.cur;
        let (xa, [r0, r1]) = write_and_read(&mut self.bufs, (cur + 1) % 3);
        let x = if cur < (cur + 2) % 3 { r0 } else { r1 };
        let acc = &mut self.acc;
        let out = f.eval(
            &f.at(t),
            x,
            &mut self.k,
            #[inline(always)]
            |j, v| {
                acc[j] = v;
                xa[j] = stage_input(x[j], half, v);
            },
        );
        for j in outside::<N>(&f.folded()) {
            self.acc[j] = self.k[j];
            xa[j] = stage_input(x[j], half, self.k[j]);
        }
        out
    }

    /// Stages 2 to 4 of the step [`Rk4Folded::first`] began: the state becomes x(t + h).
    /// Stages 2 and 3 are one loop around one evaluation of `f`, and stage 4 a second
    /// evaluation: the right-hand side is compiled twice here (three inlined copies made the
    /// lane loop's code, and its compile time, three times larger). The stage sum is
    /// [`accumulate_by_additions`] at stages 2 and 3 ([`accumulate`]'s value) and
    /// [`stage_sum`] with weights (1, 1), `acc + k4` exactly, at stage 4; stages 2 and 3
    /// write the next stage input x + c·k (c = h/2, h), stage 4 writes [`finish`] of the
    /// sum, [`combine`]'s result, and leaves `acc` as it is ([`Rk4Folded::first`] sets it
    /// again). Stage 4 has a loop of its own because one loop of three stages chose between
    /// the two writes per value, a branch and two register moves per vector in the lane
    /// loop, and stored the sum nobody reads
    /// (docs/performance.md, "Thirteenth pass"); a `Real::select` with a uniform mask there
    /// was slower still ("Eighth pass").
    #[inline(always)]
    pub fn rest<F: FoldedRhs<T, N>>(&mut self, f: &F, t: T, h: T) {
        let half = T::c(0.5) * h;
        let sixth = h / T::c(6.0);
        let folded = f.folded();
        let one = T::one();
        let cur = self.cur;
        let (ia, ib) = ((cur + 1) % 3, (cur + 2) % 3);
        // Stages 2 and 3 share their time, and so what f computes of it alone.
        let (mid, end) = (f.at(t + half), f.at(t + h));
        for s in 0..2 {
            let c = [half, h][s];
            let (read, write) = if s == 0 { (ia, ib) } else { (ib, ia) };
            let (next, [r0, r1]) = write_and_read(&mut self.bufs, write);
            let (input, xr) = if read < cur { (r0, r1) } else { (r1, r0) };
            let acc = &mut self.acc;
            f.eval(
                &mid,
                input,
                &mut self.k,
                #[inline(always)]
                |j, v| {
                    acc[j] = accumulate_by_additions(acc[j], v);
                    next[j] = stage_input(xr[j], c, v);
                },
            );
            for j in outside::<N>(&folded) {
                acc[j] = accumulate_by_additions(acc[j], self.k[j]);
                next[j] = stage_input(xr[j], c, self.k[j]);
            }
        }
        // Stage 4 reads the input stage 3 wrote (`ia`) and writes x(t + h) into `ib`, which
        // becomes the state.
        let (next, [r0, r1]) = write_and_read(&mut self.bufs, ib);
        let (input, xr) = if ia < cur { (r0, r1) } else { (r1, r0) };
        let acc = &self.acc;
        f.eval(
            &end,
            input,
            &mut self.k,
            #[inline(always)]
            |j, v| next[j] = stage_input(xr[j], sixth, stage_sum(acc[j], one, one, v)),
        );
        for j in outside::<N>(&folded) {
            next[j] = stage_input(xr[j], sixth, stage_sum(acc[j], one, one, self.k[j]));
        }
        self.cur = ib;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small nonlinear system, for comparing two ways of running the stages.
    fn f<T: Real>(t: T, x: &[T; 3], dx: &mut [T; 3]) {
        dx[0] = x[1] * t.cos() - T::c(0.3) * x[0];
        dx[1] = -(x[0] * x[2]).sin() + T::c(1e-30) * x[1];
        dx[2] = (x[0] - x[1]).exp() * T::c(0.01) - x[2];
    }

    /// The stages in a loop with [`stage_sum`], as the GPU kernel runs them.
    fn step_with_stage_sum<T: Real>(t: T, h: T, x: &mut [T; 3]) {
        let half = T::c(0.5) * h;
        let sixth = h / T::c(6.0);
        let (mut acc, mut xs, mut k) = ([T::zero(); 3], *x, [T::zero(); 3]);
        for (s, &(a, b)) in STAGE_SUM_WEIGHTS.iter().enumerate() {
            let ts = t + [T::zero(), half, half, h][s];
            f(ts, &xs, &mut k);
            let cs = [half, half, h, h][s];
            for j in 0..3 {
                acc[j] = stage_sum(acc[j], T::c(a), T::c(b), k[j]);
                xs[j] = stage_input(x[j], cs, k[j]);
            }
        }
        for j in 0..3 {
            x[j] = finish(x[j], sixth, acc[j]);
        }
    }

    fn compare<T: Real + PartialEq + std::fmt::Debug>() {
        let mut a = [T::c(0.7), T::c(-1.3), T::c(2.1)];
        let mut b = a;
        let mut scratch = Rk4Scratch::<T, 3>::default();
        let h = T::c(1e-2);
        for n in 0..200 {
            let t = T::c(n as f64) * h;
            let mut k1 = [T::zero(); 3];
            f(t, &a, &mut k1);
            scratch.step(&mut |t, x, dx| f(t, x, dx), t, h, &mut a, &k1);
            step_with_stage_sum(t, h, &mut b);
            assert_eq!(a, b, "step {n}");
        }
    }

    /// [`f`] with its middle component handed to `put`.
    struct Folded;
    impl<T: Real> FoldedRhs<T, 3> for Folded {
        type Out = T;
        type At = T;
        fn folded(&self) -> std::ops::Range<usize> {
            1..2
        }
        fn at(&self, t: T) -> T {
            t
        }
        fn eval(&self, t: &T, x: &[T; 3], dx: &mut [T; 3], mut put: impl FnMut(usize, T)) -> T {
            let mut full = [T::zero(); 3];
            f(*t, x, &mut full);
            dx[0] = full[0];
            dx[2] = full[2];
            put(1, full[1]);
            full[0]
        }
    }

    fn compare_folded<T: Real + PartialEq + std::fmt::Debug>() {
        let mut a = [T::c(0.7), T::c(-1.3), T::c(2.1)];
        let mut b = a;
        let mut plain = Rk4InPlace::<T, 3>::default();
        let mut folded = Rk4Folded::<T, 3>::default();
        *folded.x_mut() = b;
        let h = T::c(1e-2);
        for n in 0..200 {
            let t = T::c(n as f64) * h;
            let mut k1 = [T::zero(); 3];
            f(t, &a, &mut k1);
            plain.step(&mut |t, x, dx| f(t, x, dx), t, h, &mut a, &mut k1);
            let out = folded.first(&Folded, t, h);
            assert_eq!(out, {
                let mut d = [T::zero(); 3];
                f(t, &b, &mut d);
                d[0]
            });
            folded.rest(&Folded, t, h);
            b = *folded.x();
            assert_eq!(a, b, "step {n}: Rk4InPlace {a:?}, Rk4Folded {b:?}");
        }
    }

    #[test]
    fn folded_stages_are_bit_identical_to_the_step() {
        compare_folded::<f32>();
        compare_folded::<f64>();
    }

    #[test]
    fn stage_sum_in_a_loop_is_bit_identical_to_the_step() {
        compare::<f32>();
        compare::<f64>();
    }
}
