// control.wgsl: the SRWNNs (closed-loop.md section 4) and the DSC controller with its
// adaptation laws (section 3). Mirrors src/control/{srwnn,dsc}.rs function by function.
//
// A network's weights [a_k, m_k, d_k, theta_k, w] live in the state at offset `ow`
// (w_a, w_m, w_d, w_theta, w_out come from the generated header), its memories mu_k in
// the private `mu` at offset `om`. Inputs are passed in a NetIn of which the first n
// entries are used.

alias NetIn = array<f32, SRWNN_MAX_IN>;

// srwnn::output.
fn srwnn_output(
    n: u32,
    xs: ptr<private, array<f32, STATE_LEN>>,
    ow: u32,
    om: u32,
    xin: ptr<function, NetIn>,
) -> f32 {
    var phi_prod = 1.0;
    var lin = 0.0;
    for (var k = 0u; k < n; k++) {
        let u = (*xin)[k] + (*xs)[ow + w_theta(n, k)] * mu[om + k];
        let z = (u - (*xs)[ow + w_m(n, k)]) / (*xs)[ow + w_d(n, k)];
        phi_prod *= -z * exp(-0.5 * z * z);
        lin += (*xs)[ow + w_a(n, k)] * (*xin)[k];
    }
    return (*xs)[ow + w_out(n)] * phi_prod + lin;
}

// srwnn::output_theta followed by srwnn::output_adapt: the output, and
// dW = lambda (Theta s - sigma W) written into dx. P_k = prefix[k] * suffix[k+1], without
// dividing by phi_k.
fn srwnn_output_adapt(
    n: u32,
    xs: ptr<private, array<f32, STATE_LEN>>,
    ow: u32,
    om: u32,
    xin: ptr<function, NetIn>,
    s: f32,
    lambda: f32,
    sigma: f32,
    dx: ptr<private, array<f32, STATE_LEN>>,
) -> f32 {
    var z: NetIn;
    var phi: NetIn;
    var dphi: NetIn;
    var lin = 0.0;
    for (var k = 0u; k < n; k++) {
        let u = (*xin)[k] + (*xs)[ow + w_theta(n, k)] * mu[om + k];
        let zk = (u - (*xs)[ow + w_m(n, k)]) / (*xs)[ow + w_d(n, k)];
        let e = exp(-0.5 * zk * zk);
        z[k] = zk;
        phi[k] = -zk * e;
        dphi[k] = (zk * zk - 1.0) * e;
        lin += (*xs)[ow + w_a(n, k)] * (*xin)[k];
    }
    var prefix: NetIn;
    prefix[0] = 1.0;
    for (var k = 1u; k < n; k++) {
        prefix[k] = prefix[k - 1u] * phi[k - 1u];
    }
    let big_phi = prefix[n - 1u] * phi[n - 1u];
    let wout = (*xs)[ow + w_out(n)];
    var suffix = 1.0;
    for (var kk = n; kk > 0u; kk--) {
        let k = kk - 1u;
        let p = prefix[k] * suffix;
        let g = wout * p * dphi[k] / (*xs)[ow + w_d(n, k)];
        let ia = ow + w_a(n, k);
        let im = ow + w_m(n, k);
        let id = ow + w_d(n, k);
        let it = ow + w_theta(n, k);
        (*dx)[ia] = lambda * ((*xin)[k] * s - sigma * (*xs)[ia]);
        (*dx)[im] = lambda * (-g * s - sigma * (*xs)[im]);
        (*dx)[id] = lambda * (-g * z[k] * s - sigma * (*xs)[id]);
        (*dx)[it] = lambda * (g * mu[om + k] * s - sigma * (*xs)[it]);
        suffix *= phi[k];
    }
    (*dx)[ow + w_out(n)] = lambda * (big_phi * s - sigma * wout);
    return wout * big_phi + lin;
}

// srwnn::update_memory: mu_k <- phi(z_k) at the new state, with the old mu inside u_k.
fn srwnn_update_memory(
    n: u32,
    xs: ptr<private, array<f32, STATE_LEN>>,
    ow: u32,
    om: u32,
    xin: ptr<function, NetIn>,
) {
    for (var k = 0u; k < n; k++) {
        let u = (*xin)[k] + (*xs)[ow + w_theta(n, k)] * mu[om + k];
        let z = (u - (*xs)[ow + w_m(n, k)]) / (*xs)[ow + w_d(n, k)];
        mu[om + k] = -z * exp(-0.5 * z * z);
    }
}

// srwnn::init_weights: a = 0, m = 0, d = 1, theta = 0, w = 0.
fn srwnn_init_weights(n: u32, ow: u32) {
    for (var j = 0u; j <= w_out(n); j++) {
        x[ow + j] = 0.0;
    }
    for (var k = 0u; k < n; k++) {
        x[ow + w_d(n, k)] = 1.0;
    }
}

// Inputs of Xi_r: x_r = [x1, x2, x3].
fn inputs_r(xs: ptr<private, array<f32, STATE_LEN>>) -> NetIn {
    var v: NetIn;
    for (var k = 0u; k < NR_IN; k++) {
        v[k] = (*xs)[OFF_Q + k];
    }
    return v;
}

// dsc::inputs_a: x_a = [x1, x3, x4, x5].
fn inputs_a(xs: ptr<private, array<f32, STATE_LEN>>) -> NetIn {
    var v: NetIn;
    for (var k = 0u; k < NA_IN; k++) {
        if k < N_JOINTS {
            v[k] = (*xs)[OFF_Q + k];
        } else {
            v[k] = (*xs)[OFF_QM + k - N_JOINTS];
        }
    }
    return v;
}

// Inputs of Xi_e: x_e = [x4, x5].
fn inputs_e(xs: ptr<private, array<f32, STATE_LEN>>) -> NetIn {
    var v: NetIn;
    for (var k = 0u; k < NE_IN; k++) {
        v[k] = (*xs)[OFF_QMDOT + k];
    }
    return v;
}

// dsc::ControlOut.
struct ControlOut {
    u: vec3<f32>,
    xi_r: vec3<f32>,
    xi_a: vec3<f32>,
    xi_e: vec3<f32>,
}

// ControllerCoeffs::v1, given Xi_r.
fn dsc_v1(
    tr: ArmTrig,
    xs: ptr<private, array<f32, STATE_LEN>>,
    rf: RefSample,
    s1: vec3<f32>,
    xi_r: vec3<f32>,
) -> vec3<f32> {
    let qd = vec3<f32>((*xs)[OFF_QDOT], (*xs)[OFF_QDOT + 1u], (*xs)[OFF_QDOT + 2u]);
    let m = mass_matrix(P_C_ARM, tr);
    let c = coriolis(P_C_ARM, tr, qd);
    let g = gravity(P_C_ARM, tr);
    var inner: vec3<f32>;
    for (var i = 0u; i < N_JOINTS; i++) {
        inner[i] = -prm(P_C_K) * s1[i] - xi_r[i] + rf.qdd[i]
            - prm(P_C_LAMBDA + i) * (qd[i] - rf.qd[i]);
    }
    let mi = sym3_mul(m, inner);
    var v1: vec3<f32>;
    for (var i = 0u; i < N_JOINTS; i++) {
        v1[i] = prm(P_C_INV_KM + i)
            * (prm(P_C_KM + i) * (*xs)[OFF_Q + i] + c[i] + g[i]
                + prm(P_C_ARM + ARM_F + i) * qd[i] + mi[i]);
    }
    return v1;
}

// ControllerCoeffs::v3 of joint i, given s3, Xi_a and v2f_dot.
fn dsc_v3(i: u32, xs: ptr<private, array<f32, STATE_LEN>>, s3: f32, xi_a: f32, v2f_dot: f32) -> f32 {
    return prm(P_C_INV_H + i)
        * (prm(P_C_KM + i) * ((*xs)[OFF_QM + i] - (*xs)[OFF_Q + i])
            + prm(P_C_B + i) * (*xs)[OFF_QMDOT + i]
            + prm(P_C_J + i) * (-prm(P_C_K + 2u) * s3 - xi_a + v2f_dot));
}

// First surface s1 = x2 - qd_d + Lambda (x1 - q_d).
fn dsc_s1(xs: ptr<private, array<f32, STATE_LEN>>, rf: RefSample) -> vec3<f32> {
    var s1: vec3<f32>;
    for (var i = 0u; i < N_JOINTS; i++) {
        s1[i] = (*xs)[OFF_QDOT + i] - rf.qd[i]
            + prm(P_C_LAMBDA + i) * ((*xs)[OFF_Q + i] - rf.q[i]);
    }
    return s1;
}

// ControllerCoeffs::evaluate: writes the derivatives of the filters, of every network
// weight and of g_hat into dx; returns u and the network outputs.
fn dsc_evaluate(
    tr: ArmTrig,
    xs: ptr<private, array<f32, STATE_LEN>>,
    rf: RefSample,
    dx: ptr<private, array<f32, STATE_LEN>>,
) -> ControlOut {
    var out: ControlOut;
    var xr = inputs_r(xs);
    var xa = inputs_a(xs);
    var xe = inputs_e(xs);
    let s1 = dsc_s1(xs, rf);
    for (var i = 0u; i < N_JOINTS; i++) {
        out.xi_r[i] = srwnn_output_adapt(NR_IN, xs, OFF_WR + i * NR_W, MEM_R + i * NR_IN, &xr,
            s1[i], prm(P_C_GAMMA + i), prm(P_C_SIGMA), dx);
    }
    let v1 = dsc_v1(tr, xs, rf, s1, out.xi_r);
    var v2f_dot: vec3<f32>;
    for (var i = 0u; i < N_JOINTS; i++) {
        let v1f_dot = (v1[i] - (*xs)[OFF_V1F + i]) * prm(P_C_INV_TAU);
        let s2 = (*xs)[OFF_QM + i] - (*xs)[OFF_V1F + i];
        let v2 = -prm(P_C_K + 1u) * s2 + v1f_dot;
        v2f_dot[i] = (v2 - (*xs)[OFF_V2F + i]) * prm(P_C_INV_TAU + 1u);
        (*dx)[OFF_V1F + i] = v1f_dot;
        (*dx)[OFF_V2F + i] = v2f_dot[i];
    }
    for (var i = 0u; i < N_JOINTS; i++) {
        let s3 = (*xs)[OFF_QMDOT + i] - (*xs)[OFF_V2F + i];
        let xi_a = srwnn_output_adapt(NA_IN, xs, OFF_WA + i * NA_W, MEM_A + i * NA_IN, &xa,
            s3, prm(P_C_GAMMA + N_JOINTS + i), prm(P_C_SIGMA + 1u), dx);
        out.xi_a[i] = xi_a;
        let v3 = dsc_v3(i, xs, s3, xi_a, v2f_dot[i]);
        let v3f_dot = (v3 - (*xs)[OFF_V3F + i]) * prm(P_C_INV_TAU + 2u);
        (*dx)[OFF_V3F + i] = v3f_dot;

        let s4 = (*xs)[OFF_I + i] - (*xs)[OFF_V3F + i];
        let xi_e = srwnn_output_adapt(NE_IN, xs, OFF_WE + i * NE_W, MEM_E + i * NE_IN, &xe,
            s4, prm(P_C_GAMMA + 2u * N_JOINTS + i), prm(P_C_SIGMA + 2u), dx);
        out.xi_e[i] = xi_e;
        let g_hat = (*xs)[OFF_GHAT + i];
        out.u[i] = -prm(P_C_K + 3u) * s4 + prm(P_C_R + i) * (*xs)[OFF_I + i]
            + prm(P_C_KE + i) * (*xs)[OFF_QMDOT + i] - xi_e + g_hat * v3f_dot;
        (*dx)[OFF_GHAT + i] = prm(P_C_GAMMA + 3u * N_JOINTS + i)
            * (-v3f_dot * s4 - prm(P_C_SIGMA + 3u) * g_hat);
    }
    return out;
}

// ControllerCoeffs::init_filters on the private x (with mu = 0): v1f = v1, then
// v2f = v2, then v3f = v3.
fn dsc_init_filters(tr: ArmTrig, rf: RefSample) {
    var xr = inputs_r(&x);
    let s1 = dsc_s1(&x, rf);
    var xi_r: vec3<f32>;
    for (var i = 0u; i < N_JOINTS; i++) {
        xi_r[i] = srwnn_output(NR_IN, &x, OFF_WR + i * NR_W, MEM_R + i * NR_IN, &xr);
    }
    let v1 = dsc_v1(tr, &x, rf, s1, xi_r);
    for (var i = 0u; i < N_JOINTS; i++) {
        x[OFF_V1F + i] = v1[i];
    }
    // With v1f = v1, v1f_dot = 0 and v2 = -k2 s2.
    for (var i = 0u; i < N_JOINTS; i++) {
        x[OFF_V2F + i] = -prm(P_C_K + 1u) * (x[OFF_QM + i] - v1[i]);
    }
    // With v2f = v2, v2f_dot = 0.
    var xa = inputs_a(&x);
    var v3: vec3<f32>;
    for (var i = 0u; i < N_JOINTS; i++) {
        let xi_a = srwnn_output(NA_IN, &x, OFF_WA + i * NA_W, MEM_A + i * NA_IN, &xa);
        let s3 = x[OFF_QMDOT + i] - x[OFF_V2F + i];
        v3[i] = dsc_v3(i, &x, s3, xi_a, 0.0);
    }
    for (var i = 0u; i < N_JOINTS; i++) {
        x[OFF_V3F + i] = v3[i];
    }
}
