// ftz_probe.wgsl: does a CPU Vulkan driver's compute thread pool flush f32 subnormals?
// (src/backend/gpu/fpenv.rs). Every invocation squares its word of `probe` in place; the
// host fills it with 2^-70, whose square 2^-140 is subnormal: it comes back as 0 from a
// thread in flush-to-zero mode and as 2^-140 from one in IEEE mode. One invocation per
// workgroup, so that the workgroups spread over the driver's threads.
@group(0) @binding(0) var<storage, read_write> probe: array<f32>;

@compute @workgroup_size(1)
fn main(@builtin(global_invocation_id) gid: vec3<u32>) {
    let i = gid.x;
    probe[i] = probe[i] * probe[i];
}
