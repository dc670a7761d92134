//! The lane types, defined once by [`lane_type!`] (with [`lane_math!`] for what differs
//! between f64 and f32 lanes): element-wise loops over the lanes, stored either as a plain
//! array or as an x86 vector register type (see [`super`] for why the storage matters), with
//! masks of one `bool` per lane.

/// How a lane type keeps its `N` values of element type `E`: as `[E; N]` or as a vector
/// register type of the same size (a reinterpretation, no intrinsic).
pub trait Store<E, const N: usize>: Copy {
    /// The values.
    fn to_array(self) -> [E; N];
    /// From values.
    fn from_array(a: [E; N]) -> Self;
}

impl<E: Copy, const N: usize> Store<E, N> for [E; N] {
    #[inline(always)]
    fn to_array(self) -> [E; N] {
        self
    }
    #[inline(always)]
    fn from_array(a: [E; N]) -> Self {
        a
    }
}

#[cfg(target_arch = "x86_64")]
macro_rules! register_store {
    ($reg:ty, $e:ty, $n:literal) => {
        impl Store<$e, $n> for $reg {
            #[inline(always)]
            fn to_array(self) -> [$e; $n] {
                // SAFETY: same size, and every bit pattern is valid for both types. No
                // intrinsic is involved, so no instruction set is needed.
                unsafe { std::mem::transmute::<$reg, [$e; $n]>(self) }
            }
            #[inline(always)]
            fn from_array(a: [$e; $n]) -> Self {
                // SAFETY: as above.
                unsafe { std::mem::transmute::<[$e; $n], $reg>(a) }
            }
        }
    };
}

#[cfg(target_arch = "x86_64")]
register_store!(core::arch::x86_64::__m256d, f64, 4);
#[cfg(target_arch = "x86_64")]
register_store!(core::arch::x86_64::__m512d, f64, 8);
#[cfg(target_arch = "x86_64")]
register_store!([core::arch::x86_64::__m256d; 2], f64, 8);
#[cfg(target_arch = "x86_64")]
register_store!(core::arch::x86_64::__m256, f32, 8);

/// A lane type's exp, sin and cos, which differ between f64 and f32 lanes
/// ([`lane_math!`]); [`lane_type!`]'s `Real` implementation calls them.
pub trait LaneMath: Sized {
    /// e^x.
    fn lane_exp(self) -> Self;
    /// e^x for x ≤ 0 or NaN ([`Real::exp_nonpositive`](crate::real::Real::exp_nonpositive)).
    fn lane_exp_nonpositive(self) -> Self;
    /// [`Real::flush_tiny`](crate::real::Real::flush_tiny).
    fn lane_flush_tiny(self) -> Self;
    /// [`Real::exp_nonpositive_flushed`](crate::real::Real::exp_nonpositive_flushed).
    fn lane_exp_nonpositive_flushed(self) -> Self;
    /// sin x.
    fn lane_sin(self) -> Self;
    /// cos x.
    fn lane_cos(self) -> Self;
    /// (sin x, cos x) as [`LaneMath::lane_sin`] and [`LaneMath::lane_cos`] give them.
    fn lane_sin_cos(self) -> (Self, Self);
}

/// Defines a lane type `$name` of `$n` lanes of `$e` (f64 or f32) kept in `$store`, its mask
/// `$mask`, and its [`Real`](crate::real::Real) and [`Lanes`](super::Lanes) implementations,
/// all element-wise; `$twin` is the scalar type that computes one lane bit for bit. The
/// element's exp, sin and cos ([`LaneMath`]) come from [`lane_math!`].
macro_rules! lane_type {
    ($name:ident, $mask:ident, $n:literal, $e:ident, $store:ty, $isa:expr, $twin:ty, $doc:literal) => {
        #[doc = $doc]
        #[derive(Clone, Copy)]
        #[repr(transparent)]
        pub struct $name($store);

        /// One flag per lane.
        #[derive(Clone, Copy, Debug, PartialEq, Eq)]
        pub struct $mask(pub [bool; $n]);

        impl $name {
            /// The lanes as an array.
            #[inline(always)]
            pub fn to_array(self) -> [$e; $n] {
                $crate::real::lanes::elementwise::Store::to_array(self.0)
            }
            /// A vector from its lanes.
            #[inline(always)]
            pub fn from_array(a: [$e; $n]) -> Self {
                Self($crate::real::lanes::elementwise::Store::from_array(a))
            }
            /// The lanes in place: one load or store per lane rather than a round trip of the
            /// whole vector through an array (which stalls store forwarding).
            #[inline(always)]
            fn lanes(&self) -> &[$e; $n] {
                const { assert!(std::mem::size_of::<$store>() == std::mem::size_of::<[$e; $n]>()) };
                // SAFETY: the storage is `$n` values of `$e` in lane order (an array, or a
                // register type of the same size whose `to_array` is a transmute), aligned at
                // least as one `$e`, and every bit pattern is valid for both views.
                unsafe { &*(self as *const Self as *const [$e; $n]) }
            }
            /// [`Self::lanes`], mutable.
            #[inline(always)]
            fn lanes_mut(&mut self) -> &mut [$e; $n] {
                // SAFETY: as in `lanes`.
                unsafe { &mut *(self as *mut Self as *mut [$e; $n]) }
            }
            #[inline(always)]
            fn map(self, f: impl Fn($e) -> $e) -> Self {
                let a = self.to_array();
                let mut o = [0.0; $n];
                for i in 0..$n {
                    o[i] = f(a[i]);
                }
                Self::from_array(o)
            }
            #[inline(always)]
            fn zip(self, b: Self, f: impl Fn($e, $e) -> $e) -> Self {
                let (a, b) = (self.to_array(), b.to_array());
                let mut o = [0.0; $n];
                for i in 0..$n {
                    o[i] = f(a[i], b[i]);
                }
                Self::from_array(o)
            }
            #[inline(always)]
            fn cmp(self, b: Self, f: impl Fn($e, $e) -> bool) -> $mask {
                let (a, b) = (self.to_array(), b.to_array());
                let mut o = [false; $n];
                for i in 0..$n {
                    o[i] = f(a[i], b[i]);
                }
                $mask(o)
            }
        }

        impl std::fmt::Debug for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                self.to_array().fmt(f)
            }
        }

        impl $mask {
            #[inline(always)]
            fn zip(self, b: Self, f: impl Fn(bool, bool) -> bool) -> Self {
                let mut o = [false; $n];
                for i in 0..$n {
                    o[i] = f(self.0[i], b.0[i]);
                }
                Self(o)
            }
        }

        impl std::ops::BitAnd for $mask {
            type Output = Self;
            #[inline(always)]
            fn bitand(self, b: Self) -> Self {
                self.zip(b, |x, y| x & y)
            }
        }
        impl std::ops::BitOr for $mask {
            type Output = Self;
            #[inline(always)]
            fn bitor(self, b: Self) -> Self {
                self.zip(b, |x, y| x | y)
            }
        }
        impl std::ops::Not for $mask {
            type Output = Self;
            #[inline(always)]
            fn not(self) -> Self {
                let mut o = self.0;
                for v in o.iter_mut() {
                    *v = !*v;
                }
                Self(o)
            }
        }

        lane_binop!($name, Add, add, AddAssign, add_assign, +);
        lane_binop!($name, Sub, sub, SubAssign, sub_assign, -);
        lane_binop!($name, Mul, mul, MulAssign, mul_assign, *);
        lane_binop!($name, Div, div, DivAssign, div_assign, /);

        impl std::ops::Neg for $name {
            type Output = Self;
            #[inline(always)]
            fn neg(self) -> Self {
                self.map(|a| -a)
            }
        }

        impl $crate::real::Real for $name {
            type Mask = $mask;
            const CONTRACTS: bool = true;
            const GAUSSIAN_SUM_CUT: f64 = <$twin as $crate::real::Real>::GAUSSIAN_SUM_CUT;
            #[inline(always)]
            fn c(x: f64) -> Self {
                Self::from_array([x as $e; $n])
            }
            #[inline(always)]
            fn invalid() -> Self {
                Self::c(f64::NAN)
            }
            #[inline(always)]
            fn exp(self) -> Self {
                $crate::real::lanes::elementwise::LaneMath::lane_exp(self)
            }
            #[inline(always)]
            fn exp_nonpositive(self) -> Self {
                $crate::real::lanes::elementwise::LaneMath::lane_exp_nonpositive(self)
            }
            #[inline(always)]
            fn madd(self, a: Self, b: Self) -> Self {
                let (x, a, b) = (self.to_array(), a.to_array(), b.to_array());
                let mut o = [0.0; $n];
                for i in 0..$n {
                    o[i] = $e::mul_add(x[i], a[i], b[i]);
                }
                Self::from_array(o)
            }
            #[inline(always)]
            fn flush_tiny(self) -> Self {
                $crate::real::lanes::elementwise::LaneMath::lane_flush_tiny(self)
            }
            #[inline(always)]
            fn exp_nonpositive_flushed(self) -> Self {
                $crate::real::lanes::elementwise::LaneMath::lane_exp_nonpositive_flushed(self)
            }
            #[inline(always)]
            fn sin(self) -> Self {
                $crate::real::lanes::elementwise::LaneMath::lane_sin(self)
            }
            #[inline(always)]
            fn cos(self) -> Self {
                $crate::real::lanes::elementwise::LaneMath::lane_cos(self)
            }
            #[inline(always)]
            fn sin_cos(self) -> (Self, Self) {
                $crate::real::lanes::elementwise::LaneMath::lane_sin_cos(self)
            }
            #[inline(always)]
            fn sin_cos3(x: [Self; 3]) -> [(Self, Self); 3] {
                // Where each argument has the same bits in every lane, the three go into
                // the lanes of one vector (lane j of a result depends on lane j of the
                // argument only, so the bits are the same), else one vector each.
                const { assert!($n >= 3) };
                let mut same = true;
                for v in &x {
                    let a = v.to_array();
                    let first = a[0].to_bits();
                    for e in a {
                        same &= e.to_bits() == first;
                    }
                }
                if !same {
                    return [x[0].sin_cos(), x[1].sin_cos(), x[2].sin_cos()];
                }
                let mut p = [x[0].lanes()[0]; $n];
                p[1] = x[1].lanes()[0];
                p[2] = x[2].lanes()[0];
                let (s, c) = Self::from_array(p).sin_cos();
                let (s, c) = (s.to_array(), c.to_array());
                let one = |j: usize| (Self::from_array([s[j]; $n]), Self::from_array([c[j]; $n]));
                [one(0), one(1), one(2)]
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                self.map($e::sqrt)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                self.map($e::abs)
            }
            #[inline(always)]
            fn gt(self, other: Self) -> $mask {
                self.cmp(other, |a, b| a > b)
            }
            #[inline(always)]
            fn lt(self, other: Self) -> $mask {
                self.cmp(other, |a, b| a < b)
            }
            #[inline(always)]
            fn select(m: $mask, a: Self, b: Self) -> Self {
                let (a, b) = (a.to_array(), b.to_array());
                let mut o = [0.0; $n];
                for i in 0..$n {
                    o[i] = if m.0[i] { a[i] } else { b[i] };
                }
                Self::from_array(o)
            }
            #[inline(always)]
            fn any(m: $mask) -> bool {
                m.0.iter().fold(false, |a, &b| a | b)
            }
        }

        impl $crate::real::lanes::Lanes for $name {
            const N: usize = $n;
            const ISA: $crate::real::lanes::Isa = $isa;
            type Twin = $twin;
            #[inline(always)]
            fn lane(&self, j: usize) -> f64 {
                f64::from(self.lanes()[j])
            }
            #[inline(always)]
            fn set_lane(&mut self, j: usize, v: f64) {
                self.lanes_mut()[j] = v as $e;
            }
            #[inline(always)]
            fn mask_lane(m: $mask, j: usize) -> bool {
                m.0[j]
            }
            #[inline(always)]
            fn insane(plant: &[Self], rest: &[&[Self]], bound: f64) -> $mask {
                // v − v is 0 for finite v and NaN otherwise (an addition, which leaves the
                // multiplier ports to the equations), so the sum is NaN exactly where some v
                // is not finite (any order gives 0 or NaN). max |v| over the plant states
                // catches the bound (a NaN there is caught by the sum), compared in f64 so
                // that the bound need not be representable in `$e`.
                //
                // The other states need only be finite. Their plain sum (four partial sums,
                // one addition a value) is finite where they all are, unless the finite
                // values' sum overflows: only a lane whose sum is not finite takes the exact
                // test, so the result is the exact test's (docs/performance.md, "Tenth
                // pass": a third of the instructions of v − v for every value).
                use $crate::real::Real;
                let zero = Self::c(0.0);
                let mut fin = zero;
                let mut big = zero;
                for v in plant {
                    fin += *v - *v;
                    let a = v.abs();
                    // max(|v|) as a select of whole vectors (a NaN keeps `big`: the sum
                    // catches it); as a loop over the lanes LLVM regrouped them.
                    big = Self::select(big.lt(a), a, big);
                }
                let sum = if std::mem::size_of::<$e>() == 8 {
                    // f64: eight values a tree, one addition to the sum: one addition a
                    // value and a chain an eighth as long (partial sums in an array were
                    // vectorised by LLVM across neighbouring values, in odd pieces).
                    let mut sum = zero;
                    for part in rest {
                        let mut octs = part.chunks_exact(8);
                        for o in &mut octs {
                            let a = (o[0] + o[1]) + (o[2] + o[3]);
                            let b = (o[4] + o[5]) + (o[6] + o[7]);
                            sum += a + b;
                        }
                        for v in octs.remainder() {
                            sum += *v;
                        }
                    }
                    sum
                } else {
                    // f32: four partial sums (the tree LLVM turned into sums across the
                    // lanes of a vector, the wrong way round).
                    let mut sum = [zero; 4];
                    for part in rest {
                        let mut quads = part.chunks_exact(4);
                        for q in &mut quads {
                            for k in 0..4 {
                                sum[k] += q[k];
                            }
                        }
                        for (k, v) in quads.remainder().iter().enumerate() {
                            sum[k] += *v;
                        }
                    }
                    (sum[0] + sum[1]) + (sum[2] + sum[3])
                };
                let sum = (sum - sum).to_array();
                if sum.iter().any(|d| *d != 0.0) {
                    // Some lane's sum is not finite: v − v for those values, as for the
                    // plant states.
                    for part in rest {
                        for v in part.iter() {
                            fin += *v - *v;
                        }
                    }
                }
                let (fin, big) = (fin.to_array(), big.to_array());
                let mut o = [false; $n];
                for i in 0..$n {
                    o[i] = fin[i] != 0.0 || f64::from(big[i]) > bound;
                }
                $mask(o)
            }
        }
    };
}

/// exp, sin and cos of a lane type ([`LaneMath`]) and, for f64 lanes, the
/// [`KernelReal`](crate::real::kernels::KernelReal) helpers the shared kernels need.
///
/// - `f64`: exp is [`exp_fma_with`](crate::real::kernels::exp_fma_with) with its constants
///   read from a static table of vectors (`$opaque_exp`: through a pointer the compiler cannot
///   see through, see `exp_constants`); sin and cos the shared f64 kernels.
/// - `f32`: exp is [`exp_f32`](crate::real::kernels::exp_f32); sin and cos are
///   [`sin_cos_f32`](crate::real::kernels::sin_cos_f32), and beyond its range
///   ([`TRIG_MAX_F32`](crate::real::kernels::TRIG_MAX_F32)) the f64 kernels on `$wide` (the
///   f64 lane type of the same width and instruction set), rounded to f32 once.
macro_rules! lane_math {
    (f64, $name:ident, $mask:ident, $n:literal, $opaque_exp:literal) => {
        impl $name {
            /// [`crate::real::kernels::EXP_FMA_CONSTANTS`], one vector each. With
            /// `$opaque_exp` the table's address goes through `black_box`, so that the
            /// compiler cannot replace its loads by constants: exp's fused multiply-adds then
            /// take them as memory operands, where AVX2 would otherwise broadcast each from
            /// a scalar constant (`vbroadcastsd`, about 17 per call; AVX-512 folds the
            /// broadcast into the operation). The same bits either way.
            #[inline(always)]
            fn exp_constants() -> &'static [Self; $crate::real::kernels::EXP_FMA_LEN] {
                #[repr(C, align(64))]
                struct Table([[f64; $n]; $crate::real::kernels::EXP_FMA_LEN]);
                static TABLE: Table = {
                    let mut t = [[0.0; $n]; $crate::real::kernels::EXP_FMA_LEN];
                    let mut i = 0;
                    while i < $crate::real::kernels::EXP_FMA_LEN {
                        t[i] = [$crate::real::kernels::EXP_FMA_CONSTANTS[i]; $n];
                        i += 1;
                    }
                    Table(t)
                };
                const { assert!(std::mem::size_of::<Self>() == 8 * $n) };
                const {
                    assert!(
                        std::mem::align_of::<Self>() <= 64
                            && (8 * $n) % std::mem::align_of::<Self>() == 0
                    )
                };
                let p: *const Table = &TABLE;
                let p = if $opaque_exp {
                    std::hint::black_box(p)
                } else {
                    p
                };
                // SAFETY: `Table` is EXP_FMA_LEN rows of `$n` f64, each row the bytes of one `Self`
                // (same size; the rows are aligned for `Self`, asserted above), and every bit
                // pattern is valid for `Self`. The static lives for the whole program.
                unsafe { &*(p as *const [Self; $crate::real::kernels::EXP_FMA_LEN]) }
            }
        }

        impl $crate::real::lanes::elementwise::LaneMath for $name {
            #[inline(always)]
            fn lane_exp(self) -> Self {
                $crate::real::kernels::exp_fma_with(self, Self::exp_constants(), false)
            }
            #[inline(always)]
            fn lane_exp_nonpositive(self) -> Self {
                $crate::real::kernels::exp_fma_with(self, Self::exp_constants(), true)
            }
            #[inline(always)]
            fn lane_flush_tiny(self) -> Self {
                self
            }
            #[inline(always)]
            fn lane_exp_nonpositive_flushed(self) -> Self {
                self.lane_exp_nonpositive()
            }
            #[inline(always)]
            fn lane_sin(self) -> Self {
                $crate::real::kernels::sin(self)
            }
            #[inline(always)]
            fn lane_cos(self) -> Self {
                $crate::real::kernels::cos(self)
            }
            #[inline(always)]
            fn lane_sin_cos(self) -> (Self, Self) {
                $crate::real::kernels::sin_cos_pair(self)
            }
        }

        impl $crate::real::kernels::KernelReal for $name {
            #[inline(always)]
            fn pow2i(k: Self) -> Self {
                k.map($crate::real::kernels::pow2i_bits)
            }
            #[inline(always)]
            fn int_bit(n: Self, b: u32) -> $mask {
                let a = n.to_array();
                let mut o = [false; $n];
                for i in 0..$n {
                    o[i] = $crate::real::kernels::int_bit_bits(a[i], b);
                }
                $mask(o)
            }
            #[inline(always)]
            fn map_where(self, m: $mask, f: fn(f64) -> f64) -> Self {
                Self::from_array($crate::real::lanes::map_lanes(self.to_array(), m.0, f))
            }
            #[inline(always)]
            fn mul_add(self, a: Self, b: Self) -> Self {
                // The lane types' `madd` is the fused multiply-add.
                $crate::real::Real::madd(self, a, b)
            }
        }
    };
    (f32, $name:ident, $mask:ident, $n:literal, $wide:ty) => {
        impl $name {
            /// The lanes widened to f64 (exact).
            #[inline(always)]
            fn widen(self) -> $wide {
                let a = self.to_array();
                let mut o = [0.0f64; $n];
                for i in 0..$n {
                    o[i] = f64::from(a[i]);
                }
                <$wide>::from_array(o)
            }
            /// f64 lanes rounded to f32 (to nearest, as `as f32`).
            #[inline(always)]
            fn narrow(v: $wide) -> Self {
                let a = v.to_array();
                let mut o = [0.0f32; $n];
                for i in 0..$n {
                    o[i] = a[i] as f32;
                }
                Self::from_array(o)
            }
        }

        impl $crate::real::lanes::elementwise::LaneMath for $name {
            #[inline(always)]
            fn lane_exp(self) -> Self {
                $crate::real::kernels::exp_f32(self)
            }
            #[inline(always)]
            fn lane_exp_nonpositive(self) -> Self {
                $crate::real::kernels::exp_f32(self)
            }
            #[inline(always)]
            fn lane_flush_tiny(self) -> Self {
                use $crate::real::Real;
                let tiny = self
                    .abs()
                    .lt(Self::c($crate::real::kernels::FLUSH_TINY_F32));
                Self::select(tiny, Self::zero(), self)
            }
            #[inline(always)]
            fn lane_exp_nonpositive_flushed(self) -> Self {
                $crate::real::kernels::exp_f32_cut(self)
            }
            #[inline(always)]
            fn lane_sin(self) -> Self {
                self.lane_sin_cos().0
            }
            #[inline(always)]
            fn lane_cos(self) -> Self {
                self.lane_sin_cos().1
            }
            #[inline(always)]
            fn lane_sin_cos(self) -> (Self, Self) {
                use $crate::real::Real;
                let (s, c) = $crate::real::kernels::sin_cos_f32(self);
                // Beyond the f32 reduction's range: the f64 kernels, lane by lane.
                let big = self.abs().gt(Self::c($crate::real::kernels::TRIG_MAX_F32));
                if Self::any(big) {
                    let (s64, c64) = $crate::real::kernels::sin_cos_pair(self.widen());
                    (
                        Self::select(big, Self::narrow(s64), s),
                        Self::select(big, Self::narrow(c64), c),
                    )
                } else {
                    (s, c)
                }
            }
        }

        impl $crate::real::kernels::KernelF32 for $name {
            #[inline(always)]
            fn pow2i_f32(k: Self) -> Self {
                k.map($crate::real::kernels::pow2i_f32_bits)
            }
            #[inline(always)]
            fn mul_add_f32(self, a: Self, b: Self) -> Self {
                // The lane types' `madd` is the fused multiply-add.
                $crate::real::Real::madd(self, a, b)
            }
            #[inline(always)]
            fn int_bit_f32(n: Self, b: u32) -> $mask {
                let a = n.to_array();
                let mut o = [false; $n];
                for i in 0..$n {
                    o[i] = $crate::real::kernels::int_bit_f32_bits(a[i], b);
                }
                $mask(o)
            }
        }
    };
}

macro_rules! lane_binop {
    ($name:ident, $tr:ident, $f:ident, $tra:ident, $fa:ident, $op:tt) => {
        impl std::ops::$tr for $name {
            type Output = Self;
            #[inline(always)]
            fn $f(self, b: Self) -> Self {
                self.zip(b, |x, y| x $op y)
            }
        }
        impl std::ops::$tra for $name {
            #[inline(always)]
            fn $fa(&mut self, b: Self) {
                *self = self.zip(b, |x, y| x $op y);
            }
        }
    };
}
