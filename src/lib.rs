//! # edfj-mc
//!
//! Monte Carlo robustness campaigns for the dynamic-surface controller with
//! self-recurrent wavelet neural networks (DSC/SRWNN) of electrically driven
//! flexible-joint robots.
//!
//! - [`metric`]: the metrics' names, units and per-joint columns (the one definition).
//! - [`model`]: the arm, the actual plant, reference and disturbance signals.
//! - [`control`]: SRWNNs and the DSC controller with its adaptation laws.
//! - [`layout`]: the closed-loop state vector (a leaf: every other module reads it).
//! - [`sim`]: RK4 with held memories, one run and its metrics.
//! - [`scenario`]: scenario files, validation with key paths, `--set` overrides.
//! - [`campaign`]: `[uncertainty]`, `[sampling]` and `[spec]`: which plants a campaign runs.
//! - [`report`]: CSV, JSON and figures.
//! - [`search`]: worst-case search and the robustness margin.
//! - [`validate`]: the GPU against the CPU reference, with named tolerances.
//! - [`bench`]: plant-steps per second of a backend.

pub mod backend;
pub mod bench;
pub mod campaign;
pub mod cli;
pub mod control;
pub mod layout;
pub mod metric;
pub mod model;
pub mod real;
pub mod report;
pub mod scenario;
pub mod search;
pub mod sim;
pub mod stats;
pub mod validate;
