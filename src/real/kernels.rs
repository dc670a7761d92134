//! exp, sin and cos in f64, written once over [`KernelReal`] so that one plant and a vector
//! of plants in SIMD lanes compute exactly the same bits.
//!
//! Only IEEE +, −, ×, fused multiply-adds where written ([`KernelReal::mul_add`]; Rust never
//! contracts a·b + c on its own), comparisons, selects and exact integer-valued helpers are
//! used, so every lane of a vector equals the scalar result on its own argument: this is
//! what lets `replay` reproduce a campaign's metrics exactly. The scalar `f64` path uses
//! [`exp`]; the lane types (and [`super::scalar::LaneF64`]) use [`exp_fma`], the same reduction and
//! polynomial with fused multiply-adds (about half the operations), which gives 0 rather than
//! a subnormal number below ≈ −708.05.
//!
//! - `exp`: x = k ln2 + r with Cody–Waite reduction (ln2 in two parts, the first with 32
//!   significant bits so that k·ln2_hi is exact), e^r = 1 + r + r²P(r) with P a degree-10
//!   fit (|r| ≤ ln2/2, error below 4·10⁻¹⁹) evaluated by Estrin's scheme, 2^k built from
//!   exponent bits in two factors (correct gradual underflow down to subnormal results, and
//!   overflow to +∞).
//!   Arguments are clamped to [−746, 710], beyond which the result is 0 or +∞; NaN stays NaN.
//! - `sin`, `cos`: x = n π/2 + y with n = round(2x/π), the remainder kept as a double-double
//!   y = y0 + y1: π/2 in two parts (fdlibm's first round), or, where x is so close to a
//!   multiple of π/2 that this loses accuracy, in four parts with exact two-sums; then
//!   fdlibm's `__kernel_sin`/`__kernel_cos` polynomials on |y| ≤ π/4 and the quadrant
//!   n mod 4. Valid for |x| ≤ 2^20 rad; larger arguments go to the standard library's
//!   sin/cos lane by lane (the same function in the scalar and the vector path).
//!
//! Measured against the correctly rounded results of the standard library (`tests` below):
//! at most 1 ulp for exp over [−745, 709] and for sin/cos over |x| ≤ 2^20.
//! Integer-valued numbers are rounded with the 1.5·2^52 trick: (x + 1.5·2^52) − 1.5·2^52 is x
//! rounded to the nearest integer (ties to even) for |x| < 2^51.

use super::Real;

/// What the kernels need beyond [`Real`]: exact helpers on integer-valued numbers and a
/// lane-by-lane fallback.
pub trait KernelReal: Real {
    /// 2^k for integer-valued k in [−1022, 1023] (exact).
    fn pow2i(k: Self) -> Self;
    /// Where integer-valued n (|n| < 2^51) has bit `b` (0 or 1) of its two's complement set.
    fn int_bit(n: Self, b: u32) -> Self::Mask;
    /// `self` with `f` applied to the lanes where `m` holds (one plant: `f(self)` if `m`).
    fn map_where(self, m: Self::Mask, f: fn(f64) -> f64) -> Self;
    /// self·a + b with one rounding (a fused multiply-add; exact in every implementation,
    /// so every type computes the same bits): only [`exp_fma`] uses it.
    fn mul_add(self, a: Self, b: Self) -> Self;
}

/// 1.5·2^52: adding and subtracting it rounds to an integer.
pub const TO_INT: f64 = 6755399441055744.0;

/// x rounded to the nearest integer (ties to even), for |x| < 2^51.
#[inline(always)]
pub fn round_int<T: Real>(x: T) -> T {
    (x + T::c(TO_INT)) - T::c(TO_INT)
}

/// 2^k by its exponent bits, for integer-valued k in [−1022, 1023]: the bits of
/// k + 1023 + 1.5·2^52 are those of 1.5·2^52 plus k + 1023.
#[inline(always)]
pub fn pow2i_bits(k: f64) -> f64 {
    let biased = (k + (1023.0 + TO_INT))
        .to_bits()
        .wrapping_sub(TO_INT.to_bits());
    f64::from_bits(biased << 52)
}

/// Bit `b` of integer-valued n (|n| < 2^51), from the low bits of n + 1.5·2^52.
#[inline(always)]
pub fn int_bit_bits(n: f64, b: u32) -> bool {
    ((n + TO_INT).to_bits() >> b) & 1 == 1
}

const INV_LN2: f64 = std::f64::consts::LOG2_E;
const LN2_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000);
const LN2_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76);
/// e^x overflows above this (e^709.79 > f64::MAX); clamping here keeps k ≤ 1025.
const EXP_HI: f64 = 710.0;
/// e^x rounds to 0 below this (e^−745.14 < half the smallest subnormal).
const EXP_LO: f64 = -746.0;
/// P(r) ≈ (e^r − 1 − r)/r² on |r| ≤ ln2/2: Chebyshev fit of degree 10 (mpmath), whose
/// error in e^r is below 4·10⁻¹⁹ relative (`docs/performance.md` has the fit) with these double coefficients.
const EXP_P: [f64; 11] = [
    0.5,
    0.1666666666666667,
    0.04166666666666667,
    0.008333333333326136,
    0.0013888888888883748,
    0.00019841269874820627,
    2.4801587325547743e-05,
    2.7557255400206422e-06,
    2.75572736431103e-07,
    2.5105217004720745e-08,
    2.0914686968086876e-09,
];

/// e^x.
#[inline(always)]
pub fn exp<T: KernelReal>(x: T) -> T {
    let x = T::select(x.gt(T::c(EXP_HI)), T::c(EXP_HI), x);
    let x = T::select(x.lt(T::c(EXP_LO)), T::c(EXP_LO), x);
    let k = round_int(x * T::c(INV_LN2));
    let hi = x - k * T::c(LN2_HI); // exact: k·LN2_HI has ≤ 43 bits, Sterbenz
    let r = hi - k * T::c(LN2_LO);
    // P by Estrin's scheme (short dependency chains: the kernel is latency-bound).
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let a0 = T::c(EXP_P[0]) + T::c(EXP_P[1]) * r;
    let a1 = T::c(EXP_P[2]) + T::c(EXP_P[3]) * r;
    let a2 = T::c(EXP_P[4]) + T::c(EXP_P[5]) * r;
    let a3 = T::c(EXP_P[6]) + T::c(EXP_P[7]) * r;
    let a4 = T::c(EXP_P[8]) + T::c(EXP_P[9]) * r;
    let b0 = a0 + a1 * r2;
    let b1 = a2 + a3 * r2;
    let b2 = a4 + T::c(EXP_P[10]) * r2;
    let p = (b0 + b1 * r4) + b2 * r8;
    let y = T::one() + (r + r2 * p);
    // 2^k = 2^k1 · 2^k2 with both factors normal for every k in [−1077, 1025]: gradual
    // underflow down to subnormal results, overflow to +∞.
    let k1 = round_int(k * T::c(0.5));
    let k2 = k - k1;
    y * T::pow2i(k1) * T::pow2i(k2)
}

/// e^x for the lane types: [`exp`]'s reduction and polynomial, evaluated with fused
/// multiply-adds ([`KernelReal::mul_add`]), and 2^k applied as one factor unless some lane
/// needs [`exp`]'s two (results near f64::MAX or beyond). About half the operations of
/// [`exp`], also within 1 ulp of the correctly rounded result (`tests`), but not
/// bit-identical to it: the scalar `f64` path keeps [`exp`]. Unlike [`exp`] it has no
/// gradual underflow: below [`EXP_FMA_FLUSH`] (≈ −708.05, results below 1.6·10⁻³⁰⁸) it is 0,
/// so that the lanes never compute a subnormal number.
#[inline(always)]
pub fn exp_fma<T: KernelReal>(x: T) -> T {
    exp_fma_with(
        x,
        &crate::real::array(|i| T::c(EXP_FMA_CONSTANTS[i])),
        false,
    )
}

/// Where [`exp_fma_with`] finds each of its constants in [`EXP_FMA_CONSTANTS`].
mod slot {
    /// The upper clamp `EXP_HI`.
    pub const HI: usize = 0;
    /// The lower clamp `EXP_LO`.
    pub const LO: usize = 1;
    /// 1/ln 2.
    pub const INV_LN2: usize = 2;
    /// 1.5·2^52, the rounding constant.
    pub const TO_INT: usize = 3;
    /// ln 2, high part.
    pub const LN2_HI: usize = 4;
    /// ln 2, low part.
    pub const LN2_LO: usize = 5;
    /// The first of the eleven polynomial coefficients `EXP_P`.
    pub const P: usize = 6;
    /// The smallest k of a nonzero result, `EXP_FMA_K_MIN`.
    pub const K_MIN: usize = 17;
    /// 1.
    pub const ONE: usize = 18;
    /// The largest k of the one-factor scaling, 1023.
    pub const K_ONE_FACTOR: usize = 19;
}

/// Number of constants of [`exp_fma`].
pub const EXP_FMA_LEN: usize = 20;

/// The constants of [`exp_fma`], placed where [`exp_fma_with`] reads them (module `slot`).
pub const EXP_FMA_CONSTANTS: [f64; EXP_FMA_LEN] = {
    // The coefficients fill the slots between P and K_MIN, and ONE, K_ONE_FACTOR the last two.
    assert!(slot::P + EXP_P.len() == slot::K_MIN && slot::K_ONE_FACTOR + 1 == EXP_FMA_LEN);
    let mut t = [0.0; EXP_FMA_LEN];
    t[slot::HI] = EXP_HI;
    t[slot::LO] = EXP_LO;
    t[slot::INV_LN2] = INV_LN2;
    t[slot::TO_INT] = TO_INT;
    t[slot::LN2_HI] = LN2_HI;
    t[slot::LN2_LO] = LN2_LO;
    let mut i = 0;
    while i < EXP_P.len() {
        t[slot::P + i] = EXP_P[i];
        i += 1;
    }
    t[slot::K_MIN] = EXP_FMA_K_MIN;
    t[slot::ONE] = 1.0;
    t[slot::K_ONE_FACTOR] = 1023.0;
    t
};

/// [`exp_fma`] with its constants taken from `t` ([`EXP_FMA_CONSTANTS`], one per element of
/// `T`), which lets a lane type read them from memory as operands instead of broadcasting
/// each from a scalar constant (`crate::real::lanes`). With `nonpositive` the caller
/// promises x ≤ 0 or NaN (a Gaussian e^(−z²/2)): the upper clamp and the test for the
/// two-factor scaling, which such arguments never need, are left out. Same bits as
/// [`exp_fma`] wherever its promise holds.
#[inline(always)]
pub fn exp_fma_with<T: KernelReal>(x: T, t: &[T; EXP_FMA_LEN], nonpositive: bool) -> T {
    let x = if nonpositive {
        x
    } else {
        T::select(x.gt(t[slot::HI]), t[slot::HI], x)
    };
    let x = T::select(x.lt(t[slot::LO]), t[slot::LO], x);
    // k = round(x/ln2): the fused x·(1/ln2) + 1.5·2^52 rounds once, to an integer.
    let k = x.mul_add(t[slot::INV_LN2], t[slot::TO_INT]) - t[slot::TO_INT];
    let r = (-k).mul_add(t[slot::LN2_HI], x); // exact, as in `exp`
    let r = (-k).mul_add(t[slot::LN2_LO], r);
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let c = |i: usize| t[slot::P + i];
    let a0 = c(1).mul_add(r, c(0));
    let a1 = c(3).mul_add(r, c(2));
    let a2 = c(5).mul_add(r, c(4));
    let a3 = c(7).mul_add(r, c(6));
    let a4 = c(9).mul_add(r, c(8));
    let b0 = a1.mul_add(r2, a0);
    let b1 = a3.mul_add(r2, a2);
    let b2 = c(10).mul_add(r2, a4);
    let p = b2.mul_add(r8, b1.mul_add(r4, b0));
    // e^r − 1; the result is (1 + that)·2^k.
    let em1 = r2.mul_add(p, r);
    // Below k = −1021, y·2^k (y ≥ 1/√2) could be subnormal: such lanes give 0, and their k
    // is replaced so that no lane computes a subnormal (on x86 every operation with a
    // subnormal result takes a microcode assist of about a hundred cycles, for the whole
    // vector; a plant's first steps, where network inputs are large, met them often).
    let tiny = k.lt(t[slot::K_MIN]);
    let k = T::select(tiny, T::zero(), k);
    // One factor 2^k is exact and normal for k in [−1021, 1023]; y·2^k then rounds once,
    // as y·2^k1·2^k2 does (k = 1024, 1025: results near or beyond f64::MAX; x ≤ 0 gives
    // k ≤ 0).
    //
    // With one factor s = 2^k, (1 + em1)·s is one fused multiply-add em1·s + s: it rounds
    // (1 + em1)·s once, which (s a power of two, the result normal) is round(1 + em1)·s,
    // the bits of rounding y = 1 + em1 and then scaling, one dependent operation sooner.
    let e = if !nonpositive && T::any(k.gt(t[slot::K_ONE_FACTOR])) {
        let y = t[slot::ONE] + em1;
        let k1 = round_int(k * T::c(0.5));
        let k2 = k - k1;
        y * T::pow2i(k1) * T::pow2i(k2)
    } else {
        let s = T::pow2i(k);
        em1.mul_add(s, s)
    };
    T::select(tiny, T::zero(), e)
}

/// The smallest k = round(x/ln 2) for which [`exp_fma`] gives y·2^k; below it, 0.
const EXP_FMA_K_MIN: f64 = -1021.0;

/// [`exp_fma`] is 0 below this argument (k = round(x/ln 2) < −1021, i.e. x < −1021.5 ln 2,
/// where e^x < 1.6·10⁻³⁰⁸ is at most 1.4 times the smallest normal number).
pub const EXP_FMA_FLUSH: f64 = (EXP_FMA_K_MIN - 0.5) * std::f64::consts::LN_2;

const INV_PIO2: f64 = f64::from_bits(0x3fe4_5f30_6dc9_c883);
const PIO2_1: f64 = f64::from_bits(0x3ff9_21fb_5440_0000);
const PIO2_1T: f64 = f64::from_bits(0x3dd0_b461_1a62_6331);
const PIO2_2: f64 = f64::from_bits(0x3dd0_b461_1a60_0000);
const PIO2_3: f64 = f64::from_bits(0x3ba3_198a_2e00_0000);
const PIO2_3T: f64 = f64::from_bits(0x397b_839a_2520_49c1);
/// Largest |x| reduced here; beyond it the standard library's sin/cos take over.
pub const TRIG_MAX: f64 = 1_048_576.0;

/// a + b = s + e exactly (Knuth's two-sum, no condition on the magnitudes).
#[inline(always)]
fn two_sum<T: Real>(a: T, b: T) -> (T, T) {
    let s = a + b;
    let bb = s - a;
    let e = (a - (s - bb)) + (b - bb);
    (s, e)
}

/// x = n π/2 + y0 + y1 with |y0 + y1| ≲ π/4, for |x| ≤ [`TRIG_MAX`]: the first round of
/// fdlibm's reduction (π/2 = PIO2_1 + PIO2_1T, 33 + 53 bits), whose error of about
/// n·1.3·10⁻²⁶ is below 0.01 ulp of y0 unless x lies within 2⁻²⁶|x| of a multiple of π/2;
/// such lanes take [`reduce_pio2_fine`] (each lane's result depends on its own argument only).
#[inline(always)]
fn reduce_pio2<T: KernelReal>(x: T) -> (T, T, T) {
    let n = round_int(x * T::c(INV_PIO2));
    let r = x - n * T::c(PIO2_1); // exact: n has ≤ 20 bits and PIO2_1 33, Sterbenz
    let w = n * T::c(PIO2_1T);
    let y0 = r - w;
    let y1 = (r - y0) - w;
    let fine = y0.abs().lt(x.abs() * T::c(TRIG_CANCEL));
    if T::any(fine) {
        let (f0, f1) = reduce_pio2_fine(x, n);
        (n, T::select(fine, f0, y0), T::select(fine, f1, y1))
    } else {
        (n, y0, y1)
    }
}

/// Below this fraction of |x|, the remainder y0 takes the fine reduction (2⁻²⁶).
const TRIG_CANCEL: f64 = 1.0 / 67_108_864.0;

/// x − n π/2 = y0 + y1 with π/2 in four parts (three of 33 bits and a tail) and exact
/// two-sums: accurate to about 10⁻³⁰ absolute whatever the cancellation.
#[inline(always)]
fn reduce_pio2_fine<T: Real>(x: T, n: T) -> (T, T) {
    // n has ≤ 20 bits and each PIO2_k 33: the products are exact, and so is the first
    // difference (Sterbenz).
    let a = x - n * T::c(PIO2_1);
    let (s, e) = two_sum(a, -(n * T::c(PIO2_2)));
    let e = (e - n * T::c(PIO2_3)) - n * T::c(PIO2_3T);
    two_sum(s, e)
}

/// fdlibm's `__kernel_sin(x, y, 1)`: sin(x + y) for |x| ≤ π/4, |y| ≪ ulp(x).
#[inline(always)]
fn kernel_sin<T: Real>(x: T, y: T) -> T {
    const S1: f64 = f64::from_bits(0xbfc5_5555_5555_5549);
    const S2: f64 = f64::from_bits(0x3f81_1111_1110_f8a6);
    const S3: f64 = f64::from_bits(0xbf2a_01a0_19c1_61d5);
    const S4: f64 = f64::from_bits(0x3ec7_1de3_57b1_fe7d);
    const S5: f64 = f64::from_bits(0xbe5a_e5e6_8a2b_9ceb);
    const S6: f64 = f64::from_bits(0x3de5_d93a_5acf_d57c);
    let z = x * x;
    let w = z * z;
    let r = T::c(S2) + z * (T::c(S3) + z * T::c(S4)) + z * w * (T::c(S5) + z * T::c(S6));
    let v = z * x;
    x - ((z * (T::c(0.5) * y - v * r) - y) - v * T::c(S1))
}

/// fdlibm's `__kernel_cos(x, y)`: cos(x + y) for |x| ≤ π/4, |y| ≪ ulp(x).
#[inline(always)]
fn kernel_cos<T: Real>(x: T, y: T) -> T {
    const C1: f64 = f64::from_bits(0x3fa5_5555_5555_554c);
    const C2: f64 = f64::from_bits(0xbf56_c16c_16c1_5177);
    const C3: f64 = f64::from_bits(0x3efa_01a0_19cb_1590);
    const C4: f64 = f64::from_bits(0xbe92_7e4f_809c_52ad);
    const C5: f64 = f64::from_bits(0x3e21_ee9e_bdb4_b1c4);
    const C6: f64 = f64::from_bits(0xbda8_fae9_be88_38d4);
    let z = x * x;
    let w = z * z;
    let r = z * (T::c(C1) + z * (T::c(C2) + z * T::c(C3)))
        + w * w * (T::c(C4) + z * (T::c(C5) + z * T::c(C6)));
    let hz = T::c(0.5) * z;
    let w = T::one() - hz;
    w + (((T::one() - w) - hz) + (z * r - x * y))
}

/// sin x (`cos_shift` = 0) or cos x = sin(x + π/2) (`cos_shift` = 1), by quadrant.
#[inline(always)]
fn sin_cos<T: KernelReal>(x: T, cos_shift: f64) -> T {
    let (n, y0, y1) = reduce_pio2(x);
    let q = n + T::c(cos_shift);
    let s = kernel_sin(y0, y1);
    let c = kernel_cos(y0, y1);
    let v = T::select(T::int_bit(q, 0), c, s);
    T::select(T::int_bit(q, 1), -v, v)
}

/// (sin x, cos x) from one argument reduction and one evaluation of each polynomial:
/// [`sin`] and [`cos`] bit for bit.
#[inline(always)]
pub fn sin_cos_pair<T: KernelReal>(x: T) -> (T, T) {
    let (n, y0, y1) = reduce_pio2(x);
    let s = kernel_sin(y0, y1);
    let c = kernel_cos(y0, y1);
    let by_quadrant = |q: T| {
        let v = T::select(T::int_bit(q, 0), c, s);
        T::select(T::int_bit(q, 1), -v, v)
    };
    let (vs, vc) = (by_quadrant(n), by_quadrant(n + T::one()));
    let big = x.abs().gt(T::c(TRIG_MAX));
    if T::any(big) {
        (
            T::select(big, x.map_where(big, f64::sin), vs),
            T::select(big, x.map_where(big, f64::cos), vc),
        )
    } else {
        (vs, vc)
    }
}

/// sin x.
#[inline(always)]
pub fn sin<T: KernelReal>(x: T) -> T {
    let v = sin_cos(x, 0.0);
    let big = x.abs().gt(T::c(TRIG_MAX));
    if T::any(big) {
        T::select(big, x.map_where(big, f64::sin), v)
    } else {
        v
    }
}

/// cos x.
#[inline(always)]
pub fn cos<T: KernelReal>(x: T) -> T {
    let v = sin_cos(x, 1.0);
    let big = x.abs().gt(T::c(TRIG_MAX));
    if T::any(big) {
        T::select(big, x.map_where(big, f64::cos), v)
    } else {
        v
    }
}

/// What [`exp_f32`] and [`sin_cos_f32`] need beyond [`Real`]: the f32 lane types and `f32`
/// itself.
pub trait KernelF32: Real {
    /// 2^k for integer-valued k in [−126, 127] (exact), from exponent bits.
    fn pow2i_f32(k: Self) -> Self;
    /// self·a + b with one rounding (a fused multiply-add).
    fn mul_add_f32(self, a: Self, b: Self) -> Self;
    /// Where integer-valued n (|n| < 2^22) has bit `b` (0 or 1) of its two's complement set.
    fn int_bit_f32(n: Self, b: u32) -> Self::Mask;
}

/// Bit `b` of integer-valued n (|n| < 2^22) in two's complement: the low bits of the
/// mantissa of n + 1.5·2^23.
#[inline(always)]
pub fn int_bit_f32_bits(n: f32, b: u32) -> bool {
    ((n + TO_INT_F32 as f32).to_bits() >> b) & 1 == 1
}

/// Largest |x| that [`sin_cos_f32`] reduces (below 2^16 π/2, where j·PIO2_F32[0] is exact
/// and the three-part reduction holds its accuracy); the f32 lanes take larger arguments
/// to the f64 kernels.
pub const TRIG_MAX_F32: f64 = 65_536.0;
/// 2/π.
const TWO_OVER_PI: f64 = std::f64::consts::FRAC_2_PI;
/// π/2 in three f32 parts (Cephes' `sinf` DP1..DP3 doubled), the first two short enough
/// that j·part is exact for the j of [`TRIG_MAX_F32`].
const PIO2_F32: [f64; 3] = [
    1.570_312_5,
    4.837_512_969_970_703e-4,
    7.549_789_954_891_882e-8,
];
/// Cephes' `sinf` polynomial on [−π/4, π/4]: sin y ≈ y + y z (S0 + z (S1 + z S2)), z = y².
const SIN_F32: [f64; 3] = [-1.666_665_461_1e-1, 8.332_160_873_6e-3, -1.951_529_589_1e-4];
/// Cephes' `cosf` polynomial: cos y ≈ 1 − z/2 + z² (C0 + z (C1 + z C2)).
const COS_F32: [f64; 3] = [
    4.166_664_568_298_827e-2,
    -1.388_731_625_493_765e-3,
    2.443_315_711_809_948e-5,
];

/// (sin x, cos x) in f32 for the f32 lane types (and `crate::real::scalar::LaneF32`), for
/// |x| ≤ [`TRIG_MAX_F32`]: the reduction x = j π/2 + y (Cody–Waite, three parts) and the
/// polynomials of Cephes' `sinf` and `cosf` with fused multiply-adds, the quadrant by
/// selects: the sincos of the WGSL kernels (`shaders/common.wgsl`), within 2 ulp of the
/// correctly rounded result, or 2⁻²⁴ absolute where the result is below 1 (`tests`). What
/// the caller does above the bound is its own (the f32 lanes take the f64 kernels there).
#[inline(always)]
pub fn sin_cos_f32<T: KernelF32>(x: T) -> (T, T) {
    let j = x.mul_add_f32(T::c(TWO_OVER_PI), T::c(TO_INT_F32)) - T::c(TO_INT_F32);
    let y = (-j).mul_add_f32(T::c(PIO2_F32[0]), x);
    let y = (-j).mul_add_f32(T::c(PIO2_F32[1]), y);
    let y = (-j).mul_add_f32(T::c(PIO2_F32[2]), y);
    let z = y * y;
    let ps = z
        .mul_add_f32(T::c(SIN_F32[2]), T::c(SIN_F32[1]))
        .mul_add_f32(z, T::c(SIN_F32[0]));
    let sp = (y * z).mul_add_f32(ps, y);
    let pc = z
        .mul_add_f32(T::c(COS_F32[2]), T::c(COS_F32[1]))
        .mul_add_f32(z, T::c(COS_F32[0]));
    let cp = (z * z).mul_add_f32(pc, z.mul_add_f32(T::c(-0.5), T::one()));
    let by_quadrant = |q: T| {
        let v = T::select(T::int_bit_f32(q, 0), cp, sp);
        T::select(T::int_bit_f32(q, 1), -v, v)
    };
    (by_quadrant(j), by_quadrant(j + T::one()))
}

/// 1.5·2^23: adding and subtracting it rounds an f32 to an integer (|x| < 2^22).
const TO_INT_F32: f64 = 12_582_912.0;
/// e^x overflows above this in f32 (e^88.73 > f32::MAX); clamping keeps k ≤ 128.
const EXP_F32_HI: f64 = 89.0;
/// Every argument below this gives 0 (k < −125 there).
const EXP_F32_LO: f64 = -104.0;
/// ln 2 in two f32 parts, the first with 9 significant bits (Cephes' `expf`).
const EXP_F32_LN2_HI: f64 = 0.693_359_375;
const EXP_F32_LN2_LO: f64 = -2.121_944_4e-4;
/// P(r) ≈ (e^r − 1 − r)/r² on |r| ≤ ln2/2 (Cephes' `expf`, degree 5), Horner's scheme.
const EXP_F32_P: [f64; 6] = [
    1.987_569_15e-4,
    1.398_199_950_7e-3,
    8.333_451_907_3e-3,
    4.166_579_589_4e-2,
    1.666_666_545_9e-1,
    5.000_000_120_1e-1,
];
/// log₂ of [`FLUSH_TINY_F32`], the one place where the f32 lanes' flush bound is chosen.
const FLUSH_TINY_LOG2: i32 = -40;
/// [`Real::flush_tiny`]'s bound, 2⁻⁴⁰: a product of three values at or above it is normal
/// in f32 (2⁻¹²⁰ > 2⁻¹²⁶), and a value below it is under 2⁻¹⁶ ulp of any value of order 1.
pub const FLUSH_TINY_F32: f64 = 1.0 / (1u64 << -FLUSH_TINY_LOG2) as f64;

/// The smallest k for which [`exp_f32`] gives y·2^k: below it, 0 (y·2^k could be
/// subnormal there, and subnormal numbers are slow on some processors).
const EXP_F32_K_MIN: f64 = -125.0;

/// e^x in f32 for the f32 lane types (and `crate::real::scalar::LaneF32`, one plant with
/// their arithmetic): Cephes' `expf` reduction x = k ln2 + r and degree-5 polynomial,
/// evaluated with fused multiply-adds, y·2^k applied as (2y)·2^(k−1) so that one normal
/// factor covers k up to 128. Within 1 ulp of the correctly rounded result (`tests`); 0
/// rather than a subnormal number below about −86.6, +∞ above about 88.72; NaN stays NaN.
#[inline(always)]
pub fn exp_f32<T: KernelF32>(x: T) -> T {
    let x = T::select(x.gt(T::c(EXP_F32_HI)), T::c(EXP_F32_HI), x);
    let x = T::select(x.lt(T::c(EXP_F32_LO)), T::c(EXP_F32_LO), x);
    let k = x.mul_add_f32(T::c(std::f64::consts::LOG2_E), T::c(TO_INT_F32)) - T::c(TO_INT_F32);
    let tiny = k.lt(T::c(EXP_F32_K_MIN));
    let e = exp_f32_reduced(x, k, T::select(tiny, T::zero(), k));
    T::select(tiny, T::zero(), e)
}

/// e^x as (2y)·2^(k_pow−1) for the integer k = round(x/ln 2), y = e^r, r = x − k ln 2
/// (Cephes' `expf` reduction and polynomial); k_pow is k, or 0 where the caller replaces the
/// result (so that 2^(k_pow−1) stays normal).
#[inline(always)]
fn exp_f32_reduced<T: KernelF32>(x: T, k: T, k_pow: T) -> T {
    let r = (-k).mul_add_f32(T::c(EXP_F32_LN2_HI), x);
    let r = (-k).mul_add_f32(T::c(EXP_F32_LN2_LO), r);
    let mut p = T::c(EXP_F32_P[0]);
    for c in &EXP_F32_P[1..] {
        p = p.mul_add_f32(r, T::c(*c));
    }
    let y = p.mul_add_f32(r * r, r) + T::one();
    (y + y) * T::pow2i_f32(k_pow - T::one())
}

/// [`exp_f32`] for x ≤ 0 (or NaN) with results below 2⁻⁴⁰ taken as 0: 0 for
/// x < [`EXP_F32_CUT`], `exp_f32(x)` bit for bit from there to 0 (unspecified for x > 0).
/// The f32 lanes' e^(−z²/2) ([`Real::exp_nonpositive_flushed`]): the networks' products of
/// such factors then stay normal (see [`FLUSH_TINY_F32`]). Cheaper than `exp_f32`, which
/// clamps both ends and tests k: here one compare serves the clamp and the result's select
/// (the clamp keeps every intermediate of a cut lane normal).
#[inline(always)]
pub fn exp_f32_cut<T: KernelF32>(x: T) -> T {
    let cut = x.lt(T::c(EXP_F32_CUT));
    let x = T::select(cut, T::c(EXP_F32_CUT), x);
    let k = x.mul_add_f32(T::c(std::f64::consts::LOG2_E), T::c(TO_INT_F32)) - T::c(TO_INT_F32);
    let e = exp_f32_reduced(x, k, k);
    T::select(cut, T::zero(), e)
}

/// −40 ln 2 (ln of [`FLUSH_TINY_F32`]), below which [`exp_f32_cut`] is 0 (e^x < 2⁻⁴⁰ there;
/// as f32, −27.725887).
pub const EXP_F32_CUT: f64 = FLUSH_TINY_LOG2 as f64 * std::f64::consts::LN_2;

/// 2^k by its exponent bits, for integer-valued k in [−126, 127] (f32).
#[inline(always)]
pub fn pow2i_f32_bits(k: f32) -> f32 {
    const TO_INT: f32 = TO_INT_F32 as f32;
    let biased = (k + (127.0 + TO_INT))
        .to_bits()
        .wrapping_sub(TO_INT.to_bits());
    f32::from_bits(biased << 23)
}

impl KernelF32 for f32 {
    #[inline(always)]
    fn pow2i_f32(k: f32) -> f32 {
        pow2i_f32_bits(k)
    }
    #[inline(always)]
    fn int_bit_f32(n: f32, b: u32) -> bool {
        int_bit_f32_bits(n, b)
    }
    #[inline(always)]
    fn mul_add_f32(self, a: f32, b: f32) -> f32 {
        f32::mul_add(self, a, b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Distance in units in the last place (0 when both are the same NaN-or-number).
    fn ulps(a: f64, b: f64) -> u64 {
        if a == b || (a.is_nan() && b.is_nan()) {
            return 0;
        }
        let key = |x: f64| {
            let i = x.to_bits() as i64;
            if i < 0 {
                i64::MIN - i
            } else {
                i
            }
        };
        key(a).abs_diff(key(b))
    }

    /// Worst ulp distance from the standard library over `n` arguments from `gen`, and the
    /// fraction of results that are bit-identical to it.
    fn worst(
        f: fn(f64) -> f64,
        g: fn(f64) -> f64,
        n: usize,
        gen: &mut dyn FnMut() -> f64,
    ) -> (u64, f64, f64) {
        let (mut w, mut at, mut same) = (0, 0.0, 0);
        for _ in 0..n {
            let x = gen();
            let d = ulps(f(x), g(x));
            same += (d == 0) as usize;
            if d > w {
                (w, at) = (d, x);
            }
        }
        (w, at, same as f64 / n as f64)
    }

    /// What every exp kernel must give: within 1 ulp of the standard library over random
    /// arguments (`samples` from each range, seeded by `seed`) and the exact special values;
    /// then, with `flush` None, gradual underflow (subnormal results within 1 ulp too), or
    /// with `flush` Some(x₀), 0 below x₀ and within 1 ulp above it.
    fn assert_exp_kernel(
        name: &str,
        f: fn(f64) -> f64,
        seed: u64,
        samples: usize,
        flush: Option<f64>,
    ) {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let lowest = flush.map_or(-745.0, |x0| x0 + 1e-9);
        for (lo, hi) in [(lowest, 709.7), (-1.0, 1.0), (-40.0, 0.0), (-1e-8, 1e-8)] {
            let (w, at, same) = worst(f, f64::exp, samples, &mut || rng.gen_range(lo..hi));
            eprintln!("{name} on [{lo}, {hi}]: worst {w} ulp at {at:e}, {same:.4} identical");
            assert!(w <= 1, "{name}({at:e}): {w} ulp from the standard library");
        }
        for (x, want) in [
            (0.0, 1.0),
            (-0.0, 1.0),
            (f64::INFINITY, f64::INFINITY),
            (f64::NEG_INFINITY, 0.0),
            (709.8, f64::INFINITY),
            (-746.0, 0.0),
            (-1e300, 0.0),
        ] {
            assert_eq!(f(x), want, "{name}({x})");
        }
        assert!(f(f64::NAN).is_nan(), "{name}(NaN)");
        let within = |x: f64| {
            let (a, b) = (f(x), f64::exp(x));
            assert!(
                ulps(a, b) <= 1,
                "{name}({x}) = {a:e}, standard library {b:e}"
            );
        };
        within(709.78);
        match flush {
            // Gradual underflow: subnormal results agree with the standard library.
            None => [-708.5, -710.0, -720.3, -744.0, -745.1]
                .into_iter()
                .for_each(within),
            Some(x0) => {
                for x in [x0 - 1e-9, x0 - 0.4, -710.0, -720.3, -744.0, -745.1] {
                    assert_eq!(f(x), 0.0, "{name}({x}), below the flush at {x0}");
                }
                [x0 + 1e-9, x0 + 0.3, -707.0, -700.0]
                    .into_iter()
                    .for_each(within);
                assert!(
                    f(x0 + 1e-9) >= f64::MIN_POSITIVE,
                    "{name} above the flush is normal"
                );
            }
        }
    }

    #[test]
    fn exp_within_one_ulp() {
        assert_exp_kernel("exp", exp::<f64>, 1, 400_000, None);
        assert!(ulps(exp::<f64>(1.0), std::f64::consts::E) <= 1);
        assert_eq!(exp::<f64>(709.78), f64::exp(709.78));
    }

    #[test]
    fn exp_fma_within_one_ulp() {
        assert_exp_kernel("exp_fma", exp_fma::<f64>, 3, 200_000, Some(EXP_FMA_FLUSH));
    }

    /// Distance in f32 units in the last place.
    fn ulps_f32(a: f32, b: f32) -> u64 {
        if a == b || (a.is_nan() && b.is_nan()) {
            return 0;
        }
        let key = |x: f32| {
            let i = x.to_bits() as i32 as i64;
            if i < 0 {
                i64::from(i32::MIN) - i
            } else {
                i
            }
        };
        key(a).abs_diff(key(b))
    }

    /// The f32 lanes' exp: within [`EXP_F32_ULPS`] of e^x rounded to f32 (from f64's exp,
    /// correctly rounded for all but a vanishing fraction of f32 arguments), 0 below the
    /// flush, +∞ above f32's range, and the special values.
    #[test]
    fn exp_f32_within_one_ulp() {
        /// The tolerance of the f32 lanes' exp, in f32 ulp.
        const EXP_F32_ULPS: u64 = 1;
        let mut rng = rand_pcg::Pcg64::seed_from_u64(4);
        // Where e^x is normal in f32 and k ≥ −125: x ≥ −125.5 ln 2 ≈ −86.99 is enough.
        let flush = (EXP_F32_K_MIN - 0.5) * std::f64::consts::LN_2;
        for (lo, hi) in [
            (flush as f32 + 1e-4, 88.7),
            (-1.0, 1.0),
            (-12.0, 0.0),
            (-1e-6, 1e-6),
        ] {
            let (mut w, mut at) = (0, 0.0f32);
            for _ in 0..400_000 {
                let x: f32 = rng.gen_range(lo..hi);
                let d = ulps_f32(exp_f32::<f32>(x), (x as f64).exp() as f32);
                if d > w {
                    (w, at) = (d, x);
                }
            }
            eprintln!("exp_f32 on [{lo}, {hi}]: worst {w} ulp at {at:e}");
            assert!(
                w <= EXP_F32_ULPS,
                "exp_f32({at:e}) = {:e}: {w} ulp from {:e}",
                exp_f32::<f32>(at),
                (at as f64).exp() as f32
            );
        }
        for (x, want) in [
            (0.0f32, 1.0f32),
            (-0.0, 1.0),
            (f32::INFINITY, f32::INFINITY),
            (f32::NEG_INFINITY, 0.0),
            (88.8, f32::INFINITY),
            (-88.0, 0.0),
            (-1e30, 0.0),
        ] {
            assert_eq!(exp_f32::<f32>(x), want, "exp_f32({x})");
        }
        assert!(exp_f32::<f32>(f32::NAN).is_nan(), "exp_f32(NaN)");
        let top = exp_f32::<f32>(88.72);
        assert!(
            top.is_finite() && ulps_f32(top, (88.72f32 as f64).exp() as f32) <= EXP_F32_ULPS,
            "exp_f32(88.72) = {top:e}"
        );
        let low = exp_f32::<f32>(flush as f32 + 1e-4);
        assert!(
            low >= f32::MIN_POSITIVE,
            "exp_f32 above the flush is normal: {low:e}"
        );
    }

    /// `exp_f32_cut`: `exp_f32` bit for bit on [−40 ln 2, 0], 0 below, NaN kept, and
    /// never below 2⁻⁴⁰ by more than an ulp where it is not 0.
    #[test]
    fn exp_f32_cut_is_exp_f32_above_the_cut_and_0_below() {
        assert_eq!(FLUSH_TINY_F32, 2f64.powi(-40), "FLUSH_TINY_F32");
        let cut = EXP_F32_CUT as f32;
        let mut rng = rand_pcg::Pcg64::seed_from_u64(5);
        for i in 0..400_000 {
            let x: f32 = match i % 3 {
                0 => rng.gen_range(cut..=0.0),
                1 => rng.gen_range(-200.0..cut),
                _ => cut + rng.gen_range(-4i32..=4) as f32 * 2e-6,
            };
            let got = exp_f32_cut::<f32>(x);
            let want = if x < cut { 0.0 } else { exp_f32::<f32>(x) };
            assert_eq!(
                got.to_bits(),
                want.to_bits(),
                "exp_f32_cut({x:e}) = {got:e}, want {want:e}"
            );
            assert!(
                got == 0.0 || got >= FLUSH_TINY_F32 as f32 * (1.0 - f32::EPSILON),
                "exp_f32_cut({x:e}) = {got:e} is below 2^-40"
            );
        }
        for x in [f32::NEG_INFINITY, -1e30, f32::MIN] {
            assert_eq!(exp_f32_cut::<f32>(x).to_bits(), 0, "exp_f32_cut({x:e})");
        }
        assert_eq!(exp_f32_cut::<f32>(-0.0), 1.0, "exp_f32_cut(-0)");
        assert!(exp_f32_cut::<f32>(f32::NAN).is_nan(), "exp_f32_cut(NaN)");
    }

    #[test]
    fn sin_cos_pair_is_sin_and_cos_bit_for_bit() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(12);
        let canonical = |y: f64| if y.is_nan() { f64::NAN } else { y }.to_bits();
        let specials = [0.0, -0.0, f64::NAN, f64::INFINITY, -3e6, TRIG_MAX, 1e300];
        let randoms = (0..200_000).map(|i| {
            let r: f64 = rng.gen_range(-1.0..1.0);
            r * [4.0, 100.0, TRIG_MAX, 4.0 * TRIG_MAX][i % 4]
        });
        for x in specials.into_iter().chain(randoms) {
            let (want_s, want_c) = (sin::<f64>(x), cos::<f64>(x));
            for (name, (s, c)) in [
                ("sin_cos_pair", sin_cos_pair::<f64>(x)),
                ("f64 sin_cos", <f64 as Real>::sin_cos(x)),
            ] {
                assert_eq!(
                    canonical(s),
                    canonical(want_s),
                    "{name}({x:e}).0 {s:e}, sin {want_s:e}"
                );
                assert_eq!(
                    canonical(c),
                    canonical(want_c),
                    "{name}({x:e}).1 {c:e}, cos {want_c:e}"
                );
            }
        }
    }

    /// `sin_cos_f32` against the correctly rounded f32 results (f64 sin and cos rounded)
    /// over the range it reduces: within 2 ulp, or 2⁻²⁴ absolute where the result is small
    /// (the reduction's absolute error then dominates).
    #[test]
    fn sin_cos_f32_within_two_ulp() {
        let ulps32 = |a: f32, b: f32| {
            let key = |x: f32| {
                let i = x.to_bits() as i32;
                if i < 0 {
                    i32::MIN as i64 - i as i64
                } else {
                    i as i64
                }
            };
            key(a).abs_diff(key(b))
        };
        let mut rng = rand_pcg::Pcg64::seed_from_u64(32);
        for (lo, hi) in [
            (-1e-3, 1e-3),
            (-4.0, 4.0),
            (-100.0, 100.0),
            (-TRIG_MAX_F32, TRIG_MAX_F32),
        ] {
            let mut worst = (0u64, 0.0f64, 0.0f32);
            for i in 0..400_000 {
                let x = if i < 2000 {
                    // Near multiples of π/2, where the reduction cancels.
                    let k = rng.gen_range(-(lo.abs().min(1e4) as i64)..=(hi.min(1e4) as i64));
                    (k as f64 * std::f64::consts::FRAC_PI_2) as f32
                } else {
                    rng.gen_range(lo..hi) as f32
                };
                let (s, c) = sin_cos_f32::<f32>(x);
                for (name, got, want) in [
                    ("sin", s, f64::from(x).sin()),
                    ("cos", c, f64::from(x).cos()),
                ] {
                    let u = ulps32(got, want as f32);
                    let abs = (f64::from(got) - want).abs();
                    assert!(
                        u <= 2 || abs <= 1.0 / 16_777_216.0,
                        "{name}({x:e}) = {got:e}, correctly rounded {:e}: {u} ulp, {abs:e} absolute",
                        want as f32
                    );
                    if u > worst.0 {
                        worst = (u, abs, x);
                    }
                }
            }
            eprintln!(
                "sin_cos_f32 on [{lo}, {hi}]: worst {} ulp ({:e} absolute) at {:e}",
                worst.0, worst.1, worst.2
            );
        }
    }

    #[test]
    fn sin_cos_within_one_ulp() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(2);
        for (lo, hi) in [
            (-1e-6, 1e-6),
            (-4.0, 4.0),
            (-100.0, 100.0),
            (-TRIG_MAX, TRIG_MAX),
        ] {
            for (name, f, g) in [
                (
                    "sin",
                    sin::<f64> as fn(f64) -> f64,
                    f64::sin as fn(f64) -> f64,
                ),
                ("cos", cos::<f64>, f64::cos),
            ] {
                let (w, at, same) = worst(f, g, 400_000, &mut || rng.gen_range(lo..hi));
                eprintln!("{name} on [{lo}, {hi}]: worst {w} ulp at {at:e}, {same:.4} identical");
                assert!(w <= 1, "{name}({at:e}): {w} ulp from the standard library");
            }
        }
        // Near multiples of π/2, where the reduction cancels.
        for k in (1..2000).chain((1..600).map(|i| i * 1111)) {
            let x = k as f64 * std::f64::consts::FRAC_PI_2;
            for x in [
                x,
                f64::from_bits(x.to_bits() + 1),
                f64::from_bits(x.to_bits() - 1),
            ] {
                assert!(ulps(sin::<f64>(x), x.sin()) <= 1, "sin({x:e})");
                assert!(ulps(cos::<f64>(x), x.cos()) <= 1, "cos({x:e})");
            }
        }
        // Beyond the reduction's range: the standard library itself.
        for x in [2e6, -3.5e7, 1e300] {
            assert_eq!(sin::<f64>(x), x.sin());
            assert_eq!(cos::<f64>(x), x.cos());
        }
        assert!(sin::<f64>(f64::NAN).is_nan() && cos::<f64>(f64::INFINITY).is_nan());
        assert_eq!(sin::<f64>(0.0), 0.0);
        assert_eq!(cos::<f64>(0.0), 1.0);
    }
}
