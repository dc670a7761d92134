//! Worst-case search and robustness margin (`edfj-mc worst`, `edfj-mc margin`).
//!
//! A campaign says how often the controller fails under the declared uncertainty; the search
//! looks for the plant in the declared box that fails worst, with every batch of candidate
//! plants one call of the backend, and the margin says by how much the declared spread could
//! grow before some plant fails.
//!
//! - [`space`]: the box (unit cube → values through each distribution's inverse CDF).
//! - [`objective`]: spec margin or a metric column.
//! - [`rng`]: counter-based random numbers.
//! - [`cmaes`]: CMA-ES on the unit cube.
//! - [`driver`]: screen → IPOP-CMA-ES → compass search under one budget.
//! - [`output`]: `worst.json`, `evaluations.csv`, `history.csv`, the figure and page.
//! - [`scale`]: an `[uncertainty]` table with every spread scaled by k.
//! - [`margin`]: bisection on k with a search at each level; [`margin_out`]: its files.
//!
//! Data flows one way: `margin` → `output` → `driver` → `cmaes`, `space`, `objective` →
//! `rng`; `margin` → `scale`. What the search guarantees: `docs/worst-case.md`.

pub mod cmaes;
pub mod driver;
pub mod margin;
pub mod margin_out;
pub mod objective;
pub mod output;
pub mod rng;
pub mod scale;
pub mod space;
