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
