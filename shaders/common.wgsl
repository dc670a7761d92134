// common.wgsl: bindings and numerics shared by both mappings.
//
// Pieces are concatenated in a fixed order (src/backend/gpu/kernel.rs): the generated
// header, this file, the generated closed loop, the loop driver (single.wgsl or
// lanes.wgsl). Every layout constant (OFF_*, MEM_*, P_*, IP_*, ACC_*, ST_*, TR_*, WG_SIZE,
// ...) and the Dispatch struct come from that header; none is written here by hand.
//
// Storage is structure-of-arrays: component j of plant p is at [j * disp.n_plants + p],
// so consecutive invocations touch consecutive words.

@group(0) @binding(0) var<uniform> disp: Dispatch;
// Per-plant f32 parameters: dt, then the coefficients (ClosedLoop::coeffs order).
@group(0) @binding(1) var<storage, read> params: array<f32>;
// Per-plant integer parameters, IP_* offsets.
@group(0) @binding(2) var<storage, read> iparams: array<u32>;
// The 360-float ODE state, OFF_* offsets.
@group(0) @binding(3) var<storage, read_write> state_buf: array<f32>;
// The 81-float SRWNN memory, MEM_* offsets.
@group(0) @binding(4) var<storage, read_write> mem_buf: array<f32>;
// Metric accumulators, ACC_* offsets.
@group(0) @binding(5) var<storage, read_write> acc_buf: array<f32>;
// Run status (next sample, flag, steps, window count), ST_* offsets.
@group(0) @binding(6) var<storage, read_write> stat_buf: array<u32>;
// Decimated trace of plant 0, TRACE_ROW_LEN floats a row, TR_* offsets.
@group(0) @binding(7) var<storage, read_write> trace_buf: array<f32>;

// sin and cos with a Cody-Waite reduction by pi/2 and the Cephes minimax polynomials on
// [-pi/4, pi/4]. Vulkan bounds the builtins only in absolute terms on [-pi, pi]; these are
// within about 2 ulp for the arguments of a run (|x| < 2^16 * pi/2). The generated code
// calls sincos once for the sin and the cos of one argument.
const PIO2_1: f32 = 1.5703125;
const PIO2_2: f32 = 4.837512969970703125e-4;
const PIO2_3: f32 = 7.54978995489188216e-8;
const TWO_OVER_PI: f32 = 0.636619772367581343;

struct SinCos {
    s: f32,
    c: f32,
}

fn sincos(x: f32) -> SinCos {
    let j = round(x * TWO_OVER_PI);
    let y = ((x - j * PIO2_1) - j * PIO2_2) - j * PIO2_3;
    let z = y * y;
    let sp = y + y * z * (-1.6666654611e-1 + z * (8.3321608736e-3 + z * -1.9515295891e-4));
    let cp = 1.0 - 0.5 * z
        + z * z * (4.166664568298827e-2 + z * (-1.388731625493765e-3 + z * 2.443315711809948e-5));
    let q = i32(j) & 3;
    // Quadrant by selects (no branch): q = 0: (sp, cp), 1: (cp, -sp), 2: (-sp, -cp),
    // 3: (-cp, sp).
    let odd = (q & 1) == 1;
    let s = select(sp, cp, odd);
    let c = select(cp, sp, odd);
    let s_neg = q >= 2;
    let c_neg = q == 1 || q == 2;
    return SinCos(select(s, -s, s_neg), select(c, -c, c_neg));
}

// Metric accumulators (MetricsAcc), in f32 with compensated (Kahan) sums of e^2.
struct Acc {
    e_max: vec3<f32>,
    e_ult: vec3<f32>,
    sum_sq: vec3<f32>,
    comp: vec3<f32>,
    u_max: vec3<f32>,
    i_max: vec3<f32>,
    t_div: f32,
}

fn acc3(k: u32, np: u32, plant: u32) -> vec3<f32> {
    return vec3<f32>(acc_buf[k * np + plant], acc_buf[(k + 1u) * np + plant],
        acc_buf[(k + 2u) * np + plant]);
}

fn store_acc3(k: u32, np: u32, plant: u32, v: vec3<f32>) {
    acc_buf[k * np + plant] = v.x;
    acc_buf[(k + 1u) * np + plant] = v.y;
    acc_buf[(k + 2u) * np + plant] = v.z;
}

fn load_acc(np: u32, plant: u32) -> Acc {
    return Acc(acc3(ACC_E_MAX, np, plant), acc3(ACC_E_ULT, np, plant),
        acc3(ACC_SUM, np, plant), acc3(ACC_COMP, np, plant), acc3(ACC_U_MAX, np, plant),
        acc3(ACC_I_MAX, np, plant), acc_buf[ACC_T_DIV * np + plant]);
}

fn store_acc(np: u32, plant: u32, a: Acc) {
    store_acc3(ACC_E_MAX, np, plant, a.e_max);
    store_acc3(ACC_E_ULT, np, plant, a.e_ult);
    store_acc3(ACC_SUM, np, plant, a.sum_sq);
    store_acc3(ACC_COMP, np, plant, a.comp);
    store_acc3(ACC_U_MAX, np, plant, a.u_max);
    store_acc3(ACC_I_MAX, np, plant, a.i_max);
    acc_buf[ACC_T_DIV * np + plant] = a.t_div;
}

// MetricsAcc::sample at sample n: e = q - q_d, u and i.
fn sample_metrics(a0: Acc, n: u32, n_settle: u32, e: vec3<f32>, u: vec3<f32>, i: vec3<f32>) -> Acc {
    var a = a0;
    let ae = abs(e);
    a.e_max = max(a.e_max, ae);
    a.u_max = max(a.u_max, abs(u));
    a.i_max = max(a.i_max, abs(i));
    if n >= n_settle {
        a.e_ult = max(a.e_ult, ae);
        let y = e * e - a.comp;
        let s = a.sum_sq + y;
        a.comp = (s - a.sum_sq) - y;
        a.sum_sq = s;
    }
    return a;
}

// The trace row of sample n (disp.trace_rows when the sample is not traced): every
// trace_every-th sample and the last.
fn trace_row_of(n: u32, n_steps: u32) -> u32 {
    var r = disp.trace_rows;
    if disp.trace_every > 0u {
        if n % disp.trace_every == 0u {
            r = n / disp.trace_every;
        } else if n == n_steps {
            r = n / disp.trace_every + 1u;
        }
    }
    return r;
}

// The flush of the CPU-device variant (Variant::flush): v, or 0 where |v| < FLUSH_BELOW.
fn flush_tiny(v: f32) -> f32 {
    return select(v, 0.0, abs(v) < FLUSH_BELOW);
}
