//! Invariants of the arm model: M symmetric positive definite, energy conservation of the
//! free arm under RK4, G = ∂V/∂q, and C(q,q̇)q̇ consistent with M (the power identity).

use edfj_mc::model::arm::{ArmCoeffs, ArmTrig};
use edfj_mc::model::params::ArmParams;
use edfj_mc::sim::rk4::Rk4Scratch;
use nalgebra::Matrix3;
use rand::{Rng, SeedableRng};

/// M(q) as a nalgebra matrix (for eigenvalues and matrix arithmetic).
fn mass_matrix(arm: &ArmCoeffs<f64>, q: &[f64; 3]) -> Matrix3<f64> {
    let r = arm.mass_matrix(&ArmTrig::new(q)).rows();
    Matrix3::from_fn(|i, j| r[i][j])
}

fn paper_arm(gravity: f64) -> ArmParams {
    ArmParams {
        mass: [1.5, 1.4, 2.1],
        length: [0.5, 0.4, 0.3],
        inertia: [43.33e-3, 25.08e-3, 32.67e-3],
        gravity,
        friction: [0.0; 3],
    }
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    let arm = ArmCoeffs::<f64>::new(&paper_arm(9.81));
    let mut rng = rand_pcg::Pcg64::seed_from_u64(1);
    for _ in 0..10_000 {
        let q: [f64; 3] = std::array::from_fn(|_| rng.gen_range(-10.0..10.0));
        let m = mass_matrix(&arm, &q);
        assert_eq!(m, m.transpose(), "M not symmetric at q = {q:?}");
        let eig = m.symmetric_eigen().eigenvalues;
        let min = eig.min();
        assert!(
            min > 1e-4,
            "M not positive definite at q = {q:?}: eigenvalues {eig:?}"
        );
    }
}

#[test]
fn gravity_is_gradient_of_potential() {
    let arm = ArmCoeffs::<f64>::new(&paper_arm(9.81));
    let mut rng = rand_pcg::Pcg64::seed_from_u64(2);
    for _ in 0..1000 {
        let q: [f64; 3] = std::array::from_fn(|_| rng.gen_range(-4.0..4.0));
        let g = arm.gravity(&ArmTrig::new(&q));
        for k in 0..3 {
            let h = 1e-6;
            let (mut qp, mut qm) = (q, q);
            qp[k] += h;
            qm[k] -= h;
            let fd =
                (arm.potential(&ArmTrig::new(&qp)) - arm.potential(&ArmTrig::new(&qm))) / (2.0 * h);
            const TOL: f64 = 1e-7;
            assert!(
                (fd - g[k]).abs() <= TOL * (1.0 + g[k].abs()),
                "G[{k}] at {q:?}: analytic {} vs dV/dq {fd}",
                g[k]
            );
        }
    }
}

/// Free arm (no drive): M q̈ = −C q̇ − G, integrated by RK4 on the state [q, q̇].
fn free_arm_energy_drift(gravity: f64, dt: f64, t_end: f64) -> f64 {
    let arm = ArmCoeffs::<f64>::new(&paper_arm(gravity));
    let mut f = |_t: f64, x: &[f64; 6], dx: &mut [f64; 6]| {
        let q = [x[0], x[1], x[2]];
        let qd = [x[3], x[4], x[5]];
        let tr = ArmTrig::new(&q);
        let c = arm.coriolis(&tr, &qd);
        let g = arm.gravity(&tr);
        let rhs = [-c[0] - g[0], -c[1] - g[1], -c[2] - g[2]];
        let qdd = arm.mass_matrix(&tr).cholesky_solve(&rhs);
        dx[..3].copy_from_slice(&qd);
        dx[3..].copy_from_slice(&qdd);
    };
    let energy = |x: &[f64; 6]| {
        let q = [x[0], x[1], x[2]];
        let tr = ArmTrig::new(&q);
        arm.kinetic(&tr, &[x[3], x[4], x[5]]) + arm.potential(&tr)
    };
    let mut x = [0.3, -0.7, 1.1, 1.5, -2.0, 2.5];
    let e0 = energy(&x);
    let mut s = Rk4Scratch::<f64, 6>::default();
    let mut k1 = [0.0; 6];
    let n = (t_end / dt).round() as usize;
    let mut worst: f64 = 0.0;
    for step in 0..n {
        let t = step as f64 * dt;
        f(t, &x, &mut k1);
        s.step(&mut f, t, dt, &mut x, &k1);
        worst = worst.max(((energy(&x) - e0) / e0).abs());
    }
    worst
}

#[test]
fn free_arm_conserves_energy_under_rk4() {
    const TOL: f64 = 1e-9;
    let drift = free_arm_energy_drift(0.0, 1e-4, 2.0);
    assert!(
        drift < TOL,
        "relative energy drift without gravity {drift:e} ≥ {TOL:e}"
    );
    // With gravity the total energy is conserved too (G is a gradient).
    let drift_g = free_arm_energy_drift(9.81, 1e-4, 2.0);
    assert!(
        drift_g < TOL,
        "relative energy drift with gravity {drift_g:e} ≥ {TOL:e}"
    );
}

#[test]
fn coriolis_satisfies_power_identity() {
    // q̇ᵀ(Ṁ − 2C)q̇ = 0 ⇔ q̇ᵀ C q̇ = ½ q̇ᵀ Ṁ q̇ for the Christoffel C.
    let arm = ArmCoeffs::<f64>::new(&paper_arm(9.81));
    let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
    for _ in 0..1000 {
        let q: [f64; 3] = std::array::from_fn(|_| rng.gen_range(-4.0..4.0));
        let qd: [f64; 3] = std::array::from_fn(|_| rng.gen_range(-3.0..3.0));
        let c = arm.coriolis(&ArmTrig::new(&q), &qd);
        let h = 1e-6;
        let qp: [f64; 3] = std::array::from_fn(|i| q[i] + h * qd[i]);
        let qm: [f64; 3] = std::array::from_fn(|i| q[i] - h * qd[i]);
        let mdot = (mass_matrix(&arm, &qp) - mass_matrix(&arm, &qm)) / (2.0 * h);
        let v = nalgebra::Vector3::from(qd);
        let lhs = c[0] * qd[0] + c[1] * qd[1] + c[2] * qd[2];
        let rhs = 0.5 * v.dot(&(mdot * v));
        assert!(
            (lhs - rhs).abs() < 1e-6 * (1.0 + rhs.abs()),
            "q̇ᵀCq̇ = {lhs} vs ½q̇ᵀṀq̇ = {rhs} at q={q:?} q̇={qd:?}"
        );
    }
}

#[test]
fn cholesky_solve_is_bit_identical_to_nalgebra() {
    // The generic solver replaced nalgebra's Cholesky in the reference path; campaigns stay
    // byte-identical only if it rounds exactly as nalgebra does.
    let arm = ArmCoeffs::<f64>::new(&paper_arm(9.81));
    let mut rng = rand_pcg::Pcg64::seed_from_u64(4);
    for _ in 0..10_000 {
        let q: [f64; 3] = std::array::from_fn(|_| rng.gen_range(-10.0..10.0));
        let b: [f64; 3] = std::array::from_fn(|_| rng.gen_range(-100.0..100.0));
        let ours = arm.mass_matrix(&ArmTrig::new(&q)).cholesky_solve(&b);
        let m = mass_matrix(&arm, &q);
        let theirs = m.cholesky().unwrap().solve(&nalgebra::Vector3::from(b));
        let mv = arm.mass_matrix(&ArmTrig::new(&q)).mul(&b);
        let mv_na = m * nalgebra::Vector3::from(b);
        for i in 0..3 {
            assert_eq!(
                ours[i].to_bits(),
                theirs[i].to_bits(),
                "x[{i}] at q = {q:?}, b = {b:?}: ours {} vs nalgebra {}",
                ours[i],
                theirs[i]
            );
            assert_eq!(
                mv[i].to_bits(),
                mv_na[i].to_bits(),
                "(M b)[{i}] at q = {q:?}: ours {} vs nalgebra {}",
                mv[i],
                mv_na[i]
            );
        }
    }
}

#[test]
fn cholesky_solve_flags_an_indefinite_matrix() {
    use edfj_mc::model::arm::Sym3;
    let m: Sym3<f64> = Sym3 {
        a11: 1.0,
        a12: 2.0,
        a13: 0.0,
        a22: 1.0,
        a23: 0.0,
        a33: 1.0,
    };
    let x = m.cholesky_solve(&[1.0, 1.0, 1.0]);
    assert!(
        x.iter().all(|v: &f64| v.is_nan()),
        "indefinite M gave {x:?}, expected NaN"
    );
}
