//! The number types the closed loop is generic over.
//!
//! The equations of [`crate::model`], [`crate::control`] and [`crate::sim::closed_loop`] are
//! written once, against [`Real`], and instantiated for
//! - `f64`, the reference, and `f32`, the precision the GPU uses ([`Scalar`]: one plant);
//! - a vector of plants in SIMD lanes (the CPU lane backend);
//! - a symbolic scalar that records the operations, from which the WGSL step code is
//!   generated (the GPU backend).
//!
//! For `f64`, exp, sin and cos are the project's own [`kernels`] (within 1 ulp), written once
//! for one plant and for vectors of plants. The lane arithmetic fuses multiply-adds: in its
//! exp ([`kernels::exp_fma`]), wherever the equations write [`Real::madd`], and in the
//! adaptation laws it regroups ([`Real::CONTRACTS`]); the scalar `f64` does none of this, so
//! the two agree within 1 ulp per exp and within 1e-9 relative on a run's metrics (3.9·10⁻¹⁴
//! on the default campaign); [`scalar::LaneF64`] is one plant computed with the lanes'
//! arithmetic, bit for bit.
//!
//! Everything the equations need is here: arithmetic, `exp`, `sin`, `cos`, `sqrt`, `abs`,
//! comparisons that yield a [`Real::Mask`], and [`Real::select`] in place of branches on
//! values (a branch cannot differ between the lanes of one vector). `Real` deliberately
//! has no ordering and no conversion back to `f64`: those exist only for one plant
//! ([`Scalar`]).

pub mod kernels;
pub mod lanes;
pub mod scalar;

use std::fmt::Debug;
use std::ops::{
    Add, AddAssign, BitAnd, BitOr, Div, DivAssign, Mul, MulAssign, Neg, Not, Sub, SubAssign,
};

/// Numeric precision of an integration (a backend's, the CPU lanes'): re-exported as
/// `crate::backend::Precision`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// IEEE single precision.
    F32,
    /// IEEE double precision.
    F64,
}

impl Precision {
    /// `"f32"` or `"f64"`.
    pub fn name(self) -> &'static str {
        match self {
            Precision::F32 => "f32",
            Precision::F64 => "f64",
        }
    }
}

impl std::str::FromStr for Precision {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "f32" => Ok(Precision::F32),
            "f64" => Ok(Precision::F64),
            _ => Err(format!("unknown precision `{s}` (expected f32 or f64)")),
        }
    }
}

/// A number type the closed loop can be evaluated in.
pub trait Real:
    Copy
    + Send
    + Sync
    + Debug
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
{
    /// The result of a comparison: `bool` for one plant, one flag per lane for a vector.
    type Mask: Copy
        + Debug
        + BitAnd<Output = Self::Mask>
        + BitOr<Output = Self::Mask>
        + Not<Output = Self::Mask>;

    /// Converts an `f64` constant (rounding to nearest for `f32`; the same value in every
    /// lane of a vector).
    fn c(x: f64) -> Self;
    /// 0.
    #[inline(always)]
    fn zero() -> Self {
        Self::c(0.0)
    }
    /// 1.
    #[inline(always)]
    fn one() -> Self {
        Self::c(1.0)
    }
    /// A value that the divergence test always rejects, for results that do not exist
    /// (a mass matrix that is not positive definite): NaN where NaN is reliable (the CPU),
    /// a huge finite value in WGSL, which lets implementations assume that no NaN occurs.
    fn invalid() -> Self;
    /// e^x.
    fn exp(self) -> Self;
    /// e^x where the caller knows that x ≤ 0 (or NaN), as in the networks' Gaussians
    /// e^(−z²/2): the value of [`Real::exp`], bit for bit, for such arguments (unspecified
    /// for x > 0). A type may skip work that only positive arguments need (the lane types
    /// leave out their overflow handling); by default it is `exp`.
    #[inline(always)]
    fn exp_nonpositive(self) -> Self {
        self.exp()
    }
    /// x, or 0 where |x| < [`kernels::FLUSH_TINY_F32`] (2⁻⁴⁰) in the f32 lane arithmetic
    /// (the f32 lane types and `LaneF32`), which would otherwise meet subnormal numbers in
    /// products of such values; x itself for every other type.
    #[inline(always)]
    fn flush_tiny(self) -> Self {
        self
    }
    /// [`Real::exp_nonpositive`] with results below the bound of [`Real::flush_tiny`] taken
    /// as 0, for the networks' Gaussians: in the f32 lane arithmetic 0 for
    /// x < [`kernels::EXP_F32_CUT`] (−40 ln 2, where e^x < 2⁻⁴⁰, [`kernels::exp_f32_cut`]);
    /// `exp_nonpositive` itself for every other type.
    #[inline(always)]
    fn exp_nonpositive_flushed(self) -> Self {
        self.exp_nonpositive()
    }
    /// self·a + b, as the type's arithmetic contracts it: as written, a rounded product and
    /// then a rounded sum, in the reference types (`f64`, `f32`) and the GPU code generator
    /// (so that their results do not depend on where the equations use it); with one
    /// rounding (a fused multiply-add) in the lane arithmetic (the SIMD lane types and
    /// [`scalar::LaneF64`], [`scalar::LaneF32`]), where it saves an instruction and a
    /// rounding. The equations use it at their densest sites (the RK4 sums, the networks'
    /// slots and adaptation laws), so the lane path differs from the reference by
    /// roundings, not by its model (`tests/lanes.rs`: within 1e-9 relative).
    #[inline(always)]
    fn madd(self, a: Self, b: Self) -> Self {
        self * a + b
    }
    /// True for the lane arithmetic, where [`Real::madd`] is fused: there the equations
    /// may also regroup a computation into fewer operations with the same value in exact
    /// arithmetic (the networks' adaptation laws, [`crate::control::srwnn`]). False for the
    /// reference types and the GPU code generator, which compute every equation as
    /// closed-loop.md writes it.
    const CONTRACTS: bool = false;
    /// Where [`Real::CONTRACTS`] holds, the largest s = Σ_k z_k²/2 for which the networks
    /// take the product of their Gaussians, Π_k e^(−z_k²/2), as one exponential e^(−s)
    /// ([`crate::control::srwnn`]): a bound below which e^(−s) and the products of the z_k
    /// stay normal numbers. 600 in f64 (e^(−600) ≈ 2.7e−261, every |z_k| ≤ 34.7); a plant
    /// with a larger finite s takes Φ and the P_k φ'(z_k) as 0 (they are below 1e−245
    /// there: `srwnn::NEGLIGIBLE_PRODUCT`), one with an infinite or NaN s the Gaussians one
    /// by one. 0 takes them one by one always: the f32 lanes (whose exponential is cheaper,
    /// and which measured 10 % slower with one exponential) and the reference types.
    const GAUSSIAN_SUM_CUT: f64 = 0.0;
    /// sin x.
    fn sin(self) -> Self;
    /// cos x.
    fn cos(self) -> Self;
    /// (sin x, cos x): the values of [`Real::sin`] and [`Real::cos`], bit for bit. Types
    /// whose sin and cos share their argument reduction and polynomials (the project's
    /// [`kernels`]) compute them once for both.
    #[inline(always)]
    fn sin_cos(self) -> (Self, Self) {
        (self.sin(), self.cos())
    }
    /// [`Real::sin_cos`] of three arguments. The lane types compute the three in one vector
    /// where each argument has the same bits in every lane (the reference of a pack of
    /// plants in lock step): the same bits as three [`Real::sin_cos`], since a lane's result
    /// depends on its own argument only, for a third of the work.
    #[inline(always)]
    fn sin_cos3(x: [Self; 3]) -> [(Self, Self); 3] {
        // Written out rather than `x.map(..)`, which may stay an outlined call (see [`array`]).
        [x[0].sin_cos(), x[1].sin_cos(), x[2].sin_cos()]
    }
    /// √x.
    fn sqrt(self) -> Self;
    /// |x|.
    fn abs(self) -> Self;
    /// `self > other`.
    fn gt(self, other: Self) -> Self::Mask;
    /// `self < other`.
    fn lt(self, other: Self) -> Self::Mask;
    /// `a` where `m` holds, else `b`.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    /// True if `m` may hold anywhere (in some lane). Code may skip work guarded by `m`
    /// when this is false; a symbolic type answers true (it emits the guarded work with
    /// [`Real::select`]).
    fn any(m: Self::Mask) -> bool;
    /// Evaluates `f`, one named piece of the equations (`variant` tells apart instances of
    /// different shape, such as the input count of a network; 0 for none). Numbers just
    /// call `f`; the symbolic type of the GPU code generator records the piece so that it
    /// becomes one named WGSL function.
    #[inline(always)]
    fn scope<R>(name: &'static str, variant: usize, f: impl FnOnce() -> R) -> R {
        let _ = (name, variant);
        f()
    }
}

/// `[f(0), f(1), …, f(N − 1)]`: `std::array::from_fn` for numbers, as a plain loop that is
/// always inlined. (The standard one may stay an outlined call inside a
/// `#[target_feature]` function, and then runs without that function's instruction set.)
#[inline(always)]
pub fn array<T: Real, const N: usize>(f: impl FnMut(usize) -> T) -> [T; N] {
    array_of(f)
}

/// [`array`] for any `Copy` element (a struct of numbers, say). The array is not set to
/// zero first: for a vector of plants an array of `N` structs is kilobytes, and the
/// compiler does not remove the dead `memset` (it was ≈ 7 % of the lane loop).
#[inline(always)]
pub fn array_of<U: Copy, const N: usize>(f: impl FnMut(usize) -> U) -> [U; N] {
    let mut a = std::mem::MaybeUninit::<[U; N]>::uninit();
    array_in(&mut a, f);
    // SAFETY: `array_in` wrote all N elements.
    unsafe { a.assume_init() }
}

/// [`array_of`] written in place into `slot` and returned by reference: returning an array
/// of `N` structs of vectors by value copies its kilobytes (a `memcpy` in the lane loop's
/// networks, a few percent of it).
#[inline(always)]
pub fn array_in<U: Copy, const N: usize>(
    slot: &mut std::mem::MaybeUninit<[U; N]>,
    mut f: impl FnMut(usize) -> U,
) -> &[U; N] {
    let p = slot.as_mut_ptr().cast::<U>();
    for i in 0..N {
        // SAFETY: i < N, so the write stays inside the array. `U: Copy` has no drop, so a
        // panic in `f` leaves nothing to drop in the partly written array.
        unsafe { p.add(i).write(f(i)) };
    }
    // SAFETY: the loop wrote all N elements.
    unsafe { slot.assume_init_ref() }
}

/// One plant's floating-point scalar: `f32` or `f64`, with what the run loop needs
/// beyond [`Real`] (widening, finiteness, step times).
pub trait Scalar: Real<Mask = bool> + PartialOrd {
    /// Name used in outputs (`"f32"` or `"f64"`).
    const NAME: &'static str;
    /// Widens to `f64`.
    fn f64(self) -> f64;
    /// Converts a step index exactly (indices stay below 2^24 for `f32` runs).
    fn from_index(n: usize) -> Self;
    /// Neither infinite nor NaN.
    fn is_finite(self) -> bool;
}
