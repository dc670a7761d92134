// closed_loop.wgsl: the closed-loop right-hand side, RK4 with the memories held over a
// step, the memory update, the divergence test, the run metrics and the entry point.
// Mirrors src/sim/{closed_loop,rk4,run}.rs and src/sim/metrics.rs.
//
// One invocation integrates one plant. A dispatch advances each running plant by at most
// disp.steps_per_dispatch samples; the plant's state, memories, metric accumulators and
// status stay in the storage buffers between dispatches. Loop iteration n evaluates the
// right-hand side at sample n (t_n = f32(n) * dt), which gives both u for the metrics and
// RK4's first stage (the CPU's first-stage trick), records the sample, and unless
// n = n_steps takes step n, updates the memories and tests for divergence. Every sample is
// thus evaluated exactly once, however the steps are cut into dispatches.

// RhsOut: the controller outputs and q_d at the evaluation.
struct RhsOut {
    ctrl: ControlOut,
    ref_q: vec3<f32>,
}

// ClosedLoop::rhs: dx = f(t, xv; mu).
fn rhs(
    t: f32,
    xv: ptr<private, array<f32, STATE_LEN>>,
    dx: ptr<private, array<f32, STATE_LEN>>,
) -> RhsOut {
    let rf = reference_at(t);
    let dist = disturbance_at(t);
    let q = vec3<f32>((*xv)[OFF_Q], (*xv)[OFF_Q + 1u], (*xv)[OFF_Q + 2u]);
    let tr = arm_trig(q);
    let ctrl = dsc_evaluate(tr, xv, rf, dx);
    plant_derivatives(tr, xv, ctrl.u, dist, dx);
    return RhsOut(ctrl, rf.q);
}

// Rk4Scratch::step: advances x from t to t + h; racc holds k1 = f(t, x) on entry.
fn rk4_step(t: f32, h: f32) {
    let half = 0.5 * h;
    let sixth = h / 6.0;
    for (var j = 0u; j < STATE_LEN; j++) {
        xs[j] = x[j] + half * racc[j];
    }
    rhs(t + half, &xs, &kstage);
    for (var j = 0u; j < STATE_LEN; j++) {
        racc[j] += 2.0 * kstage[j];
        xs[j] = x[j] + half * kstage[j];
    }
    rhs(t + half, &xs, &kstage);
    for (var j = 0u; j < STATE_LEN; j++) {
        racc[j] += 2.0 * kstage[j];
        xs[j] = x[j] + h * kstage[j];
    }
    rhs(t + h, &xs, &kstage);
    for (var j = 0u; j < STATE_LEN; j++) {
        x[j] += sixth * (racc[j] + kstage[j]);
    }
}

// ClosedLoop::update_memory: mu <- phi(z) at the new state with the old mu inside.
fn update_memory() {
    var xr = inputs_r(&x);
    var xa = inputs_a(&x);
    var xe = inputs_e(&x);
    for (var i = 0u; i < N_JOINTS; i++) {
        srwnn_update_memory(NR_IN, &x, OFF_WR + i * NR_W, MEM_R + i * NR_IN, &xr);
        srwnn_update_memory(NA_IN, &x, OFF_WA + i * NA_W, MEM_A + i * NA_IN, &xa);
        srwnn_update_memory(NE_IN, &x, OFF_WE + i * NE_W, MEM_E + i * NE_IN, &xe);
    }
}

// ClosedLoop::initial_state: plant at rest at zero, initial weights, g_hat(0), mu = 0, and
// the filters started at their inputs.
fn initial_state() {
    for (var j = 0u; j < STATE_LEN; j++) {
        x[j] = 0.0;
    }
    for (var j = 0u; j < MEM_LEN; j++) {
        mu[j] = 0.0;
    }
    for (var i = 0u; i < N_JOINTS; i++) {
        srwnn_init_weights(NR_IN, OFF_WR + i * NR_W);
        srwnn_init_weights(NA_IN, OFF_WA + i * NA_W);
        srwnn_init_weights(NE_IN, OFF_WE + i * NE_W);
        x[OFF_GHAT + i] = prm(P_G_HAT0 + i);
    }
    let q = vec3<f32>(x[OFF_Q], x[OFF_Q + 1u], x[OFF_Q + 2u]);
    let tr = arm_trig(q);
    let rf = reference_at(0.0);
    dsc_init_filters(tr, rf);
}

// run.rs is_diverged: |x| <= DIVERGENCE_BOUND on the plant and filter states, finite
// elsewhere and in mu.
fn is_diverged() -> bool {
    for (var j = 0u; j < OFF_WR; j++) {
        if !(is_finite_f32(x[j]) && abs(x[j]) <= DIVERGENCE_BOUND) {
            return true;
        }
    }
    for (var j = OFF_WR; j < STATE_LEN; j++) {
        if !is_finite_f32(x[j]) {
            return true;
        }
    }
    for (var j = 0u; j < MEM_LEN; j++) {
        if !is_finite_f32(mu[j]) {
            return true;
        }
    }
    return false;
}

fn load_plant() {
    let np = disp.n_plants;
    for (var j = 0u; j < STATE_LEN; j++) {
        x[j] = state_buf[j * np + plant];
    }
    for (var j = 0u; j < MEM_LEN; j++) {
        mu[j] = mem_buf[j * np + plant];
    }
}

fn store_plant() {
    let np = disp.n_plants;
    for (var j = 0u; j < STATE_LEN; j++) {
        state_buf[j * np + plant] = x[j];
    }
    for (var j = 0u; j < MEM_LEN; j++) {
        mem_buf[j * np + plant] = mu[j];
    }
}

// MetricsAcc, in f32 with compensated (Kahan) sums of e^2.
struct Acc {
    e_max: vec3<f32>,
    e_ult: vec3<f32>,
    sum_sq: vec3<f32>,
    comp: vec3<f32>,
    u_max: vec3<f32>,
    i_max: vec3<f32>,
    t_div: f32,
}

fn acc3(k: u32) -> vec3<f32> {
    let np = disp.n_plants;
    return vec3<f32>(acc_buf[k * np + plant], acc_buf[(k + 1u) * np + plant],
        acc_buf[(k + 2u) * np + plant]);
}

fn store_acc3(k: u32, v: vec3<f32>) {
    let np = disp.n_plants;
    acc_buf[k * np + plant] = v.x;
    acc_buf[(k + 1u) * np + plant] = v.y;
    acc_buf[(k + 2u) * np + plant] = v.z;
}

fn load_acc() -> Acc {
    return Acc(acc3(ACC_E_MAX), acc3(ACC_E_ULT), acc3(ACC_SUM), acc3(ACC_COMP),
        acc3(ACC_U_MAX), acc3(ACC_I_MAX), acc_buf[ACC_T_DIV * disp.n_plants + plant]);
}

fn store_acc(a: Acc) {
    store_acc3(ACC_E_MAX, a.e_max);
    store_acc3(ACC_E_ULT, a.e_ult);
    store_acc3(ACC_SUM, a.sum_sq);
    store_acc3(ACC_COMP, a.comp);
    store_acc3(ACC_U_MAX, a.u_max);
    store_acc3(ACC_I_MAX, a.i_max);
    acc_buf[ACC_T_DIV * disp.n_plants + plant] = a.t_div;
}

// L2 norm of `len` weights at offset ow of x.
fn net_norm(ow: u32, len: u32) -> f32 {
    var s = 0.0;
    for (var j = 0u; j < len; j++) {
        s += x[ow + j] * x[ow + j];
    }
    return sqrt(s);
}

fn put3(base: u32, v: vec3<f32>) {
    trace_buf[base] = v.x;
    trace_buf[base + 1u] = v.y;
    trace_buf[base + 2u] = v.z;
}

fn x3(off: u32) -> vec3<f32> {
    return vec3<f32>(x[off], x[off + 1u], x[off + 2u]);
}

// run.rs trace_row, into row r of the trace buffer.
fn trace_row(r: u32, t: f32, out: RhsOut) {
    let b = r * TRACE_ROW_LEN;
    trace_buf[b + TR_T] = t;
    let q = x3(OFF_Q);
    put3(b + TR_Q, q);
    put3(b + TR_QD, out.ref_q);
    put3(b + TR_E, q - out.ref_q);
    put3(b + TR_QM, x3(OFF_QM));
    put3(b + TR_I, x3(OFF_I));
    put3(b + TR_U, out.ctrl.u);
    put3(b + TR_XI_R, out.ctrl.xi_r);
    put3(b + TR_XI_A, out.ctrl.xi_a);
    put3(b + TR_XI_E, out.ctrl.xi_e);
    put3(b + TR_G_HAT, x3(OFF_GHAT));
    for (var i = 0u; i < N_JOINTS; i++) {
        trace_buf[b + TR_WR_NORM + i] = net_norm(OFF_WR + i * NR_W, NR_W);
        trace_buf[b + TR_WA_NORM + i] = net_norm(OFF_WA + i * NA_W, NA_W);
        trace_buf[b + TR_WE_NORM + i] = net_norm(OFF_WE + i * NE_W, NE_W);
    }
}

@compute @workgroup_size(WG_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    if gid.x >= disp.n_plants {
        return;
    }
    plant = gid.x;
    let np = disp.n_plants;
    var flag = stat_buf[ST_FLAG * np + plant];
    if flag >= FLAG_DONE {
        return;
    }
    var n = 0u;
    var steps = 0u;
    var count = 0u;
    var a: Acc;
    if flag == FLAG_FRESH {
        initial_state();
        a = Acc(vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0), vec3<f32>(0.0),
            vec3<f32>(0.0), vec3<f32>(0.0), 0.0);
        flag = FLAG_RUNNING;
    } else {
        load_plant();
        a = load_acc();
        n = stat_buf[ST_N * np + plant];
        steps = stat_buf[ST_STEPS * np + plant];
        count = stat_buf[ST_COUNT * np + plant];
    }
    let n_steps = iprm(IP_N_STEPS);
    let n_settle = iprm(IP_N_SETTLE);
    let h = prm(P_DT);
    let n_end = min(n + disp.steps_per_dispatch, n_steps + 1u);
    while n < n_end {
        let t = f32(n) * h;
        // The sample's evaluation; its derivative is RK4's k1.
        let out = rhs(t, &x, &racc);
        // MetricsAcc::sample.
        let e = x3(OFF_Q) - out.ref_q;
        let ae = abs(e);
        a.e_max = max(a.e_max, ae);
        a.u_max = max(a.u_max, abs(out.ctrl.u));
        a.i_max = max(a.i_max, abs(x3(OFF_I)));
        if n >= n_settle {
            a.e_ult = max(a.e_ult, ae);
            let y = e * e - a.comp;
            let s = a.sum_sq + y;
            a.comp = (s - a.sum_sq) - y;
            a.sum_sq = s;
            count += 1u;
        }
        if disp.trace_every > 0u {
            var r = disp.trace_rows;
            if n % disp.trace_every == 0u {
                r = n / disp.trace_every;
            } else if n == n_steps {
                r = n / disp.trace_every + 1u;
            }
            if r < disp.trace_rows {
                trace_row(r, t, out);
            }
        }
        if n == n_steps {
            flag = FLAG_DONE;
            n += 1u;
            break;
        }
        rk4_step(t, h);
        update_memory();
        n += 1u;
        steps = n;
        if is_diverged() {
            flag = FLAG_DIVERGED;
            a.t_div = f32(n) * h;
            break;
        }
    }
    // Canary: a loop with a run-time trip count. A driver that caps an invocation's loop
    // iterations (llvmpipe) and has cut a loop above runs this one short too; report that
    // rather than a silently wrong state.
    var canary = 0u;
    for (var c = 0u; c < disp.canary; c++) {
        canary += 1u;
    }
    if canary != disp.canary || (flag == FLAG_RUNNING && n != n_end) {
        flag = FLAG_CUT;
    }
    store_plant();
    store_acc(a);
    stat_buf[ST_N * np + plant] = n;
    stat_buf[ST_FLAG * np + plant] = flag;
    stat_buf[ST_STEPS * np + plant] = steps;
    stat_buf[ST_COUNT * np + plant] = count;
}
