//! The floating-point type the closed loop is generic over.
//!
//! The CPU reference path is one implementation instantiated for `f64` (the reference)
//! and `f32` (the precision the GPU uses), so the two can be compared plant by plant.

use nalgebra::RealField;

/// A floating-point scalar usable by the closed loop: `f32` or `f64`.
pub trait Real: RealField + Copy + Send + Sync + std::fmt::Debug + 'static {
    /// Name used in outputs (`"f32"` or `"f64"`).
    const NAME: &'static str;
    /// Converts an `f64` constant (rounding to nearest for `f32`).
    fn c(x: f64) -> Self;
    /// Widens to `f64`.
    fn f64(self) -> f64;
    /// Converts a step index exactly (indices stay below 2^24 for `f32` runs).
    fn from_index(n: usize) -> Self;
}

impl Real for f64 {
    const NAME: &'static str = "f64";
    #[inline(always)]
    fn c(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn f64(self) -> f64 {
        self
    }
    #[inline(always)]
    fn from_index(n: usize) -> Self {
        n as f64
    }
}

impl Real for f32 {
    const NAME: &'static str = "f32";
    #[inline(always)]
    fn c(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn f64(self) -> f64 {
        self as f64
    }
    #[inline(always)]
    fn from_index(n: usize) -> Self {
        n as f32
    }
}
