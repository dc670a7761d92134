//! The lane path against the scalar reference path, plant by plant, for every lane width and
//! instruction set this processor has: every metric and the final state within [`REL`]
//! relative (the lane types' exp uses fused multiply-adds, the `f64` reference does not),
//! `diverged`, `t_diverged` and the step count
//! identical; and bit-identical to one plant alone in the lanes' arithmetic
//! (`simulate_lane_arithmetic`, what `replay` of a lane-path campaign runs), so that a
//! plant's bits depend neither on its lane, pack or width nor on the path that replays it.

use edfj_mc::campaign::CampaignPlan;
use edfj_mc::model::params::RunParams;
use edfj_mc::scenario::load_file;
use edfj_mc::sim::lanes::{simulate_lane_arithmetic, simulate_lanes, Isa, LaneConfig};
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

/// Largest relative difference allowed between the lane and the scalar path, on every
/// metric and every entry of the final state (the acceptance bound).
const REL: f64 = 1e-9;
/// Absolute floor of the comparison, for values that are zero up to rounding (adapted
/// weights that stay near 0).
const ABS: f64 = 1e-15;

/// Bit patterns of everything a run reports (any NaN equal to any NaN: the sign and payload
/// of a NaN depend on which operand an instruction passes through).
fn bits(o: &RunOutput) -> Vec<u64> {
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

/// How many of [`values`] are metrics (six per-joint metrics × 3 joints).
const N_METRICS: usize = 18;

/// The reported numbers, named: metrics, then the final state.
fn values(o: &RunOutput) -> Vec<(String, f64)> {
    let m = &o.metrics;
    let mut v = Vec::new();
    for (name, a) in [
        ("e_max", m.e_max),
        ("e_ult", m.e_ult),
        ("e_rms", m.e_rms),
        ("u_max", m.u_max),
        ("i_max", m.i_max),
        ("g_hat_end", m.g_hat_end),
    ] {
        v.extend(
            a.iter()
                .enumerate()
                .map(|(i, x)| (format!("{name}[{i}]"), *x)),
        );
    }
    v.extend(
        o.final_state
            .iter()
            .enumerate()
            .map(|(i, x)| (format!("x[{i}]"), *x)),
    );
    v
}

/// Whether `a` and `b` agree within [`REL`] (both NaN counts as agreement).
fn close(a: f64, b: f64) -> bool {
    a == b || (a.is_nan() && b.is_nan()) || (a - b).abs() <= REL * a.abs().max(b.abs()) + ABS
}

/// The lane path agrees with the scalar path within [`REL`], with identical divergence and
/// step counts, and every lane configuration gives the bits of one plant alone in the lanes'
/// arithmetic; returns the scalar runs.
fn assert_agree(what: &str, plants: &[RunParams]) -> Vec<RunOutput> {
    let scalar: Vec<RunOutput> = plants.iter().map(|p| simulate::<f64>(p, None)).collect();
    let alone: Vec<RunOutput> = plants
        .iter()
        .map(|p| simulate_lane_arithmetic(p, None))
        .collect();
    let mut worst = 0.0f64;
    for cfg in configs() {
        let lanes = simulate_lanes(plants, cfg);
        for (k, (a, b)) in scalar.iter().zip(&lanes).enumerate() {
            let (ma, mb) = (&a.metrics, &b.metrics);
            assert!(
                (ma.diverged, ma.t_diverged, ma.steps) == (mb.diverged, mb.t_diverged, mb.steps),
                "{what}, plant {k}, {cfg:?}: divergence or step count differs\nscalar {ma:?}\nlanes  {mb:?}"
            );
            assert_eq!(
                a.final_state.len(),
                b.final_state.len(),
                "{what}, plant {k}"
            );
            for (i, ((name, x), (_, y))) in values(a).into_iter().zip(values(b)).enumerate() {
                assert!(
                    close(x, y),
                    "{what}, plant {k}, {cfg:?}: {name} scalar {x:e}, lanes {y:e} (relative tolerance {REL:e})"
                );
                // The largest relative difference on a metric of a converged plant (what
                // the acceptance bound is about).
                if i < N_METRICS && !ma.diverged && x != y {
                    worst = worst.max((x - y).abs() / x.abs().max(y.abs()));
                }
            }
        }
        for (k, (a, b)) in alone.iter().zip(&lanes).enumerate() {
            assert!(
                bits(a) == bits(b),
                "{what}, plant {k}, {cfg:?}: lane path differs from the plant alone in the lanes' arithmetic\nalone {:?}\nlanes {:?}",
                a.metrics,
                b.metrics
            );
        }
    }
    eprintln!("{what}: largest relative difference of a metric, lanes vs scalar: {worst:e}");
    scalar
}

#[test]
fn paper_and_adaptive_runs_agree() {
    let paper = scenario(
        "scenarios/paper.toml",
        &["simulation.t_end=1.0", "simulation.dt=1e-4"],
    );
    let adaptive = scenario("scenarios/adaptive.toml", &["simulation.t_end=1.0"]);
    // One plant alone (the other lanes parked), and the two mixed with different dt and T.
    assert_agree("paper", std::slice::from_ref(&paper));
    assert_agree("paper and adaptive", &[paper.clone(), adaptive, paper]);
}

#[test]
fn randomised_campaign_plants_agree() {
    let plants = campaign(
        "scenarios/paper-mc.toml",
        256,
        &["simulation.t_end=0.05", "simulation.t_settle=0.02"],
    );
    assert_agree("paper-mc", &plants);
}

#[test]
fn diverging_plants_agree() {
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
    let out = assert_agree("diverging", &plants);
    let n_div = out.iter().filter(|o| o.metrics.diverged).count();
    assert!(
        n_div > 4 && n_div < 36,
        "expected a mix of diverging and stable plants, got {n_div} of 40 diverged"
    );
}

/// Two `plants.csv` files with the same rows and columns, whose numeric fields agree within
/// [`REL`] (the lane path vs the scalar path) and whose other fields (`diverged`, `pass`, an
/// empty `t_diverged`) are equal; `t_diverged` is equal exactly.
fn assert_csv_agree(lanes: &[u8], scalar: &[u8]) {
    let (a, b) = (
        String::from_utf8_lossy(lanes),
        String::from_utf8_lossy(scalar),
    );
    let (la, lb): (Vec<&str>, Vec<&str>) = (a.lines().collect(), b.lines().collect());
    assert_eq!(la.len(), lb.len(), "plants.csv row count, lanes vs scalar");
    assert_eq!(la[0], lb[0], "plants.csv header, lanes vs scalar");
    let header: Vec<&str> = la[0].split(',').collect();
    for (row, (ra, rb)) in la.iter().zip(&lb).enumerate().skip(1) {
        for ((name, x), y) in header.iter().zip(ra.split(',')).zip(rb.split(',')) {
            let agree = match (x.parse::<f64>(), y.parse::<f64>()) {
                (Ok(u), Ok(v)) if *name != "t_diverged" => close(u, v),
                _ => x == y,
            };
            assert!(
                agree,
                "plants.csv row {row}, {name}: lanes {x}, scalar {y} (relative tolerance {REL:e})"
            );
        }
    }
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
fn lane_path_campaign_is_invariant_and_agrees_with_the_scalar_path() {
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
    assert_csv_agree(&one, &scalar);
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
