// lanes.wgsl: placeholder.
@compute @workgroup_size(WG_SIZE)
fn main() {
}
