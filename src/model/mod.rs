//! The electrically driven flexible-joint (EDFJ) robot: arm dynamics, the actual plant,
//! and the reference and disturbance signals (closed-loop.md §1, §2, §6).

pub mod arm;
pub mod params;
pub mod plant;
pub mod signals;
