// common.wgsl: bindings, per-plant accessors and numerics shared by every piece.
//
// Pieces are concatenated in a fixed order after the generated header
// (src/backend/gpu/kernel.rs): header, common, model, control, closed_loop.
// Every layout constant (OFF_*, MEM_*, P_*, IP_*, ACC_*, ST_*, TR_*, WG_SIZE, ...) comes
// from that header; none is written here by hand.
//
// Storage is structure-of-arrays: component j of plant p is at [j * disp.n_plants + p],
// so consecutive invocations touch consecutive words.

struct Dispatch {
    // Plants in this chunk (the stride of every per-plant buffer).
    n_plants: u32,
    // Samples (loop iterations) one dispatch advances each plant by.
    steps_per_dispatch: u32,
    // Trace every k-th sample (0: no trace).
    trace_every: u32,
    // Rows the trace buffer holds.
    trace_rows: u32,
    // Trip count of the canary loop (see closed_loop.wgsl main).
    canary: u32,
    pad0: u32,
    pad1: u32,
    pad2: u32,
}

@group(0) @binding(0) var<uniform> disp: Dispatch;
// Per-plant f32 parameters (the flattened ClosedLoop<f32>), P_* offsets.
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

// The plant this invocation integrates.
var<private> plant: u32;

fn prm(k: u32) -> f32 {
    return params[k * disp.n_plants + plant];
}

fn prm3(k: u32) -> vec3<f32> {
    return vec3<f32>(prm(k), prm(k + 1u), prm(k + 2u));
}

fn iprm(k: u32) -> u32 {
    return iparams[k * disp.n_plants + plant];
}

// Finite test on the bits: WGSL lets implementations assume that no NaN or infinity
// occurs, so comparisons cannot be trusted to detect them.
fn is_finite_f32(v: f32) -> bool {
    return (bitcast<u32>(v) & 0x7f800000u) != 0x7f800000u;
}

// sin and cos with a Cody-Waite reduction by pi/2 and the Cephes minimax polynomials on
// [-pi/4, pi/4]. Vulkan bounds the builtins only in absolute terms on [-pi, pi]; these are
// within about 2 ulp for the arguments of a run (|x| < 2^16 * pi/2).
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
    var r: SinCos;
    if q == 0 {
        r = SinCos(sp, cp);
    } else if q == 1 {
        r = SinCos(cp, -sp);
    } else if q == 2 {
        r = SinCos(-sp, -cp);
    } else {
        r = SinCos(-cp, sp);
    }
    return r;
}

fn sin_r(x: f32) -> f32 {
    return sincos(x).s;
}

fn cos_r(x: f32) -> f32 {
    return sincos(x).c;
}

// Per-invocation working arrays: the state x, the RK4 stage state xs, the stage
// derivative kstage and the weighted sum of the stages racc (which first holds k1), and the
// SRWNN memories mu (held over a step).
var<private> x: array<f32, STATE_LEN>;
var<private> xs: array<f32, STATE_LEN>;
var<private> kstage: array<f32, STATE_LEN>;
var<private> racc: array<f32, STATE_LEN>;
var<private> mu: array<f32, MEM_LEN>;
