// lanes.wgsl: the loop driver of the N > 1 mapping: a plant spread over LANES invocations
// of a workgroup (PLANTS_PER_WG plants per workgroup). The equations are generated from the
// Rust closed loop (src/backend/gpu/codegen/lanes.rs): lane0_pre (ClosedLoop::rhs_pre),
// lane0_post (the networks from their slots, then ClosedLoop::rhs_post), slot_forward,
// slot_adapt, slot_memory (src/control/srwnn.rs), the RK4 combinations (src/sim/rk4.rs).
//
// Lane 0 owns the plant, filter and g_hat states and the networks' output weights w;
// lanes 1.. own the 81 network-input slots (each slot: a, m, d, theta and mu), slot g on
// lane 1 + g % (LANES - 1), as the slot table (binding 8, written by the host) says. Every
// RK4 stage has two barriers:
//   phase 0: lane 0 computes the stage input of its states, rhs_pre, and writes region A
//            (plant states, surfaces, w, status);
//   barrier;
//   phase 1: each slot lane reads its inputs from region A, updates its memories (first
//            stage of a sample after a step, then tests its states for divergence) and
//            writes phi and a*x of its slots into region B;
//   barrier;
//   phase 2: lane 0 tests for divergence (first stage), combines the networks from region
//            B, runs rhs_post, samples the metrics (first stage) and advances its RK4 data;
//            the slot lanes compute P_k from region B and their adaptation laws and
//            advance theirs.
// Nothing in the step loop indexes a private or function array with a run-time value or
// touches a storage buffer (tests/shaders_naga.rs; the traced variant writes trace_buf).
// The step loop has a uniform trip count (barriers need uniform control flow); a plant
// that has finished idles through the rest of the dispatch.

// One network-input slot of a slot lane: all registers.
struct Slot {
    valid: bool,
    g: u32,
    in_idx: u32,
    net: u32,
    k: u32,
    n: u32,
    g0: u32,
    // State indices of a, m, d, theta.
    off: vec4<u32>,
    lam: f32,
    sig: f32,
    // a, m, d, theta at the sample, their derivative at the current stage, the weighted
    // sum of the stages, and their values at the current stage.
    x: array<f32, 4>,
    kd: array<f32, 4>,
    acc: array<f32, 4>,
    xs: array<f32, 4>,
    mu: f32,
    // The slot's input, surface and output weight at the current stage (from region A).
    xin: f32,
    s: f32,
    w: f32,
    // slot_forward's by-products for slot_adapt.
    z: f32,
    inv_d: f32,
    dphi: f32,
    bad: bool,
}

fn finite(v: f32) -> bool {
    return (bitcast<u32>(v) & 0x7f800000u) != 0x7f800000u;
}

fn slot_init(lane: u32, j: u32, np: u32, plant: u32, cb: u32, fresh: bool) -> Slot {
    var o: Slot;
    let g = (lane - 1u) + j * (LANES - 1u);
    o.valid = lane > 0u && g < N_SLOTS;
    if !o.valid {
        return o;
    }
    let t = g * (SLOT_WORDS / 4u);
    let r0 = slot_tab[t];
    let r1 = slot_tab[t + 1u];
    let r2 = slot_tab[t + 2u];
    let r3 = slot_tab[t + 3u];
    o.g = g;
    o.in_idx = r0.x;
    o.net = r0.y;
    o.k = r0.z;
    o.n = r0.w;
    o.off = r1;
    o.lam = wg_c[cb + r2.x];
    o.sig = wg_c[cb + r2.y];
    o.g0 = r2.z;
    if fresh {
        o.x = array<f32, 4>(bitcast<f32>(r3.x), bitcast<f32>(r3.y), bitcast<f32>(r3.z),
            bitcast<f32>(r3.w));
        o.mu = 0.0;
    } else {
        o.x = array<f32, 4>(state_buf[r1.x * np + plant], state_buf[r1.y * np + plant],
            state_buf[r1.z * np + plant], state_buf[r1.w * np + plant]);
        o.mu = mem_buf[g * np + plant];
    }
    return o;
}

fn slot_phase1(sl: Slot, ab: u32, bb: u32, s: u32, cs: f32, mem: bool) -> Slot {
    var o = sl;
    if !o.valid {
        return o;
    }
    o.xin = wg_a[ab + A_X + o.in_idx];
    o.s = wg_a[ab + A_S + o.net];
    o.w = wg_a[ab + A_W + o.net];
    if mem {
        // ClosedLoop::update_memory for this slot, then its part of is_diverged.
        o.mu = slot_memory(o.xin, o.mu, o.x[1], o.x[2], o.x[3]).mu;
        o.bad = !(finite(o.x[0]) && finite(o.x[1]) && finite(o.x[2]) && finite(o.x[3])
            && finite(o.mu));
    }
    if s == 0u {
        o.xs = o.x;
    } else {
        o.xs = rk4_stage_input_w4(o.x, cs, o.kd).v;
    }
    let f = slot_forward(o.xin, o.mu, o.xs[0], o.xs[1], o.xs[2], o.xs[3]);
    o.z = f.z;
    o.inv_d = f.inv_d;
    o.dphi = f.dphi;
    wg_b[bb + B_PHI + o.g] = f.phi;
    wg_b[bb + B_AX + o.g] = f.ax;
    return o;
}

fn slot_phase2(sl: Slot, bb: u32, s: u32, sixth: f32) -> Slot {
    var o = sl;
    if !o.valid {
        return o;
    }
    let p = exclusive_product(bb + B_PHI + o.g0, o.k, o.n);
    let d = slot_adapt(o.xin, o.mu, o.z, o.inv_d, o.dphi, p, o.w, o.s, o.lam, o.sig,
        o.xs[0], o.xs[1], o.xs[2], o.xs[3]).dw;
    o.kd = d;
    if s == 0u {
        o.acc = d;
    } else if s < 3u {
        o.acc = rk4_accumulate_w4(o.acc, d).v;
    } else {
        o.x = rk4_combine_w4(o.x, sixth, o.acc, d).v;
    }
    return o;
}

fn slot_store(o: Slot, np: u32, plant: u32) {
    if !o.valid {
        return;
    }
    state_buf[o.off.x * np + plant] = o.x[0];
    state_buf[o.off.y * np + plant] = o.x[1];
    state_buf[o.off.z * np + plant] = o.x[2];
    state_buf[o.off.w * np + plant] = o.x[3];
    mem_buf[o.g * np + plant] = o.mu;
}

@compute @workgroup_size(LANES_WG_SIZE)
fn main(@builtin(local_invocation_index) li: u32, @builtin(workgroup_id) wid: vec3<u32>) {
    let np = disp.n_plants;
    let ps = li / LANES;
    let lane = li % LANES;
    let plant_id = wid.x * PLANTS_PER_WG + ps;
    let valid = plant_id < np;
    // Padding invocations read plant np - 1 and write nothing; they take part in the
    // barriers.
    let plant = min(plant_id, np - 1u);
    let ab = ps * A_LEN;
    let bb = ps * B_LEN;
    let cb = ps * N_COEFFS;
    var flag = stat_buf[ST_FLAG * np + plant];
    var running = valid && flag < FLAG_DONE;
    let fresh = flag == FLAG_FRESH;
    for (var i = lane; i < N_COEFFS; i += LANES) {
        wg_c[cb + i] = params[(P_COEFFS + i) * np + plant];
    }
    let h = params[P_DT * np + plant];
    let n_steps = iparams[IP_N_STEPS * np + plant];
    let n_settle = iparams[IP_N_SETTLE * np + plant];
    var x0: L0;
    var k0: L0;
    var acc0: L0;
    var xs0: L0;
    var pre: Pre;
    var a: Acc;
    var n = 0u;
    var steps = 0u;
    var count = 0u;
    if lane == 0u {
        if fresh {
            x0 = l0_of_state(initial_state(load_coeffs(np, plant)).x);
            flag = FLAG_RUNNING;
        } else {
            x0 = load_l0(np, plant);
            a = load_acc(np, plant);
            n = stat_buf[ST_N * np + plant];
            steps = stat_buf[ST_STEPS * np + plant];
            count = stat_buf[ST_COUNT * np + plant];
        }
    }
    workgroupBarrier();
    var sl = slots_init(lane, np, plant, cb, fresh);
    let n_end = min(n + disp.steps_per_dispatch, n_steps + 1u);
    let half = 0.5 * h;
    let sixth = h / 6.0;
    for (var it = 0u; it < disp.steps_per_dispatch; it++) {
        let t = f32(n) * h;
        for (var s = 0u; s < 4u; s++) {
            var cs = half;
            var ts = t + half;
            if s == 0u {
                cs = 0.0;
                ts = t;
            }
            if s == 3u {
                cs = h;
                ts = t + h;
            }
            // Phase 0.
            if lane == 0u {
                var st = 0.0;
                if running {
                    xs0 = x0;
                    if s > 0u {
                        xs0 = rk4_stage_input_l0(x0, cs, k0).v;
                    }
                    let p0 = lane0_pre(ts, xs0, cb);
                    pre = p0.pre;
                    write_region_a(ab, p0.a);
                    st = select(1.0, 2.0, s == 0u && n > 0u);
                }
                wg_a[ab + A_STATUS] = st;
                wg_a[ab + A_N] = f32(n);
            }
            workgroupBarrier();
            // Phase 1.
            let status = wg_a[ab + A_STATUS];
            if lane > 0u && status > 0.0 {
                sl = slots_phase1(sl, ab, bb, s, cs, status > 1.5);
                if s == 0u {
                    wg_b[bb + B_BAD + lane] = select(0.0, 1.0, status > 1.5 && slots_bad(sl));
                    if TRACED {
                        let row = trace_row_of(u32(wg_a[ab + A_N]), n_steps);
                        if row < disp.trace_rows {
                            sl = slots_trace(sl, row);
                        }
                    }
                }
            }
            workgroupBarrier();
            // Phase 2.
            if lane == 0u && running {
                var go = true;
                if s == 0u && n > 0u && lane0_diverged(x0, bb) {
                    flag = FLAG_DIVERGED;
                    a.t_div = f32(n) * h;
                    running = false;
                    go = false;
                }
                if go {
                    let r = lane0_post(pre, xs0, bb, cb);
                    k0 = r.dx;
                    if s == 0u {
                        // MetricsAcc::sample.
                        let e = vec3<f32>(x0[OFF_Q], x0[OFF_Q + 1u], x0[OFF_Q + 2u])
                            - vec3<f32>(r.ref_q[0], r.ref_q[1], r.ref_q[2]);
                        let u = vec3<f32>(r.u[0], r.u[1], r.u[2]);
                        let cur = vec3<f32>(x0[OFF_I], x0[OFF_I + 1u], x0[OFF_I + 2u]);
                        a = sample_metrics(a, n, n_settle, e, u, cur);
                        if n >= n_settle {
                            count += 1u;
                        }
                        if TRACED {
                            let row = trace_row_of(n, n_steps);
                            if row < disp.trace_rows {
                                write_trace_l0(row, t, x0, r);
                            }
                        }
                        if n == n_steps {
                            flag = FLAG_DONE;
                            n += 1u;
                            running = false;
                        } else {
                            acc0 = k0;
                        }
                    } else if s < 3u {
                        acc0 = rk4_accumulate_l0(acc0, k0).v;
                    } else {
                        x0 = rk4_combine_l0(x0, sixth, acc0, k0).v;
                        n += 1u;
                        steps = n;
                    }
                }
            }
            if lane > 0u && status > 0.0 {
                sl = slots_phase2(sl, bb, s, sixth);
            }
        }
    }
    // Canary (see single.wgsl).
    var canary = 0u;
    for (var i = 0u; i < disp.canary; i++) {
        canary += 1u;
    }
    if lane == 0u && valid {
        if canary != disp.canary || (flag == FLAG_RUNNING && n != n_end) {
            flag = FLAG_CUT;
        }
        store_l0(np, plant, x0);
        store_acc(np, plant, a);
        stat_buf[ST_N * np + plant] = n;
        stat_buf[ST_FLAG * np + plant] = flag;
        stat_buf[ST_STEPS * np + plant] = steps;
        stat_buf[ST_COUNT * np + plant] = count;
    }
    if lane > 0u && valid {
        slots_store(sl, np, plant);
    }
}
