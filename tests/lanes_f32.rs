//! The f32 lane path (`--precision f32 --cpu-lanes 8`) against one plant alone in the f32
//! lanes' arithmetic (`LaneF32`, what `replay` of such a campaign runs): bit for bit, on
//! every f32 configuration this processor runs; against the scalar f32 path (the standard
//! library's exp, sin and cos) within [`TOL_VS_CPU_F32`], the tolerance of two f32
//! computations of one plant that differ in the order of operations and the
//! transcendental functions; against the f64 reference within [`TOL_VS_CPU_F64`]; and a
//! campaign's `plants.csv` does not depend on threads or chunks.

mod common;
use common::{campaign_plants, run_bits, scenario};
use edfj_mc::model::params::RunParams;
use edfj_mc::sim::lanes::{simulate_lane_arithmetic, simulate_lanes, Isa, LaneConfig, Precision};
use edfj_mc::sim::run::{simulate, RunOutput};
use edfj_mc::validate::{PlantDiff, TOL_VS_CPU_F32, TOL_VS_CPU_F64};
use std::path::Path;

/// Every f32 configuration this processor can run (the portable one always).
fn configs() -> Vec<LaneConfig> {
    let v: Vec<LaneConfig> = [Isa::Portable, Isa::Avx2]
        .into_iter()
        .filter_map(|isa| LaneConfig::with_isa_in(8, isa, Precision::F32))
        .collect();
    assert!(!v.is_empty(), "the portable f32 lanes always exist");
    v
}

/// Every f32 lane configuration gives the bits of one plant alone in `LaneF32`; returns
/// the lane runs of the first configuration.
fn assert_bit_identical(what: &str, plants: &[RunParams]) -> Vec<RunOutput> {
    let alone: Vec<RunOutput> = plants
        .iter()
        .map(|p| simulate_lane_arithmetic(p, Precision::F32, None))
        .collect();
    let mut first = None;
    for cfg in configs() {
        let lanes = simulate_lanes(plants, cfg);
        for (k, (a, b)) in alone.iter().zip(&lanes).enumerate() {
            assert!(
                run_bits(a) == run_bits(b),
                "{what}, plant {k}, {cfg:?}: f32 lanes differ from the plant alone in LaneF32\nalone {:?}\nlanes {:?}",
                a.metrics,
                b.metrics
            );
        }
        first.get_or_insert(lanes);
    }
    first.expect("at least one configuration")
}

/// The f32 lanes against the scalar f32 and f64 paths, with the GPU's named tolerances;
/// prints the largest differences.
fn assert_close_to_scalar(what: &str, plants: &[RunParams], lanes: &[RunOutput]) {
    for (reference, tol, f) in [
        (
            "scalar f32",
            TOL_VS_CPU_F32,
            (|p: &RunParams| simulate::<f32>(p, None)) as fn(&RunParams) -> RunOutput,
        ),
        ("scalar f64", TOL_VS_CPU_F64, |p| simulate::<f64>(p, None)),
    ] {
        let mut worst = 0.0f64;
        for (k, (p, l)) in plants.iter().zip(lanes).enumerate() {
            let s = f(p);
            let d = PlantDiff::of(&l.metrics, &s.metrics);
            assert!(
                d.within(tol),
                "{what}, plant {k}: f32 lanes vs {reference} beyond {tol:e}: {d:?}\nlanes  {:?}\n{reference} {:?}",
                l.metrics,
                s.metrics
            );
            worst = worst.max(d.worst().map_or(0.0, |w| w.0));
        }
        eprintln!("{what}: largest relative difference of a metric, f32 lanes vs {reference}: {worst:e} (tolerance {tol:e})");
    }
}

#[test]
fn f32_lanes_paper_and_adaptive() {
    let paper = scenario(
        "scenarios/paper.toml",
        &["simulation.t_end=1.0", "simulation.dt=1e-4"],
    );
    let adaptive = scenario("scenarios/adaptive.toml", &["simulation.t_end=1.0"]);
    let plants = [paper.clone(), adaptive, paper];
    let lanes = assert_bit_identical("paper and adaptive", &plants);
    assert_close_to_scalar("paper and adaptive", &plants, &lanes);
}

#[test]
fn f32_lanes_randomised_campaign_plants() {
    let plants = campaign_plants(
        "scenarios/paper-mc.toml",
        64,
        &["simulation.t_end=0.05", "simulation.t_settle=0.02"],
    );
    let lanes = assert_bit_identical("paper-mc", &plants);
    assert_close_to_scalar("paper-mc", &plants, &lanes);
}

#[test]
fn f32_lanes_diverging_plants_are_reproduced() {
    // As in tests/lanes.rs: plants of which a part diverge (`common::DIVERGING`).
    let out = assert_bit_identical("diverging", &common::diverging_plants());
    common::assert_mixed_divergence(&out);
}

/// [`common::run_small_campaign`] in f32 with `extra` flags.
fn run_f32(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec!["--precision", "f32"];
    args.extend_from_slice(extra);
    common::run_small_campaign(out, &args)
}

#[test]
fn f32_lane_campaign_is_invariant() {
    let dir = tempfile::tempdir().unwrap();
    let d = |name: &str| dir.path().join(name);
    let csv = |name: &str, extra: &[&str]| {
        let o = run_f32(&d(name), extra);
        assert!(
            o.status.success(),
            "edfj-mc run --precision f32 {extra:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        std::fs::read(d(name).join("plants.csv")).unwrap()
    };
    let one = csv(
        "one",
        &["--cpu-lanes", "8", "--threads", "1", "--chunk", "5"],
    );
    let two = csv(
        "two",
        &["--cpu-lanes", "8", "--threads", "2", "--chunk", "13"],
    );
    assert!(
        one == two,
        "f32 lanes: 1 thread/chunk 5 vs 2 threads/chunk 13"
    );
    let scalar = csv("scalar", &[]);
    assert!(
        one != scalar,
        "the f32 lanes (exp_f32, f64 sin/cos) and the scalar f32 path (the standard library's) are different computations"
    );
    // A replay of a plant of the f32 lane campaign is exact (it runs in LaneF32).
    let text = String::from_utf8(one.clone()).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let row: Vec<&str> = lines
        .find(|l| l.split(',').next() == Some("3"))
        .expect("plant 3 in plants.csv")
        .split(',')
        .collect();
    let rep = d("replay3");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_edfj-mc"))
        .args([
            "replay",
            d("one").to_str().unwrap(),
            "--plant",
            "3",
            "--out",
        ])
        .arg(&rep)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "replay: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(rep.join("metrics.json")).unwrap()).unwrap();
    for metric in ["e_max", "e_ult", "e_rms", "u_max", "i_max"] {
        for joint in 0..3 {
            let col = header
                .iter()
                .position(|h| *h == format!("{metric}_{}", joint + 1))
                .unwrap();
            let stored: f64 = row[col].parse().unwrap();
            let got = m[metric][joint].as_f64().unwrap();
            assert_eq!(got, stored, "replay of f32 lane plant 3: {metric}[{joint}]");
        }
    }
    // Four f32 lanes do not exist: bad input, exit 2, before any work.
    let o = run_f32(&d("four"), &["--cpu-lanes", "4"]);
    assert_eq!(o.status.code(), Some(2), "--cpu-lanes 4 in f32");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("--cpu-lanes 4"), "names the flag: {err}");
    assert!(!d("four").exists(), "no output for bad input");
}
