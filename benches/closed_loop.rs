//! `cargo bench`: plant-steps per second of the CPU closed loop (paper scenario, 5000 steps),
//! on one core and on every core, for the scalar reference path (`lanes=1`, f64 and f32) and
//! the f64 SIMD lane path (`lanes=8` with AVX-512, else 4), measured by
//! [`edfj_mc::bench::measure`] — the same measurement as `edfj-mc bench` (which also
//! measures the GPU backend).

use edfj_mc::backend::cpu::CpuBackend;
use edfj_mc::backend::Precision;
use edfj_mc::bench::{measure, with_steps, DEFAULT_STEPS};
use edfj_mc::scenario::{load_str, PAPER_TOML};

fn main() {
    let paper = load_str(PAPER_TOML, "paper", &[]).expect("paper scenario");
    let p = with_steps(&paper.run, DEFAULT_STEPS);
    let cores = std::thread::available_parallelism()
        .map(|n| n.get())
        .unwrap_or(1);
    // (precision, lanes): None is the default width of the lane path.
    for (precision, lanes) in [
        (Precision::F64, Some(1)),
        (Precision::F64, None),
        (Precision::F32, Some(1)),
    ] {
        for threads in [1, cores] {
            let b = CpuBackend::with_lanes(precision, threads, lanes).expect("thread pool");
            // One plant per core on the scalar path, two full packs per core on the lanes.
            let plants = match b.lanes() {
                1 if threads == 1 => 1,
                1 => 8 * threads,
                l => 2 * l * threads,
            };
            let row = measure(&b, &p, plants, threads, 3).expect("bench run");
            println!(
                "cpu {} lanes={} threads={threads} plants={plants}: {:.0} plant-steps/s",
                precision.name(),
                b.lanes(),
                row.plant_steps_per_s
            );
        }
    }
}
