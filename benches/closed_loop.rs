//! `cargo bench`: plant-steps per second of the CPU closed loop (paper scenario, 5000 steps),
//! one plant on one core and a batch on every core, in f64 and f32, measured by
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
    for precision in [Precision::F64, Precision::F32] {
        for (threads, plants) in [(1, 1), (cores, 8 * cores)] {
            let b = CpuBackend::new(precision, threads).expect("thread pool");
            let row = measure(&b, &p, plants, threads, 3).expect("bench run");
            println!(
                "cpu {} threads={threads} plants={plants}: {:.0} plant-steps/s",
                precision.name(),
                row.plant_steps_per_s
            );
        }
    }
}
