//! The closed-loop state vector: the one definition of its layout.
//!
//! Every path (CPU f64/f32 and the WGSL kernels) indexes the 360-float ODE state and the
//! 81-float SRWNN memory through these constants. [`wgsl_header`] emits them as WGSL
//! `const` declarations that are prepended to every shader, so nothing is copied by hand.

/// Number of joints of the arm.
pub const N_JOINTS: usize = 3;
/// Inputs of the robot-dynamics network Ξ̂r: x_r = [x1, x2, x3].
pub const NR_IN: usize = 3 * N_JOINTS;
/// Inputs of the joint-flexibility network Ξ̂a: x_a = [x1, x3, x4, x5].
pub const NA_IN: usize = 4 * N_JOINTS;
/// Inputs of the actuator network Ξ̂e: x_e = [x4, x5].
pub const NE_IN: usize = 2 * N_JOINTS;

/// Weights of a one-product-node SRWNN with `n` inputs: [a_k, m_k, d_k, θ_k] for each
/// input, then the output weight w.
pub const fn net_len(n: usize) -> usize {
    4 * n + 1
}
/// Weights of one Ξ̂r network (one per joint).
pub const NR_W: usize = net_len(NR_IN);
/// Weights of one Ξ̂a network (one per joint).
pub const NA_W: usize = net_len(NA_IN);
/// Weights of one Ξ̂e network (one per joint).
pub const NE_W: usize = net_len(NE_IN);

/// Link angles q (rad).
pub const OFF_Q: usize = 0;
/// Link velocities q̇ (rad/s).
pub const OFF_QDOT: usize = OFF_Q + N_JOINTS;
/// Motor angles q_m (rad).
pub const OFF_QM: usize = OFF_QDOT + N_JOINTS;
/// Motor velocities q̇_m (rad/s).
pub const OFF_QMDOT: usize = OFF_QM + N_JOINTS;
/// Armature currents i (A).
pub const OFF_I: usize = OFF_QMDOT + N_JOINTS;
/// Filtered virtual control v1f (rad).
pub const OFF_V1F: usize = OFF_I + N_JOINTS;
/// Filtered virtual control v2f (rad/s).
pub const OFF_V2F: usize = OFF_V1F + N_JOINTS;
/// Filtered virtual control v3f (A).
pub const OFF_V3F: usize = OFF_V2F + N_JOINTS;
/// Ξ̂r weights, joint after joint.
pub const OFF_WR: usize = OFF_V3F + N_JOINTS;
/// Ξ̂a weights, joint after joint.
pub const OFF_WA: usize = OFF_WR + N_JOINTS * NR_W;
/// Ξ̂e weights, joint after joint.
pub const OFF_WE: usize = OFF_WA + N_JOINTS * NA_W;
/// ĝ, the estimate of the inductance L̄ (H).
pub const OFF_GHAT: usize = OFF_WE + N_JOINTS * NE_W;
/// Length of the ODE state.
pub const STATE_LEN: usize = OFF_GHAT + N_JOINTS;

/// Memories μ of the Ξ̂r networks in the memory vector.
pub const MEM_R: usize = 0;
/// Memories μ of the Ξ̂a networks.
pub const MEM_A: usize = MEM_R + N_JOINTS * NR_IN;
/// Memories μ of the Ξ̂e networks.
pub const MEM_E: usize = MEM_A + N_JOINTS * NA_IN;
/// Length of the memory vector (held over a step, not an ODE state).
pub const MEM_LEN: usize = MEM_E + N_JOINTS * NE_IN;

/// Offsets inside one network's weight block of `n` inputs.
pub const fn w_a(_n: usize, k: usize) -> usize {
    k
}
/// Offset of m_k.
pub const fn w_m(n: usize, k: usize) -> usize {
    n + k
}
/// Offset of d_k.
pub const fn w_d(n: usize, k: usize) -> usize {
    2 * n + k
}
/// Offset of θ_k.
pub const fn w_theta(n: usize, k: usize) -> usize {
    3 * n + k
}
/// Offset of the output weight w.
pub const fn w_out(n: usize) -> usize {
    4 * n
}

/// Every named constant of the layout, as (name, value): the source of [`wgsl_header`].
pub const LAYOUT_CONSTANTS: &[(&str, usize)] = &[
    ("N_JOINTS", N_JOINTS),
    ("NR_IN", NR_IN),
    ("NA_IN", NA_IN),
    ("NE_IN", NE_IN),
    ("NR_W", NR_W),
    ("NA_W", NA_W),
    ("NE_W", NE_W),
    ("OFF_Q", OFF_Q),
    ("OFF_QDOT", OFF_QDOT),
    ("OFF_QM", OFF_QM),
    ("OFF_QMDOT", OFF_QMDOT),
    ("OFF_I", OFF_I),
    ("OFF_V1F", OFF_V1F),
    ("OFF_V2F", OFF_V2F),
    ("OFF_V3F", OFF_V3F),
    ("OFF_WR", OFF_WR),
    ("OFF_WA", OFF_WA),
    ("OFF_WE", OFF_WE),
    ("OFF_GHAT", OFF_GHAT),
    ("STATE_LEN", STATE_LEN),
    ("MEM_R", MEM_R),
    ("MEM_A", MEM_A),
    ("MEM_E", MEM_E),
    ("MEM_LEN", MEM_LEN),
];

/// The layout as WGSL `const` declarations (`const STATE_LEN: u32 = 360u;` …), prepended
/// to each shader by the GPU backend.
pub fn wgsl_header() -> String {
    let mut s = String::from("// Generated from src/layout.rs: do not edit.\n");
    for (name, value) in LAYOUT_CONSTANTS {
        s.push_str(&format!("const {name}: u32 = {value}u;\n"));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_matches_closed_loop_spec() {
        // closed-loop.md §5: 15 plant, 9 filter, 111 + 147 + 75 weights, 3 ĝ = 360.
        assert_eq!(OFF_V1F, 15);
        assert_eq!(N_JOINTS * NR_W, 111);
        assert_eq!(N_JOINTS * NA_W, 147);
        assert_eq!(N_JOINTS * NE_W, 75);
        assert_eq!(STATE_LEN, 360);
        assert_eq!(MEM_LEN, 81);
    }
}
