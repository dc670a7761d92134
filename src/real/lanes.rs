//! Vectors with one plant per lane, implementing [`Real`](super::Real) so that the closed
//! loop runs on them unchanged:
//!
//! - [`avx512::F64x8`]: eight f64 lanes in one AVX-512 register (`__m512d`);
//! - [`avx2::F64x4`]: four f64 lanes in one AVX2 register (`__m256d`), and [`avx2::F64x8`]
//!   in two;
//! - [`avx2::F32x8`]: eight f32 lanes in one AVX2 register (`__m256`);
//! - [`portable::F64x4`], [`portable::F64x8`], [`portable::F32x8`]: plain arrays with
//!   element-wise loops, for processors without AVX2 (and other architectures).
//!
//! The x86 types keep their lanes in `core::arch` register types, so that each element-wise
//! loop becomes one vector instruction in LLVM's IR. Plain arrays vectorise well in small
//! functions but not in the closed loop: there LLVM's loop vectorizer also sees the per-lane
//! scalar code inside the model's loops over network inputs and state entries, vectorises
//! *those* loops instead (gathers and 8×8 transposes), and the result was barely faster than
//! the scalar path (docs/performance.md). Crates such as `wide` or `simba` choose their
//! implementation by compile-time `cfg(target_feature)`, which a run-time dispatched function
//! does not change, so in a portable build they use SSE2 even inside an AVX-512 function.
//!
//! Every operation is the IEEE element-wise one (+, −, ×, ÷, √, |x|, −x, fused
//! multiply-add, ordered comparisons, blends); [`super::Real::madd`] is a fused
//! multiply-add and [`super::Real::CONTRACTS`] holds (the regrouped adaptation laws), as in
//! the scalar twins. In f64, sin/cos are the shared
//! [`super::kernels`] and exp is [`super::kernels::exp_fma`] (as
//! [`super::kernels::exp_fma_with`], its constants read from a table, and without the
//! overflow handling for the networks' non-positive arguments,
//! [`super::Real::exp_nonpositive`]), so lane j of a result is bit-identical to the
//! [`super::scalar::LaneF64`] computation on lane j of the arguments, whatever the width and
//! the instruction set (and within 1 ulp of `f64`'s exp). In f32, exp is
//! [`super::kernels::exp_f32`] and sin/cos are [`super::kernels::sin_cos_f32`] (the f64
//! kernels rounded to f32 beyond its range), bit-identical to [`super::scalar::LaneF32`];
//! and there, alone, [`super::Real::flush_tiny`] and
//! [`super::Real::exp_nonpositive_flushed`] take values below 2⁻⁴⁰ in the networks' products
//! as 0, which keeps every intermediate normal (a subnormal result costs a microcode assist
//! for the whole vector: docs/performance.md, "Eighth pass").
//!
//! Safety: the intrinsics of [`avx512`] and [`avx2`] need their instruction sets at run time;
//! both modules are private to the crate for that reason.
//! Values of those types are only operated on inside the lane loop of `crate::sim::lanes`,
//! which creates them only after [`Isa::available`] has confirmed the instruction set;
//! constructing a value ([`Real::c`](super::Real::c), [`Lanes::set_lane`]) uses no intrinsic.

use super::{Real, Scalar};

#[macro_use]
mod elementwise;

/// Lanes as plain arrays: any processor (see [`super::lanes`] for their limits).
pub mod portable {
    use crate::real::scalar::{LaneF32, LaneF64};
    lane_type!(
        F64x4,
        M4,
        4,
        f64,
        [f64; 4],
        super::Isa::Portable,
        LaneF64,
        "Four f64 lanes in an array."
    );
    lane_math!(f64, F64x4, M4, 4, false);
    lane_type!(
        F64x8,
        M8,
        8,
        f64,
        [f64; 8],
        super::Isa::Portable,
        LaneF64,
        "Eight f64 lanes in an array."
    );
    lane_math!(f64, F64x8, M8, 8, false);
    lane_type!(
        F32x8,
        M8f,
        8,
        f32,
        [f32; 8],
        super::Isa::Portable,
        LaneF32,
        "Eight f32 lanes in an array."
    );
    lane_math!(f32, F32x8, M8f, 8, F64x8);
}

/// Lanes kept in AVX register types, computed with AVX2.
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx2 {
    use crate::real::scalar::{LaneF32, LaneF64};
    lane_type!(
        F64x4,
        M4,
        4,
        f64,
        core::arch::x86_64::__m256d,
        super::Isa::Avx2,
        LaneF64,
        "Four f64 lanes in one `ymm` register."
    );
    lane_math!(f64, F64x4, M4, 4, true);
    lane_type!(
        F64x8,
        M8,
        8,
        f64,
        [core::arch::x86_64::__m256d; 2],
        super::Isa::Avx2,
        LaneF64,
        "Eight f64 lanes in two `ymm` registers."
    );
    lane_math!(f64, F64x8, M8, 8, true);
    lane_type!(
        F32x8,
        M8f,
        8,
        f32,
        core::arch::x86_64::__m256,
        super::Isa::Avx2,
        LaneF32,
        "Eight f32 lanes in one `ymm` register."
    );
    lane_math!(f32, F32x8, M8f, 8, F64x8);
}

/// Eight lanes kept in an AVX-512 register type, computed with AVX-512.
#[cfg(target_arch = "x86_64")]
pub(crate) mod avx512 {
    use crate::real::scalar::LaneF64;
    lane_type!(
        F64x8,
        M8,
        8,
        f64,
        core::arch::x86_64::__m512d,
        super::Isa::Avx512,
        LaneF64,
        "Eight f64 lanes in one `zmm` register."
    );
    lane_math!(f64, F64x8, M8, 8, false);
}

/// Instruction set a lane type is computed with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Isa {
    /// The baseline instruction set of the build (SSE2 on x86-64).
    Portable,
    /// AVX2 and FMA (used only where the code asks for a fused multiply-add: Rust does not
    /// contract a·b + c).
    Avx2,
    /// AVX-512 F/DQ/VL/BW.
    Avx512,
}

impl Isa {
    /// Whether this processor runs code compiled for `self`.
    pub fn available(self) -> bool {
        match self {
            Isa::Portable => true,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2 => {
                std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
            }
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512 => {
                Isa::Avx2.available()
                    && std::is_x86_feature_detected!("avx512f")
                    && std::is_x86_feature_detected!("avx512dq")
                    && std::is_x86_feature_detected!("avx512vl")
                    && std::is_x86_feature_detected!("avx512bw")
            }
            #[cfg(not(target_arch = "x86_64"))]
            _ => false,
        }
    }

    /// Name used in device strings.
    pub fn name(self) -> &'static str {
        match self {
            Isa::Portable => "portable",
            Isa::Avx2 => "AVX2",
            Isa::Avx512 => "AVX-512",
        }
    }
}

/// A vector of lanes as the lane run loop sees it (beyond [`Real`]).
pub trait Lanes: Real {
    /// Number of lanes.
    const N: usize;
    /// The instruction set its operations need.
    const ISA: Isa;
    /// One plant computed as one lane computes it, bit for bit
    /// ([`LaneF64`](super::scalar::LaneF64) or [`LaneF32`](super::scalar::LaneF32)).
    type Twin: Scalar;
    /// Lane j (widened to f64, exactly).
    fn lane(&self, j: usize) -> f64;
    /// Sets lane j (rounded to the lane's precision, exact for values of it).
    fn set_lane(&mut self, j: usize, v: f64);
    /// Lane j of a mask.
    fn mask_lane(m: Self::Mask, j: usize) -> bool;
    /// Where any value of `plant` (the 24 plant and filter states, bounded by `bound`) or of
    /// `rest` (only required to be finite) is not a sane trajectory: lane by lane
    /// `!v.is_finite() || |v| > bound` over `plant`, `!v.is_finite()` over `rest`.
    fn insane(plant: &[Self], rest: &[&[Self]], bound: f64) -> Self::Mask;
}

/// The scalar kernel of `f` on each lane where `m` holds, else the lane itself (the slow
/// path of [`KernelReal::map_where`], shared by the lane types).
#[inline(never)]
#[cold]
fn map_lanes<const N: usize>(mut v: [f64; N], m: [bool; N], f: fn(f64) -> f64) -> [f64; N] {
    for i in 0..N {
        if m[i] {
            v[i] = f(v[i]);
        }
    }
    v
}

#[cfg(test)]
mod tests;
