//! Planar 3R arm in a vertical plane: inertia M(q), Coriolis/centrifugal vector C(q,q̇)q̇,
//! gravity G(q) and potential energy (closed-loop.md §1).
//!
//! q1 is measured from the horizontal, q2 and q3 are relative angles. The same code serves
//! the nominal arm (inside the controller) and the actual arm (inside the plant).

use super::params::ArmParams;
use crate::real::Real;

/// Constants of one arm, precomputed from its masses, lengths and inertias.
#[derive(Clone, Copy, Debug)]
pub struct ArmCoeffs<T> {
    /// d1..d6 of closed-loop.md §1 (kg m²).
    pub d: [T; 6],
    /// Gravity coefficients: g(m1/2+m2+m3)a1, g(m2/2+m3)a2, g(m3/2)a3 (N m).
    pub gc: [T; 3],
    /// Viscous friction diagonal F (N m s/rad).
    pub friction: [T; 3],
}

/// Trigonometric functions of q shared by the nominal and the actual arm.
#[derive(Clone, Copy, Debug)]
pub struct ArmTrig<T> {
    /// cos q2, cos q3, cos(q2+q3).
    pub c2: T,
    /// cos q3.
    pub c3: T,
    /// cos(q2+q3).
    pub c23: T,
    /// sin q2.
    pub s2: T,
    /// sin q3.
    pub s3: T,
    /// sin(q2+q3).
    pub s23: T,
    /// cos q1, cos(q1+q2), cos(q1+q2+q3): absolute link angles.
    pub ca: [T; 3],
    /// sin of the absolute link angles (for the potential energy).
    pub sa: [T; 3],
}

impl<T: Real> ArmTrig<T> {
    /// Evaluates the functions of q once. The reference types take the sine and cosine of
    /// each of the six angles; the lane arithmetic ([`Real::CONTRACTS`]) takes those of q1,
    /// q2 and q3 and builds the sums' from them by the angle-addition formulas (each a
    /// product and a fused multiply-add: the same values in exact arithmetic, within a few
    /// units in the last place of 1 in floating point), three `sin_cos` where the reference
    /// takes six (docs/performance.md, "Twelfth pass").
    #[inline(always)]
    pub fn new(q: &[T; 3]) -> Self {
        T::scope(
            "arm_trig",
            0,
            #[inline(always)]
            || {
                let (s2, c2) = q[1].sin_cos();
                let (s3, c3) = q[2].sin_cos();
                let (s1, c1) = q[0].sin_cos();
                let ((s23, c23), (s12, c12), (s123, c123)) = if T::CONTRACTS {
                    // sin(a + b) = sin a cos b + cos a sin b, cos(a + b) = cos a cos b −
                    // sin a sin b; q1 + q2 + q3 as q1 + (q2 + q3).
                    #[inline(always)]
                    fn add<T: Real>((sa, ca): (T, T), (sb, cb): (T, T)) -> (T, T) {
                        (sa.madd(cb, ca * sb), ca.madd(cb, -(sa * sb)))
                    }
                    let sc23 = add((s2, c2), (s3, c3));
                    (sc23, add((s1, c1), (s2, c2)), add((s1, c1), sc23))
                } else {
                    let q23 = q[1] + q[2];
                    let q12 = q[0] + q[1];
                    let q123 = q12 + q[2];
                    (q23.sin_cos(), q12.sin_cos(), q123.sin_cos())
                };
                Self {
                    c2,
                    c3,
                    c23,
                    s2,
                    s3,
                    s23,
                    ca: [c1, c12, c123],
                    sa: [s1, s12, s123],
                }
            },
        )
    }
}

impl<T: Real> ArmCoeffs<T> {
    /// Precomputes the constants of an arm.
    pub fn new(p: &ArmParams) -> Self {
        let [m1, m2, m3] = p.mass;
        let [a1, a2, a3] = p.length;
        let [i1, i2, i3] = p.inertia;
        let d = [
            ((m1 / 4.0 + m2 + m3) * a1 * a1 + i1) / 2.0,
            ((m2 / 4.0 + m3) * a2 * a2 + i2) / 2.0,
            (m3 * a3 * a3 / 4.0 + i3) / 2.0,
            (m2 / 2.0 + m3) * a1 * a2,
            m3 * a1 * a3 / 2.0,
            m3 * a2 * a3 / 2.0,
        ];
        let g = p.gravity;
        let gc = [
            g * (m1 / 2.0 + m2 + m3) * a1,
            g * (m2 / 2.0 + m3) * a2,
            g * (m3 / 2.0) * a3,
        ];
        Self {
            d: d.map(T::c),
            gc: gc.map(T::c),
            friction: p.friction.map(T::c),
        }
    }

    /// Visits every coefficient, field by field in declaration order (see
    /// [`crate::sim::closed_loop::ClosedLoop::coeffs`]).
    pub fn visit(&mut self, f: &mut dyn FnMut(&'static str, &mut [T])) {
        f("d", &mut self.d);
        f("gc", &mut self.gc);
        f("friction", &mut self.friction);
    }

    /// An arm whose coefficients are all zero (to be filled by [`ArmCoeffs::visit`]).
    pub fn zeroed() -> Self {
        Self {
            d: [T::zero(); 6],
            gc: [T::zero(); 3],
            friction: [T::zero(); 3],
        }
    }

    /// Inertia matrix M(q) (kg m²), symmetric.
    #[inline(always)]
    pub fn mass_matrix(&self, tr: &ArmTrig<T>) -> Sym3<T> {
        T::scope(
            "mass_matrix",
            0,
            #[inline(always)]
            || {
                let [d1, d2, d3, d4, d5, d6] = self.d;
                let two = T::c(2.0);
                let m33 = two * d3;
                let m23 = m33 + d6 * tr.c3;
                let m22 = two * (d2 + d3) + two * d6 * tr.c3;
                let m13 = m33 + d5 * tr.c23 + d6 * tr.c3;
                let m12 = two * (d2 + d3) + d4 * tr.c2 + d5 * tr.c23 + two * d6 * tr.c3;
                let m11 =
                    two * (d1 + d2 + d3) + two * d4 * tr.c2 + two * d5 * tr.c23 + two * d6 * tr.c3;
                Sym3 {
                    a11: m11,
                    a12: m12,
                    a13: m13,
                    a22: m22,
                    a23: m23,
                    a33: m33,
                }
            },
        )
    }

    /// ∂M/∂q2 and ∂M/∂q3 (M does not depend on q1), as the six upper entries
    /// [11, 12, 13, 22, 23, 33].
    #[inline(always)]
    fn mass_partials(&self, tr: &ArmTrig<T>) -> ([T; 6], [T; 6]) {
        let [_, _, _, d4, d5, d6] = self.d;
        let two = T::c(2.0);
        let z = T::zero();
        let a = d4 * tr.s2;
        let b = d5 * tr.s23;
        let c = d6 * tr.s3;
        let dq2 = [-two * (a + b), -(a + b), -b, z, z, z];
        let dq3 = [-two * (b + c), -b - two * c, -(b + c), -two * c, -c, z];
        (dq2, dq3)
    }

    /// Coriolis/centrifugal vector C(q,q̇)q̇ = Ṁq̇ − ½[q̇ᵀ(∂M/∂q_k)q̇]_k (N m).
    #[inline(always)]
    pub fn coriolis(&self, tr: &ArmTrig<T>, qd: &[T; 3]) -> [T; 3] {
        T::scope(
            "coriolis",
            0,
            #[inline(always)]
            || {
                let (p2, p3) = self.mass_partials(tr);
                let a2 = sym_mul(&p2, qd);
                let a3 = sym_mul(&p3, qd);
                // Ṁq̇ = (∂M/∂q2 q̇2 + ∂M/∂q3 q̇3) q̇
                let mdot_qd = [
                    a2[0] * qd[1] + a3[0] * qd[2],
                    a2[1] * qd[1] + a3[1] * qd[2],
                    a2[2] * qd[1] + a3[2] * qd[2],
                ];
                let half = T::c(0.5);
                let quad2 = qd[0] * a2[0] + qd[1] * a2[1] + qd[2] * a2[2];
                let quad3 = qd[0] * a3[0] + qd[1] * a3[1] + qd[2] * a3[2];
                [
                    mdot_qd[0],
                    mdot_qd[1] - half * quad2,
                    mdot_qd[2] - half * quad3,
                ]
            },
        )
    }

    /// Gravity vector G(q) (N m).
    #[inline(always)]
    pub fn gravity(&self, tr: &ArmTrig<T>) -> [T; 3] {
        T::scope(
            "gravity",
            0,
            #[inline(always)]
            || {
                let g3 = self.gc[2] * tr.ca[2];
                let g2 = self.gc[1] * tr.ca[1] + g3;
                let g1 = self.gc[0] * tr.ca[0] + g2;
                [g1, g2, g3]
            },
        )
    }

    /// Potential energy V(q) with G = ∂V/∂q (J).
    pub fn potential(&self, tr: &ArmTrig<T>) -> T {
        self.gc[0] * tr.sa[0] + self.gc[1] * tr.sa[1] + self.gc[2] * tr.sa[2]
    }

    /// Kinetic energy ½ q̇ᵀ M q̇ (J).
    pub fn kinetic(&self, tr: &ArmTrig<T>, qd: &[T; 3]) -> T {
        let mv = self.mass_matrix(tr).mul(qd);
        T::c(0.5) * (qd[0] * mv[0] + qd[1] * mv[1] + qd[2] * mv[2])
    }
}

/// The product of the symmetric matrix with upper entries `e` = [11, 12, 13, 22, 23, 33]
/// and `v`. (A function rather than a closure: a closure is compiled for the instruction set
/// of the function it is written in, which stays the baseline even when the caller is
/// inlined into a SIMD-compiled loop, and is then left as a slow out-of-line call.)
#[inline(always)]
fn sym_mul<T: Real>(e: &[T; 6], v: &[T; 3]) -> [T; 3] {
    [
        e[0] * v[0] + e[1] * v[1] + e[2] * v[2],
        e[1] * v[0] + e[3] * v[1] + e[4] * v[2],
        e[2] * v[0] + e[4] * v[1] + e[5] * v[2],
    ]
}

/// A symmetric 3×3 matrix by its six upper entries.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Sym3<T> {
    /// Entry (1, 1).
    pub a11: T,
    /// Entries (1, 2) and (2, 1).
    pub a12: T,
    /// Entries (1, 3) and (3, 1).
    pub a13: T,
    /// Entry (2, 2).
    pub a22: T,
    /// Entries (2, 3) and (3, 2).
    pub a23: T,
    /// Entry (3, 3).
    pub a33: T,
}

impl<T: Real> Sym3<T> {
    /// The full matrix, row by row.
    pub fn rows(&self) -> [[T; 3]; 3] {
        [
            [self.a11, self.a12, self.a13],
            [self.a12, self.a22, self.a23],
            [self.a13, self.a23, self.a33],
        ]
    }

    /// The product with `v`, each entry summed left to right (the order of nalgebra's
    /// matrix-vector product, which the reference path used before it was made generic).
    #[inline(always)]
    pub fn mul(&self, v: &[T; 3]) -> [T; 3] {
        [
            self.a11 * v[0] + self.a12 * v[1] + self.a13 * v[2],
            self.a12 * v[0] + self.a22 * v[1] + self.a23 * v[2],
            self.a13 * v[0] + self.a23 * v[1] + self.a33 * v[2],
        ]
    }

    /// Solves M x = b by Cholesky factorisation M = L Lᵀ, in the operation order of
    /// nalgebra's `Cholesky::new` and `solve` (column updates, then forward and backward
    /// substitution; `tests/arm.rs` checks bit equality). Where M is not positive
    /// definite (a pivot ≤ 0, impossible for positive masses) every entry is
    /// [`Real::invalid`], which the integrator reports as divergence.
    #[inline(always)]
    pub fn cholesky_solve(&self, b: &[T; 3]) -> [T; 3] {
        T::scope(
            "cholesky_solve",
            0,
            #[inline(always)]
            || {
                let zero = T::zero();
                let l11 = self.a11.sqrt();
                let l21 = self.a12 / l11;
                let l31 = self.a13 / l11;
                let a22 = self.a22 + (-l21) * l21;
                let a32 = self.a23 + (-l21) * l31;
                let l22 = a22.sqrt();
                let l32 = a32 / l22;
                let a33 = (self.a33 + (-l31) * l31) + (-l32) * l32;
                let l33 = a33.sqrt();
                // L y = b
                let y1 = b[0] / l11;
                let y2 = (b[1] - l21 * y1) / l22;
                let y3 = ((b[2] - l31 * y1) - l32 * y2) / l33;
                // Lᵀ x = y
                let x3 = y3 / l33;
                let x2 = (y2 - l32 * x3) / l22;
                let x1 = (y1 - (l21 * x2 + l31 * x3)) / l11;
                let ok = self.a11.gt(zero) & a22.gt(zero) & a33.gt(zero);
                let bad = T::invalid();
                [
                    T::select(ok, x1, bad),
                    T::select(ok, x2, bad),
                    T::select(ok, x3, bad),
                ]
            },
        )
    }
}
