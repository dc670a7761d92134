//! Scenario files (campaign.md): TOML in, validated [`RunParams`](crate::model::params::RunParams)
//! out, with every error naming the key path and the reason.
//!
//! - [`schema`]: the numeric keys (path, width, sign, default, unit, getter), declared once.
//! - [`load`]: reading and validating a file with the schema.
//! - [`overrides`]: `--set key=value`.
//! - [`error`]: [`ScenarioError`], why a scenario cannot be used.

pub mod error;
pub mod load;
pub mod overrides;
pub mod schema;

pub use error::ScenarioError;
pub use load::{load_file, load_str, Scenario};

/// The paper scenario (`scenarios/paper.toml`), built into the binary for `bench`.
pub const PAPER_TOML: &str = include_str!("../../scenarios/paper.toml");

/// The default campaign (`scenarios/paper-mc.toml`), built into the binary for `bench`.
pub const PAPER_MC_TOML: &str = include_str!("../../scenarios/paper-mc.toml");
