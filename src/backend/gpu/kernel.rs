//! The WGSL kernel: its pieces (loaded with `include_str!`), the generated header that
//! shares every layout constant with Rust, and the compute pipeline.
//!
//! The source is `wgsl_header()` followed by the pieces in [`SHADER_PIECES`] order. The
//! header holds [`crate::layout::wgsl_header`], the packing constants of
//! [`super::pack`], the workgroup size, the divergence bound and the SRWNN weight-offset
//! functions, the latter generated from `layout::w_a` … `layout::w_out` (checked to be
//! affine in `n` and `k`), so no number is copied into WGSL by hand.

use super::pack::PACK_CONSTANTS;
use crate::layout::{self, NA_IN, NE_IN, NR_IN};
use crate::sim::metrics::DIVERGENCE_BOUND;

/// Invocations per workgroup (one plant each).
pub const WG_SIZE: usize = 64;

/// Bindings of the kernel's bind group, in binding order.
pub const BINDINGS: usize = 8;

/// The shader pieces, in concatenation order, as (file name, source).
pub const SHADER_PIECES: &[(&str, &str)] = &[
    ("common.wgsl", include_str!("../../../shaders/common.wgsl")),
    ("model.wgsl", include_str!("../../../shaders/model.wgsl")),
    (
        "control.wgsl",
        include_str!("../../../shaders/control.wgsl"),
    ),
    (
        "closed_loop.wgsl",
        include_str!("../../../shaders/closed_loop.wgsl"),
    ),
];

/// Entry point of the kernel.
pub const ENTRY_POINT: &str = "main";

/// Emits `fn name(n: u32, k: u32) -> u32 { return A * n + B + k; }` for a layout
/// function, after checking that it is that affine map on every network size.
fn offset_fn(name: &str, f: fn(usize, usize) -> usize) -> String {
    let b = f(0, 0);
    let a = f(1, 0) - b;
    for n in [NR_IN, NA_IN, NE_IN] {
        for k in 0..n {
            assert_eq!(
                f(n, k),
                a * n + b + k,
                "layout::{name} is not affine; update kernel::offset_fn"
            );
        }
    }
    format!("fn {name}(n: u32, k: u32) -> u32 {{\n    return {a}u * n + {b}u + k;\n}}\n")
}

/// The generated header: every constant and layout function the pieces use.
pub fn wgsl_header() -> String {
    let mut s = layout::wgsl_header();
    s.push_str("// Generated from src/backend/gpu/pack.rs and kernel.rs: do not edit.\n");
    for (name, value) in PACK_CONSTANTS {
        s.push_str(&format!("const {name}: u32 = {value}u;\n"));
    }
    s.push_str(&format!("const WG_SIZE: u32 = {WG_SIZE}u;\n"));
    s.push_str(&format!(
        "const SRWNN_MAX_IN: u32 = {}u;\n",
        NR_IN.max(NA_IN).max(NE_IN)
    ));
    s.push_str(&format!(
        "const DIVERGENCE_BOUND: f32 = {:?};\n",
        DIVERGENCE_BOUND as f32
    ));
    s.push_str(&offset_fn("w_a", layout::w_a));
    s.push_str(&offset_fn("w_m", layout::w_m));
    s.push_str(&offset_fn("w_d", layout::w_d));
    s.push_str(&offset_fn("w_theta", layout::w_theta));
    let out0 = layout::w_out(0);
    let out1 = layout::w_out(1) - out0;
    for n in [NR_IN, NA_IN, NE_IN] {
        assert_eq!(
            layout::w_out(n),
            out1 * n + out0,
            "layout::w_out is not affine"
        );
    }
    s.push_str(&format!(
        "fn w_out(n: u32) -> u32 {{\n    return {out1}u * n + {out0}u;\n}}\n"
    ));
    s
}

/// The full kernel source: the header, then every piece.
pub fn shader_source() -> String {
    shader_source_upto(SHADER_PIECES.len())
}

/// The header followed by the first `pieces` pieces (for validating them in order).
pub fn shader_source_upto(pieces: usize) -> String {
    let mut s = wgsl_header();
    for (name, src) in &SHADER_PIECES[..pieces] {
        s.push_str(&format!("\n// ---- {name} ----\n"));
        s.push_str(src);
    }
    s
}

/// The compute pipeline and its bind group layout.
pub struct Kernel {
    /// The pipeline.
    pub pipeline: wgpu::ComputePipeline,
    /// Layout of group 0.
    pub layout: wgpu::BindGroupLayout,
}

impl Kernel {
    /// Compiles the kernel on `device`.
    pub fn new(device: &wgpu::Device) -> Self {
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("edfj closed loop"),
            source: wgpu::ShaderSource::Wgsl(shader_source().into()),
        });
        let entry = |binding: u32, ty: wgpu::BufferBindingType| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: wgpu::ShaderStages::COMPUTE,
            ty: wgpu::BindingType::Buffer {
                ty,
                has_dynamic_offset: false,
                min_binding_size: None,
            },
            count: None,
        };
        let ro = wgpu::BufferBindingType::Storage { read_only: true };
        let rw = wgpu::BufferBindingType::Storage { read_only: false };
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("edfj closed loop"),
            entries: &[
                entry(0, wgpu::BufferBindingType::Uniform),
                entry(1, ro),
                entry(2, ro),
                entry(3, rw),
                entry(4, rw),
                entry(5, rw),
                entry(6, rw),
                entry(7, rw),
            ],
        });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("edfj closed loop"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("edfj closed loop"),
            layout: Some(&pl),
            module: &module,
            entry_point: Some(ENTRY_POINT),
            compilation_options: Default::default(),
            cache: None,
        });
        Self { pipeline, layout }
    }
}
