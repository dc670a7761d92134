//! [`Real`] and [`Scalar`] for `f32` and `f64`: IEEE arithmetic, with exp, sin and cos from
//! the project's own [`kernels`] in f64 and from the standard library in f32; and for
//! [`LaneF64`], one plant in the arithmetic of the SIMD lane types (their exp with fused
//! multiply-adds, shared bit for bit with them).

use super::{kernels, Real, Scalar};

macro_rules! scalar_real {
    ($t:ty, $name:literal, $exp:path, $sin:path, $cos:path) => {
        impl Real for $t {
            type Mask = bool;
            #[inline(always)]
            fn c(x: f64) -> Self {
                x as $t
            }
            #[inline(always)]
            fn invalid() -> Self {
                <$t>::NAN
            }
            #[inline(always)]
            fn exp(self) -> Self {
                $exp(self)
            }
            #[inline(always)]
            fn sin(self) -> Self {
                $sin(self)
            }
            #[inline(always)]
            fn cos(self) -> Self {
                $cos(self)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline(always)]
            fn gt(self, other: Self) -> bool {
                self > other
            }
            #[inline(always)]
            fn lt(self, other: Self) -> bool {
                self < other
            }
            #[inline(always)]
            fn select(m: bool, a: Self, b: Self) -> Self {
                if m {
                    a
                } else {
                    b
                }
            }
            #[inline(always)]
            fn any(m: bool) -> bool {
                m
            }
        }

        impl Scalar for $t {
            const NAME: &'static str = $name;
            #[inline(always)]
            fn f64(self) -> f64 {
                self as f64
            }
            #[inline(always)]
            fn from_index(n: usize) -> Self {
                n as $t
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                <$t>::is_finite(self)
            }
        }
    };
}

// f64 uses the project's own kernels, which the SIMD lane types share bit for bit; f32 (the
// precision compared with the GPU) keeps the standard library's functions.
scalar_real!(
    f64,
    "f64",
    kernels::exp::<f64>,
    kernels::sin::<f64>,
    kernels::cos::<f64>
);
scalar_real!(f32, "f32", f32::exp, f32::sin, f32::cos);

impl kernels::KernelReal for f64 {
    #[inline(always)]
    fn pow2i(k: f64) -> f64 {
        kernels::pow2i_bits(k)
    }
    #[inline(always)]
    fn int_bit(n: f64, b: u32) -> bool {
        kernels::int_bit_bits(n, b)
    }
    #[inline(always)]
    fn map_where(self, m: bool, f: fn(f64) -> f64) -> f64 {
        if m {
            f(self)
        } else {
            self
        }
    }
    #[inline(always)]
    fn mul_add(self, a: f64, b: f64) -> f64 {
        f64::mul_add(self, a, b)
    }
}

/// One plant in f64 computed exactly as one lane of the SIMD lane types computes it: IEEE
/// f64 arithmetic, the same sin and cos as `f64`, and the lane types' exp
/// ([`kernels::exp_fma`], with fused multiply-adds). The traced runs that must reproduce a
/// lane-path campaign bit for bit (`replay` of a plant of a default CPU campaign) use it
/// (`crate::sim::lanes::simulate_lane_arithmetic`);
/// `f64` itself stays the reference, within 1e-9 relative of it (`tests/lanes.rs`).
#[derive(Clone, Copy, Debug, PartialEq, PartialOrd, Default)]
#[repr(transparent)]
pub struct LaneF64(pub f64);

macro_rules! lane_f64_binop {
    ($tr:ident, $f:ident, $tra:ident, $fa:ident, $op:tt) => {
        impl std::ops::$tr for LaneF64 {
            type Output = Self;
            #[inline(always)]
            fn $f(self, b: Self) -> Self {
                LaneF64(self.0 $op b.0)
            }
        }
        impl std::ops::$tra for LaneF64 {
            #[inline(always)]
            fn $fa(&mut self, b: Self) {
                self.0 = self.0 $op b.0;
            }
        }
    };
}
lane_f64_binop!(Add, add, AddAssign, add_assign, +);
lane_f64_binop!(Sub, sub, SubAssign, sub_assign, -);
lane_f64_binop!(Mul, mul, MulAssign, mul_assign, *);
lane_f64_binop!(Div, div, DivAssign, div_assign, /);

impl std::ops::Neg for LaneF64 {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        LaneF64(-self.0)
    }
}

impl Real for LaneF64 {
    type Mask = bool;
    #[inline(always)]
    fn c(x: f64) -> Self {
        LaneF64(x)
    }
    #[inline(always)]
    fn invalid() -> Self {
        LaneF64(f64::NAN)
    }
    #[inline(always)]
    fn exp(self) -> Self {
        LaneF64(kernels::exp_fma::<f64>(self.0))
    }
    #[inline(always)]
    fn sin(self) -> Self {
        LaneF64(kernels::sin::<f64>(self.0))
    }
    #[inline(always)]
    fn cos(self) -> Self {
        LaneF64(kernels::cos::<f64>(self.0))
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        LaneF64(self.0.sqrt())
    }
    #[inline(always)]
    fn abs(self) -> Self {
        LaneF64(self.0.abs())
    }
    #[inline(always)]
    fn gt(self, other: Self) -> bool {
        self.0 > other.0
    }
    #[inline(always)]
    fn lt(self, other: Self) -> bool {
        self.0 < other.0
    }
    #[inline(always)]
    fn select(m: bool, a: Self, b: Self) -> Self {
        if m {
            a
        } else {
            b
        }
    }
    #[inline(always)]
    fn any(m: bool) -> bool {
        m
    }
}

impl Scalar for LaneF64 {
    const NAME: &'static str = "f64";
    #[inline(always)]
    fn f64(self) -> f64 {
        self.0
    }
    #[inline(always)]
    fn from_index(n: usize) -> Self {
        LaneF64(n as f64)
    }
    #[inline(always)]
    fn is_finite(self) -> bool {
        self.0.is_finite()
    }
}
