//! CPU-only: every WGSL piece, with the generated header prepended, parses and validates
//! with naga, alone-in-order (header + pieces up to it) and as the full kernel.

use edfj_mc::backend::gpu::kernel::{
    shader_source, shader_source_upto, ENTRY_POINT, SHADER_PIECES,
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

#[test]
fn every_piece_validates_in_order() {
    for i in 1..=SHADER_PIECES.len() {
        let src = shader_source_upto(i);
        validate(
            &format!("header + pieces up to {}", SHADER_PIECES[i - 1].0),
            &src,
        );
    }
}

#[test]
fn full_kernel_validates_and_has_the_entry_point() {
    let src = shader_source();
    let m = validate("full kernel", &src);
    let eps: Vec<&str> = m.entry_points.iter().map(|e| e.name.as_str()).collect();
    assert!(
        eps.contains(&ENTRY_POINT),
        "entry points {eps:?} lack {ENTRY_POINT}"
    );
    let ep = m
        .entry_points
        .iter()
        .find(|e| e.name == ENTRY_POINT)
        .unwrap();
    assert_eq!(ep.stage, naga::ShaderStage::Compute);
    assert_eq!(
        ep.workgroup_size,
        [edfj_mc::backend::gpu::kernel::WG_SIZE as u32, 1, 1],
        "workgroup size"
    );
}

#[test]
fn header_carries_the_rust_layout() {
    let h = edfj_mc::backend::gpu::kernel::wgsl_header();
    for (name, value) in edfj_mc::layout::LAYOUT_CONSTANTS
        .iter()
        .chain(edfj_mc::backend::gpu::pack::PACK_CONSTANTS)
    {
        let line = format!("const {name}: u32 = {value}u;");
        assert!(h.contains(&line), "header lacks `{line}`");
    }
}
