//! Helpers shared by the integration tests (`mod common;` in each test file that uses them).

// Each test binary uses its own subset.
#![allow(dead_code)]

use std::path::Path;
use std::process::Command;

/// The `edfj-mc` binary built for these tests.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_edfj-mc"))
}

/// `EDFJ_REQUIRE_GPU` is set: a test that finds no GPU adapter fails instead of skipping.
pub fn gpu_required() -> bool {
    std::env::var_os("EDFJ_REQUIRE_GPU").is_some()
}

/// Prints that a GPU test skipped, and why.
pub fn skip_without_gpu(why: &dyn std::fmt::Display) {
    eprintln!("SKIPPED: no GPU adapter ({why}); set EDFJ_REQUIRE_GPU=1 to fail instead");
}

/// The run parameters of scenario `file` with `--set` overrides `sets`.
pub fn scenario(file: &str, sets: &[&str]) -> edfj_mc::model::params::RunParams {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    edfj_mc::scenario::load_file(Path::new(file), &sets)
        .unwrap()
        .run
}

/// A CSV file's header and rows, as text.
pub fn read_csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let mut r = csv::Reader::from_path(path).unwrap();
    let header = r.headers().unwrap().iter().map(String::from).collect();
    let rows = r
        .records()
        .map(|rec| rec.unwrap().iter().map(String::from).collect())
        .collect();
    (header, rows)
}

/// A CSV file of numbers: its header and rows.
pub fn read_csv_f64(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let (header, rows) = read_csv(path);
    let rows = rows
        .iter()
        .map(|r| r.iter().map(|v| v.parse::<f64>().unwrap()).collect())
        .collect();
    (header, rows)
}

/// The first `n` plants of campaign scenario `file` with `--set` overrides `sets`.
pub fn campaign_plants(
    file: &str,
    n: usize,
    sets: &[&str],
) -> Vec<edfj_mc::model::params::RunParams> {
    let mut sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    sets.push(format!("sampling.plants={n}"));
    let scn = edfj_mc::scenario::load_file(Path::new(file), &sets).unwrap();
    let plan = edfj_mc::campaign::CampaignPlan::from_scenario(&scn).unwrap();
    (0..n).map(|k| plan.plant(&scn, k).unwrap().1).collect()
}

/// Overrides of `scenarios/paper-mc.toml` under which part of the plants diverge: Ξ̂a
/// adaptation gains above ≈ 0.3 destabilise the loop within milliseconds, mixed with stable
/// plants of different horizons so that lanes are refilled at different times.
pub const DIVERGING: [&str; 4] = [
    "simulation.t_end=0.08",
    "simulation.t_settle=0.01",
    "uncertainty.\"controller.gamma2\"={ dist = \"uniform\", low = 0.0, high = 0.6, shared = true }",
    "uncertainty.\"simulation.t_end\"={ dist = \"uniform\", low = 0.01, high = 0.08 }",
];

/// The 40 plants of `scenarios/paper-mc.toml` under [`DIVERGING`].
pub fn diverging_plants() -> Vec<edfj_mc::model::params::RunParams> {
    campaign_plants("scenarios/paper-mc.toml", 40, &DIVERGING)
}

/// The runs of [`diverging_plants`] are a mix: more than 4 and fewer than 36 of the 40
/// diverged.
pub fn assert_mixed_divergence(out: &[edfj_mc::sim::run::RunOutput]) {
    let n_div = out.iter().filter(|o| o.metrics.diverged).count();
    assert!(
        n_div > 4 && n_div < 36,
        "expected a mix of diverging and stable plants, got {n_div} of {} diverged",
        out.len()
    );
}

/// Bit patterns of everything a run reports (any NaN equal to any NaN: the sign and payload
/// of a NaN depend on which operand an instruction passes through).
pub fn run_bits(o: &edfj_mc::sim::run::RunOutput) -> Vec<u64> {
    let canonical = |x: &f64| if x.is_nan() { f64::NAN } else { *x }.to_bits();
    let m = &o.metrics;
    let mut v: Vec<u64> = [m.e_max, m.e_ult, m.e_rms, m.u_max, m.i_max, m.g_hat_end]
        .iter()
        .flatten()
        .map(canonical)
        .collect();
    v.push(m.diverged as u64);
    v.push(m.t_diverged.map_or(u64::MAX, f64::to_bits));
    v.push(m.steps as u64);
    v.extend(o.final_state.iter().map(canonical));
    v
}

/// `edfj-mc run` of 29 plants of paper-mc (not a multiple of any lane width, so the last
/// pack of every chunk is padded) with a short horizon into `out`, on the CPU with `extra`
/// flags; the process's output.
pub fn run_small_campaign(out: &Path, extra: &[&str]) -> std::process::Output {
    bin()
        .args([
            "run",
            "scenarios/paper-mc.toml",
            "--out",
            out.to_str().unwrap(),
            "--plants",
            "29",
            "--set",
            "simulation.t_end=0.05",
            "--set",
            "simulation.t_settle=0.02",
            "--backend",
            "cpu",
        ])
        .args(extra)
        .output()
        .unwrap()
}
