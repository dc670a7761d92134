//! The `N = 1` mapping: one invocation integrates one plant, which lives in
//! function-scope arrays indexed by literals only (so a compiler keeps it in registers).
//!
//! Generated here, from the Rust closed loop: `rhs` ([`ClosedLoop::rhs`]),
//! `update_memory`, `initial_state`, the RK4 combinations of [`crate::sim::rk4`], the
//! divergence test, the loads and stores of the per-plant buffers and the trace writer.
//! The loop driver is `shaders/single.wgsl`.

use super::emit::{Module, OutGroup, RootFn};
use super::sym::{self, Sym};
use super::{coeff_names, flushed_slot, load_fn, mem_name, state_name, store_fn, Variant};
use crate::layout::*;
use crate::real::Real;
use crate::sim::closed_loop::ClosedLoop;
use crate::sim::rk4;
use std::fmt::Write;

/// An output group of `values` with element comments from `name`.
pub fn group(field: &str, values: &[Sym], name: Option<fn(usize) -> String>) -> OutGroup {
    OutGroup {
        field: field.into(),
        values: values.to_vec(),
        scalar: false,
        names: name.map(|f| Box::new(f) as Box<dyn Fn(usize) -> String>),
    }
}

/// Symbolic coefficients read from `c[i]`.
pub fn coeff_inputs(n_dist: usize, expr: impl Fn(usize) -> String) -> Vec<Sym> {
    coeff_names(n_dist)
        .into_iter()
        .enumerate()
        .map(|(i, n)| Sym::input(expr(i), n))
        .collect()
}

/// Symbolic state read from `xs[j]` (the network weights through `flush_tiny` when
/// `flush`).
pub fn state_inputs(var: &str, flush: bool) -> [Sym; STATE_LEN] {
    std::array::from_fn(|j| {
        Sym::input_with(
            format!("{var}[{j}u]"),
            state_name(j),
            flush && flushed_slot(j),
        )
    })
}

/// Symbolic memories read from `mu[j]` (through `flush_tiny` when `flush`).
pub fn mem_inputs(var: &str, flush: bool) -> [Sym; MEM_LEN] {
    std::array::from_fn(|j| Sym::input_with(format!("{var}[{j}u]"), mem_name(j), flush))
}

/// `rhs_stage`: [`ClosedLoop::rhs`] at the stage input `xs`, then the RK4 stage update of
/// every component ([`rk4::stage_sum`] into `acc` and [`rk4::stage_input`], the next
/// stage's input `x + cs k`; the same arithmetic at every stage, with the stage's weights
/// as arguments), written through the pointers `acc_out` and `xs_out`. The update of a
/// component is emitted right after the call that computes its derivative
/// (`Module::root_sunk`), so that neither the derivative nor the old `acc` and `xs` stay
/// live to the end of the right-hand side.
fn emit_rhs_stage(m: &mut Module, n_dist: usize, flush: bool) {
    let arr = |var: &str| input_array(var, STATE_LEN);
    let (t, (sum, xs, out, from)) = sym::trace(|| {
        let c = coeff_inputs(n_dist, |i| format!("c[{i}u]"));
        let cl = ClosedLoop::<Sym>::from_coeffs(n_dist, &c);
        let tt = Sym::input("t", "t");
        let x = state_inputs("xs", flush);
        let mu = mem_inputs("mu", flush);
        let mut dx = [Sym::zero(); STATE_LEN];
        let out = cl.rhs(tt, &x, &mu, &mut dx);
        let from = sym::mark();
        let (acc, x0) = (arr("acc"), arr("x"));
        let (a, b, cs) = (
            Sym::input("a", "a"),
            Sym::input("b", "b"),
            Sym::input("cs", "cs"),
        );
        let sum: Vec<Sym> = (0..STATE_LEN)
            .map(|j| rk4::stage_sum(acc[j], a, b, dx[j]))
            .collect();
        let xs: Vec<Sym> = (0..STATE_LEN)
            .map(|j| rk4::stage_input(x0[j], cs, dx[j]))
            .collect();
        (sum, xs, out, from)
    });
    m.root_sunk(
        &t,
        RootFn {
            name: "rhs_stage",
            params: "t: f32, xs: State, mu: Mem, c: Coeffs, acc: State, a: f32, b: f32, x: State, \
                     cs: f32, acc_out: ptr<function, State>, xs_out: ptr<function, State>",
            out_struct: "RhsResult",
            outputs: vec![
                group("acc_out", &sum, None),
                group("xs_out", &xs, None),
                group("u", &out.ctrl.u, None),
                group("xi_r", &out.ctrl.xi_r, None),
                group("xi_a", &out.ctrl.xi_a, None),
                group("xi_e", &out.ctrl.xi_e, None),
                group("ref_q", &out.reference.q, None),
            ],
            doc: "ClosedLoop::rhs: k = f(t, xs; mu), with u, the network outputs and q_d; and \
                  the RK4 stage\nupdate *acc_out <- rk4::stage_sum(acc, a, b, k), the next stage's \
                  input *xs_out <- rk4::stage_input(x, cs, k).",
            named_inputs: true,
        },
        from,
        &["acc_out", "xs_out"],
    );
}

fn emit_update_memory(m: &mut Module, flush: bool) {
    let (t, mu) = sym::trace(|| {
        let cl = ClosedLoop::<Sym>::zeroed(0);
        let x = state_inputs("x", flush);
        let mut mu = mem_inputs("mu", flush);
        cl.update_memory(&x, &mut mu);
        mu
    });
    m.root(
        &t,
        RootFn {
            name: "update_memory",
            params: "x: State, mu: Mem",
            out_struct: "MemResult",
            outputs: vec![group("mu", &mu, Some(mem_name))],
            doc: "ClosedLoop::update_memory: mu <- phi(z) at the new state, the old mu inside.",
            named_inputs: true,
        },
    );
}

/// `initial_state(c: Coeffs) -> InitResult`: [`ClosedLoop::initial_state`].
pub fn emit_initial_state_into(m: &mut Module, n_dist: usize) {
    let (t, x) = sym::trace(|| {
        let c = coeff_inputs(n_dist, |i| format!("c[{i}u]"));
        let cl = ClosedLoop::<Sym>::from_coeffs(n_dist, &c);
        let (x, mu) = cl.initial_state();
        let zero = Sym::zero();
        assert!(mu.iter().all(|&v| v == zero), "initial memories are zero");
        x
    });
    m.root(
        &t,
        RootFn {
            name: "initial_state",
            params: "c: Coeffs",
            out_struct: "InitResult",
            outputs: vec![group("x", &x, Some(state_name))],
            doc: "ClosedLoop::initial_state (the memories start at 0).",
            named_inputs: true,
        },
    );
}

/// Traces `f` (one value per component) and emits it as the WGSL function `name`, whose
/// result struct `out_struct` has the one array field `v`.
fn per_component_root(
    m: &mut Module,
    name: &str,
    params: &str,
    out_struct: &str,
    doc: &str,
    f: impl FnOnce() -> Vec<Sym>,
) {
    let (t, v) = sym::trace(f);
    m.root(
        &t,
        RootFn {
            name,
            params,
            out_struct,
            outputs: vec![group("v", &v, None)],
            doc,
            named_inputs: false,
        },
    );
}

/// `len` inputs `var[j]` named `var{j}`.
fn input_array(var: &str, len: usize) -> Vec<Sym> {
    (0..len)
        .map(|j| Sym::input(format!("{var}[{j}u]"), format!("{var}{j}")))
        .collect()
}

/// `rk4_finish` of the `N = 1` driver ([`rk4::finish`], component by component; the
/// stage update is part of `rhs_stage`).
pub fn emit_rk4_finish(m: &mut Module) {
    per_component_root(
        m,
        "rk4_finish",
        "x: State, sixth: f32, sum: State",
        "rk4_finish_result",
        "rk4::finish per component: x + h/6 sum.",
        || {
            let (x, sum) = (input_array("x", STATE_LEN), input_array("sum", STATE_LEN));
            let sixth = Sym::input("sixth", "sixth");
            (0..STATE_LEN)
                .map(|j| rk4::finish(x[j], sixth, sum[j]))
                .collect()
        },
    );
}

/// The RK4 combinations over arrays of `len` components, named `rk4_*` or `rk4_*_{tag}`.
pub fn emit_rk4_len(m: &mut Module, len: usize, tag: &str) {
    let name = |n: &str| -> String {
        if tag.is_empty() {
            format!("rk4_{n}")
        } else {
            format!("rk4_{n}_{tag}")
        }
    };
    let arr = |var: &str| input_array(var, len);
    let ty = format!("array<f32, {len}>");
    per_component_root(
        m,
        &name("stage_input"),
        &format!("x: {ty}, c: f32, k: {ty}"),
        &name("stage_result"),
        "rk4::stage_input per component: x + c k.",
        || {
            let (x, k) = (arr("x"), arr("k"));
            let c = Sym::input("c", "c");
            (0..len).map(|j| rk4::stage_input(x[j], c, k[j])).collect()
        },
    );
    per_component_root(
        m,
        &name("accumulate"),
        &format!("acc: {ty}, k: {ty}"),
        &name("accumulate_result"),
        "rk4::accumulate per component: acc + 2 k.",
        || {
            let (acc, k) = (arr("acc"), arr("k"));
            (0..len).map(|j| rk4::accumulate(acc[j], k[j])).collect()
        },
    );
    per_component_root(
        m,
        &name("combine"),
        &format!("x: {ty}, sixth: f32, acc: {ty}, k: {ty}"),
        &name("combine_result"),
        "rk4::combine per component: x + h/6 (acc + k4).",
        || {
            let (x, acc, k) = (arr("x"), arr("acc"), arr("k"));
            let sixth = Sym::input("sixth", "sixth");
            (0..len)
                .map(|j| rk4::combine(x[j], sixth, acc[j], k[j]))
                .collect()
        },
    );
}

/// `is_diverged` of `run.rs`: plant and filter states finite and within the bound, every
/// other state and memory finite. Finiteness is read from the exponent bits (WGSL lets
/// compilers assume finite arithmetic).
pub fn divergence_fn() -> String {
    let mut s = String::from(
        "// run.rs is_diverged: |x| <= DIVERGENCE_BOUND for the plant and filter states, finite\n\
         // elsewhere and in mu. e collects the exponent bits: all ones means inf or NaN.\n\
         fn is_diverged(x: State, mu: Mem) -> bool {\n    var e = 0u;\n    var big = false;\n",
    );
    for j in 0..STATE_LEN {
        let _ = writeln!(s, "    e = max(e, bitcast<u32>(x[{j}u]) & 0x7f800000u);");
        if j < OFF_WR {
            let _ = writeln!(s, "    big = big || abs(x[{j}u]) > DIVERGENCE_BOUND;");
        }
    }
    for j in 0..MEM_LEN {
        let _ = writeln!(s, "    e = max(e, bitcast<u32>(mu[{j}u]) & 0x7f800000u);");
    }
    s.push_str("    return big || e == 0x7f800000u;\n}\n\n");
    s
}

/// The trace writer: row `r` of the trace buffer (empty in the untraced variant, so that
/// the untraced kernel touches no storage buffer inside its step loop).
fn trace_fn(traced: bool) -> String {
    let mut s = String::from(
        "// One trace row: t, the state, u, the network outputs and q_d (TR_* offsets).\n\
         fn write_trace_row(r: u32, t: f32, x: State, o: RhsResult) {\n",
    );
    if traced {
        s.push_str("    let b = r * TRACE_ROW_LEN;\n    trace_buf[b + TR_T] = t;\n");
        for j in 0..STATE_LEN {
            let _ = writeln!(s, "    trace_buf[b + TR_X + {j}u] = x[{j}u];");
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
    } else {
        s.push_str("    // Untraced variant: nothing.\n");
    }
    s.push_str("}\n\n");
    s
}

/// Everything the `N = 1` driver needs, for variant `v`.
pub fn generate(v: Variant) -> String {
    let nc = ClosedLoop::<f32>::n_coeffs(v.n_dist);
    let mut s = format!(
        "alias State = array<f32, {STATE_LEN}>;\nalias Mem = array<f32, {MEM_LEN}>;\n\
         alias Coeffs = array<f32, {nc}>;\n\n"
    );
    let mut m = Module::default();
    emit_rhs_stage(&mut m, v.n_dist, v.flush);
    emit_update_memory(&mut m, v.flush);
    emit_initial_state_into(&mut m, v.n_dist);
    emit_rk4_finish(&mut m);
    s.push_str(&m.finish());
    s.push_str(&divergence_fn());
    s.push_str(&trace_fn(v.traced));
    s.push_str(&load_fn(
        "load_coeffs",
        "params",
        crate::backend::gpu::pack::P_COEFFS,
        nc,
        "The plant's coefficients (ClosedLoop::coeffs order), read once per dispatch.",
    ));
    s.push_str(&load_fn(
        "load_state",
        "state_buf",
        0,
        STATE_LEN,
        "The state.",
    ));
    s.push_str(&load_fn("load_mem", "mem_buf", 0, MEM_LEN, "The memories."));
    s.push_str(&store_fn(
        "store_state",
        "state_buf",
        STATE_LEN,
        "The state.",
    ));
    s.push_str(&store_fn("store_mem", "mem_buf", MEM_LEN, "The memories."));
    s
}
