//! The adaptive controller: self-recurrent wavelet neural networks (SRWNN) and the
//! dynamic-surface controller (DSC) with its filters and adaptation laws
//! (closed-loop.md §3, §4).

pub mod dsc;
pub mod srwnn;
