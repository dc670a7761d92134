//! Throughput per CPU-second of the scalar f64 and f32 paths and of each lane configuration
//! this processor runs, on one thread (paper scenario): `cargo run --release --example
//! lanes_prof [STEPS] [REPEATS] [FILTER]`, e.g. `2000 5 AVX-512` (the f32 lanes are named
//! `8xAVX2-f32` and `8xportable-f32`). CPU time (CLOCK_PROCESS_CPUTIME_ID)
//! rather than wall time, so that it stays meaningful on a shared machine; also the target
//! for `perf record`.
//!
//! `lanes_prof short [PLANTS] [STEPS]` measures the lane path's cost per plant for short
//! plants instead (default 100 000 plants of 2 steps, the best lane configuration, one
//! thread, results dropped as the CPU backend drops them): CPU µs per plant, and what is left
//! of it after the steps themselves (priced at the long-run cost per plant-step).

use edfj_mc::scenario::{load_str, PAPER_TOML};
use edfj_mc::sim::lanes::{run_worker, simulate_lanes, Isa, LaneConfig, Precision};
use std::sync::atomic::AtomicUsize;
#[repr(C)]
struct Timespec {
    s: i64,
    ns: i64,
}
extern "C" {
    fn clock_gettime(clk: i32, tp: *mut Timespec) -> i32;
}
fn cpu_ns() -> u64 {
    let mut t = Timespec { s: 0, ns: 0 };
    unsafe { clock_gettime(3, &mut t) };
    (t.s as u64) * 1_000_000_000 + t.ns as u64
}
struct Instant(u64);
impl Instant {
    fn now() -> Self {
        Instant(cpu_ns())
    }
    fn elapsed(&self) -> std::time::Duration {
        std::time::Duration::from_nanos(cpu_ns() - self.0)
    }
}
/// The `short` mode (see the module documentation).
fn short(args: &[String]) {
    let n: usize = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(100_000);
    let steps: usize = args.get(3).map(|s| s.parse().unwrap()).unwrap_or(2);
    let cfg = LaneConfig::auto();
    let mut p = load_str(PAPER_TOML, "paper", &[]).unwrap().run;
    p.simulation.t_settle = 0.0;
    // The long-run price of a plant-step on this configuration.
    p.simulation.t_end = 2000.0 * p.simulation.dt;
    let long = vec![p.clone(); cfg.lanes];
    let t = Instant::now();
    simulate_lanes(&long, cfg);
    let per_step = t.elapsed().as_secs_f64() / (2000 * cfg.lanes) as f64;
    p.simulation.t_end = steps as f64 * p.simulation.dt;
    let plants = vec![p; n];
    let next = AtomicUsize::new(0);
    let mut count = 0usize;
    let t = Instant::now();
    run_worker(cfg, &plants, &next, false, &mut |_, o| {
        count += o.metrics.steps;
    });
    let per_plant = t.elapsed().as_secs_f64() / n as f64;
    assert_eq!(count, n * steps, "every plant made its steps");
    println!(
        "{n} plants of {steps} steps, {} lanes {}: {:.2} µs CPU per plant, {:.2} µs per plant-step (long run): {:.2} µs per plant beyond its steps",
        cfg.lanes,
        cfg.isa.name(),
        per_plant * 1e6,
        per_step * 1e6,
        (per_plant - steps as f64 * per_step) * 1e6
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.get(1).map(String::as_str) == Some("short") {
        return short(&args);
    }
    let steps: usize = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(2000);
    let reps: usize = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(5);
    let only: Option<String> = args.get(3).cloned();
    let mut p = load_str(PAPER_TOML, "paper", &[]).unwrap().run;
    p.simulation.t_end = steps as f64 * p.simulation.dt;
    p.simulation.t_settle = 0.0;
    let cfgs: Vec<(String, LaneConfig)> = [
        (8, Isa::Avx512, Precision::F64),
        (4, Isa::Avx2, Precision::F64),
        (8, Isa::Avx2, Precision::F64),
        (4, Isa::Portable, Precision::F64),
        (8, Isa::Avx2, Precision::F32),
        (8, Isa::Portable, Precision::F32),
    ]
    .iter()
    .filter_map(|&(l, i, pr)| {
        let suffix = if pr == Precision::F32 { "-f32" } else { "" };
        LaneConfig::with_isa_in(l, i, pr).map(|c| (format!("{l}x{}{suffix}", i.name()), c))
    })
    .filter(|(n, _)| only.as_ref().is_none_or(|o| n.contains(o.as_str())))
    .collect();
    let mut best = vec![0.0f64; cfgs.len() + 1];
    let mut best_f32 = 0.0f64;
    for _ in 0..reps {
        let t = Instant::now();
        edfj_mc::sim::run::simulate::<f64>(&p, None);
        best[0] = best[0].max(steps as f64 / t.elapsed().as_secs_f64());
        let t = Instant::now();
        edfj_mc::sim::run::simulate::<f32>(&p, None);
        best_f32 = best_f32.max(steps as f64 / t.elapsed().as_secs_f64());
        for (i, (_, c)) in cfgs.iter().enumerate() {
            let plants = vec![p.clone(); c.lanes];
            let t = Instant::now();
            simulate_lanes(&plants, *c);
            best[i + 1] = best[i + 1].max((c.lanes * steps) as f64 / t.elapsed().as_secs_f64());
        }
    }
    print!("scalar {:.0}  scalar-f32 {best_f32:.0}", best[0]);
    for (i, (n, _)) in cfgs.iter().enumerate() {
        print!("  {n} {:.0} ({:.2}x)", best[i + 1], best[i + 1] / best[0]);
    }
    println!();
}
