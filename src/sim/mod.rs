//! Integration of the closed loop: RK4 with held memories, the
//! right-hand side (plant + controller) and the run metrics (closed-loop.md §5, §7).

pub mod closed_loop;
pub mod lanes;
pub mod metrics;
pub mod rk4;
pub mod run;
