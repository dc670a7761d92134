//! CPU-only: every kernel variant (both mappings, traced and not), with the generated
//! header prepended, parses and validates with naga, piece by piece in order and as the
//! full kernel.

use edfj_mc::backend::gpu::codegen::Variant;
use edfj_mc::backend::gpu::kernel::{
    shader_pieces, shader_source, shader_source_upto, ENTRY_POINT,
};

fn validate(label: &str, src: &str) -> naga::Module {
    let module = match naga::front::wgsl::parse_str(src) {
        Ok(m) => m,
        Err(e) => panic!("{label}: WGSL parse error:\n{}", e.emit_to_string(src)),
    };
    let mut v = naga::valid::Validator::new(
        naga::valid::ValidationFlags::all(),
        naga::valid::Capabilities::default(),
    );
    if let Err(e) = v.validate(&module) {
        panic!("{label}: validation error:\n{}", e.emit_to_string(src));
    }
    module
}

fn variants() -> Vec<Variant> {
    let mut v = Vec::new();
    for lanes in [1, 16] {
        for traced in [false, true] {
            v.push(Variant {
                lanes,
                n_dist: 2,
                traced,
                flush: lanes == 1,
            });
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
        std::fs::write(format!("/tmp/kernel-{}-{}.wgsl", v.lanes, v.traced), &src).unwrap();
        let m = validate(&format!("{v:?}"), &src);
        let ep = m
            .entry_points
            .iter()
            .find(|e| e.name == ENTRY_POINT)
            .unwrap_or_else(|| panic!("{v:?}: no entry point {ENTRY_POINT}"));
        assert_eq!(ep.stage, naga::ShaderStage::Compute);
        assert_eq!(
            ep.workgroup_size,
            [edfj_mc::backend::gpu::kernel::WG_SIZE as u32, 1, 1],
            "workgroup size"
        );
    }
}
