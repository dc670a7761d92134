//! [`Real`] and [`Scalar`] for `f32` and `f64`: IEEE arithmetic, with exp, sin and cos from
//! the project's own [`kernels`] in f64 and from the standard library in f32; and for
//! [`LaneF64`], one plant in the arithmetic of the SIMD lane types (their exp with fused
//! multiply-adds, shared bit for bit with them).

use super::{kernels, Real, Scalar};

macro_rules! scalar_real {
    ($t:ty, $name:literal, $exp:path, $sin:path, $cos:path, $sin_cos:expr) => {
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
            fn sin_cos(self) -> (Self, Self) {
                $sin_cos(self)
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
    kernels::cos::<f64>,
    kernels::sin_cos_pair::<f64>
);
scalar_real!(f32, "f32", f32::exp, f32::sin, f32::cos, |x: f32| (
    f32::sin(x),
    f32::cos(x)
));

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

macro_rules! lane_scalar {
    (
        $name:ident,
        $e:ident,
        $cut:expr,
        $exp:expr,
        $exp_flushed:expr,
        $flush:expr,
        $sin:expr,
        $cos:expr,
        $sin_cos:expr,
        $doc:literal
    ) => {
        #[doc = $doc]
        #[derive(Clone, Copy, Debug, PartialEq, PartialOrd, Default)]
        #[repr(transparent)]
        pub struct $name(pub $e);

        lane_scalar_binop!($name, Add, add, AddAssign, add_assign, +);
        lane_scalar_binop!($name, Sub, sub, SubAssign, sub_assign, -);
        lane_scalar_binop!($name, Mul, mul, MulAssign, mul_assign, *);
        lane_scalar_binop!($name, Div, div, DivAssign, div_assign, /);

        impl std::ops::Neg for $name {
            type Output = Self;
            #[inline(always)]
            fn neg(self) -> Self {
                $name(-self.0)
            }
        }

        // Everything but exp, sin and cos is the element type's own (`scalar_real!`).
        impl Real for $name {
            type Mask = bool;
            const CONTRACTS: bool = true;
            const GAUSSIAN_SUM_CUT: f64 = $cut;
            #[inline(always)]
            fn c(x: f64) -> Self {
                $name(<$e as Real>::c(x))
            }
            #[inline(always)]
            fn invalid() -> Self {
                $name(<$e as Real>::invalid())
            }
            #[inline(always)]
            fn exp(self) -> Self {
                $name($exp(self.0))
            }
            #[inline(always)]
            fn madd(self, a: Self, b: Self) -> Self {
                $name(<$e>::mul_add(self.0, a.0, b.0))
            }
            #[inline(always)]
            fn flush_tiny(self) -> Self {
                $name($flush(self.0))
            }
            #[inline(always)]
            fn exp_nonpositive_flushed(self) -> Self {
                $name($exp_flushed(self.0))
            }
            #[inline(always)]
            fn sin(self) -> Self {
                $name($sin(self.0))
            }
            #[inline(always)]
            fn cos(self) -> Self {
                $name($cos(self.0))
            }
            #[inline(always)]
            fn sin_cos(self) -> (Self, Self) {
                let (s, c) = $sin_cos(self.0);
                ($name(s), $name(c))
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                $name(<$e as Real>::sqrt(self.0))
            }
            #[inline(always)]
            fn abs(self) -> Self {
                $name(<$e as Real>::abs(self.0))
            }
            #[inline(always)]
            fn gt(self, other: Self) -> bool {
                <$e as Real>::gt(self.0, other.0)
            }
            #[inline(always)]
            fn lt(self, other: Self) -> bool {
                <$e as Real>::lt(self.0, other.0)
            }
            #[inline(always)]
            fn select(m: bool, a: Self, b: Self) -> Self {
                $name(<$e as Real>::select(m, a.0, b.0))
            }
            #[inline(always)]
            fn any(m: bool) -> bool {
                m
            }
        }

        impl Scalar for $name {
            const NAME: &'static str = <$e as Scalar>::NAME;
            #[inline(always)]
            fn f64(self) -> f64 {
                <$e as Scalar>::f64(self.0)
            }
            #[inline(always)]
            fn from_index(n: usize) -> Self {
                $name(<$e as Scalar>::from_index(n))
            }
            #[inline(always)]
            fn is_finite(self) -> bool {
                <$e as Scalar>::is_finite(self.0)
            }
        }
    };
}

macro_rules! lane_scalar_binop {
    ($name:ident, $tr:ident, $f:ident, $tra:ident, $fa:ident, $op:tt) => {
        impl std::ops::$tr for $name {
            type Output = Self;
            #[inline(always)]
            fn $f(self, b: Self) -> Self {
                $name(self.0 $op b.0)
            }
        }
        impl std::ops::$tra for $name {
            #[inline(always)]
            fn $fa(&mut self, b: Self) {
                self.0 = self.0 $op b.0;
            }
        }
    };
}

lane_scalar!(
    LaneF64,
    f64,
    600.0,
    kernels::exp_fma::<f64>,
    kernels::exp_fma::<f64>,
    |x: f64| x,
    kernels::sin::<f64>,
    kernels::cos::<f64>,
    kernels::sin_cos_pair::<f64>,
    "One plant in f64 computed exactly as one lane of the SIMD lane types computes it: IEEE \
     f64 arithmetic, the same sin and cos as `f64`, and the lane types' exp \
     ([`kernels::exp_fma`], with fused multiply-adds). The traced runs that must reproduce a \
     lane-path campaign bit for bit (`replay` of a plant of a default CPU campaign) use it \
     (`crate::sim::lanes::simulate_lane_arithmetic`); `f64` itself stays the reference, \
     within 1e-9 relative of it (`tests/lanes.rs`)."
);

lane_scalar!(
    LaneF32,
    f32,
    0.0,
    kernels::exp_f32::<f32>,
    kernels::exp_f32_cut::<f32>,
    |x: f32| if x.abs() < kernels::FLUSH_TINY_F32 as f32 {
        0.0
    } else {
        x
    },
    |x: f32| lane_f32_sin_cos(x).0,
    |x: f32| lane_f32_sin_cos(x).1,
    lane_f32_sin_cos,
    "One plant in f32 computed exactly as one lane of the f32 lane types computes it: IEEE \
     f32 arithmetic, [`kernels::exp_f32`], and sin and cos by [`kernels::sin_cos_f32`] (the \
     f64 kernels rounded to f32 beyond [`kernels::TRIG_MAX_F32`]). \
     What `replay` uses for a plant of an f32 lane-path campaign; `f32` (the standard \
     library's functions) stays the scalar f32 path."
);

/// sin and cos of the f32 lanes for one plant: [`kernels::sin_cos_f32`], or beyond
/// [`kernels::TRIG_MAX_F32`] the f64 kernels rounded to f32.
#[inline(always)]
fn lane_f32_sin_cos(x: f32) -> (f32, f32) {
    if x.abs() > kernels::TRIG_MAX_F32 as f32 {
        let (s, c) = kernels::sin_cos_pair::<f64>(f64::from(x));
        (s as f32, c as f32)
    } else {
        kernels::sin_cos_f32(x)
    }
}
