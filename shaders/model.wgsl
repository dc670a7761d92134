// model.wgsl: the planar 3R arm, the actual EDFJ plant and the time signals
// (closed-loop.md sections 1, 2, 6). Mirrors src/model/{arm,plant,signals}.rs.
//
// An arm block in the parameters (nominal at P_C_ARM, actual at P_P_ARM) is
// [d1..d6, gc1..gc3, friction1..3] (ARM_D, ARM_GC, ARM_F offsets).

// ArmTrig::new: the functions of q shared by the nominal and the actual arm.
struct ArmTrig {
    c2: f32,
    c3: f32,
    c23: f32,
    s2: f32,
    s3: f32,
    s23: f32,
    // cos of the absolute link angles q1, q1+q2, q1+q2+q3.
    ca: vec3<f32>,
}

fn arm_trig(q: vec3<f32>) -> ArmTrig {
    let q23 = q.y + q.z;
    let q12 = q.x + q.y;
    let q123 = q12 + q.z;
    let t2 = sincos(q.y);
    let t3 = sincos(q.z);
    let t23 = sincos(q23);
    return ArmTrig(t2.c, t3.c, t23.c, t2.s, t3.s, t23.s,
        vec3<f32>(cos_r(q.x), cos_r(q12), cos_r(q123)));
}

// The six upper entries [11, 12, 13, 22, 23, 33] of a symmetric 3x3 matrix.
struct Sym3 {
    a11: f32,
    a12: f32,
    a13: f32,
    a22: f32,
    a23: f32,
    a33: f32,
}

fn sym3_mul(m: Sym3, v: vec3<f32>) -> vec3<f32> {
    return vec3<f32>(
        m.a11 * v.x + m.a12 * v.y + m.a13 * v.z,
        m.a12 * v.x + m.a22 * v.y + m.a23 * v.z,
        m.a13 * v.x + m.a23 * v.y + m.a33 * v.z,
    );
}

// ArmCoeffs::mass_matrix.
fn mass_matrix(arm: u32, tr: ArmTrig) -> Sym3 {
    let d1 = prm(arm + ARM_D);
    let d2 = prm(arm + ARM_D + 1u);
    let d3 = prm(arm + ARM_D + 2u);
    let d4 = prm(arm + ARM_D + 3u);
    let d5 = prm(arm + ARM_D + 4u);
    let d6 = prm(arm + ARM_D + 5u);
    let m33 = 2.0 * d3;
    let m23 = m33 + d6 * tr.c3;
    let m22 = 2.0 * (d2 + d3) + 2.0 * d6 * tr.c3;
    let m13 = m33 + d5 * tr.c23 + d6 * tr.c3;
    let m12 = 2.0 * (d2 + d3) + d4 * tr.c2 + d5 * tr.c23 + 2.0 * d6 * tr.c3;
    let m11 = 2.0 * (d1 + d2 + d3) + 2.0 * d4 * tr.c2 + 2.0 * d5 * tr.c23 + 2.0 * d6 * tr.c3;
    return Sym3(m11, m12, m13, m22, m23, m33);
}

// ArmCoeffs::coriolis: C(q,qd)qd = Mdot qd - 1/2 [qd^T (dM/dq_k) qd]_k.
fn coriolis(arm: u32, tr: ArmTrig, qd: vec3<f32>) -> vec3<f32> {
    let a = prm(arm + ARM_D + 3u) * tr.s2;
    let b = prm(arm + ARM_D + 4u) * tr.s23;
    let c = prm(arm + ARM_D + 5u) * tr.s3;
    // dM/dq2 and dM/dq3 (mass_partials).
    let p2 = Sym3(-2.0 * (a + b), -(a + b), -b, 0.0, 0.0, 0.0);
    let p3 = Sym3(-2.0 * (b + c), -b - 2.0 * c, -(b + c), -2.0 * c, -c, 0.0);
    let a2 = sym3_mul(p2, qd);
    let a3 = sym3_mul(p3, qd);
    let mdot_qd = vec3<f32>(
        a2.x * qd.y + a3.x * qd.z,
        a2.y * qd.y + a3.y * qd.z,
        a2.z * qd.y + a3.z * qd.z,
    );
    let quad2 = qd.x * a2.x + qd.y * a2.y + qd.z * a2.z;
    let quad3 = qd.x * a3.x + qd.y * a3.y + qd.z * a3.z;
    return vec3<f32>(mdot_qd.x, mdot_qd.y - 0.5 * quad2, mdot_qd.z - 0.5 * quad3);
}

// ArmCoeffs::gravity.
fn gravity(arm: u32, tr: ArmTrig) -> vec3<f32> {
    let g3 = prm(arm + ARM_GC + 2u) * tr.ca.z;
    let g2 = prm(arm + ARM_GC + 1u) * tr.ca.y + g3;
    let g1 = prm(arm + ARM_GC) * tr.ca.x + g2;
    return vec3<f32>(g1, g2, g3);
}

// A value far beyond DIVERGENCE_BOUND: what a singular mass matrix yields (the CPU yields
// NaN; either way the step is declared diverged).
const SINGULAR: f32 = 1.0e30;

// Solves M a = b by Cholesky, in the operation order of nalgebra's Cholesky::new and
// solve (column axpy updates, then forward and adjoint substitution).
fn cholesky_solve(m: Sym3, b: vec3<f32>) -> vec3<f32> {
    if !(m.a11 > 0.0) {
        return vec3<f32>(SINGULAR);
    }
    let l11 = sqrt(m.a11);
    let l21 = m.a12 / l11;
    let l31 = m.a13 / l11;
    let a22 = m.a22 + (-l21) * l21;
    let a32 = m.a23 + (-l21) * l31;
    if !(a22 > 0.0) {
        return vec3<f32>(SINGULAR);
    }
    let l22 = sqrt(a22);
    let l32 = a32 / l22;
    let a33 = (m.a33 + (-l31) * l31) + (-l32) * l32;
    if !(a33 > 0.0) {
        return vec3<f32>(SINGULAR);
    }
    let l33 = sqrt(a33);
    // L y = b
    let y1 = b.x / l11;
    let y2 = (b.y - l21 * y1) / l22;
    let y3 = ((b.z - l31 * y1) - l32 * y2) / l33;
    // L^T x = y
    let x3 = y3 / l33;
    let x2 = (y2 - l32 * x3) / l22;
    let x1 = (y1 - (l21 * x2 + l31 * x3)) / l11;
    return vec3<f32>(x1, x2, x3);
}

// DistSample: T_r, T_a, T_e at one time.
struct DistSample {
    r: vec3<f32>,
    a: vec3<f32>,
    e: vec3<f32>,
}

// PlantCoeffs::derivatives: writes the 15 plant derivatives into dx.
fn plant_derivatives(
    tr: ArmTrig,
    xs: ptr<private, array<f32, STATE_LEN>>,
    u: vec3<f32>,
    dist: DistSample,
    dx: ptr<private, array<f32, STATE_LEN>>,
) {
    let q = vec3<f32>((*xs)[OFF_Q], (*xs)[OFF_Q + 1u], (*xs)[OFF_Q + 2u]);
    let qd = vec3<f32>((*xs)[OFF_QDOT], (*xs)[OFF_QDOT + 1u], (*xs)[OFF_QDOT + 2u]);
    let m = mass_matrix(P_P_ARM, tr);
    let c = coriolis(P_P_ARM, tr, qd);
    let g = gravity(P_P_ARM, tr);
    var force: vec3<f32>;
    for (var i = 0u; i < N_JOINTS; i++) {
        let defl = (*xs)[OFF_QM + i] - q[i];
        force[i] = prm(P_P_KM + i) * defl - c[i] - g[i] - prm(P_P_ARM + ARM_F + i) * qd[i]
            - dist.r[i];
    }
    let qdd = cholesky_solve(m, force);
    for (var i = 0u; i < N_JOINTS; i++) {
        let defl = (*xs)[OFF_QM + i] - q[i];
        (*dx)[OFF_Q + i] = qd[i];
        (*dx)[OFF_QDOT + i] = qdd[i];
        (*dx)[OFF_QM + i] = (*xs)[OFF_QMDOT + i];
        (*dx)[OFF_QMDOT + i] = prm(P_P_INV_J + i)
            * (prm(P_P_H + i) * (*xs)[OFF_I + i] - prm(P_P_B + i) * (*xs)[OFF_QMDOT + i]
                - prm(P_P_KM + i) * defl - dist.a[i]);
        (*dx)[OFF_I + i] = prm(P_P_INV_L + i)
            * (u[i] - prm(P_P_R + i) * (*xs)[OFF_I + i] - prm(P_P_KE + i) * (*xs)[OFF_QMDOT + i]
                - dist.e[i]);
    }
}

// RefSample: q_d, qd_d, qdd_d.
struct RefSample {
    q: vec3<f32>,
    qd: vec3<f32>,
    qdd: vec3<f32>,
}

// Reference::at.
fn reference_at(t: f32) -> RefSample {
    var s: RefSample;
    for (var i = 0u; i < N_JOINTS; i++) {
        let w = prm(P_R_OMEGA + i);
        let arg = w * t + prm(P_R_PHASE + i);
        let sc = sincos(arg);
        let a = prm(P_R_AMP + i);
        s.q[i] = a * sc.c;
        s.qd[i] = -a * w * sc.s;
        s.qdd[i] = -a * w * w * sc.c;
    }
    return s;
}

// disturbance_at: the sum of the plant's IP_N_DIST windows (strict t_on < t < t_off).
fn disturbance_at(t: f32) -> DistSample {
    var s = DistSample(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0));
    let nw = iprm(IP_N_DIST);
    for (var w = 0u; w < nw; w++) {
        let base = P_DIST + w * DIST_LEN;
        if t > prm(base + DIST_T_ON) && t < prm(base + DIST_T_OFF) {
            for (var i = 0u; i < N_JOINTS; i++) {
                let v = prm(base + DIST_BIAS + i)
                    + prm(base + DIST_AMP + i)
                        * sin_r(prm(base + DIST_OMEGA + i) * t + prm(base + DIST_PHASE + i));
                s.r[i] += prm(base + DIST_TARGET) * v;
                s.a[i] += prm(base + DIST_TARGET + 1u) * v;
                s.e[i] += prm(base + DIST_TARGET + 2u) * v;
            }
        }
    }
    return s;
}
