//! The GPU backend against the CPU reference (f32 and f64), plant by plant.
//!
//! Every test runs both mappings: one invocation per plant (`lanes = 1`) and a plant spread
//! over 16 invocations. One device per test binary (a `OnceLock`), shared by every test.
//! Without an adapter a test prints that it skipped, unless `EDFJ_REQUIRE_GPU` is set, in
//! which case it fails.

mod common;

use common::{gpu_required, scenario, skip_without_gpu};
use edfj_mc::backend::gpu::{GpuBackend, GpuConfig};
use edfj_mc::backend::{Backend, BackendError};
use edfj_mc::metric::column_names;
use edfj_mc::model::params::RunParams;
use edfj_mc::sim::metrics::RunMetrics;
use edfj_mc::sim::run::{simulate, RunOutput};
use edfj_mc::validate::{
    failures, rel_diff as rel, worst_per_column, TOL_TRACE as TRACE_REL,
    TOL_VS_CPU_F32 as REL_VS_CPU_F32, TOL_VS_CPU_F64 as REL_VS_CPU_F64,
};
use rand::{Rng, SeedableRng};
use std::sync::OnceLock;
use std::time::Instant;

static GPU: OnceLock<Option<GpuBackend>> = OnceLock::new();

fn gpu() -> Option<&'static GpuBackend> {
    GPU.get_or_init(|| {
        let t = Instant::now();
        match GpuBackend::new(None) {
            Ok(b) => {
                eprintln!(
                    "GPU device: {} (opened in {:.1} s)",
                    b.device(),
                    t.elapsed().as_secs_f64()
                );
                Some(b)
            }
            Err(BackendError::NoAdapter(m)) if !gpu_required() => {
                skip_without_gpu(&m);
                None
            }
            Err(e) => panic!("cannot open the GPU backend: {e}"),
        }
    })
    .as_ref()
}

/// Compares `gpu` with `cpu` plant by plant ([`edfj_mc::validate::failures`]); returns the
/// failures (as text) and prints the worst difference of each metric column.
fn compare(label: &str, gpu: &[RunMetrics], cpu: &[RunMetrics], tol: f64) -> Vec<String> {
    assert_eq!(gpu.len(), cpu.len());
    for (name, worst) in column_names().iter().zip(worst_per_column(gpu, cpu)) {
        if let Some((r, plant)) = worst {
            eprintln!(
                "{label}: {name}: worst relative difference {r:.2e} (plant {plant}; tolerance {tol:.0e})"
            );
        }
    }
    failures(label, gpu, cpu, tol)
}

fn check_against_cpu(label: &str, plants: &[RunParams], gpu: &[RunMetrics]) {
    let c32: Vec<RunMetrics> = plants
        .iter()
        .map(|p| simulate::<f32>(p, None).metrics)
        .collect();
    let c64: Vec<RunMetrics> = plants
        .iter()
        .map(|p| simulate::<f64>(p, None).metrics)
        .collect();
    let mut fails = compare(&format!("{label} vs CPU f32"), gpu, &c32, REL_VS_CPU_F32);
    fails.extend(compare(
        &format!("{label} vs CPU f64"),
        gpu,
        &c64,
        REL_VS_CPU_F64,
    ));
    for (i, (g, c)) in gpu.iter().zip(&c32).enumerate() {
        if g.diverged && c.diverged {
            eprintln!(
                "{label}: plant {i} diverged: GPU t = {:?} ({} steps), CPU f32 t = {:?} ({} steps)",
                g.t_diverged, g.steps, c.t_diverged, c.steps
            );
        } else if g.steps != c.steps {
            fails.push(format!(
                "{label}: plant {i}: GPU {} steps, CPU {}",
                g.steps, c.steps
            ));
        }
    }
    assert!(
        fails.is_empty(),
        "{} failures:\n{}",
        fails.len(),
        fails.join("\n")
    );
}

/// The mappings every test checks.
const LANES: [usize; 2] = [1, 16];

fn cfg(b: &GpuBackend, lanes: usize) -> GpuConfig {
    GpuConfig {
        lanes,
        ..b.config().clone()
    }
}

fn run_gpu(b: &GpuBackend, plants: &[RunParams], lanes: usize) -> Vec<RunMetrics> {
    let t = Instant::now();
    let m = b.run_chunk_with(plants, &cfg(b, lanes)).unwrap();
    eprintln!(
        "GPU ({lanes} lanes): {} plants in {:.2} s",
        plants.len(),
        t.elapsed().as_secs_f64()
    );
    m
}

#[test]
fn paper_scenario_matches_cpu() {
    let Some(b) = gpu() else { return };
    let p = scenario(
        "scenarios/paper.toml",
        &["simulation.t_end=1.0", "simulation.dt=1e-4"],
    );
    for lanes in LANES {
        let g = run_gpu(b, std::slice::from_ref(&p), lanes);
        eprintln!("paper GPU ({lanes} lanes): {:?}", g[0]);
        check_against_cpu(
            &format!("paper, {lanes} lanes"),
            std::slice::from_ref(&p),
            &g,
        );
        // closed-loop.md §8, the independent f64 implementation.
        let want_rms = [0.01896493, 0.00996350, 0.00588402];
        for j in 0..3 {
            let r = rel(g[0].e_rms[j], want_rms[j]);
            assert!(
                r <= REL_VS_CPU_F64,
                "paper e_rms[{j}] ({lanes} lanes): GPU {:.8e} vs closed-loop.md {:.8e}: {r:.2e}",
                g[0].e_rms[j],
                want_rms[j]
            );
        }
    }
}

#[test]
fn adaptive_scenario_matches_cpu() {
    let Some(b) = gpu() else { return };
    let p = scenario(
        "scenarios/adaptive.toml",
        &["simulation.t_end=1.0", "simulation.dt=1e-4"],
    );
    for lanes in LANES {
        let g = run_gpu(b, std::slice::from_ref(&p), lanes);
        eprintln!("adaptive GPU ({lanes} lanes): {:?}", g[0]);
        check_against_cpu(
            &format!("adaptive, {lanes} lanes"),
            std::slice::from_ref(&p),
            &g,
        );
    }
}

/// 64 plants of the paper scenario with perturbed actual parameters, three of them
/// diverging (γ1..γ3 = 1, 2, 3), two strongly adaptive, some with another dt and horizon.
fn random_plants() -> Vec<RunParams> {
    let base = scenario(
        "scenarios/paper.toml",
        &[
            "simulation.t_end=0.3",
            "simulation.dt=2e-4",
            "simulation.t_settle=0.1",
        ],
    );
    let mut rng = rand_pcg::Pcg64::seed_from_u64(20240611);
    let f = |x: &mut [f64; 3], rng: &mut rand_pcg::Pcg64| {
        for v in x.iter_mut() {
            *v *= rng.gen_range(0.8..1.2);
        }
    };
    (0..64)
        .map(|i| {
            let mut p = base.clone();
            f(&mut p.actual.arm.mass, &mut rng);
            f(&mut p.actual.drive.km, &mut rng);
            f(&mut p.actual.l, &mut rng);
            f(&mut p.actual.drive.r, &mut rng);
            f(&mut p.actual.drive.ke, &mut rng);
            f(&mut p.actual.drive.h, &mut rng);
            // γ1 = γ2 = γ3 = 1, 2, 3 diverge within 5 ms (γ2 alone = 1 does too; γ1
            // alone = 1 does not: it only adapts strongly).
            match i {
                5 => p.controller.gamma[..3].fill([1.0; 3]),
                21 => p.controller.gamma[..3].fill([2.0; 3]),
                40 => p.controller.gamma[..3].fill([3.0; 3]),
                10 | 50 => p.controller.gamma[0] = [1.0; 3],
                _ => {}
            }
            if i % 16 == 7 {
                // Another step and horizon in the same chunk.
                p.simulation.dt = 1e-4;
                p.simulation.t_end = 0.2;
            }
            p
        })
        .collect()
}

#[test]
fn random_plants_match_cpu_and_do_not_depend_on_dispatch_sizes() {
    let Some(b) = gpu() else { return };
    let plants = random_plants();
    for lanes in LANES {
        let g = run_gpu(b, &plants, lanes);
        let n_div = g.iter().filter(|m| m.diverged).count();
        assert!(
            n_div >= 1,
            "no plant diverged: the divergence path is untested"
        );
        check_against_cpu(&format!("random, {lanes} lanes"), &plants, &g);

        // Cut into chunks of 24 plants and dispatches of 7 samples: the same numbers.
        let small = GpuConfig {
            max_chunk: 24,
            plant_steps_per_dispatch: usize::MAX,
            max_steps_per_dispatch: 7,
            lanes,
        };
        let t = Instant::now();
        let g2 = b.run_chunk_with(&plants, &small).unwrap();
        eprintln!(
            "GPU ({lanes} lanes), small dispatches: {:.2} s",
            t.elapsed().as_secs_f64()
        );
        for (i, (a, c)) in g.iter().zip(&g2).enumerate() {
            // Debug text, so that the NaN e_rms of a plant diverged before t_settle compares.
            assert_eq!(
                format!("{a:?}"),
                format!("{c:?}"),
                "plant {i} ({lanes} lanes): default dispatches vs chunks of 24 plants × 7 samples"
            );
        }
    }
}

#[test]
fn traced_adaptive_run_matches_cpu() {
    let Some(b) = gpu() else { return };
    let p = scenario(
        "scenarios/adaptive.toml",
        &[
            "simulation.t_end=0.5",
            "simulation.dt=1e-4",
            "simulation.t_settle=0.2",
        ],
    );
    for lanes in LANES {
        check_traced(b, &p, lanes);
    }
}

fn check_traced(b: &GpuBackend, p: &RunParams, lanes: usize) {
    let every = 37;
    let g: RunOutput = b.simulate_traced_with(p, every, &cfg(b, lanes)).unwrap();
    let untraced = run_gpu(b, std::slice::from_ref(p), lanes);
    assert_eq!(
        g.metrics, untraced[0],
        "traced vs untraced metrics ({lanes} lanes)"
    );
    eprintln!("trace ({lanes} lanes):");
    for (label, c) in [
        ("CPU f32", simulate::<f32>(p, Some(every))),
        ("CPU f64", simulate::<f64>(p, Some(every))),
    ] {
        assert_eq!(g.trace.len(), c.trace.len(), "trace rows GPU vs {label}");
        for (r, (gr, cr)) in g.trace.iter().zip(&c.trace).enumerate() {
            // t = f32(n)·dt on the GPU and the CPU f32 path, f64 on the CPU f64 path.
            assert!(
                (gr.t - cr.t).abs() <= 1e-7 * cr.t.abs(),
                "row {r}: t GPU {} vs {label} {}",
                gr.t,
                cr.t
            );
        }
        type TF = (&'static str, fn(&edfj_mc::sim::run::TraceRow) -> [f64; 3]);
        let fields: [TF; 7] = [
            ("xi_r", |r| r.xi_r),
            ("xi_a", |r| r.xi_a),
            ("xi_e", |r| r.xi_e),
            ("wr_norm", |r| r.wr_norm),
            ("wa_norm", |r| r.wa_norm),
            ("we_norm", |r| r.we_norm),
            ("g_hat", |r| r.g_hat),
        ];
        let mut fails = Vec::new();
        for (name, f) in fields {
            for j in 0..3 {
                let scale = c.trace.iter().map(|r| f(r)[j].abs()).fold(0.0, f64::max);
                let (mut worst, mut at) = (0.0f64, 0usize);
                for (r, (gr, cr)) in g.trace.iter().zip(&c.trace).enumerate() {
                    let d = (f(gr)[j] - f(cr)[j]).abs();
                    if d.is_nan() || d > worst {
                        worst = d;
                        at = r;
                    }
                }
                let relw = worst / scale.max(f64::MIN_POSITIVE);
                eprintln!(
                    "trace vs {label}: {name}[{j}]: worst |Δ| {worst:.3e} at row {at} (GPU {:.6e}, CPU {:.6e}), largest |CPU| {scale:.3e}, relative {relw:.2e}",
                    f(&g.trace[at])[j],
                    f(&c.trace[at])[j]
                );
                if relw.is_nan() || relw > TRACE_REL {
                    fails.push(format!(
                        "{name}[{j}] vs {label}: {relw:.2e} > {TRACE_REL:.0e}"
                    ));
                }
            }
        }
        assert!(fails.is_empty(), "trace failures:\n{}", fails.join("\n"));
    }
    assert_eq!(g.final_state.len(), edfj_mc::layout::STATE_LEN);
    let c = simulate::<f32>(p, None);
    for (j, (a, b)) in g
        .final_state
        .iter()
        .zip(&c.final_state)
        .enumerate()
        .take(edfj_mc::layout::OFF_WR)
    {
        assert!(
            (a - b).abs() <= 1e-3 * b.abs().max(1.0),
            "final state[{j}]: GPU {a:e} vs CPU f32 {b:e}"
        );
    }
}

/// On lavapipe on x86-64, the compute threads are created in flush-to-zero mode and the
/// probe confirms it (src/backend/gpu/fpenv.rs); the other tests then run the plain kernel
/// on it and compare it with the IEEE CPU reference.
#[test]
fn cpu_device_threads_flush_subnormals() {
    let Some(b) = gpu() else { return };
    let ctx = b.context();
    eprintln!(
        "{}: compute threads flush subnormals: {}",
        ctx.info.name, ctx.flushes_subnormals
    );
    if ctx.is_cpu() && cfg!(target_arch = "x86_64") && ctx.info.name.contains("llvmpipe") {
        assert!(ctx.flushes_subnormals, "lavapipe's threads should flush");
    }
    if !ctx.is_cpu() {
        assert!(
            !ctx.flushes_subnormals,
            "the probe runs on CPU devices only"
        );
    }
}

#[test]
fn too_many_disturbance_windows_is_unsupported() {
    let Some(b) = gpu() else { return };
    let mut p = scenario(
        "scenarios/paper.toml",
        &["simulation.t_end=0.001", "simulation.t_settle=0.0"],
    );
    let w = p.disturbances[0].clone();
    p.disturbances = vec![w; edfj_mc::backend::gpu::pack::MAX_DIST + 1];
    match b.run_chunk(std::slice::from_ref(&p)) {
        Err(BackendError::Unsupported(m)) => eprintln!("as expected: {m}"),
        other => panic!("expected Unsupported, got {other:?}"),
    }
}

/// Throughput on the device at hand (run with `--ignored`); `EDFJ_BENCH_PLANTS` sets the
/// plant counts (default 1000,10000), `EDFJ_BENCH_STEPS` the steps per plant (default 24).
#[test]
#[ignore]
fn bench_throughput() {
    let Some(b) = gpu() else { return };
    let counts: Vec<usize> = std::env::var("EDFJ_BENCH_PLANTS")
        .unwrap_or_else(|_| "1000,10000".into())
        .split(',')
        .map(|s| s.trim().parse().unwrap())
        .collect();
    let steps: usize = std::env::var("EDFJ_BENCH_STEPS")
        .map(|s| s.parse().unwrap())
        .unwrap_or(24);
    let dt = 2e-4;
    let t_end = format!("simulation.t_end={}", steps as f64 * dt);
    let p = scenario(
        "scenarios/paper.toml",
        &[&t_end, "simulation.dt=2e-4", "simulation.t_settle=0.0"],
    );
    // The CPU backend (f32, all cores) on the same plants, for scale.
    let cpu = edfj_mc::backend::cpu::CpuBackend::new(edfj_mc::backend::Precision::F32, 0).unwrap();
    let n_cpu = 1000;
    let t = Instant::now();
    cpu.run_chunk(&vec![p.clone(); n_cpu]).unwrap();
    let w = t.elapsed().as_secs_f64();
    eprintln!(
        "bench: CPU f32 backend, {n_cpu} plants × {steps} steps: {w:.3} s, {:.3e} plant-steps/s on {}",
        (n_cpu * steps) as f64 / w,
        cpu.device()
    );
    for n in counts {
        let r = edfj_mc::bench::measure(b, &p, n, 0, 1).unwrap();
        eprintln!(
            "bench: {} plants × {} steps: {:.3} s wall (warm-up {:.2} s), {:.3e} plant-steps/s on {}",
            r.plants, r.steps, r.wall_s, r.warmup_s, r.plant_steps_per_s, r.device
        );
    }
}
