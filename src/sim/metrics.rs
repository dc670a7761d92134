//! Metrics of one run (closed-loop.md §7), accumulated in `f64` whatever the precision of
//! the integration, so that the f32 path measures its trajectory, not its summation error.

use serde::{Deserialize, Serialize};

/// Bound on |state| of the plant and filter states (rad, rad/s, A): beyond it a run is
/// declared diverged. Non-finite values anywhere in the state also count as divergence.
pub const DIVERGENCE_BOUND: f64 = 1.0e6;

/// The metrics of one run. Error metrics in rad, u in V, i in A.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunMetrics {
    /// max |e_i| over [0, T].
    pub e_max: [f64; 3],
    /// max |e_i| over [t_settle, T]: the ultimate bound.
    pub e_ult: [f64; 3],
    /// RMS of e_i over the samples in [t_settle, T].
    pub e_rms: [f64; 3],
    /// max |u_i| (V).
    pub u_max: [f64; 3],
    /// max |i_i| (A).
    pub i_max: [f64; 3],
    /// ĝ at the end of the run (H).
    pub g_hat_end: [f64; 3],
    /// A state became non-finite or left the divergence bound.
    pub diverged: bool,
    /// Time of the first sample found diverged (s).
    pub t_diverged: Option<f64>,
    /// Steps integrated.
    pub steps: usize,
}

/// Accumulates the metrics sample by sample.
#[derive(Clone, Debug)]
pub struct MetricsAcc {
    n_settle: usize,
    e_max: [f64; 3],
    e_ult: [f64; 3],
    sum_sq: [f64; 3],
    count: usize,
    u_max: [f64; 3],
    i_max: [f64; 3],
}

impl MetricsAcc {
    /// An accumulator whose ultimate window starts at sample `n_settle`.
    pub fn new(n_settle: usize) -> Self {
        Self {
            n_settle,
            e_max: [0.0; 3],
            e_ult: [0.0; 3],
            sum_sq: [0.0; 3],
            count: 0,
            u_max: [0.0; 3],
            i_max: [0.0; 3],
        }
    }

    /// Adds sample `n` (t = n·dt).
    #[inline]
    pub fn sample(&mut self, n: usize, e: [f64; 3], u: [f64; 3], i: [f64; 3]) {
        let in_window = n >= self.n_settle;
        for j in 0..3 {
            let ae = e[j].abs();
            self.e_max[j] = self.e_max[j].max(ae);
            self.u_max[j] = self.u_max[j].max(u[j].abs());
            self.i_max[j] = self.i_max[j].max(i[j].abs());
            if in_window {
                self.e_ult[j] = self.e_ult[j].max(ae);
                self.sum_sq[j] += e[j] * e[j];
            }
        }
        if in_window {
            self.count += 1;
        }
    }

    /// The metrics. An empty window (a run that diverged before t_settle) gives NaN RMS.
    pub fn finish(&self, g_hat_end: [f64; 3], steps: usize, t_diverged: Option<f64>) -> RunMetrics {
        let n = self.count as f64;
        RunMetrics {
            e_max: self.e_max,
            e_ult: self.e_ult,
            e_rms: self.sum_sq.map(|s| (s / n).sqrt()),
            u_max: self.u_max,
            i_max: self.i_max,
            g_hat_end,
            diverged: t_diverged.is_some(),
            t_diverged,
            steps,
        }
    }
}
