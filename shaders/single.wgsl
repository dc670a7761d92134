// single.wgsl: the loop driver of the N = 1 mapping (one invocation per plant). The
// equations (rhs_stage, update_memory, initial_state, the RK4 combinations, is_diverged) are
// generated from the Rust closed loop (src/backend/gpu/codegen/single.rs); this file
// sequences them. Mirrors src/sim/run.rs and src/sim/rk4.rs.
//
// The plant lives in function-scope arrays (State, Mem, Coeffs) that are indexed by
// literals only, so the compiler can keep them in registers: nothing in the step loop
// indexes an array with a run-time value or touches a storage buffer (tests/shaders_naga.rs
// checks it; the traced variant writes trace_buf there). The coefficients are read once
// per dispatch, the state, memories and accumulators at its start and written at its end.
//
// A dispatch advances each running plant by at most disp.steps_per_dispatch samples.
// Sample n (t_n = f32(n) * dt) is RK4's first stage: its right-hand side gives u for the
// metrics and k1. Unless n = n_steps, stages 2..4 follow, then the memory update and the
// divergence test. Every sample is thus evaluated exactly once, however the steps are cut
// into dispatches.
//
// The four stages are four calls of rhs_stage, each with its stage's weights
// (rk4::STAGE_SUM_WEIGHTS as the header's RK4_A*, RK4_B* constants, so the compiler folds
// the multiplications by 0, 1 and 2), inside one loop over the samples. A CPU Vulkan driver executes a loop under an
// execution mask and blends every value the loop carries from one iteration to the next;
// with the stages unrolled, acc and xs live within one iteration and only x, mu and the
// accumulators are carried (a stage loop carried acc and xs, 720 blends per stage).
@compute @workgroup_size(WG_SIZE)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let np = disp.n_plants;
    if gid.x >= np {
        return;
    }
    let plant = gid.x;
    var flag = stat_buf[ST_FLAG * np + plant];
    if flag >= FLAG_DONE {
        return;
    }
    let c = load_coeffs(np, plant);
    let h = params[P_DT * np + plant];
    let n_steps = iparams[IP_N_STEPS * np + plant];
    let n_settle = iparams[IP_N_SETTLE * np + plant];
    var x: State;
    var mu: Mem;
    var a: Acc;
    var n = 0u;
    var steps = 0u;
    var count = 0u;
    if flag == FLAG_FRESH {
        x = initial_state(c).x;
        flag = FLAG_RUNNING;
    } else {
        x = load_state(np, plant);
        mu = load_mem(np, plant);
        a = load_acc(np, plant);
        n = stat_buf[ST_N * np + plant];
        steps = stat_buf[ST_STEPS * np + plant];
        count = stat_buf[ST_COUNT * np + plant];
    }
    let n_end = min(n + disp.steps_per_dispatch, n_steps + 1u);
    let half = 0.5 * h;
    let sixth = h / 6.0;
    // xs: the next stage's input; acc: the weighted sum of the stages so far (both set by
    // the first stage: its weight of the old acc is 0).
    var xs: State;
    var acc: State;
    while n < n_end {
        let t = f32(n) * h;
        let r = rhs_stage(t, x, mu, c, acc, RK4_A1, RK4_B1, x, half, &acc, &xs);
        // MetricsAcc::sample.
        let e = vec3<f32>(x[OFF_Q], x[OFF_Q + 1u], x[OFF_Q + 2u])
            - vec3<f32>(r.ref_q[0], r.ref_q[1], r.ref_q[2]);
        let u = vec3<f32>(r.u[0], r.u[1], r.u[2]);
        let cur = vec3<f32>(x[OFF_I], x[OFF_I + 1u], x[OFF_I + 2u]);
        a = sample_metrics(a, n, n_settle, e, u, cur);
        if n >= n_settle {
            count += 1u;
        }
        if TRACED {
            let row = trace_row_of(n, n_steps);
            if row < disp.trace_rows {
                write_trace_row(row, t, x, r);
            }
        }
        n += 1u;
        if n > n_steps {
            flag = FLAG_DONE;
            break;
        }
        // Stages 2..4 (the last stage's input, x + h k4, is not used).
        _ = rhs_stage(t + half, xs, mu, c, acc, RK4_A2, RK4_B2, x, half, &acc, &xs);
        _ = rhs_stage(t + half, xs, mu, c, acc, RK4_A3, RK4_B3, x, h, &acc, &xs);
        _ = rhs_stage(t + h, xs, mu, c, acc, RK4_A4, RK4_B4, x, h, &acc, &xs);
        x = rk4_finish(x, sixth, acc).v;
        mu = update_memory(x, mu).mu;
        steps = n;
        if is_diverged(x, mu) {
            flag = FLAG_DIVERGED;
            a.t_div = f32(n) * h;
            break;
        }
    }
    // Canary: a loop with a run-time trip count. A driver that caps an invocation's loop
    // iterations (llvmpipe) and has cut a loop above runs this one short too; report that
    // rather than a silently wrong state.
    var canary = 0u;
    for (var i = 0u; i < disp.canary; i++) {
        canary += 1u;
    }
    if canary != disp.canary || (flag == FLAG_RUNNING && n != n_end) {
        flag = FLAG_CUT;
    }
    store_state(np, plant, x);
    store_mem(np, plant, mu);
    store_acc(np, plant, a);
    stat_buf[ST_N * np + plant] = n;
    stat_buf[ST_FLAG * np + plant] = flag;
    stat_buf[ST_STEPS * np + plant] = steps;
    stat_buf[ST_COUNT * np + plant] = count;
}
