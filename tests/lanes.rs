//! The lane path against the scalar reference path: bit-identical metrics, divergence and
//! final states, plant by plant, for every lane width and instruction set this processor has.

use edfj_mc::campaign::CampaignPlan;
use edfj_mc::model::params::RunParams;
use edfj_mc::scenario::load_file;
use edfj_mc::sim::lanes::{simulate_lanes, Isa, LaneConfig};
use edfj_mc::sim::run::{simulate, RunOutput};
use std::path::Path;

fn scenario(file: &str, sets: &[&str]) -> RunParams {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    load_file(Path::new(file), &sets).unwrap().run
}

/// The first `n` plants of a campaign scenario.
fn campaign(file: &str, n: usize, sets: &[&str]) -> Vec<RunParams> {
    let mut sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    sets.push(format!("sampling.plants={n}"));
    let scn = load_file(Path::new(file), &sets).unwrap();
    let plan = CampaignPlan::from_scenario(&scn).unwrap();
    (0..n).map(|k| plan.plant(&scn, k).unwrap().1).collect()
}

/// Every configuration this processor can run.
fn configs() -> Vec<LaneConfig> {
    let mut v = Vec::new();
    for lanes in [4, 8] {
        for isa in [Isa::Portable, Isa::Avx2, Isa::Avx512] {
            if let Some(c) = LaneConfig::with_isa(lanes, isa) {
                v.push(c);
            }
        }
    }
    v
}

/// Bit patterns of everything a run reports (NaN equal to NaN).
fn bits(o: &RunOutput) -> Vec<u64> {
    let m = &o.metrics;
    let mut v: Vec<u64> = [m.e_max, m.e_ult, m.e_rms, m.u_max, m.i_max, m.g_hat_end]
        .iter()
        .flatten()
        .map(|x| x.to_bits())
        .collect();
    v.push(m.diverged as u64);
    v.push(m.t_diverged.map_or(u64::MAX, f64::to_bits));
    v.push(m.steps as u64);
    v.extend(o.final_state.iter().map(|x| x.to_bits()));
    v
}

fn assert_identical(what: &str, plants: &[RunParams]) -> Vec<RunOutput> {
    let scalar: Vec<RunOutput> = plants.iter().map(|p| simulate::<f64>(p, None)).collect();
    for cfg in configs() {
        let lanes = simulate_lanes(plants, cfg);
        for (k, (a, b)) in scalar.iter().zip(&lanes).enumerate() {
            assert!(
                bits(a) == bits(b),
                "{what}, plant {k}, {cfg:?}: lane path differs from the scalar path\nscalar {:?}\nlanes  {:?}",
                a.metrics,
                b.metrics
            );
        }
    }
    scalar
}

#[test]
fn paper_and_adaptive_runs_are_bit_identical() {
    let paper = scenario(
        "scenarios/paper.toml",
        &["simulation.t_end=1.0", "simulation.dt=1e-4"],
    );
    let adaptive = scenario("scenarios/adaptive.toml", &["simulation.t_end=1.0"]);
    // One plant alone (the other lanes parked), and the two mixed with different dt and T.
    assert_identical("paper", std::slice::from_ref(&paper));
    assert_identical("paper and adaptive", &[paper.clone(), adaptive, paper]);
}

#[test]
fn randomised_campaign_plants_are_bit_identical() {
    let plants = campaign(
        "scenarios/paper-mc.toml",
        256,
        &["simulation.t_end=0.05", "simulation.t_settle=0.02"],
    );
    assert_identical("paper-mc", &plants);
}

#[test]
fn diverging_plants_are_bit_identical() {
    // Ξ̂a adaptation gains above ≈ 0.3 destabilise the loop within milliseconds; mixed with
    // stable plants of different horizons so that lanes are refilled at different times.
    let plants = campaign(
        "scenarios/paper-mc.toml",
        40,
        &[
            "simulation.t_end=0.08",
            "simulation.t_settle=0.01",
            "uncertainty.\"controller.gamma2\"={ dist = \"uniform\", low = 0.0, high = 0.6, shared = true }",
            "uncertainty.\"simulation.t_end\"={ dist = \"uniform\", low = 0.01, high = 0.08 }",
        ],
    );
    let out = assert_identical("diverging", &plants);
    let n_div = out.iter().filter(|o| o.metrics.diverged).count();
    assert!(
        n_div > 4 && n_div < 36,
        "expected a mix of diverging and stable plants, got {n_div} of 40 diverged"
    );
}

/// `edfj-mc run` of 29 plants of paper-mc (not a multiple of any lane width, so the last
/// pack of every chunk is padded) into `out`, on the CPU with `extra` flags.
fn run_campaign(out: &Path, extra: &[&str]) -> Vec<u8> {
    let mut args = vec![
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
    ];
    args.extend_from_slice(extra);
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_edfj-mc"))
        .args(&args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "edfj-mc {args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    std::fs::read(out.join("plants.csv")).unwrap()
}

#[test]
fn lane_path_campaign_is_invariant_and_equals_the_scalar_path() {
    let dir = tempfile::tempdir().unwrap();
    let d = |name: &str| dir.path().join(name);
    // The default CPU path is the lane path; --cpu-lanes 1 the scalar reference.
    let one = run_campaign(&d("one"), &["--threads", "1", "--chunk", "5"]);
    let two = run_campaign(&d("two"), &["--threads", "2", "--chunk", "13"]);
    assert!(
        one == two,
        "lane path: 1 thread/chunk 5 vs 2 threads/chunk 13"
    );
    let scalar = run_campaign(&d("scalar"), &["--cpu-lanes", "1"]);
    assert!(one == scalar, "lane path vs scalar path (--cpu-lanes 1)");
    let four = run_campaign(&d("four"), &["--cpu-lanes", "4", "--threads", "2"]);
    assert!(one == four, "8 (or default) lanes vs 4 lanes");

    let shards: Vec<_> = (0..3).map(|s| d(&format!("shard{s}"))).collect();
    for (s, p) in shards.iter().enumerate() {
        run_campaign(p, &["--shard", &format!("{s}/3"), "--chunk", "3"]);
    }
    let merged = d("merged");
    let mut args = vec!["merge".to_string()];
    args.extend(shards.iter().map(|p| p.display().to_string()));
    args.extend(["--out".into(), merged.display().to_string()]);
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_edfj-mc"))
        .args(&args)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "merge: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    let merged = std::fs::read(merged.join("plants.csv")).unwrap();
    assert!(one == merged, "lane path: 3 shards merged vs one run");
}
