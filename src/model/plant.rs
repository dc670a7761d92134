//! The actual EDFJ plant (closed-loop.md §2):
//!
//! ```text
//! M̄(q) q̈ = K̄m (qm − q) − C̄(q,q̇)q̇ − Ḡ(q) − F̄ q̇ − T_r(t)
//! J̄ q̈m   = H̄ i − B̄ q̇m − K̄m (qm − q) − T_a(t)
//! L̄ di/dt = u − R̄ i − K̄e q̇m − T_e(t)
//! ```

use super::arm::{ArmCoeffs, ArmTrig};
use super::params::ActualParams;
use super::signals::DistSample;
use crate::layout::*;
use crate::real::Real;

/// The actual plant's constants in precision `T`.
#[derive(Clone, Copy, Debug)]
pub struct PlantCoeffs<T> {
    /// Actual arm (M̄, C̄, Ḡ, F̄).
    pub arm: ArmCoeffs<T>,
    /// K̄m (N m/rad).
    pub km: [T; 3],
    /// 1/J̄ (1/(kg m²)).
    pub inv_j: [T; 3],
    /// B̄ (N m s/rad).
    pub b: [T; 3],
    /// H̄ (N m/A).
    pub h: [T; 3],
    /// R̄ (Ω).
    pub r: [T; 3],
    /// K̄e (V s/rad).
    pub ke: [T; 3],
    /// 1/L̄ (1/H).
    pub inv_l: [T; 3],
}

impl<T: Real> PlantCoeffs<T> {
    /// Converts the actual parameters.
    pub fn new(p: &ActualParams) -> Self {
        Self {
            arm: ArmCoeffs::new(&p.arm),
            km: p.drive.km.map(T::c),
            inv_j: p.drive.j.map(|v| T::c(1.0 / v)),
            b: p.drive.b.map(T::c),
            h: p.drive.h.map(T::c),
            r: p.drive.r.map(T::c),
            ke: p.drive.ke.map(T::c),
            inv_l: p.l.map(|v| T::c(1.0 / v)),
        }
    }

    /// Visits every coefficient, field by field in declaration order.
    pub fn visit(&mut self, f: &mut dyn FnMut(&'static str, &mut [T])) {
        self.arm.visit(f);
        f("km", &mut self.km);
        f("inv_j", &mut self.inv_j);
        f("b", &mut self.b);
        f("h", &mut self.h);
        f("r", &mut self.r);
        f("ke", &mut self.ke);
        f("inv_l", &mut self.inv_l);
    }

    /// A plant whose coefficients are all zero (to be filled by [`PlantCoeffs::visit`]).
    pub fn zeroed() -> Self {
        let z = [T::zero(); 3];
        Self {
            arm: ArmCoeffs::zeroed(),
            km: z,
            inv_j: z,
            b: z,
            h: z,
            r: z,
            ke: z,
            inv_l: z,
        }
    }

    /// Writes the derivatives of the 15 plant states into `dx`. `tr` holds the functions
    /// of x1 = q. A singular M̄ (impossible for positive masses) yields
    /// [`Real::invalid`], which the integrator reports as divergence.
    #[inline(always)]
    pub fn derivatives(
        &self,
        tr: &ArmTrig<T>,
        x: &[T; STATE_LEN],
        u: &[T; 3],
        dist: &DistSample<T>,
        dx: &mut [T; STATE_LEN],
    ) {
        T::scope(
            "plant_derivatives",
            0,
            #[inline(always)]
            || {
                let q = [x[OFF_Q], x[OFF_Q + 1], x[OFF_Q + 2]];
                let qd = [x[OFF_QDOT], x[OFF_QDOT + 1], x[OFF_QDOT + 2]];
                let m = self.arm.mass_matrix(tr);
                let c = self.arm.coriolis(tr, &qd);
                let g = self.arm.gravity(tr);
                let mut rhs = [T::zero(); 3];
                for i in 0..3 {
                    let defl = x[OFF_QM + i] - q[i];
                    rhs[i] =
                        self.km[i] * defl - c[i] - g[i] - self.arm.friction[i] * qd[i] - dist.r[i];
                }
                let qdd = m.cholesky_solve(&rhs);
                for i in 0..3 {
                    let defl = x[OFF_QM + i] - q[i];
                    dx[OFF_Q + i] = qd[i];
                    dx[OFF_QDOT + i] = qdd[i];
                    dx[OFF_QM + i] = x[OFF_QMDOT + i];
                    dx[OFF_QMDOT + i] = self.inv_j[i]
                        * (self.h[i] * x[OFF_I + i]
                            - self.b[i] * x[OFF_QMDOT + i]
                            - self.km[i] * defl
                            - dist.a[i]);
                    dx[OFF_I + i] = self.inv_l[i]
                        * (u[i]
                            - self.r[i] * x[OFF_I + i]
                            - self.ke[i] * x[OFF_QMDOT + i]
                            - dist.e[i]);
                }
            },
        )
    }
}
