//! Typed, unit-documented parameters of one closed-loop run, in `f64`.
//!
//! These are what a scenario file resolves to (after `--set` overrides and, in a campaign,
//! after one plant's sampled values are applied). All vectors are per joint.

use serde::Serialize;

/// Per-joint vector.
pub type J3 = [f64; 3];

/// Rigid-arm parameters of the planar 3R arm (closed-loop.md §1).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ArmParams {
    /// Link masses m_i (kg).
    pub mass: J3,
    /// Link lengths a_i (m); centre of mass at mid-link.
    pub length: J3,
    /// Link inertias I_i about the centre of mass (kg m²).
    pub inertia: J3,
    /// Gravitational acceleration g (m/s²).
    pub gravity: f64,
    /// Viscous link friction, the diagonal of F (N m s/rad).
    pub friction: J3,
}

/// Joint-flexibility and motor parameters, per joint (diagonal matrices).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct DriveParams {
    /// Joint stiffness K_m (N m/rad).
    pub km: J3,
    /// Motor inertia J (kg m²).
    pub j: J3,
    /// Motor damping B (N m s/rad).
    pub b: J3,
    /// Torque constant H, current to torque (N m/A).
    pub h: J3,
    /// Armature resistance R (Ω).
    pub r: J3,
    /// Back-EMF constant K_e (V s/rad).
    pub ke: J3,
}

/// What the controller knows: the nominal arm and drive.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NominalParams {
    /// Nominal arm.
    pub arm: ArmParams,
    /// Nominal drive.
    pub drive: DriveParams,
}

/// The actual plant that is integrated.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ActualParams {
    /// Actual arm (M̄, C̄, Ḡ, F̄).
    pub arm: ArmParams,
    /// Actual drive (K̄m, J̄, B̄, H̄, R̄, K̄e).
    pub drive: DriveParams,
    /// Armature inductance L̄ (H); the controller estimates it as ĝ.
    pub l: J3,
}

/// DSC/SRWNN gains (closed-loop.md §3).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ControllerParams {
    /// Surface gains k1..k4 (1/s).
    pub k: [f64; 4],
    /// Λ, the diagonal of the first surface (1/s).
    pub lambda: J3,
    /// Adaptation gains λ1..λ4 of the paper (per joint), here `gamma[0..4]`.
    pub gamma: [J3; 4],
    /// σ-modification leakages σ1..σ4.
    pub sigma: [f64; 4],
    /// Filter time constants τ1..τ3 (s).
    pub tau: [f64; 3],
    /// Initial inductance estimate ĝ(0) (H).
    pub g_hat0: J3,
}

/// Reference q_d,i = amplitude_i · cos(omega_i · t + phase_i).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ReferenceParams {
    /// Amplitude (rad).
    pub amplitude: J3,
    /// Angular frequency (rad/s).
    pub omega: J3,
    /// Phase (rad).
    pub phase: J3,
}

/// Which equations a disturbance enters.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct Targets {
    /// Link equation (T_r, N m).
    pub r: bool,
    /// Motor equation (T_a, N m).
    pub a: bool,
    /// Electrical equation (T_e, V).
    pub e: bool,
}

/// One disturbance window: value_i = bias_i + amplitude_i · sin(omega_i t + phase_i)
/// for t_on < t < t_off (strict), zero elsewhere.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Disturbance {
    /// Start of the window (s), exclusive.
    pub t_on: f64,
    /// End of the window (s), exclusive.
    pub t_off: f64,
    /// Constant part (N m or V).
    pub bias: J3,
    /// Sinusoid amplitude (N m or V).
    pub amplitude: J3,
    /// Sinusoid angular frequency (rad/s).
    pub omega: J3,
    /// Sinusoid phase (rad).
    pub phase: J3,
    /// Equations it enters.
    pub target: Targets,
}

/// Integration settings.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SimParams {
    /// Horizon T (s).
    pub t_end: f64,
    /// Fixed RK4 step (s).
    pub dt: f64,
    /// Start of the window of the ultimate bound and RMS (s).
    pub t_settle: f64,
    /// Multiplies every disturbance (dimensionless).
    pub disturbance_scale: f64,
}

impl SimParams {
    /// Number of RK4 steps, round(T/dt).
    pub fn n_steps(&self) -> usize {
        (self.t_end / self.dt).round() as usize
    }
    /// First sample index inside [t_settle, T], round(t_settle/dt).
    pub fn n_settle(&self) -> usize {
        (self.t_settle / self.dt).round() as usize
    }
}

/// Everything one closed-loop run needs.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct RunParams {
    /// Integration settings.
    pub simulation: SimParams,
    /// What the controller knows.
    pub nominal: NominalParams,
    /// The plant.
    pub actual: ActualParams,
    /// Gains.
    pub controller: ControllerParams,
    /// Reference trajectory.
    pub reference: ReferenceParams,
    /// Disturbance windows.
    pub disturbances: Vec<Disturbance>,
}
