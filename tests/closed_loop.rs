//! The closed loop against closed-loop.md §8, across precisions and step sizes, and with
//! strong adaptation (where the networks really move the result).

use edfj_mc::model::params::RunParams;
use edfj_mc::scenario::load_file;
use edfj_mc::sim::run::simulate;
use std::path::Path;

fn scenario(file: &str, sets: &[&str]) -> RunParams {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    load_file(Path::new(file), &sets).unwrap().run
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

fn assert_rel(name: &str, got: [f64; 3], want: [f64; 3], tol: f64) {
    for j in 0..3 {
        let r = rel(got[j], want[j]);
        assert!(
            r <= tol,
            "{name}[{j}]: got {:.10e}, reference {:.10e}, relative error {r:.2e} > {tol:.0e}",
            got[j],
            want[j]
        );
    }
}

#[test]
fn paper_t6_matches_reference_f64() {
    let p = scenario("scenarios/paper.toml", &[]);
    assert_eq!(p.simulation.t_end, 6.0);
    assert_eq!(p.simulation.dt, 2e-4);
    let m = simulate::<f64>(&p, None).metrics;
    const TOL: f64 = 1e-5;
    assert_rel("e_ult", m.e_ult, [0.0679431, 0.183434, 0.291427], TOL);
    assert_rel("e_rms", m.e_rms, [0.0261167, 0.0611741, 0.0914662], TOL);
    assert!(!m.diverged);
}

#[test]
fn f32_matches_f64_on_paper_and_adaptive_runs() {
    const TOL: f64 = 1e-3;
    for (file, sets) in [
        (
            "scenarios/paper.toml",
            vec!["simulation.t_end=1.0", "simulation.dt=1e-4"],
        ),
        ("scenarios/adaptive.toml", vec![]),
    ] {
        let p = scenario(file, &sets);
        let m64 = simulate::<f64>(&p, None).metrics;
        let m32 = simulate::<f32>(&p, None).metrics;
        eprintln!("{file}: e_rms f64 {:?} f32 {:?}", m64.e_rms, m32.e_rms);
        assert_rel(&format!("{file} f32 e_rms"), m32.e_rms, m64.e_rms, TOL);
        assert_rel(&format!("{file} f32 e_ult"), m32.e_ult, m64.e_ult, TOL);
    }
}

#[test]
fn paper_e_rms_converges_at_first_order_in_dt() {
    // closed-loop.md §8: e_rms(joint 1) for dt = 2e-4, 1e-4, 5e-5.
    let want = [0.01896607, 0.01896493, 0.01896436];
    let e: Vec<[f64; 3]> = ["2e-4", "1e-4", "5e-5"]
        .iter()
        .map(|dt| {
            let p = scenario(
                "scenarios/paper.toml",
                &["simulation.t_end=1.0", &format!("simulation.dt={dt}")],
            );
            simulate::<f64>(&p, None).metrics.e_rms
        })
        .collect();
    for (k, w) in want.iter().enumerate() {
        let r = rel(e[k][0], *w);
        assert!(
            r < 1e-6,
            "e_rms_1 at dt #{k}: {} vs reference {w} (rel {r:e})",
            e[k][0]
        );
    }
    for j in 0..3 {
        let d1 = (e[0][j] - e[1][j]).abs();
        let d2 = (e[1][j] - e[2][j]).abs();
        assert!(
            d1 / e[1][j] < 1e-4,
            "joint {j}: halving dt changed e_rms by {:e} relative (≥ 1e-4)",
            d1 / e[1][j]
        );
        let ratio = d1 / d2;
        assert!(
            (1.5..2.7).contains(&ratio),
            "joint {j}: successive e_rms changes {d1:e}, {d2:e}: ratio {ratio} is not ≈ 2 (first order)"
        );
    }
}

#[test]
fn adaptive_run_converges_in_dt_and_networks_matter() {
    let run = |dt: &str, gamma: Option<&str>| {
        let mut sets = vec![format!("simulation.dt={dt}")];
        if let Some(g) = gamma {
            for k in 1..=3 {
                sets.push(format!("controller.gamma{k}={g}"));
            }
        }
        let refs: Vec<&str> = sets.iter().map(|s| s.as_str()).collect();
        simulate::<f64>(&scenario("scenarios/adaptive.toml", &refs), None).metrics
    };
    let a = run("2e-4", None);
    let b = run("1e-4", None);
    let c = run("5e-5", None);
    for j in 0..3 {
        let d1 = (a.e_rms[j] - b.e_rms[j]).abs();
        let d2 = (b.e_rms[j] - c.e_rms[j]).abs();
        assert!(
            d1 / b.e_rms[j] < 1e-3,
            "joint {j}: adaptive e_rms changes by {:e} relative when dt halves",
            d1 / b.e_rms[j]
        );
        assert!(
            d2 < d1,
            "joint {j}: adaptive e_rms changes do not shrink with dt: {d1:e} then {d2:e}"
        );
    }
    // Frozen networks (γ1..γ3 = 0) give a clearly different result: the test above
    // exercised the SRWNNs, not just the DSC skeleton.
    let frozen = run("1e-4", Some("0.0"));
    let change = (0..3)
        .map(|j| rel(b.e_rms[j], frozen.e_rms[j]))
        .fold(0.0, f64::max);
    assert!(
        change > 0.05,
        "adaptation changes e_rms by only {change:.3} relative: adaptive {:?} frozen {:?}",
        b.e_rms,
        frozen.e_rms
    );
}

#[test]
fn states_converge_at_rk4_order_with_frozen_networks() {
    // γ = 0 freezes the weights (w = 0, so the held memories have no effect): the closed
    // loop is a smooth ODE before the first disturbance, and RK4 is fourth order.
    let state = |dt: &str| {
        let p = scenario(
            "scenarios/paper.toml",
            &[
                "simulation.t_end=0.4",
                &format!("simulation.dt={dt}"),
                "simulation.t_settle=0.1",
                "controller.gamma1=0",
                "controller.gamma2=0",
                "controller.gamma3=0",
                "controller.gamma4=0",
            ],
        );
        simulate::<f64>(&p, None).final_state
    };
    let s: Vec<Vec<f64>> = ["2e-4", "1e-4", "5e-5"].iter().map(|d| state(d)).collect();
    // Compare the 15 plant states, each scaled by its magnitude.
    let diff = |a: &[f64], b: &[f64]| {
        (0..15)
            .map(|j| (a[j] - b[j]).abs() / (1.0 + b[j].abs()))
            .fold(0.0, f64::max)
    };
    let d1 = diff(&s[0], &s[1]);
    let d2 = diff(&s[1], &s[2]);
    let order = (d1 / d2).log2();
    eprintln!("state differences {d1:e} {d2:e}: observed order {order:.2}");
    assert!(
        (3.5..4.6).contains(&order),
        "observed order {order:.2} (differences {d1:e}, {d2:e}) is not RK4's 4"
    );
}

#[test]
fn unstable_gains_are_reported_as_diverged() {
    let p = scenario(
        "scenarios/paper.toml",
        &[
            "simulation.t_end=0.5",
            "simulation.dt=1e-4",
            "simulation.t_settle=0.1",
            "controller.gamma1=1.0",
            "controller.gamma2=1.0",
            "controller.gamma3=1.0",
        ],
    );
    for m in [
        simulate::<f64>(&p, None).metrics,
        simulate::<f32>(&p, None).metrics,
    ] {
        assert!(m.diverged, "γ = 1 should diverge: {m:?}");
        let t = m.t_diverged.unwrap();
        assert!(t > 0.0 && t < 0.05, "divergence time {t} s");
        assert!(
            m.steps < 500,
            "integration should stop at divergence, ran {}",
            m.steps
        );
    }
}

#[test]
fn simd_dispatch_is_bit_identical_to_the_portable_build() {
    use edfj_mc::sim::closed_loop::ClosedLoop;
    use edfj_mc::sim::run::{simulate_loop, simulate_loop_portable};
    let p = scenario(
        "scenarios/adaptive.toml",
        &["simulation.t_end=0.3", "simulation.t_settle=0.1"],
    );
    let (dt, n, ns) = (
        p.simulation.dt,
        p.simulation.n_steps(),
        p.simulation.n_settle(),
    );
    let cl64 = ClosedLoop::<f64>::new(&p);
    let (a, b) = (
        simulate_loop(&cl64, dt, n, ns, None),
        simulate_loop_portable(&cl64, dt, n, ns, None),
    );
    assert_eq!(
        a.metrics, b.metrics,
        "f64 metrics differ between the dispatched and portable code"
    );
    assert_eq!(a.final_state, b.final_state, "f64 states differ");
    let cl32 = ClosedLoop::<f32>::new(&p);
    let (a, b) = (
        simulate_loop(&cl32, dt, n, ns, None),
        simulate_loop_portable(&cl32, dt, n, ns, None),
    );
    assert_eq!(
        a.metrics, b.metrics,
        "f32 metrics differ between the dispatched and portable code"
    );
    assert_eq!(a.final_state, b.final_state, "f32 states differ");
}
