//! The GPU backend against the CPU reference: the same plants, metric by metric, against
//! named tolerances. `edfj-mc validate` and `tests/gpu_validation.rs` both judge with what is
//! here.
//!
//! Two runs of one plant agree when both diverged, or when neither did and every metric
//! column (`e_max_1` … `i_max_3`) differs by at most the tolerance, relatively. A NaN
//! difference never agrees. A diverged run's metrics describe a trajectory cut short and are
//! not compared.

use crate::metric::{column_names, column_values, MetricColumn};
use crate::sim::metrics::RunMetrics;

/// GPU f32 against CPU f32: the same arithmetic up to the order of operations and the
/// transcendental functions (relative, per metric and joint).
pub const TOL_VS_CPU_F32: f64 = 3e-4;
/// GPU f32 against the CPU f64 reference (relative, per metric and joint).
pub const TOL_VS_CPU_F64: f64 = 1e-3;
/// Traced network outputs and weight norms: |GPU − CPU| over the largest |CPU| of the field
/// and joint.
pub const TOL_TRACE: f64 = 1e-3;

/// Relative difference of `got` from `want`, with a floor for a `want` of zero; 0 when equal.
pub fn rel_diff(got: f64, want: f64) -> f64 {
    if got == want {
        0.0
    } else {
        (got - want).abs() / want.abs().max(f64::MIN_POSITIVE)
    }
}

/// One plant's run against a reference run of the same plant.
#[derive(Clone, Debug, PartialEq)]
pub enum PlantDiff {
    /// One run diverged and the other did not.
    DivergenceDiffers,
    /// Both diverged (their metrics are not compared).
    BothDiverged,
    /// Neither diverged: the relative difference of every metric column, in column order.
    Columns(Vec<f64>),
}

impl PlantDiff {
    /// Compares `got` with the reference `want`.
    pub fn of(got: &RunMetrics, want: &RunMetrics) -> PlantDiff {
        match (got.diverged, want.diverged) {
            (true, true) => PlantDiff::BothDiverged,
            (false, false) => {
                let (g, w) = (column_values(got), column_values(want));
                PlantDiff::Columns(g.iter().zip(&w).map(|(g, w)| rel_diff(*g, *w)).collect())
            }
            _ => PlantDiff::DivergenceDiffers,
        }
    }

    /// The largest relative difference and its column (a NaN difference counts as the
    /// largest); `(0, 0)` when both diverged, `None` when divergence differs.
    pub fn worst(&self) -> Option<(f64, usize)> {
        match self {
            PlantDiff::DivergenceDiffers => None,
            PlantDiff::BothDiverged => Some((0.0, 0)),
            PlantDiff::Columns(d) => Some(d.iter().copied().enumerate().fold(
                (0.0, 0),
                |(w, wc), (c, x)| {
                    if x.is_nan() || x > w {
                        (x, c)
                    } else {
                        (w, wc)
                    }
                },
            )),
        }
    }

    /// The runs agree within `tolerance` (see the module docs).
    pub fn within(&self, tolerance: f64) -> bool {
        match self {
            PlantDiff::DivergenceDiffers => false,
            PlantDiff::BothDiverged => true,
            PlantDiff::Columns(d) => d.iter().all(|x| *x <= tolerance),
        }
    }
}

/// One plant of the GPU against both CPU references.
#[derive(Clone, Debug, PartialEq)]
pub struct PlantCheck {
    /// Index of the plant in the compared slices.
    pub plant: usize,
    /// Against CPU f32 ([`TOL_VS_CPU_F32`]).
    pub vs_f32: PlantDiff,
    /// Against CPU f64 ([`TOL_VS_CPU_F64`]).
    pub vs_f64: PlantDiff,
}

impl PlantCheck {
    /// Both comparisons are within their tolerances.
    pub fn passes(&self) -> bool {
        self.vs_f32.within(TOL_VS_CPU_F32) && self.vs_f64.within(TOL_VS_CPU_F64)
    }

    /// How far from its tolerance the plant is: the larger of difference / tolerance of the
    /// two comparisons (∞ when divergence differs, NaN for a NaN difference). Above 1 fails.
    pub fn score(&self) -> f64 {
        match (self.vs_f32.worst(), self.vs_f64.worst()) {
            (Some((d32, _)), Some((d64, _))) => (d32 / TOL_VS_CPU_F32).max(d64 / TOL_VS_CPU_F64),
            _ => f64::INFINITY,
        }
    }
}

/// Checks every plant of `gpu` against `cpu_f32` and `cpu_f64` (the same plants, in order).
///
/// # Panics
/// If the three slices differ in length.
pub fn check_plants(
    gpu: &[RunMetrics],
    cpu_f32: &[RunMetrics],
    cpu_f64: &[RunMetrics],
) -> Vec<PlantCheck> {
    assert!(
        gpu.len() == cpu_f32.len() && gpu.len() == cpu_f64.len(),
        "check_plants: runs of different plant sets"
    );
    gpu.iter()
        .zip(cpu_f32.iter().zip(cpu_f64))
        .enumerate()
        .map(|(plant, (g, (c32, c64)))| PlantCheck {
            plant,
            vs_f32: PlantDiff::of(g, c32),
            vs_f64: PlantDiff::of(g, c64),
        })
        .collect()
}

/// Every disagreement of `got` with the reference `want` beyond `tolerance`, as text naming
/// the plant, the column and both values (prefixed by `label`): one line per plant whose
/// divergence differs, then up to five lines per column, largest difference first.
///
/// # Panics
/// If the slices differ in length.
pub fn failures(
    label: &str,
    got: &[RunMetrics],
    want: &[RunMetrics],
    tolerance: f64,
) -> Vec<String> {
    assert_eq!(
        got.len(),
        want.len(),
        "failures: runs of different plant sets"
    );
    let diffs: Vec<PlantDiff> = got
        .iter()
        .zip(want)
        .map(|(g, w)| PlantDiff::of(g, w))
        .collect();
    let mut out = Vec::new();
    for (i, d) in diffs.iter().enumerate() {
        if *d == PlantDiff::DivergenceDiffers {
            let (g, w) = (&got[i], &want[i]);
            out.push(format!(
                "{label}: plant {i}: diverged {} (t {:?}, {} steps) vs reference {} (t {:?}, {} steps)",
                g.diverged, g.t_diverged, g.steps, w.diverged, w.t_diverged, w.steps
            ));
        }
    }
    for (c, name) in column_names().iter().enumerate() {
        let mut bad: Vec<(f64, usize)> = diffs
            .iter()
            .enumerate()
            .filter_map(|(i, d)| match d {
                PlantDiff::Columns(x) if x[c].is_nan() || x[c] > tolerance => Some((x[c], i)),
                _ => None,
            })
            .collect();
        bad.sort_by(|a, b| b.0.total_cmp(&a.0));
        for &(r, i) in bad.iter().take(5) {
            out.push(format!(
                "{label}: {name} of plant {i}: {:.9e} vs reference {:.9e}, relative {r:.2e} > {tolerance:.0e}",
                column_values(&got[i])[c],
                column_values(&want[i])[c],
            ));
        }
    }
    out
}

/// The largest relative difference of each metric column over the plants where neither run
/// diverged, with the plant (`None` for a column with no such plant). A NaN difference counts
/// as the largest.
pub fn worst_per_column(got: &[RunMetrics], want: &[RunMetrics]) -> Vec<Option<(f64, usize)>> {
    let mut worst: Vec<Option<(f64, usize)>> = vec![None; MetricColumn::COUNT];
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        if let PlantDiff::Columns(d) = PlantDiff::of(g, w) {
            for (slot, x) in worst.iter_mut().zip(d) {
                if slot.is_none_or(|(y, _)| x.is_nan() || x > y) {
                    *slot = Some((x, i));
                }
            }
        }
    }
    worst
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(e_ult: f64, diverged: bool) -> RunMetrics {
        RunMetrics {
            e_max: [0.5; 3],
            e_ult: [e_ult, 0.01, 0.01],
            e_rms: [0.01; 3],
            u_max: [100.0; 3],
            i_max: [10.0; 3],
            g_hat_end: [0.0; 3],
            diverged,
            t_diverged: diverged.then_some(0.01),
            steps: 10,
        }
    }

    #[test]
    fn differences_tolerances_and_divergence() {
        let want = run(0.01, false);
        let d = PlantDiff::of(&run(0.01 * (1.0 + 2e-4), false), &want);
        assert!(d.within(TOL_VS_CPU_F32));
        assert_eq!(d.worst().unwrap().1, 3, "e_ult_1 is column 3");
        assert!(!PlantDiff::of(&run(0.0102, false), &want).within(TOL_VS_CPU_F64));
        assert!(
            !PlantDiff::of(&run(f64::NAN, false), &want).within(1.0),
            "NaN fails"
        );
        assert!(PlantDiff::of(&run(f64::NAN, false), &want)
            .worst()
            .unwrap()
            .0
            .is_nan());
        assert_eq!(
            PlantDiff::of(&run(0.01, true), &want),
            PlantDiff::DivergenceDiffers
        );
        assert!(PlantDiff::of(&run(0.3, true), &run(0.01, true)).within(0.0));
        let one = std::slice::from_ref(&want);
        let checks = check_plants(one, one, &[run(0.0102, false)]);
        assert!(!checks[0].passes() && checks[0].score() > 1.0);
        let f = failures("x", &[run(0.0102, false)], one, TOL_VS_CPU_F64);
        assert_eq!(f.len(), 1, "{f:?}");
        assert!(f[0].contains("e_ult_1 of plant 0"), "{f:?}");
        let w = worst_per_column(&[run(0.0102, false)], one);
        assert_eq!(w[3].unwrap().1, 0);
        assert_eq!(rel_diff(0.0, 0.0), 0.0);
    }
}
