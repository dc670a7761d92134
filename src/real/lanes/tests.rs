//! Each lane type's kernels and divergence test against its scalar twin's, bit for bit, on
//! every type this processor can run (f64 lanes: exp, and exp of non-positive arguments,
//! against [`crate::real::kernels::exp_fma`], the lanes' exp, sin and cos against `f64`'s;
//! f32 lanes against `LaneF32`).

use super::*;
use crate::real::scalar::{LaneF32, LaneF64};
use crate::real::{kernels, Real, Scalar};
use rand::{Rng, SeedableRng};

/// Random arguments: moderate, large, beyond the reduction's range, and special values.
fn arguments(rng: &mut impl Rng) -> f64 {
    const SPECIALS: [f64; 12] = [
        0.0,
        -0.0,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        3e6,
        -1e300,
        -745.5,
        709.9,
        5e-324,
        kernels::FLUSH_TINY_F32,
        -kernels::FLUSH_TINY_F32,
    ];
    match rng.gen_range(0..5) {
        0 => rng.gen_range(-10.0..10.0),
        // Around `flush_tiny`'s bound.
        4 => rng.gen_range(-2.0..2.0) * kernels::FLUSH_TINY_F32,
        1 => rng.gen_range(-800.0..800.0),
        2 => rng.gen_range(-2e6..2e6),
        _ => SPECIALS[rng.gen_range(0..SPECIALS.len())],
    }
}

/// Lane j of exp, sin, cos, exp of non-positive arguments, and the divergence test equal
/// the results of the lane type's scalar twin (`LaneF64`, whose exp is `exp_fma` and whose
/// sin and cos are `f64`'s, or `LaneF32`) on lane j's argument.
fn check<L: Lanes>(seed: u64) {
    type T<L> = <L as Lanes>::Twin;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    for trial in 0..5_000 {
        let mut v = L::zero();
        for j in 0..L::N {
            v.set_lane(j, arguments(&mut rng));
        }
        // −|x| (NaN stays NaN): the arguments `exp_nonpositive` is promised.
        let vn = -v.abs();
        type Pair<L> = (&'static str, fn(L) -> L, fn(T<L>) -> T<L>);
        let fs: [(Pair<L>, bool); 8] = [
            (("exp", L::exp, <T<L> as Real>::exp), false),
            (("sin", L::sin, <T<L> as Real>::sin), false),
            (("cos", L::cos, <T<L> as Real>::cos), false),
            // The pair: each of its values equals the twin's sin and cos.
            (
                ("sin_cos.0", |x| L::sin_cos(x).0, <T<L> as Real>::sin),
                false,
            ),
            (
                ("sin_cos.1", |x| L::sin_cos(x).1, <T<L> as Real>::cos),
                false,
            ),
            (
                (
                    "exp_nonpositive",
                    L::exp_nonpositive,
                    <T<L> as Real>::exp_nonpositive,
                ),
                true,
            ),
            (
                ("flush_tiny", L::flush_tiny, <T<L> as Real>::flush_tiny),
                false,
            ),
            (
                (
                    "exp_nonpositive_flushed",
                    L::exp_nonpositive_flushed,
                    <T<L> as Real>::exp_nonpositive_flushed,
                ),
                true,
            ),
        ];
        for ((name, fv, f1), nonpositive) in fs {
            let arg = if nonpositive { vn } else { v };
            let r = fv(arg);
            for j in 0..L::N {
                let x = arg.lane(j);
                // Bit for bit, except that any NaN equals any NaN (the sign and payload of a
                // NaN result depend on which operand an instruction passes through).
                let canonical = |y: f64| if y.is_nan() { f64::NAN } else { y }.to_bits();
                assert_eq!(
                    canonical(r.lane(j)),
                    canonical(f1(<T<L> as Real>::c(x)).f64()),
                    "{name}({x:e}) in lane {j} of {:?} {} (trial {trial})",
                    L::ISA,
                    <T<L> as Scalar>::NAME
                );
            }
        }
        check_sin_cos3(v, vn, &mut rng, trial);
        // The divergence test: a few values scaled into the bound's neighbourhood.
        let scaled = v * L::c(1e6 / 800.0);
        let plant = [scaled, L::c(1.0)];
        let rest = [v];
        let m = L::insane(&plant, &[&rest], 1e6);
        for j in 0..L::N {
            let (p, x) = (scaled.lane(j), v.lane(j));
            let want = !p.is_finite() || p.abs() > 1e6 || !x.is_finite();
            assert_eq!(L::mask_lane(m, j), want, "insane, lane {j}: {x}");
        }
    }
    // Finite states whose sum overflows are sane (the exact test decides such lanes); a NaN
    // or ±∞ among them is not, in its lane only.
    let huge = L::c(if <T<L> as Scalar>::NAME == "f32" {
        1e38
    } else {
        1e308
    });
    let mut rest = [huge; 9];
    rest[4].set_lane(1, f64::NAN);
    rest[8].set_lane(L::N - 1, f64::NEG_INFINITY);
    let m = L::insane(&[L::c(1.0)], &[&rest, &[-huge, huge]], 1e6);
    for j in 0..L::N {
        let want = j == 1 || j == L::N - 1;
        assert_eq!(
            L::mask_lane(m, j),
            want,
            "insane with overflowing sums, lane {j} of {:?} {}",
            L::ISA,
            <T<L> as Scalar>::NAME
        );
    }
}

/// `flush_tiny` of the scalar twins: 0 strictly below 2⁻⁴⁰ in magnitude for `LaneF32`
/// (NaN and ±∞ kept), the identity for `LaneF64`, `f64` and `f32`.
#[test]
fn flush_tiny_of_the_scalar_types() {
    let b = kernels::FLUSH_TINY_F32 as f32;
    let below = f32::from_bits(b.to_bits() - 1);
    for (x, want) in [
        (b, b),
        (-b, -b),
        (below, 0.0),
        (-below, 0.0),
        (1e-30, 0.0),
        (f32::MIN_POSITIVE / 4.0, 0.0),
        (-0.0, 0.0),
        (1.5, 1.5),
        (f32::INFINITY, f32::INFINITY),
    ] {
        let got = LaneF32(x).flush_tiny().0;
        assert_eq!(
            got.to_bits(),
            want.to_bits(),
            "LaneF32 flush_tiny({x:e}) = {got:e}"
        );
        assert_eq!(
            x.flush_tiny().to_bits(),
            x.to_bits(),
            "f32 flush_tiny({x:e})"
        );
        let d = f64::from(x) / 4.0;
        assert_eq!(
            LaneF64(d).flush_tiny().0.to_bits(),
            d.to_bits(),
            "LaneF64({d:e})"
        );
        assert_eq!(
            d.flush_tiny().to_bits(),
            d.to_bits(),
            "f64 flush_tiny({d:e})"
        );
    }
    assert!(
        LaneF32(f32::NAN).flush_tiny().0.is_nan(),
        "LaneF32 flush_tiny(NaN)"
    );
}

#[test]
fn portable_lanes_equal_scalar_bit_for_bit() {
    check::<portable::F64x4>(3);
    check::<portable::F64x8>(4);
    check::<portable::F32x8>(8);
}

#[cfg(target_arch = "x86_64")]
#[test]
fn avx2_lanes_equal_scalar_bit_for_bit() {
    if Isa::Avx2.available() {
        check::<avx2::F64x4>(5);
        check::<avx2::F64x8>(7);
        check::<avx2::F32x8>(9);
    } else {
        eprintln!("no AVX2: skipped");
    }
}

#[cfg(target_arch = "x86_64")]
#[test]
fn avx512_lanes_equal_scalar_bit_for_bit() {
    if Isa::Avx512.available() {
        check::<avx512::F64x8>(6);
    } else {
        eprintln!("no AVX-512: skipped");
    }
}

/// [`Real::sin_cos3`] of three arguments, each the same in every lane (one value, or lane
/// 0's bits in all but one lane, which takes the other zero or a random value) or not,
/// lane by lane against the twin's sin and cos: `v` and `vn` are [`check`]'s arguments.
fn check_sin_cos3<L: Lanes>(v: L, vn: L, rng: &mut impl Rng, trial: usize) {
    type T<L> = <L as Lanes>::Twin;
    let one = |x: f64| {
        let mut u = L::zero();
        for j in 0..L::N {
            u.set_lane(j, x);
        }
        u
    };
    let x0 = v.lane(0);
    let mut odd = one(x0);
    let other = if x0 == 0.0 { -x0 } else { arguments(rng) };
    odd.set_lane(rng.gen_range(0..L::N), other);
    let threes = [
        [one(x0), one(v.lane(1)), one(v.lane(L::N - 1))],
        [one(v.lane(2)), odd, one(x0)],
        [v, one(x0), vn],
    ];
    for args in threes {
        let r = L::sin_cos3(args);
        for (i, (sn, cs)) in r.into_iter().enumerate() {
            for j in 0..L::N {
                let x = <T<L> as Real>::c(args[i].lane(j));
                let canonical = |y: f64| if y.is_nan() { f64::NAN } else { y }.to_bits();
                let (s1, c1) = x.sin_cos();
                assert_eq!(
                    (canonical(sn.lane(j)), canonical(cs.lane(j))),
                    (canonical(s1.f64()), canonical(c1.f64())),
                    "sin_cos3, argument {i} = {:e} in lane {j} of {:?} {} (trial {trial})",
                    x.f64(),
                    L::ISA,
                    <T<L> as Scalar>::NAME
                );
            }
        }
    }
}
