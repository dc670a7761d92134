//! The paper scenario against the reference values of closed-loop.md §8.

use edfj_mc::scenario::load_file;
use edfj_mc::sim::run::simulate;
use std::path::Path;

fn paper(sets: &[&str]) -> edfj_mc::model::params::RunParams {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    load_file(Path::new("scenarios/paper.toml"), &sets)
        .unwrap()
        .run
}

fn assert_rel(name: &str, got: [f64; 3], want: [f64; 3], tol: f64) {
    for j in 0..3 {
        let rel = (got[j] - want[j]).abs() / want[j].abs();
        assert!(
            rel <= tol,
            "{name}[{j}]: got {:.10e}, reference {:.10e}, relative error {rel:.2e} > {tol:.0e}",
            got[j],
            want[j]
        );
    }
}

#[test]
fn paper_t1_matches_reference_f64() {
    let p = paper(&["simulation.t_end=1.0", "simulation.dt=1e-4"]);
    let m = simulate::<f64>(&p, None).metrics;
    eprintln!("{m:?}");
    const TOL: f64 = 1e-6;
    assert_rel("e_max", m.e_max, [0.5, 1.2, 0.80018791], TOL);
    assert_rel("e_ult", m.e_ult, [0.02945439, 0.01407435, 0.01030701], TOL);
    assert_rel("e_rms", m.e_rms, [0.01896493, 0.00996350, 0.00588402], TOL);
    assert_rel("u_max", m.u_max, [10747.5675, 5587.96202, 1719.43588], TOL);
    assert_rel("i_max", m.i_max, [171.686675, 89.0421180, 26.6741075], TOL);
    // ĝ(T) is given to 6 significant digits.
    assert_rel(
        "g_hat",
        m.g_hat_end,
        [2.25364e-3, 4.60350e-4, 2.52285e-5],
        5e-6,
    );
    assert!(!m.diverged);
}
