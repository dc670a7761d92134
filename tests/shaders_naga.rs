//! CPU-only: every kernel variant (both mappings, traced and not, flushed and not), with
//! the generated header prepended, parses and validates with naga, piece by piece in order
//! and as the full kernel; and a static check of the properties that keep a plant in
//! registers: no private or function-scope array (or vector) is indexed with a run-time
//! value anywhere in the kernel, and nothing inside a loop touches a storage buffer (the
//! traced variants may write `trace_buf` there). It also reports the barriers per step.
//! The flush-to-zero probe of CPU devices (`shaders/ftz_probe.wgsl`) validates too.

use edfj_mc::backend::gpu::codegen::Variant;
use edfj_mc::backend::gpu::kernel::{
    shader_pieces, shader_source, shader_source_upto, ENTRY_POINT,
};

fn validate(label: &str, src: &str) -> naga::Module {
    validate_with_info(label, src).0
}

fn validate_with_info(label: &str, src: &str) -> (naga::Module, naga::valid::ModuleInfo) {
    let module = match naga::front::wgsl::parse_str(src) {
        Ok(m) => m,
        Err(e) => panic!("{label}: WGSL parse error:\n{}", e.emit_to_string(src)),
    };
    let mut v = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::default(),
    );
    match v.validate(&module) {
        Ok(info) => (module, info),
        Err(e) => panic!("{label}: validation error:\n{}", e.emit_to_string(src)),
    }
}

/// What [`analyse`] finds.
#[derive(Debug, Default)]
struct Report {
    /// Run-time indexed private/function arrays, vectors or matrices ("function: type").
    dynamic_private: Vec<String>,
    /// Storage accesses inside a loop (global names), `trace_buf` excluded.
    storage_in_loop: Vec<String>,
    /// Accesses of `trace_buf` inside a loop.
    trace_in_loop: usize,
    /// Step loops found (outermost loops that call a function or hold a nested loop).
    step_loops: usize,
    /// Barriers in the outermost loops (outside a nested loop).
    barriers_outer: usize,
    /// Barriers inside nested loops.
    barriers_inner: usize,
}

use naga::{AddressSpace, Expression, Function, Handle, Module, Statement, TypeInner};

/// The global variable a pointer expression is rooted at.
fn root(f: &Function, mut h: Handle<Expression>) -> Option<Handle<naga::GlobalVariable>> {
    loop {
        match f.expressions[h] {
            Expression::Access { base, .. } | Expression::AccessIndex { base, .. } => h = base,
            Expression::GlobalVariable(g) => return Some(g),
            _ => return None,
        }
    }
}

fn storage_root(m: &Module, f: &Function, h: Handle<Expression>) -> Option<String> {
    let g = root(f, h)?;
    let gv = &m.global_variables[g];
    matches!(gv.space, AddressSpace::Storage { .. }).then(|| gv.name.clone().unwrap_or_default())
}

fn dynamic_private(
    m: &Module,
    f: &Function,
    fi: &naga::valid::FunctionInfo,
    out: &mut Vec<String>,
) {
    for (h, e) in f.expressions.iter() {
        if let Expression::Access { base, .. } = *e {
            let ty = fi[base].ty.inner_with(&m.types);
            let bad = match *ty {
                TypeInner::Pointer { space, .. } | TypeInner::ValuePointer { space, .. } => {
                    matches!(space, AddressSpace::Function | AddressSpace::Private)
                }
                TypeInner::Array { .. } | TypeInner::Vector { .. } | TypeInner::Matrix { .. } => {
                    true
                }
                _ => false,
            };
            if bad {
                out.push(format!(
                    "{}: {:?} (expression {h:?})",
                    f.name.clone().unwrap_or_default(),
                    ty
                ));
            }
        }
    }
}

/// True if `block` holds a loop or a function call (outside nested loops too).
fn has_loop_or_call(block: &naga::Block) -> bool {
    block.iter().any(|st| match st {
        Statement::Loop { .. } | Statement::Call { .. } => true,
        Statement::Block(b) => has_loop_or_call(b),
        Statement::If { accept, reject, .. } => {
            has_loop_or_call(accept) || has_loop_or_call(reject)
        }
        Statement::Switch { cases, .. } => cases.iter().any(|c| has_loop_or_call(&c.body)),
        _ => false,
    })
}

/// Walks `block`; inside the step loop (`depth` > 0), records storage accesses and the
/// functions called.
fn walk(
    m: &Module,
    f: &Function,
    block: &naga::Block,
    depth: usize,
    r: &mut Report,
    called_in_loop: &mut Vec<Handle<Function>>,
) {
    let note = |name: Option<String>, r: &mut Report| {
        if let Some(n) = name {
            if n == "trace_buf" {
                r.trace_in_loop += 1;
            } else {
                r.storage_in_loop.push(n);
            }
        }
    };
    for st in block.iter() {
        match st {
            Statement::Emit(range) if depth > 0 => {
                for h in range.clone() {
                    match f.expressions[h] {
                        Expression::Load { pointer } => note(storage_root(m, f, pointer), r),
                        Expression::ArrayLength(p) => note(storage_root(m, f, p), r),
                        _ => {}
                    }
                }
            }
            Statement::Store { pointer, .. } | Statement::Atomic { pointer, .. } if depth > 0 => {
                note(storage_root(m, f, *pointer), r)
            }
            Statement::Call { function, .. } if depth > 0 => called_in_loop.push(*function),
            Statement::ControlBarrier(_) => match depth {
                0 => {}
                1 => r.barriers_outer += 1,
                _ => r.barriers_inner += 1,
            },
            Statement::Block(b) => walk(m, f, b, depth, r, called_in_loop),
            Statement::If { accept, reject, .. } => {
                walk(m, f, accept, depth, r, called_in_loop);
                walk(m, f, reject, depth, r, called_in_loop);
            }
            Statement::Switch { cases, .. } => {
                for c in cases {
                    walk(m, f, &c.body, depth, r, called_in_loop);
                }
            }
            Statement::Loop {
                body, continuing, ..
            } => {
                // The step loop is the outermost loop that calls the generated functions
                // (the right-hand side) or holds the RK4 stage loop; an outermost loop with
                // neither (per-dispatch loads, the canary) does not count.
                let d = if depth == 0 && !has_loop_or_call(body) && !has_loop_or_call(continuing) {
                    0
                } else {
                    depth + 1
                };
                if depth == 0 && d > 0 {
                    r.step_loops += 1;
                }
                walk(m, f, body, d, r, called_in_loop);
                walk(m, f, continuing, d, r, called_in_loop);
            }
            _ => {}
        }
    }
}

/// The static check of a validated module with one entry point.
fn analyse(m: &Module, info: &naga::valid::ModuleInfo) -> Report {
    let mut r = Report::default();
    for (h, f) in m.functions.iter() {
        dynamic_private(m, f, &info[h], &mut r.dynamic_private);
    }
    let ep = &m.entry_points[0].function;
    dynamic_private(m, ep, info.get_entry_point(0), &mut r.dynamic_private);
    let mut called = Vec::new();
    walk(m, ep, &ep.body, 0, &mut r, &mut called);
    // Every function called inside a loop, transitively, counts as inside the loop.
    let mut seen = std::collections::HashSet::new();
    while let Some(h) = called.pop() {
        if seen.insert(h) {
            let f = &m.functions[h];
            walk(m, f, &f.body, 1, &mut r, &mut called);
        }
    }
    r
}

fn variants() -> Vec<Variant> {
    let mut v = Vec::new();
    for lanes in [1, 16] {
        for traced in [false, true] {
            for flush in [false, true] {
                v.push(Variant {
                    lanes,
                    n_dist: 2,
                    traced,
                    flush,
                });
            }
        }
    }
    v
}

#[test]
fn every_piece_validates_in_order() {
    let v = Variant {
        lanes: 1,
        n_dist: 2,
        traced: false,
        flush: true,
    };
    let pieces = shader_pieces(v);
    for i in 1..=pieces.len() {
        let src = shader_source_upto(v, i);
        if i < pieces.len() {
            // Without the driver there is no entry point; parse and validate anyway.
        }
        validate(&format!("pieces up to {}", pieces[i - 1].0), &src);
    }
}

#[test]
fn full_kernel_validates_and_has_the_entry_point() {
    for v in variants() {
        let src = shader_source(v);
        let m = validate(&format!("{v:?}"), &src);
        let ep = m
            .entry_points
            .iter()
            .find(|e| e.name == ENTRY_POINT)
            .unwrap_or_else(|| panic!("{v:?}: no entry point {ENTRY_POINT}"));
        assert_eq!(ep.stage, naga::ShaderStage::Compute);
        assert_eq!(
            ep.workgroup_size,
            [
                edfj_mc::backend::gpu::kernel::workgroup_size(v) as u32,
                1,
                1
            ],
            "workgroup size"
        );
    }
}

#[test]
fn the_flush_to_zero_probe_validates() {
    let m = validate("ftz_probe.wgsl", edfj_mc::backend::gpu::fpenv::PROBE);
    assert!(m.entry_points.iter().any(|e| e.name == "main"));
}

#[test]
fn kernels_keep_plants_in_registers_and_report_barriers() {
    for v in variants() {
        let (m, info) = validate_with_info(&format!("{v:?}"), &shader_source(v));
        let r = analyse(&m, &info);
        let per_step = r.barriers_outer + 4 * r.barriers_inner;
        eprintln!(
            "{v:?}: {} run-time indexed private/function accesses, {} storage accesses in loops \
             (+{} of trace_buf), barriers per step {per_step} ({} per RK4 stage)",
            r.dynamic_private.len(),
            r.storage_in_loop.len(),
            r.trace_in_loop,
            r.barriers_inner
        );
        assert_eq!(r.step_loops, 1, "{v:?}: step loops found");
        assert!(
            r.dynamic_private.is_empty(),
            "{v:?}: {:?}",
            r.dynamic_private
        );
        assert!(
            r.storage_in_loop.is_empty(),
            "{v:?}: {:?}",
            r.storage_in_loop
        );
        assert_eq!(
            r.trace_in_loop > 0,
            v.traced,
            "{v:?}: trace writes in the loop"
        );
        let want = if v.lanes == 1 { 0 } else { 8 };
        assert_eq!(per_step, want, "{v:?}: barriers per step");
    }
}

#[test]
fn the_static_check_finds_what_it_looks_for() {
    let src = r#"
        @group(0) @binding(0) var<storage, read_write> buf: array<f32>;
        @group(0) @binding(1) var<storage, read_write> trace_buf: array<f32>;
        fn helper(i: u32) -> f32 { return buf[i + 7u]; }
        @compute @workgroup_size(1)
        fn main() {
            var a: array<f32, 4>;
            for (var j = 0u; j < 4u; j++) {
                buf[j] = 1.0;
            }
            for (var n = 0u; n < 9u; n++) {
                for (var i = 0u; i < 4u; i++) {
                    a[i] = buf[i] + helper(i);
                    trace_buf[i] = a[0];
                }
                workgroupBarrier();
            }
            buf[0] = a[1];
        }
    "#;
    let (m, info) = validate_with_info("probe", src);
    let r = analyse(&m, &info);
    assert_eq!(r.dynamic_private.len(), 1, "{r:?}");
    // buf[i] and the one in helper; not the loop outside the step loop, nor the last store.
    assert_eq!(
        r.storage_in_loop,
        vec!["buf".to_string(), "buf".to_string()],
        "{r:?}"
    );
    assert_eq!(r.trace_in_loop, 1, "{r:?}");
    assert_eq!((r.barriers_outer, r.barriers_inner), (1, 0), "{r:?}");
    assert_eq!(r.step_loops, 1, "{r:?}");
}

#[test]
fn the_static_check_finds_a_step_loop_without_a_nested_loop() {
    // The N = 1 driver: the stages unrolled, the step loop calls the right-hand side.
    let src = r#"
        @group(0) @binding(0) var<storage, read_write> buf: array<f32>;
        fn rhs(x: f32) -> f32 { return x * 2.0 + buf[3]; }
        @compute @workgroup_size(1)
        fn main() {
            var x = buf[0];
            for (var j = 0u; j < 4u; j++) {
                x += 1.0;
            }
            var n = 0u;
            while n < 9u {
                x = rhs(x);
                n += 1u;
            }
            buf[0] = x;
        }
    "#;
    let (m, info) = validate_with_info("probe", src);
    let r = analyse(&m, &info);
    assert_eq!(r.step_loops, 1, "{r:?}");
    assert_eq!(r.storage_in_loop, vec!["buf".to_string()], "{r:?}");
}
