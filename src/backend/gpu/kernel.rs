//! The WGSL kernel: the generated header that shares every constant with Rust, the
//! hand-written pieces in `shaders/` (loaded with `include_str!`), the code generated from
//! the Rust closed loop ([`super::codegen`]), and the compute pipeline of each [`Variant`].
//!
//! A kernel's source is, in order: [`wgsl_header`], `common.wgsl` (bindings, `sincos`),
//! the generated functions, and the loop driver of the mapping (`single.wgsl` for one
//! invocation per plant, `lanes.wgsl` for a plant spread over several). No number is copied
//! into WGSL by hand.

use super::codegen::{self, Variant};
use super::pack::{param_len, DISPATCH_FIELDS, PACK_CONSTANTS};
use crate::layout;
use crate::sim::closed_loop::ClosedLoop;
use crate::sim::metrics::DIVERGENCE_BOUND;

pub use super::codegen::WG_SIZE;

/// Bindings of the kernel's bind group, in binding order (the last, the slot table, only
/// in the lanes mapping).
pub const BINDINGS: usize = 9;

/// Bindings used by the mapping with `lanes` invocations per plant.
pub fn bindings(lanes: usize) -> usize {
    if lanes == 1 {
        BINDINGS - 1
    } else {
        BINDINGS
    }
}

/// `shaders/common.wgsl`.
pub const COMMON: &str = include_str!("../../../shaders/common.wgsl");
/// `shaders/single.wgsl`: the driver of the one-invocation-per-plant mapping.
pub const SINGLE: &str = include_str!("../../../shaders/single.wgsl");
/// `shaders/lanes.wgsl`: the driver of the mapping with several invocations per plant.
pub const LANES: &str = include_str!("../../../shaders/lanes.wgsl");

/// Entry point of the kernel.
pub const ENTRY_POINT: &str = "main";

/// The generated header: every constant the pieces use.
pub fn wgsl_header(v: Variant) -> String {
    let mut s = layout::wgsl_header();
    s.push_str("// Generated from src/backend/gpu/pack.rs and kernel.rs: do not edit.\n");
    for (name, value) in PACK_CONSTANTS {
        s.push_str(&format!("const {name}: u32 = {value}u;\n"));
    }
    s.push_str(&format!("const WG_SIZE: u32 = {WG_SIZE}u;\n"));
    s.push_str(&format!("const LANES: u32 = {}u;\n", v.lanes));
    s.push_str(&format!("const N_DIST: u32 = {}u;\n", v.n_dist));
    s.push_str(&format!(
        "const N_COEFFS: u32 = {}u;\n",
        ClosedLoop::<f32>::n_coeffs(v.n_dist)
    ));
    s.push_str(&format!(
        "const PARAM_LEN: u32 = {}u;\n",
        param_len(v.n_dist)
    ));
    s.push_str(&format!("const TRACED: bool = {};\n", v.traced));
    s.push_str(&format!(
        "const FLUSH_BELOW: f32 = {};\n",
        codegen::emit::f32_lit(codegen::FLUSH_BELOW)
    ));
    s.push_str(&format!(
        "const DIVERGENCE_BOUND: f32 = {};\n",
        codegen::emit::f32_lit(DIVERGENCE_BOUND as f32)
    ));
    // rk4::STAGE_SUM_WEIGHTS (a, b) of stages 1..4, as RK4_A1.., RK4_B1..
    for (i, (a, b)) in crate::sim::rk4::STAGE_SUM_WEIGHTS.iter().enumerate() {
        for (name, w) in [("A", a), ("B", b)] {
            s.push_str(&format!(
                "const RK4_{name}{}: f32 = {};\n",
                i + 1,
                codegen::emit::f32_lit(*w as f32)
            ));
        }
    }
    s.push_str("\n// The dispatch uniform (pack::DispatchUniform).\nstruct Dispatch {\n");
    for f in DISPATCH_FIELDS {
        s.push_str(&format!("    {f}: u32,\n"));
    }
    s.push_str("}\n");
    s.push_str(&codegen::lanes::header(v));
    s
}

/// Invocations per workgroup of variant `v`.
pub fn workgroup_size(v: Variant) -> usize {
    codegen::lanes::workgroup_size(v.lanes)
}

/// The pieces of variant `v`'s source, in order, as (name, source).
pub fn shader_pieces(v: Variant) -> Vec<(&'static str, String)> {
    let (gen, driver) = if v.lanes == 1 {
        (codegen::single::generate(v), SINGLE)
    } else {
        (codegen::lanes::generate(v), LANES)
    };
    vec![
        ("header (generated)", wgsl_header(v)),
        ("common.wgsl", COMMON.to_string()),
        ("closed loop (generated)", gen),
        (
            if v.lanes == 1 {
                "single.wgsl"
            } else {
                "lanes.wgsl"
            },
            driver.to_string(),
        ),
    ]
}

/// The full source of variant `v`.
pub fn shader_source(v: Variant) -> String {
    shader_source_upto(v, 4)
}

/// The first `pieces` pieces of variant `v` (for validating them in order).
pub fn shader_source_upto(v: Variant, pieces: usize) -> String {
    let mut s = String::new();
    for (name, src) in shader_pieces(v).into_iter().take(pieces) {
        s.push_str(&format!("\n// ---- {name} ----\n"));
        s.push_str(&src);
    }
    s
}

/// The compute pipeline of one variant and its bind group layout.
pub struct Kernel {
    /// The variant.
    pub variant: Variant,
    /// The pipeline.
    pub pipeline: wgpu::ComputePipeline,
    /// Layout of group 0.
    pub layout: wgpu::BindGroupLayout,
}

impl Kernel {
    /// Compiles variant `v` on `device` (drivers may compile lazily, at the first dispatch).
    pub fn new(device: &wgpu::Device, v: Variant) -> Self {
        let label = format!(
            "edfj closed loop (lanes {}, {} windows{}{})",
            v.lanes,
            v.n_dist,
            if v.traced { ", traced" } else { "" },
            if v.flush { ", flushed" } else { "" }
        );
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some(&label),
            source: wgpu::ShaderSource::Wgsl(shader_source(v).into()),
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
        let mut entries = vec![
            entry(0, wgpu::BufferBindingType::Uniform),
            entry(1, ro),
            entry(2, ro),
            entry(3, rw),
            entry(4, rw),
            entry(5, rw),
            entry(6, rw),
            entry(7, rw),
        ];
        if v.lanes > 1 {
            entries.push(entry(8, wgpu::BufferBindingType::Uniform));
        }
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some(&label),
            entries: &entries,
        });
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some(&label),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(&label),
            layout: Some(&pl),
            module: &module,
            entry_point: Some(ENTRY_POINT),
            compilation_options: Default::default(),
            cache: None,
        });
        Self {
            variant: v,
            pipeline,
            layout,
        }
    }
}
