//! [`Real`] and [`Scalar`] for `f32` and `f64`: IEEE arithmetic, with exp, sin and cos from
//! the project's own [`kernels`] in f64 (shared bit for bit with the SIMD lane types) and
//! from the standard library in f32.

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
}
