//! The `N > 1` mapping: one plant over `N` invocations ("lanes") of a workgroup, four
//! plants per workgroup.
//!
//! - Lane 0 (the plant lane) owns the 15 plant, 9 filter and 3 ĝ states and the output
//!   weights w of the nine networks (36 states): it runs [`ClosedLoop::rhs_pre`] (reference,
//!   disturbances, trigonometric functions, surfaces), combines the networks from their
//!   slots ([`srwnn::combine`], the adaptation of w) and runs [`ClosedLoop::rhs_post`]
//!   (the rest of the controller, the plant, the Cholesky solve).
//! - Lanes 1..N-1 own the 81 network-input slots, slot g on lane 1 + g mod (N-1): each
//!   slot's a_k, m_k, d_k, θ_k (with their RK4 stage data) and μ_k. They run
//!   [`srwnn::slot_forward`], [`srwnn::slot_theta`] with [`srwnn::adapt`] and
//!   [`srwnn::slot_memory`].
//! - Per RK4 stage, two barriers: lane 0 writes region A (the plant states at the stage,
//!   the surfaces, the w) → barrier → the slot lanes write region B (φ_k and a_k x_k of each
//!   slot) → barrier → lane 0 and the slot lanes finish the stage from region B.
//!
//! The memory update after a step is done by the slot lanes at the next sample's first
//! stage (it needs the new plant states from region A), followed there by the divergence
//! test (each lane tests its own states; lane 0 reads the slot lanes' flags). The slot
//! table (a uniform written by the host, [`slot_table`]) tells each lane where its slots'
//! weights, inputs and gains are; it is built from the Rust layout and network definitions
//! ([`network`], [`input_slot`], [`ControllerCoeffs::net_gains`], the traced initial
//! weights), not written by hand. The loop driver is `shaders/lanes.wgsl`.

use super::emit::{Module, OutGroup, RootFn};
use super::single::{coeff_inputs, group};
use super::sym::{self, Op, Sym};
use super::{flushed_slot, state_name, Variant};
use crate::control::dsc::{input_slot, network, NetOuts, Surfaces, N_NETS};
use crate::control::srwnn;
use crate::layout::*;
use crate::model::arm::ArmTrig;
use crate::model::signals::{DistSample, RefSample};
use crate::real::Real;
use crate::sim::closed_loop::{ClosedLoop, RhsPre};
use std::fmt::Write;

/// Network-input slots (= memories).
pub const N_SLOTS: usize = MEM_LEN;
/// Plants per workgroup in the lanes mapping.
pub const PLANTS_PER_WG: usize = 4;
/// u32 words per slot in the slot table.
pub const SLOT_WORDS: usize = 16;
/// Region A (per plant): the 15 plant states at the stage.
pub const A_X: usize = 0;
/// Region A: the surface of each network.
pub const A_S: usize = A_X + OFF_V1F;
/// Region A: the output weight w of each network (at the stage).
pub const A_W: usize = A_S + N_NETS;
/// Region A: 0 stopped, 1 running, 2 running and the memories are due (first stage of a
/// sample after a step).
pub const A_STATUS: usize = A_W + N_NETS;
/// Region A: the sample index n (as f32, exact below 2^24).
pub const A_N: usize = A_STATUS + 1;
/// Region A: words per plant.
pub const A_LEN: usize = A_N + 1;
/// Region B (per plant): φ(z_k) of each slot.
pub const B_PHI: usize = 0;
/// Region B: a_k x_k of each slot.
pub const B_AX: usize = B_PHI + N_SLOTS;
/// Region B: the divergence flag of each lane (1.0: diverged).
pub const B_BAD: usize = B_AX + N_SLOTS;

/// Words of region B for `lanes` lanes.
pub fn b_len(lanes: usize) -> usize {
    B_BAD + lanes
}

/// Slots per slot lane.
pub fn slots_per_lane(lanes: usize) -> usize {
    N_SLOTS.div_ceil(lanes.max(2) - 1)
}

/// Invocations per workgroup of the mapping with `lanes` lanes (64 for one lane).
pub fn workgroup_size(lanes: usize) -> usize {
    if lanes == 1 {
        super::WG_SIZE
    } else {
        PLANTS_PER_WG * lanes
    }
}

/// The states of lane 0, in its array order: plant and filter states, ĝ, the nine w.
pub fn lane0_slots() -> Vec<usize> {
    let mut v: Vec<usize> = (0..OFF_WR).collect();
    v.extend(OFF_GHAT..OFF_GHAT + N_JOINTS);
    for net in 0..N_NETS {
        let nw = network(net);
        v.push(nw.w_off + w_out(nw.n_in));
    }
    v
}

/// Number of lane-0 states.
pub const L0_LEN: usize = OFF_WR + N_JOINTS + N_NETS;

/// Header constants of the lanes mapping (empty for one lane).
pub fn header(v: Variant) -> String {
    if v.lanes == 1 {
        return String::new();
    }
    let mut s = String::from("// The lanes mapping (src/backend/gpu/codegen/lanes.rs).\n");
    let consts = [
        ("PLANTS_PER_WG", PLANTS_PER_WG),
        ("LANES_WG_SIZE", workgroup_size(v.lanes)),
        ("SLOTS_PER_LANE", slots_per_lane(v.lanes)),
        ("N_SLOTS", N_SLOTS),
        ("N_NETS", N_NETS),
        ("SLOT_WORDS", SLOT_WORDS),
        ("SLOT_VEC4", N_SLOTS * SLOT_WORDS / 4),
        ("L0_LEN", L0_LEN),
        ("A_X", A_X),
        ("A_S", A_S),
        ("A_W", A_W),
        ("A_STATUS", A_STATUS),
        ("A_N", A_N),
        ("A_LEN", A_LEN),
        ("B_PHI", B_PHI),
        ("B_AX", B_AX),
        ("B_BAD", B_BAD),
        ("B_LEN", b_len(v.lanes)),
    ];
    for (n, val) in consts {
        let _ = writeln!(s, "const {n}: u32 = {val}u;");
    }
    s
}

/// The coefficient index of each network's λ and σ ([`ControllerCoeffs::net_gains`]),
/// read off a trace whose inputs are the coefficients in order.
fn gain_indices() -> Vec<(usize, usize)> {
    let (t, gains) = sym::trace(|| {
        let c = coeff_inputs(0, |i| format!("c{i}"));
        let cl = ClosedLoop::<Sym>::from_coeffs(0, &c);
        (0..N_NETS)
            .map(|n| cl.ctrl.net_gains(n))
            .collect::<Vec<_>>()
    });
    let idx = |s: Sym| match t.nodes[s.0 as usize].0 {
        Op::Input(i) => i as usize,
        other => panic!("a network gain is not a coefficient: {other:?}"),
    };
    gains.into_iter().map(|(l, s)| (idx(l), idx(s))).collect()
}

/// The initial weights (a, m, d, θ) of every slot, read off the traced initial state
/// (they must be literals: the slot lanes start from them without the coefficients).
fn initial_weights() -> Vec<[f32; 4]> {
    let (t, x) = sym::trace(|| {
        let c = coeff_inputs(0, |i| format!("c{i}"));
        ClosedLoop::<Sym>::from_coeffs(0, &c).initial_state().0
    });
    let lit = |s: Sym| match t.nodes[s.0 as usize].0 {
        Op::Lit(b) => f32::from_bits(b),
        other => panic!("an initial network weight is not a constant: {other:?}"),
    };
    (0..N_SLOTS)
        .map(|g| {
            let (net, k) = slot_net(g);
            let nw = network(net);
            let n = nw.n_in;
            [w_a(n, k), w_m(n, k), w_d(n, k), w_theta(n, k)].map(|o| lit(x[nw.w_off + o]))
        })
        .collect()
}

/// Network and input index of slot `g` (slots in memory order).
pub fn slot_net(g: usize) -> (usize, usize) {
    let net = (0..N_NETS)
        .rev()
        .find(|&n| network(n).mem_off <= g)
        .expect("slot in range");
    (net, g - network(net).mem_off)
}

/// The slot table: [`SLOT_WORDS`] u32 per slot: input state index, network, k, n, the
/// state indices of a_k, m_k, d_k, θ_k, the coefficient indices of λ and σ, the first slot
/// of the network, 0, and the initial a_k, m_k, d_k, θ_k (f32 bits).
pub fn slot_table() -> Vec<u32> {
    let gains = gain_indices();
    let init = initial_weights();
    let mut t = Vec::with_capacity(N_SLOTS * SLOT_WORDS);
    for (g, w0) in init.iter().enumerate() {
        let (net, k) = slot_net(g);
        let nw = network(net);
        let n = nw.n_in;
        let row = [
            input_slot(nw.kind, k),
            net,
            k,
            n,
            nw.w_off + w_a(n, k),
            nw.w_off + w_m(n, k),
            nw.w_off + w_d(n, k),
            nw.w_off + w_theta(n, k),
            gains[net].0,
            gains[net].1,
            nw.mem_off,
            0,
        ];
        t.extend(row.iter().map(|&v| v as u32));
        t.extend(w0.iter().map(|v| v.to_bits()));
    }
    t
}

/// Inputs of lane 0's states at `var[i]`, as a full state (other slots are an
/// identifier that does not exist, so a trace that used them would not compile).
fn lane0_state(var: &str, flush: bool) -> [Sym; STATE_LEN] {
    let l0 = lane0_slots();
    std::array::from_fn(|j| match l0.iter().position(|&s| s == j) {
        Some(i) => Sym::input_with(
            format!("{var}[{i}u]"),
            state_name(j),
            flush && flushed_slot(j),
        ),
        None => Sym::input("NOT_ON_LANE_0", state_name(j)),
    })
}

/// RhsPre flattened: reference (q, q̇, q̈), disturbances (r, a, e), trigonometric
/// functions (c2, c3, c23, s2, s3, s23, ca, sa), surfaces (s1, s3, s4).
fn pre_flat(p: &RhsPre<Sym>) -> Vec<Sym> {
    let r = &p.reference;
    let d = &p.dist;
    let t = &p.trig;
    let s = &p.surfaces;
    let mut v = Vec::new();
    for a in [r.q, r.qd, r.qdd, d.r, d.a, d.e] {
        v.extend(a);
    }
    v.extend([t.c2, t.c3, t.c23, t.s2, t.s3, t.s23]);
    v.extend(t.ca);
    v.extend(t.sa);
    for a in [s.s1, s.s3, s.s4] {
        v.extend(a);
    }
    v
}

fn pre_unflat(v: &[Sym]) -> RhsPre<Sym> {
    let a3 = |o: usize| -> [Sym; 3] { [v[o], v[o + 1], v[o + 2]] };
    RhsPre {
        reference: RefSample {
            q: a3(0),
            qd: a3(3),
            qdd: a3(6),
        },
        dist: DistSample {
            r: a3(9),
            a: a3(12),
            e: a3(15),
        },
        trig: ArmTrig {
            c2: v[18],
            c3: v[19],
            c23: v[20],
            s2: v[21],
            s3: v[22],
            s23: v[23],
            ca: a3(24),
            sa: a3(27),
        },
        surfaces: Surfaces {
            s1: a3(30),
            s3: a3(33),
            s4: a3(36),
        },
    }
}

/// Length of the flattened RhsPre.
pub const PRE_LEN: usize = 39;

/// [`srwnn::combine`] of a network of `N` inputs from slices: (y, Φ).
fn combine_n<const N: usize>(phi: &[Sym], ax: &[Sym], wout: Sym) -> (Sym, Sym) {
    let phi: [Sym; N] = phi.try_into().expect("N slots");
    let ax: [Sym; N] = ax.try_into().expect("N slots");
    let (y, big_phi, _) = srwnn::combine(&phi, &ax, wout);
    (y, big_phi)
}

fn emit_lane0(m: &mut Module, v: Variant) {
    let (t, (pre, a)) = sym::trace(|| {
        let c = coeff_inputs(v.n_dist, |i| format!("wg_c[cb + {i}u]"));
        let cl = ClosedLoop::<Sym>::from_coeffs(v.n_dist, &c);
        let ts = Sym::input("t", "t");
        let x = lane0_state("xs", v.flush);
        let pre = cl.rhs_pre(ts, &x);
        let mut a: Vec<Sym> = x[..OFF_V1F].to_vec();
        a.extend((0..N_NETS).map(|n| pre.surfaces.of(network(n).kind, network(n).joint)));
        a.extend((0..N_NETS).map(|n| x[network(n).w_off + w_out(network(n).n_in)]));
        (pre_flat(&pre), a)
    });
    m.root(
        &t,
        RootFn {
            name: "lane0_pre",
            params: "t: f32, xs: L0, cb: u32",
            out_struct: "Lane0Pre",
            outputs: vec![group("pre", &pre, None), group("a", &a, None)],
            doc: "Lane 0, before the networks: ClosedLoop::rhs_pre, and region A (plant states,\n\
                  the surface and the w of each network).",
            named_inputs: true,
        },
    );
    let (t, (dx, out)) = sym::trace(|| {
        let c = coeff_inputs(v.n_dist, |i| format!("wg_c[cb + {i}u]"));
        let cl = ClosedLoop::<Sym>::from_coeffs(v.n_dist, &c);
        let pre_in: Vec<Sym> = (0..PRE_LEN)
            .map(|i| Sym::input(format!("pre[{i}u]"), format!("pre{i}")))
            .collect();
        let pre = pre_unflat(&pre_in);
        let x = lane0_state("xs", v.flush);
        let phi: Vec<Sym> = (0..N_SLOTS)
            .map(|g| Sym::input(format!("wg_b[bb + {}u]", B_PHI + g), format!("phi{g}")))
            .collect();
        let ax: Vec<Sym> = (0..N_SLOTS)
            .map(|g| Sym::input(format!("wg_b[bb + {}u]", B_AX + g), format!("ax{g}")))
            .collect();
        let mut dx = [Sym::zero(); STATE_LEN];
        let mut y = [Sym::zero(); N_NETS];
        for net in 0..N_NETS {
            let nw = network(net);
            let r = nw.mem_off..nw.mem_off + nw.n_in;
            let iw = nw.w_off + w_out(nw.n_in);
            let (yn, big_phi) = match nw.n_in {
                NR_IN => combine_n::<NR_IN>(&phi[r.clone()], &ax[r], x[iw]),
                NA_IN => combine_n::<NA_IN>(&phi[r.clone()], &ax[r], x[iw]),
                _ => combine_n::<NE_IN>(&phi[r.clone()], &ax[r], x[iw]),
            };
            let (lambda, sigma) = cl.ctrl.net_gains(net);
            let s = pre.surfaces.of(nw.kind, nw.joint);
            dx[iw] = srwnn::adapt(big_phi, s, lambda, sigma, x[iw]);
            y[net] = yn;
        }
        let xi = NetOuts {
            xi_r: [y[0], y[1], y[2]],
            xi_a: [y[3], y[4], y[5]],
            xi_e: [y[6], y[7], y[8]],
        };
        let out = cl.rhs_post(&pre, &x, &xi, &mut dx);
        let dx0: Vec<Sym> = lane0_slots().iter().map(|&j| dx[j]).collect();
        (dx0, out)
    });
    let l0 = lane0_slots();
    let names = move |i: usize| format!("d/dt {}", state_name(l0[i]));
    m.root(
        &t,
        RootFn {
            name: "lane0_post",
            params: "pre: Pre, xs: L0, bb: u32, cb: u32",
            out_struct: "Lane0Post",
            outputs: vec![
                OutGroup {
                    field: "dx".into(),
                    values: dx,
                    scalar: false,
                    names: Some(Box::new(names)),
                },
                group("u", &out.ctrl.u, None),
                group("xi_r", &out.ctrl.xi_r, None),
                group("xi_a", &out.ctrl.xi_a, None),
                group("xi_e", &out.ctrl.xi_e, None),
                group("ref_q", &out.reference.q, None),
            ],
            doc: "Lane 0, after the slot lanes: each network from region B (srwnn::combine and\n\
                  the adaptation of w), then ClosedLoop::rhs_post.",
            named_inputs: true,
        },
    );
}

fn emit_slots(m: &mut Module, flush: bool) {
    let w = |n: &str| Sym::input_with(n, n, flush);
    let (t, f) = sym::trace(|| {
        let (x, mu) = (Sym::input("xin", "xin"), w("mu"));
        srwnn::slot_forward(x, mu, w("wa"), w("wm"), w("wd"), w("wt"))
    });
    m.root(
        &t,
        RootFn {
            name: "slot_forward",
            params: "xin: f32, mu: f32, wa: f32, wm: f32, wd: f32, wt: f32",
            out_struct: "SlotFwd",
            outputs: [
                ("z", f.z),
                ("inv_d", f.inv_d),
                ("phi", f.phi),
                ("dphi", f.dphi),
                ("ax", f.ax),
            ]
            .into_iter()
            .map(|(n, v)| OutGroup {
                field: n.into(),
                values: vec![v],
                scalar: true,
                names: None,
            })
            .collect(),
            doc: "srwnn::slot_forward of one slot (weights a, m, d, theta at the stage).",
            named_inputs: true,
        },
    );
    let (t, d) = sym::trace(|| {
        let i = |n: &str| Sym::input(n, n);
        let (x, mu) = (i("xin"), w("mu"));
        let f = srwnn::SlotFwd {
            z: i("z"),
            inv_d: i("inv_d"),
            phi: Sym::zero(),
            dphi: i("dphi"),
            ax: Sym::zero(),
        };
        let th = srwnn::slot_theta(x, mu, &f, i("p"), i("wout"));
        let ws = [w("wa"), w("wm"), w("wd"), w("wt")];
        let (s, lambda, sigma) = (i("s"), i("lambda"), i("sigma"));
        let d: [Sym; 4] = std::array::from_fn(|j| srwnn::adapt(th[j], s, lambda, sigma, ws[j]));
        d
    });
    m.root(
        &t,
        RootFn {
            name: "slot_adapt",
            params:
                "xin: f32, mu: f32, z: f32, inv_d: f32, dphi: f32, p: f32, wout: f32, s: f32,\n    \
                     lambda: f32, sigma: f32, wa: f32, wm: f32, wd: f32, wt: f32",
            out_struct: "SlotAdapt",
            outputs: vec![group("dw", &d, None)],
            doc: "srwnn::slot_theta and srwnn::adapt of one slot: d/dt of a, m, d, theta.",
            named_inputs: true,
        },
    );
    let (t, mu) = sym::trace(|| {
        srwnn::slot_memory(Sym::input("xin", "xin"), w("mu"), w("wm"), w("wd"), w("wt"))
    });
    m.root(
        &t,
        RootFn {
            name: "slot_memory",
            params: "xin: f32, mu: f32, wm: f32, wd: f32, wt: f32",
            out_struct: "SlotMemory",
            outputs: vec![OutGroup {
                field: "mu".into(),
                values: vec![mu],
                scalar: true,
                names: None,
            }],
            doc: "srwnn::slot_memory: the memory of one slot after a step.",
            named_inputs: true,
        },
    );
}

/// P_k = Π_{l<k} φ_l · Π_{k<l<n} φ_l over the network's slots in region B (at `b`), in the
/// order of srwnn::output_theta (prefix from the left, suffix from the right; the factors
/// masked to 1 are exact).
fn exclusive_product_fn() -> String {
    let max = NR_IN.max(NA_IN).max(NE_IN);
    let mut s = String::from(
        "// srwnn::output_theta's P_k = prefix[k] * suffix[k+1] for slot k of a network of n\n\
         // inputs whose phi start at wg_b[b] (factors outside the product are 1, exactly).\n\
         fn exclusive_product(b: u32, k: u32, n: u32) -> f32 {\n    var pre = 1.0;\n",
    );
    for l in 0..max {
        let _ = writeln!(s, "    pre = pre * select(1.0, wg_b[b + {l}u], {l}u < k);");
    }
    s.push_str("    var suf = 1.0;\n");
    for l in (0..max).rev() {
        let _ = writeln!(
            s,
            "    suf = suf * select(1.0, wg_b[b + {l}u], {l}u > k && {l}u < n);"
        );
    }
    s.push_str("    return pre * suf;\n}\n\n");
    s
}

/// Lane 0's load, store, region-A write, divergence test and trace.
fn lane_helpers(v: Variant) -> String {
    let l0 = lane0_slots();
    let mut s = String::new();
    let _ = writeln!(
        s,
        "fn load_l0(np: u32, plant: u32) -> L0 {{\n    return L0("
    );
    for &j in &l0 {
        let _ = writeln!(
            s,
            "        state_buf[{j}u * np + plant], // {}",
            state_name(j)
        );
    }
    s.push_str("    );\n}\n\n");
    let _ = writeln!(s, "fn l0_of_state(x: State) -> L0 {{\n    return L0(");
    for &j in &l0 {
        let _ = writeln!(s, "        x[{j}u],");
    }
    s.push_str("    );\n}\n\n");
    s.push_str("fn store_l0(np: u32, plant: u32, x: L0) {\n");
    for (i, &j) in l0.iter().enumerate() {
        let _ = writeln!(s, "    state_buf[{j}u * np + plant] = x[{i}u];");
    }
    s.push_str("}\n\n// Region A of one plant: what lane0_pre computed, then the status.\n");
    s.push_str("fn write_region_a(ab: u32, a: array<f32, A_STATUS>) {\n");
    for i in 0..A_STATUS {
        let _ = writeln!(s, "    wg_a[ab + {i}u] = a[{i}u];");
    }
    s.push_str("}\n\n");
    s.push_str(
        "// Lane 0's part of run.rs is_diverged (plant and filter states bounded and finite, ĝ\n\
         // and w finite), and the flags of the slot lanes.\nfn lane0_diverged(x: L0, bb: u32) -> bool {\n    var e = 0u;\n    var big = false;\n",
    );
    for (i, &j) in l0.iter().enumerate() {
        let _ = writeln!(s, "    e = max(e, bitcast<u32>(x[{i}u]) & 0x7f800000u);");
        if j < OFF_WR {
            let _ = writeln!(s, "    big = big || abs(x[{i}u]) > DIVERGENCE_BOUND;");
        }
    }
    for l in 1..v.lanes {
        let _ = writeln!(s, "    big = big || wg_b[bb + B_BAD + {l}u] > 0.5;");
    }
    s.push_str("    return big || e == 0x7f800000u;\n}\n\n");
    s.push_str("// Lane 0's part of a trace row (the slot lanes write their weights).\n");
    s.push_str("fn write_trace_l0(r: u32, t: f32, x: L0, o: Lane0Post) {\n");
    if v.traced {
        s.push_str("    let b = r * TRACE_ROW_LEN;\n    trace_buf[b + TR_T] = t;\n");
        for (i, &j) in l0.iter().enumerate() {
            let _ = writeln!(s, "    trace_buf[b + TR_X + {j}u] = x[{i}u];");
        }
        for (f, c) in [
            ("u", "TR_U"),
            ("xi_r", "TR_XI_R"),
            ("xi_a", "TR_XI_A"),
            ("xi_e", "TR_XI_E"),
            ("ref_q", "TR_QD"),
        ] {
            for i in 0..N_JOINTS {
                let _ = writeln!(s, "    trace_buf[b + {c} + {i}u] = o.{f}[{i}u];");
            }
        }
    }
    s.push_str("}\n\n");
    s
}

/// The slot lane's unrolled per-slot calls (one struct field per slot).
fn slot_helpers(v: Variant) -> String {
    let j_max = slots_per_lane(v.lanes);
    let mut s = String::from(
        "// A slot lane's slots, one struct each (no array: every access is a field).\nstruct Slots {\n",
    );
    for j in 0..j_max {
        let _ = writeln!(s, "    s{j}: Slot,");
    }
    s.push_str("}\n\n");
    s.push_str("// One slot's weights into a trace row (empty in the untraced variant).\n");
    s.push_str("fn slot_trace(o: Slot, r: u32) -> Slot {\n");
    if v.traced {
        s.push_str("    if o.valid {\n        let b = r * TRACE_ROW_LEN + TR_X;\n");
        for (i, c) in ["x", "y", "z", "w"].iter().enumerate() {
            let _ = writeln!(s, "        trace_buf[b + o.off.{c}] = o.x[{i}u];");
        }
        s.push_str("    }\n");
    }
    s.push_str("    return o;\n}\n\n");
    let per = [
        (
            "slots_init",
            "lane: u32, np: u32, plant: u32, cb: u32, fresh: bool",
            "slot_init(lane, {j}u, np, plant, cb, fresh)",
        ),
        (
            "slots_phase1",
            "sl: Slots, ab: u32, bb: u32, s: u32, cs: f32, mem: bool",
            "slot_phase1(sl.s{j}, ab, bb, s, cs, mem)",
        ),
        (
            "slots_phase2",
            "sl: Slots, bb: u32, s: u32, sixth: f32",
            "slot_phase2(sl.s{j}, bb, s, sixth)",
        ),
        ("slots_trace", "sl: Slots, r: u32", "slot_trace(sl.s{j}, r)"),
    ];
    for (name, params, call) in per {
        let _ = writeln!(s, "fn {name}({params}) -> Slots {{\n    var o: Slots;");
        for j in 0..j_max {
            let _ = writeln!(s, "    o.s{j} = {};", call.replace("{j}", &j.to_string()));
        }
        s.push_str("    return o;\n}\n\n");
    }
    s.push_str("fn slots_bad(sl: Slots) -> bool {\n    return false");
    for j in 0..j_max {
        let _ = write!(s, "\n        || sl.s{j}.bad");
    }
    s.push_str(";\n}\n\n");
    s.push_str("fn slots_store(sl: Slots, np: u32, plant: u32) {\n");
    for j in 0..j_max {
        let _ = writeln!(s, "    slot_store(sl.s{j}, np, plant);");
    }
    s.push_str("}\n\n");
    s
}

/// Everything the lanes driver needs, for variant `v`.
pub fn generate(v: Variant) -> String {
    assert!(v.lanes > 1, "the lanes mapping has several lanes");
    let nc = ClosedLoop::<f32>::n_coeffs(v.n_dist);
    let mut s = format!(
        "alias State = array<f32, {STATE_LEN}>;\nalias Coeffs = array<f32, {nc}>;\n\
         alias L0 = array<f32, {L0_LEN}>;\nalias Pre = array<f32, {PRE_LEN}>;\n\n\
         @group(0) @binding(8) var<uniform> slot_tab: array<vec4<u32>, SLOT_VEC4>;\n\
         var<workgroup> wg_a: array<f32, {}>;\nvar<workgroup> wg_b: array<f32, {}>;\n\
         var<workgroup> wg_c: array<f32, {}>;\n\n",
        PLANTS_PER_WG * A_LEN,
        PLANTS_PER_WG * b_len(v.lanes),
        PLANTS_PER_WG * nc
    );
    let mut m = Module::default();
    emit_lane0(&mut m, v);
    emit_slots(&mut m, v.flush);
    super::single::emit_initial_state_into(&mut m, v.n_dist);
    super::single::emit_rk4_len(&mut m, L0_LEN, "l0");
    super::single::emit_rk4_len(&mut m, 4, "w4");
    s.push_str(&m.finish());
    s.push_str(&exclusive_product_fn());
    s.push_str(&lane_helpers(v));
    s.push_str(&slot_helpers(v));
    s.push_str(&super::load_fn(
        "load_coeffs",
        "params",
        crate::backend::gpu::pack::P_COEFFS,
        nc,
        "The plant's coefficients, for its initial state (lane 0, a fresh plant).",
    ));
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slot_table_follows_the_layout() {
        let t = slot_table();
        assert_eq!(t.len(), N_SLOTS * SLOT_WORDS);
        for g in 0..N_SLOTS {
            let r = &t[g * SLOT_WORDS..(g + 1) * SLOT_WORDS];
            let (net, k) = slot_net(g);
            assert_eq!((r[1] as usize, r[2] as usize), (net, k));
            assert_eq!(r[10] as usize + k, g, "first slot of the network");
            // Initial weights a = m = θ = 0, d = 1 (closed-loop.md §4).
            assert_eq!(
                [r[12], r[13], r[14], r[15]].map(f32::from_bits),
                [0.0, 0.0, 1.0, 0.0]
            );
        }
        assert_eq!(lane0_slots().len(), L0_LEN);
        assert_eq!(A_LEN, 35);
    }
}
